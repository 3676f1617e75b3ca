"""/tf_static of the camera: the stabilizer's camera→world map as a static transform, and a listener for it.

The stabilizer maps every skeleton from its frame into the world with StabilizerConfig's camera pose
(world = scale · R · camera + translation). It broadcasts that pose as tf2's static broadcaster does
(reliable and transient local, so a late joiner gets it), parent the world frame (the wands' frame_id),
child `camera_frame_id` (the skeleton publisher's frame_id), so RViz, Foxglove and the visualizer place
the skeletons where the wands are. tf has no scale: a scale other than 1 is
left out (and said once in the log).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from enum import Enum

import numpy as np
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from scipy.spatial.transform import Rotation
from tf2_msgs.msg import TFMessage

from bubble_ros.input.stabilizer import StabilizerConfig
from bubble_ros.nodes import qos
from bubble_ros.nodes.params import Param, declare

CAMERA_FRAME = Param("camera_frame_id", "camera", "Frame of the camera's skeletons (the skeleton publisher's "
                     "frame_id): the child of the world→camera transform on /tf_static.")
WORLD_FRAME = Param("world_frame_id", "world", "Parent frame of the camera transform read from /tf_static "
                    "(the stabilizer's frame_id).")
BROADCASTER_PARAMS = (CAMERA_FRAME,)
LISTENER_PARAMS = (CAMERA_FRAME, WORLD_FRAME)


def camera_transform(config: StabilizerConfig) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """(translation, quaternion x, y, z, w) of the camera in the world, from the stabilizer's config."""
    x, y, z = (float(v) for v in config.camera_translation_m)
    quaternion = Rotation.from_matrix(config.rotation()).as_quat()
    return (x, y, z), tuple(float(v) for v in quaternion)


def transform_msg(config: StabilizerConfig, parent: str, child: str, stamp) -> TransformStamped:
    """The world→camera TransformStamped (header.frame_id = parent, child_frame_id = child)."""
    (x, y, z), (qx, qy, qz, qw) = camera_transform(config)
    msg = TransformStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = parent
    msg.child_frame_id = child
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = x, y, z
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = qx, qy, qz, qw
    return msg


def pose_of(msg: TransformStamped) -> tuple[np.ndarray, np.ndarray]:
    """(translation 3, rotation 3x3) of a transform; ValueError unless finite with a nonzero quaternion."""
    t, q = msg.transform.translation, msg.transform.rotation
    translation = np.array([t.x, t.y, t.z], dtype=np.float64)
    quaternion = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    norm = float(np.linalg.norm(quaternion))
    if not (np.all(np.isfinite(translation)) and np.all(np.isfinite(quaternion))) or norm < 1e-9:
        raise ValueError(f"transform {msg.header.frame_id}→{msg.child_frame_id} is not finite or has a zero "
                         f"quaternion: t={translation.tolist()}, q={quaternion.tolist()}")
    return translation, Rotation.from_quat(quaternion / norm).as_matrix()


class CameraTfBroadcaster:
    """The stabilizer's camera pose on /tf_static as world→camera_frame_id, sent once (latched).

    Only that frame: a skeleton in another frame (a markers source keeps its own) is mapped with the same
    pose, but its frame may already have a parent in the driver's own tf tree, so it is counted and said
    once rather than given a second parent.
    """

    def __init__(self, node: Node, config: StabilizerConfig, parent: str) -> None:
        self.node = node
        self.params = declare(node, BROADCASTER_PARAMS)
        self.child = self.params["camera_frame_id"]
        self.other_frames = 0  # skeletons whose frame_id is neither empty nor camera_frame_id
        stamp = node.get_clock().now().to_msg()
        self.message = TFMessage(transforms=[transform_msg(config, parent, self.child, stamp)])
        self.pub = node.create_publisher(TFMessage, qos.TF_STATIC, qos.TF_STATIC_PUB_QOS)
        if config.scale != 1.0:
            node.get_logger().warning(f"/tf_static carries no scale: the camera transform leaves out scale "
                                      f"{config.scale:g} (the wands use it)")
        self.pub.publish(self.message)

    def check(self, frame_id: str) -> bool:
        """False (counted; said once) for a skeleton in a frame other than the one broadcast."""
        if not frame_id or frame_id.lstrip("/") == self.child:
            return True
        self.other_frames += 1
        if self.other_frames == 1:
            self.node.get_logger().warning(f"skeletons arrive in frame {frame_id!r} but /tf_static places "
                                           f"{self.child!r} (parameter camera_frame_id); the wands are right, "
                                           "RViz/Foxglove cannot place those skeletons")
        return False


class PoseSource(Enum):
    """Where the visualizer's camera pose comes from."""

    DEFAULT = "default"      # StabilizerConfig's defaults, until /tf_static has world→camera
    TF_STATIC = "tf_static"  # the newest world→camera transform on /tf_static


class CameraTfListener:
    """Reads world→camera_frame_id from /tf_static and hands each new pose to `on_pose(translation, rotation)`."""

    def __init__(self, node: Node, on_pose: Callable[[np.ndarray, np.ndarray], None]) -> None:
        self.node = node
        self.on_pose = on_pose
        self.params = declare(node, LISTENER_PARAMS)
        self.source = PoseSource.DEFAULT
        self.counters: Counter[str] = Counter({"tf_applied": 0, "tf_rejected": 0})
        self._last: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        node.create_subscription(TFMessage, qos.TF_STATIC, self.on_tf_static, qos.TF_STATIC_QOS)
        node.get_logger().info(f"camera pose: the stabilizer's defaults until /tf_static has "
                               f"{self.params['world_frame_id']}→{self.params['camera_frame_id']}")

    def on_tf_static(self, msg: TFMessage) -> None:
        """Apply the world→camera transform of a TFMessage (other transforms are not ours)."""
        for transform in msg.transforms:
            if (transform.header.frame_id.lstrip("/") != self.params["world_frame_id"]
                    or transform.child_frame_id.lstrip("/") != self.params["camera_frame_id"]):
                continue
            try:
                translation, rotation = pose_of(transform)
                key = (tuple(translation.tolist()), tuple(rotation.ravel().tolist()))
                if key == self._last:
                    continue  # the same pose again (a repeated static broadcast): nothing to redo
                self.on_pose(translation, rotation)  # may refuse it with a ValueError too
            except ValueError as exc:
                self.counters["tf_rejected"] += 1
                self.node.get_logger().warning(f"/tf_static camera pose rejected: {exc}")
                continue
            self._last = key
            self.counters["tf_applied"] += 1
            if self.source is PoseSource.DEFAULT:
                self.node.get_logger().info(f"camera pose from /tf_static: t={np.round(translation, 4).tolist()}")
            self.source = PoseSource.TF_STATIC

    def values(self) -> dict[str, int | str]:
        """Diagnostics values: where the pose comes from, poses applied and rejected."""
        return {"camera_pose": self.source.value, **self.counters}
