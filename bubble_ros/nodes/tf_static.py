"""/tf_static of the camera: the stabilizer's camera→world map as a static transform, and a listener for it.

The stabilizer maps every skeleton from its frame into the world with StabilizerConfig's camera pose
(world = scale · R · camera + translation). It broadcasts that pose as tf2's static broadcaster does
(reliable and transient local, so a late joiner gets it), parent the world frame (the wands' frame_id),
child `camera_frame_id` (the skeleton publisher's frame_id), so RViz, Foxglove and the visualizer place
the skeletons where the wands are. tf has no scale: a scale other than 1 is
left out (and said once in the log). The listener composes every broadcaster's static transforms, so a
camera driver's own tree below camera_frame_id (camera_base→depth_camera_link) places its skeletons too.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from enum import Enum

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from scipy.spatial.transform import Rotation
from tf2_msgs.msg import TFMessage

from bubble_ros.input.stabilizer import StabilizerConfig
from bubble_ros.io.frames import CameraFrames
from bubble_ros.nodes import qos
from bubble_ros.nodes.params import Param, declare
from bubble_ros.nodes.throttle import ThrottledLog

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


def transform_msg(config: StabilizerConfig, parent: str, child: str, stamp: Time) -> TransformStamped:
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

    DEFAULT = "default"      # StabilizerConfig's defaults, until /tf_static links world to the skeletons' frame
    TF_STATIC = "tf_static"  # the newest pose of that frame composed from /tf_static


class CameraTfListener:
    """Reads /tf_static (every broadcaster's transforms, kept as tf2 keeps them) and hands the pose of the
    skeletons' frame in the world to `on_pose(translation, rotation)`: the chain world_frame_id→…→the frame
    the skeletons arrive in (`follow`; camera_frame_id until then), each new pose once."""

    def __init__(self, node: Node, on_pose: Callable[[np.ndarray, np.ndarray], None]) -> None:
        self.node = node
        self.on_pose = on_pose
        self.params = declare(node, LISTENER_PARAMS)
        self.frames = CameraFrames(self.params["world_frame_id"], self.params["camera_frame_id"])
        self.source = PoseSource.DEFAULT
        self.counters: Counter[str] = Counter({"tf_applied": 0, "tf_rejected": 0})
        self._log = ThrottledLog(node.get_logger())  # skeletons' frames and transforms come from outside
        node.create_subscription(TFMessage, qos.TF_STATIC, self.on_tf_static, qos.TF_STATIC_QOS)
        node.get_logger().info(f"camera pose: the stabilizer's defaults until /tf_static links "
                               f"{self.frames.world}→{self.frames.target}")

    def on_tf_static(self, msg: TFMessage) -> None:
        """Keep the message's transforms (unusable ones counted and said); apply the pose if it changed."""
        for reason in self.frames.add(msg.transforms):
            self.counters["tf_rejected"] += 1
            self._log.warning(f"/tf_static transform rejected: {reason}")
        self._update()

    def follow(self, frame_id: str) -> None:
        """The skeletons arrive in this frame (a header.frame_id; '' changes nothing): place that one."""
        if self.frames.follow(frame_id):
            self._log.info(f"skeletons in frame {self.frames.target!r}: placed by the /tf_static chain from "
                           f"{self.frames.world!r} once it links them")
            self._update()

    def _update(self) -> None:
        pose = self.frames.new_pose()
        if pose is None:
            return
        self.frames.given(pose)  # a refused pose is not retried at every skeleton
        try:
            self.on_pose(pose.translation, pose.rotation)
        except ValueError as exc:
            self.counters["tf_rejected"] += 1
            self._log.warning(f"/tf_static camera pose rejected: {exc}")
            return
        self.counters["tf_applied"] += 1
        if self.source is PoseSource.DEFAULT:
            self.node.get_logger().info(f"camera pose from /tf_static ({self.frames.world}→{self.frames.target}): "
                                        f"t={np.round(pose.translation, 4).tolist()}")
        self.source = PoseSource.TF_STATIC

    def values(self) -> dict[str, int | str]:
        """Diagnostics values: where the pose comes from, static frames known, poses applied and rejected (the
        skeletons' frame name is input text: it goes to the log, not into figures)."""
        return {"camera_pose": self.source.value, "static_frames": len(self.frames.frames), **self.counters}
