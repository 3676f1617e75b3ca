"""Static frames as tf2 keeps them: every /tf_static transform (parent→child), composed along a chain.

ROS-free: a transform is anything shaped like geometry_msgs/TransformStamped (rclpy's message or the one
rosbags decodes), so the visualizer node and bubble_bag_to_rrd place the skeletons the same way. A pose is
parent-from-child: p_parent = rotation · p_child + translation.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from bubble_ros.io.shapes import HeaderLike, XyzLike


class QuaternionLike(XyzLike, Protocol):
    """geometry_msgs/Quaternion."""

    @property
    def w(self) -> float: ...


class TransformLike(Protocol):
    """geometry_msgs/Transform."""

    @property
    def translation(self) -> XyzLike: ...
    @property
    def rotation(self) -> QuaternionLike: ...


class TransformStampedLike(Protocol):
    """geometry_msgs/TransformStamped: header.frame_id is the parent, child_frame_id the child."""

    @property
    def header(self) -> HeaderLike: ...
    @property
    def child_frame_id(self) -> str: ...
    @property
    def transform(self) -> TransformLike: ...


def frame_name(frame_id: str) -> str:
    """A frame id as tf2 compares it (tf2 dropped the leading '/' of ROS 1 names)."""
    return frame_id.lstrip("/")


@dataclass(frozen=True)
class FramePose:
    """A parent-from-child rigid transform: translation (3,) and rotation (3, 3)."""

    translation: np.ndarray
    rotation: np.ndarray

    @classmethod
    def identity(cls) -> FramePose:
        return cls(np.zeros(3), np.eye(3))

    def then(self, child: FramePose) -> FramePose:
        """parent←self.child composed with that child←child.child: parent-from-grandchild."""
        return FramePose(self.rotation @ child.translation + self.translation, self.rotation @ child.rotation)

    def key(self) -> tuple[float, ...]:
        """The pose as a hashable tuple (a repeated broadcast gives the same key)."""
        return tuple(self.translation.tolist()) + tuple(self.rotation.ravel().tolist())


def pose_of(msg: TransformStampedLike) -> tuple[np.ndarray, np.ndarray]:
    """(translation 3, rotation 3x3) of a transform; ValueError unless finite with a nonzero quaternion."""
    t, q = msg.transform.translation, msg.transform.rotation
    translation = np.array([t.x, t.y, t.z], dtype=np.float64)
    quaternion = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    norm = float(np.linalg.norm(quaternion))
    if not (np.all(np.isfinite(translation)) and np.all(np.isfinite(quaternion))) or norm < 1e-9:
        raise ValueError(f"transform {msg.header.frame_id}→{msg.child_frame_id} is not finite or has a zero "
                         f"quaternion: t={translation.tolist()}, q={quaternion.tolist()}")
    return translation, Rotation.from_quat(quaternion / norm).as_matrix()


class StaticFrames:
    """The static tf tree: each child frame's parent and pose (the newest transform per child wins, as in
    tf2's buffer), and the pose of any frame in any of its ancestors by composing the chain between them."""

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, FramePose]] = {}

    def __len__(self) -> int:
        return len(self._parent)

    def add(self, transform: TransformStampedLike) -> None:
        """Keep one transform; ValueError (nothing kept) when it is not finite, has a zero quaternion or
        names its own frame as its parent."""
        parent, child = frame_name(transform.header.frame_id), frame_name(transform.child_frame_id)
        if not child or parent == child:
            raise ValueError(f"transform {parent!r}→{child!r} needs two different frames")
        translation, rotation = pose_of(transform)
        self._parent[child] = (parent, FramePose(translation, rotation))

    def add_all(self, transforms: Iterable[TransformStampedLike]) -> list[str]:
        """Keep every usable transform of a TFMessage; returns why each of the others was refused."""
        refused = []
        for transform in transforms:
            try:
                self.add(transform)
            except ValueError as exc:
                refused.append(str(exc))
        return refused

    def pose(self, root: str, frame: str) -> FramePose | None:
        """root-from-frame, composed along frame's parents up to root; None when root is not an ancestor of
        frame (a missing link, a cycle)."""
        root, frame = frame_name(root), frame_name(frame)
        chain: list[FramePose] = []
        current = frame
        while current != root:
            link = self._parent.get(current)
            if link is None or len(chain) > len(self._parent):  # no parent, or a cycle
                return None
            current, pose = link
            chain.append(pose)
        out = FramePose.identity()
        for pose in reversed(chain):  # root's child first
            out = out.then(pose)
        return out


class CameraFrames:
    """Where the skeletons' frame sits in the world: the /tf_static chain world→…→the frame the skeletons
    arrive in (the newest skeleton's frame_id; `camera` until one says), e.g. world→camera_base (the
    stabilizer's pose) →depth_camera_link (a camera driver's own static tree). Gives each new pose once."""

    def __init__(self, world: str, camera: str) -> None:
        self.frames = StaticFrames()
        self.world = frame_name(world)
        self.target = frame_name(camera)
        self._given: tuple[float, ...] | None = None

    def add(self, transforms: Iterable[TransformStampedLike]) -> list[str]:
        """Keep a TFMessage's transforms; returns why each unusable one was refused."""
        return self.frames.add_all(transforms)

    def follow(self, frame_id: str) -> bool:
        """Place skeletons of this frame from now on ('' keeps the current one); True if it changed."""
        frame = frame_name(frame_id)
        if not frame or frame == self.target:
            return False
        self.target = frame
        return True

    def new_pose(self) -> FramePose | None:
        """world-from-target if the chain reaches it and differs from the pose given last, else None (the last
        pose stays while the chain is incomplete). The caller marks it given with `given`."""
        pose = self.frames.pose(self.world, self.target)
        if pose is None or pose.key() == self._given:
            return None
        return pose

    def given(self, pose: FramePose) -> None:
        """The pose was applied (or refused for good): not handed out again."""
        self._given = pose.key()
