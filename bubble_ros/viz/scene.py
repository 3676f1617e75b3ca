"""The Rerun scene's frames and entity paths: a z-up world, the camera placed in it, skeletons under the camera.

Skeletons arrive in camera coordinates (Kinect space: x the sensor's left, y up, z away). They are logged
as they are under `world/camera`, whose Transform3D is the stabilizer's own camera→world map
(world = scale · R · camera + translation), so the viewer draws the visitor where the wands are.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
import rerun as rr

from bubble_ros.input.stabilizer import StabilizerConfig
from bubble_ros.render.errors import RenderError

TIMELINE = "ros_time"  # the message stamps
WORLD = "world"
CAMERA = "world/camera"
SKELETON = f"{CAMERA}/skeleton"
WANDS = "world/wands"  # film, wire and droplets are world/film, world/wire, world/droplets
TRAJECTORIES = "world/trajectories"
DIAGNOSTICS = "diagnostics"
RATES = f"{DIAGNOSTICS}/rates"  # what the logger itself receives per second of stamp time
CAMERA_AXIS_LENGTH_M = 0.25


class SkeletonSource(Enum):
    """Which skeleton stream a body belongs to; each has its own entity subtree and colours."""

    TRACKED = "tracked"  # what the body tracker reports (noisy, with tracking states)
    GROUND_TRUTH = "ground_truth"  # the synthetic source's noiseless body (/bubble/skeleton/ground_truth)

    @classmethod
    def of_topic(cls, topic: str) -> SkeletonSource:
        """The source a Skeleton topic carries (…/ground_truth is the truth, anything else is tracked)."""
        return cls.GROUND_TRUTH if topic.rstrip("/").endswith("/ground_truth") else cls.TRACKED


def body_entity(source: SkeletonSource, body_id: int) -> str:
    """Entity of one body of one source, below the camera frame."""
    return f"{SKELETON}/{source.value}/body_{int(body_id)}"


@dataclass(frozen=True)
class CameraPose:
    """Camera→world map of the stabilizer: world = scale · rotation · camera + translation."""

    translation: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...]  # 3x3, rows
    scale: float = 1.0

    @classmethod
    def from_stabilizer(cls, config: StabilizerConfig | None = None) -> CameraPose:
        """The pose a stabilizer with this config uses (its defaults when None)."""
        config = config or StabilizerConfig()
        rows = tuple(tuple(float(v) for v in row) for row in config.rotation())
        x, y, z = (float(v) for v in config.camera_translation_m)
        return cls((x, y, z), rows, float(config.scale))  # type: ignore[arg-type]

    @classmethod
    def of(cls, translation: Sequence[float] | np.ndarray, rotation: Sequence[Sequence[float]] | np.ndarray,
           scale: float = 1.0) -> CameraPose:
        """A pose from a 3-vector and a 3x3 rotation (e.g. a /tf_static transform, which has no scale)."""
        rows = tuple(tuple(float(v) for v in row) for row in np.asarray(rotation, dtype=np.float64).reshape(3, 3))
        x, y, z = (float(v) for v in np.asarray(translation, dtype=np.float64).reshape(3))
        return cls((x, y, z), rows, float(scale))  # type: ignore[arg-type]

    def validate(self) -> None:
        """RenderError unless the pose is finite, a proper rotation and a positive scale."""
        r = np.asarray(self.rotation, dtype=np.float64)
        t = np.asarray(self.translation, dtype=np.float64)
        if r.shape != (3, 3) or t.shape != (3,) or not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
            raise RenderError(f"camera pose needs a finite 3-vector and 3x3 rotation, got {self}")
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) <= 0:
            raise RenderError(f"camera rotation must be orthonormal with determinant +1, got {self.rotation}")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise RenderError(f"camera scale must be > 0, got {self.scale}")

    def to_world(self, p_camera: Sequence[float] | np.ndarray) -> np.ndarray:
        """World position(s) of camera-frame point(s) (N x 3 or 3)."""
        p = np.asarray(p_camera, dtype=np.float64)
        return self.scale * (p @ np.asarray(self.rotation).T) + np.asarray(self.translation)

    def transform(self) -> rr.Transform3D:
        """The pose as Rerun's parent-from-child Transform3D of the camera entity."""
        return rr.Transform3D(translation=self.translation, mat3x3=np.asarray(self.rotation, dtype=np.float32),
                              scale=self.scale)


def static_scene(pose: CameraPose) -> list[tuple[str, object]]:
    """The static records every recording file starts with: z-up world, camera transform and its axes."""
    return [(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP),
            (CAMERA, pose.transform()),
            (CAMERA, rr.TransformAxes3D(CAMERA_AXIS_LENGTH_M))]
