"""Azure Kinect ROS driver body markers (id = body·100 + K4ABT joint index) → SkeletonFrames, ROS-free.

The node turns `visualization_msgs/MarkerArray` into (id, x, y, z, stamp_ns) tuples (ADD markers only)
and calls `MarkerBridge.convert`.
"""
from __future__ import annotations

from enum import Enum
from typing import Iterable

import numpy as np

from bubble_ros.input.skeleton import JOINT_NAMES, SkeletonFrame, TrackingState

MARKER_ID_STRIDE = 100


class MarkerAxes(Enum):
    """Axis convention of the marker positions."""

    OPTICAL_Y_DOWN = "optical"   # K4A depth camera: x right, y down, z forward → x and y negated (180° about z)
    Y_UP = "y_up"                # already Kinect camera space: x to the sensor's left, y up, z away


Marker = tuple[int, float, float, float, int]


class MarkerBridge:
    """Groups markers by body; joints a body lacks are NOT_TRACKED at the origin. Rejections counted."""

    def __init__(self, axes: MarkerAxes = MarkerAxes.OPTICAL_Y_DOWN) -> None:
        self.axes = axes
        self.counters: dict[str, int] = {"bad_joint_index": 0, "nonfinite": 0, "negative_id": 0}

    def convert(self, markers: Iterable[Marker]) -> list[SkeletonFrame]:
        """SkeletonFrames sorted by body id; the stamp of a body is the newest of its markers."""
        n = len(JOINT_NAMES)
        bodies: dict[int, tuple[np.ndarray, np.ndarray, list[int]]] = {}
        flip = -1.0 if self.axes is MarkerAxes.OPTICAL_Y_DOWN else 1.0
        for marker_id, x, y, z, stamp_ns in markers:
            marker_id = int(marker_id)
            if marker_id < 0:
                self.counters["negative_id"] += 1
                continue
            body, joint = divmod(marker_id, MARKER_ID_STRIDE)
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
            pos, state, stamps = bodies[body]
            pos[joint] = p
            state[joint] = TrackingState.TRACKED
            stamps.append(int(stamp_ns))
        frames = []
        for body in sorted(bodies):
            pos, state, stamps = bodies[body]
            conf = (state == TrackingState.TRACKED).astype(np.float32)
            frames.append(SkeletonFrame(max(stamps), body, JOINT_NAMES, pos, conf, state))
        return frames
