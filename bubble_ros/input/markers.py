"""Azure Kinect ROS driver body markers (id = body·100 + K4ABT joint index) → SkeletonFrames, ROS-free.

The node turns each `visualization_msgs/MarkerArray` into (id, x, y, z, stamp_ns, action, frame_id) tuples
and calls `MarkerBridge.bodies`. Markers apply in order, as RViz applies them: ADD sets a joint, DELETE
removes that marker's body, DELETEALL removes every body so far (neither ever becomes a body).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from enum import Enum, IntEnum
from typing import NamedTuple

import numpy as np

from bubble_ros.input.skeleton import JOINT_NAMES, SkeletonFrame, TrackingState

MARKER_ID_STRIDE = 100


class MarkerAxes(Enum):
    """Axis convention of the marker positions."""

    OPTICAL_Y_DOWN = "optical"   # K4A depth camera: x right, y down, z forward → x and y negated (180° about z)
    Y_UP = "y_up"                # already Kinect camera space: x to the sensor's left, y up, z away


class MarkerAction(IntEnum):
    """visualization_msgs/Marker actions (MODIFY is ADD's other name)."""

    ADD = 0
    DELETE = 2
    DELETEALL = 3


# (id, x, y, z, stamp_ns) of an ADD marker, optionally followed by its action and header.frame_id.
Marker = tuple[int, float, float, float, int] | tuple[int, float, float, float, int, int, str]


class TrackedBody(NamedTuple):
    """A body of the markers and the frame its positions are in (the markers' header.frame_id; '' if unset)."""

    frame: SkeletonFrame
    frame_id: str


class MarkerBridge:
    """Groups markers by body; joints a body lacks are NOT_TRACKED at the origin. Rejections counted in
    `counters`; deletions and unknown actions in `actions`."""

    def __init__(self, axes: MarkerAxes = MarkerAxes.OPTICAL_Y_DOWN) -> None:
        self.axes = axes
        self.counters: dict[str, int] = {"bad_joint_index": 0, "nonfinite": 0, "negative_id": 0}
        self.actions: Counter[str] = Counter()  # deleted_bodies, delete_all, unknown_action

    def convert(self, markers: Iterable[Marker]) -> list[SkeletonFrame]:
        """SkeletonFrames sorted by body id; the stamp of a body is the newest of its markers."""
        return [body.frame for body in self.bodies(markers)]

    def bodies(self, markers: Iterable[Marker]) -> list[TrackedBody]:
        """The bodies left after applying the markers in order, sorted by body id, each with its frame_id."""
        n = len(JOINT_NAMES)
        bodies: dict[int, tuple[np.ndarray, np.ndarray, list[int]]] = {}
        frames: dict[int, str] = {}
        flip = -1.0 if self.axes is MarkerAxes.OPTICAL_Y_DOWN else 1.0
        for marker in markers:
            marker_id, x, y, z, stamp_ns = marker[:5]
            action = int(marker[5]) if len(marker) > 5 else MarkerAction.ADD
            if action == MarkerAction.DELETEALL:
                self.actions["delete_all"] += 1
                bodies.clear()
                continue
            if action not in (MarkerAction.ADD, MarkerAction.DELETE):
                self.actions["unknown_action"] += 1
                continue
            marker_id = int(marker_id)
            if marker_id < 0:
                self.counters["negative_id"] += 1
                continue
            body, joint = divmod(marker_id, MARKER_ID_STRIDE)
            if action == MarkerAction.DELETE:
                if bodies.pop(body, None) is not None:
                    self.actions["deleted_bodies"] += 1
                continue
            if joint >= n:
                self.counters["bad_joint_index"] += 1
                continue
            p = np.array([flip * x, flip * y, z], dtype=np.float64)
            with np.errstate(over="ignore"):  # finite as the float32 of a Skeleton (1e300 is not)
                finite = bool(np.all(np.isfinite(p.astype(np.float32))))
            if not finite:
                self.counters["nonfinite"] += 1
                continue
            if body not in bodies:
                bodies[body] = (np.zeros((n, 3), np.float32), np.zeros(n, np.uint8), [])
                frames[body] = str(marker[6]) if len(marker) > 6 else ""
            pos, state, stamps = bodies[body]
            pos[joint] = p
            state[joint] = TrackingState.TRACKED
            stamps.append(int(stamp_ns))
        found = []
        for body in sorted(bodies):
            pos, state, stamps = bodies[body]
            conf = (state == TrackingState.TRACKED).astype(np.float32)
            found.append(TrackedBody(SkeletonFrame(max(stamps), body, JOINT_NAMES, pos, conf, state), frames[body]))
        return found
