"""One tracked body in Kinect camera space: right-handed, x to the sensor's left, y up, z away from it (metres)."""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from bubble_ros.input.errors import InputError


class TrackingState(IntEnum):
    """Per-joint tracking state; values match the TRACKING_* constants of msg/Skeleton.msg."""

    NOT_TRACKED = 0
    INFERRED = 1
    TRACKED = 2


# K4ABT (Azure Kinect Body Tracking) joint order: index i here is k4abt_joint_id_t value i.
JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "spine_navel", "spine_chest", "neck",
    "clavicle_left", "shoulder_left", "elbow_left", "wrist_left",
    "hand_left", "handtip_left", "thumb_left",
    "clavicle_right", "shoulder_right", "elbow_right", "wrist_right",
    "hand_right", "handtip_right", "thumb_right",
    "hip_left", "knee_left", "ankle_left", "foot_left",
    "hip_right", "knee_right", "ankle_right", "foot_right",
    "head", "nose", "eye_left", "ear_left", "eye_right", "ear_right",
)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}


@dataclass(frozen=True, eq=False)
class SkeletonFrame:
    """Joints of one body at one stamp as parallel arrays; validated on construction."""

    stamp_ns: int
    body_id: int
    joint_names: tuple[str, ...]
    positions: np.ndarray        # float32 (J,3), camera frame, metres
    confidence: np.ndarray       # float32 (J,) in [0,1]
    tracking_state: np.ndarray   # uint8 (J,) TrackingState values

    def __post_init__(self) -> None:
        if not isinstance(self.stamp_ns, (int, np.integer)) or isinstance(self.stamp_ns, bool):
            raise InputError(f"stamp_ns must be an int (nanoseconds), got {type(self.stamp_ns).__name__}")
        if self.body_id < 0:
            raise InputError(f"body_id must be >= 0, got {self.body_id}")
        names = tuple(self.joint_names)
        n = len(names)
        positions = np.ascontiguousarray(self.positions, dtype=np.float32)
        confidence = np.ascontiguousarray(self.confidence, dtype=np.float32)
        states = np.ascontiguousarray(self.tracking_state, dtype=np.uint8)
        if positions.shape != (n, 3):
            raise InputError(f"positions must have shape ({n}, 3) for {n} joints, got {positions.shape}")
        if confidence.shape != (n,) or states.shape != (n,):
            raise InputError(f"confidence and tracking_state must have shape ({n},), "
                             f"got {confidence.shape} and {states.shape}")
        if np.any(states > TrackingState.TRACKED):
            raise InputError("tracking_state values must be 0 (not tracked), 1 (inferred) or 2 (tracked)")
        if len(set(names)) != n:
            raise InputError("joint_names must be unique")
        object.__setattr__(self, "stamp_ns", int(self.stamp_ns))
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "confidence", confidence)
        object.__setattr__(self, "tracking_state", states)

    def index(self, name: str) -> int:
        """Index of joint `name`; InputError naming the available joints when absent."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise InputError(f"joint {name!r} not in frame (has {', '.join(self.joint_names)})") from None

    def has_joint(self, name: str) -> bool:
        """True when the frame carries joint `name`."""
        return name in self.joint_names

    def position(self, name: str) -> np.ndarray:
        """Position (3,) float64 of joint `name`."""
        return self.positions[self.index(name)].astype(np.float64)

    def state(self, name: str) -> TrackingState:
        """Tracking state of joint `name`."""
        return TrackingState(int(self.tracking_state[self.index(name)]))


def make_frame(stamp_ns: int, body_id: int, positions: np.ndarray,
               states: np.ndarray | None = None, confidence: np.ndarray | None = None,
               joint_names: tuple[str, ...] = JOINT_NAMES) -> SkeletonFrame:
    """Build a SkeletonFrame with default all-tracked states and full confidence."""
    n = len(joint_names)
    if states is None:
        states = np.full(n, TrackingState.TRACKED, dtype=np.uint8)
    if confidence is None:
        confidence = np.where(np.asarray(states) == TrackingState.TRACKED, 1.0,
                              np.where(np.asarray(states) == TrackingState.INFERRED, 0.5, 0.0))
    return SkeletonFrame(stamp_ns, body_id, joint_names, positions, confidence, states)
