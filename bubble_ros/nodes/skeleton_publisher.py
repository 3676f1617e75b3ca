"""skeleton_publisher node: tracked bodies from a synthetic script, a bag, a Kinect driver or an SDK."""
from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from enum import Enum
from typing import TYPE_CHECKING

from bubble_ros_msgs.msg import Skeleton
from rclpy.node import Node
from rclpy.publisher import Publisher

from bubble_ros.input.errors import InputError
from bubble_ros.input.skeleton import SkeletonFrame
from bubble_ros.input.synthetic import RANDOM_GESTURE, Gesture, SyntheticSource, gesture_for_loop
from bubble_ros.io import messages as conv
from bubble_ros.nodes import qos
from bubble_ros.nodes.params import Param, ParameterError, declare
from bubble_ros.nodes.rates import RecordedPacing
from bubble_ros.nodes.runner import run_node

if TYPE_CHECKING:  # visualization_msgs is imported only for source=markers
    from visualization_msgs.msg import MarkerArray


class SourceKind(Enum):
    """Where skeletons come from."""

    SYNTHETIC = "synthetic"   # scripted paper gestures + Kinect-like noise, with ground truth
    BAG = "bag"               # the skeleton topic of a recorded bag, at recorded timing
    MARKERS = "markers"       # Azure Kinect ROS driver body-tracking MarkerArray
    NITE2 = "nite2"           # Kinect v1 / Xtion through OpenNI2 + NiTE2 (optional extra)
    MEDIAPIPE = "mediapipe"   # webcam + a user-supplied MediaPipe pose model (optional extra)


PARAMS = (
    Param("source", "synthetic", "Skeleton source.", choices=[k.value for k in SourceKind]),
    Param("gesture", "straight", "Synthetic gesture (paper Fig. 10a-f, 11b); random: a new one every loop.",
          choices=[g.value for g in Gesture] + [RANDOM_GESTURE]),
    Param("seed", 1, "Seed of the synthetic noise.", low=0, high=2**31 - 1),
    Param("rate_hz", 30.0, "Synthetic camera rate.", low=1.0, high=240.0),
    Param("duration_s", 0.0, "Synthetic script length (0 = the gesture's own length).", low=0.0, high=86400.0),
    Param("loop", False, "Start the synthetic script or bag again when it ends (a day-long stand-in).",
          runtime=True),
    Param("second_visitor", False, "Add a second, farther visitor to the synthetic scene."),
    Param("speed", 1.0, "Playback speed: 1 = real time, 2 = twice as fast (synthetic and bag).", low=0.01, high=100.0),
    Param("wait_for_subscribers_s", 3.0, "A script or bag starts once a subscriber is matched, or after this long "
          "(best effort keeps nothing for late joiners).", low=0.0, high=600.0),
    Param("match_settle_s", 0.5, "Wait this long after the first match before publishing (the writer sees the match "
          "a moment before the reader takes samples); 0 for a looping stand-in, whose restart then costs less.",
          low=0.0, high=10.0),
    Param("exit_when_done", True, "Exit once a finite source has been published (ignored with loop)."),
    Param("bag_path", "", "Bag directory or .mcap file for source=bag."),
    Param("bag_topic", qos.SKELETON, "Skeleton topic inside the bag."),
    Param("markers_topic", "/body_tracking_data", "MarkerArray topic for source=markers."),
    Param("model_path", "", "Pose model file for source=mediapipe."),
    Param("device", "", "Camera device/URI for source=nite2 or mediapipe ('' = first found)."),
    Param("frame_id", "camera", "Frame of the published skeletons (markers keep their header.frame_id if set).",
          runtime=True),
)


class SkeletonPublisherNode(Node):
    """Publishes one Skeleton per visible body on /bubble/skeleton (reliable: subscribers choose, REP-2003)."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("skeleton_publisher", **node_kwargs)
        self.config = declare(self, PARAMS)
        self.kind = SourceKind(self.config["source"])
        self.pub = self.create_publisher(Skeleton, qos.SKELETON, qos.SKELETON_PUB_QOS)
        self.truth_pub: Publisher | None = None  # the synthetic source's ground truth
        self.published = 0
        self._done = False
        self._queue: Iterator = iter(())
        self._started = False
        self._matched_ns: int | None = None
        self._created_ns = self.get_clock().now().nanoseconds
        try:
            self._start()
        except InputError as exc:
            raise ParameterError(f"parameter 'source' = {self.kind.value!r}: {exc}") from exc

    def _start(self) -> None:
        if self.kind is SourceKind.SYNTHETIC:
            self.truth_pub = self.create_publisher(Skeleton, qos.SKELETON_TRUTH, qos.SKELETON_PUB_QOS)
            self._loops = 0
            self._source: SyntheticSource | None = None   # built at the first tick, on the node clock
            self._last_stamp_ns: int | None = None
            period = 1.0 / (self.config["rate_hz"] * self.config["speed"])
            self.create_timer(period, self._on_synthetic_tick)
        elif self.kind is SourceKind.BAG:
            self._start_bag()
        elif self.kind is SourceKind.MARKERS:
            from visualization_msgs.msg import MarkerArray

            from bubble_ros.input.markers import MarkerBridge

            self._bridge = MarkerBridge()
            self.create_subscription(MarkerArray, self.config["markers_topic"], self._on_markers,
                                     qos.SKELETON_QOS)
        else:
            from bubble_ros.input.optional_sources import open_optional_source

            self._device = open_optional_source(self.kind.value, model_path=self.config["model_path"],
                                                device=self.config["device"])
            self.create_timer(1.0 / self.config["rate_hz"], self._on_device_tick)

    def _synthetic(self, start_ns: int) -> SyntheticSource:
        duration = self.config["duration_s"] or None
        return SyntheticSource(gesture_for_loop(self.config["gesture"], self.config["seed"], self._loops),
                               seed=self.config["seed"] + self._loops,
                               rate_hz=self.config["rate_hz"], duration_s=duration,
                               second_visitor=self.config["second_visitor"], start_ns=start_ns)

    def _publish(self, frame: SkeletonFrame, frame_id: str = "") -> None:
        """One skeleton, in the frame of its source if it has one (markers), else the frame_id parameter."""
        self.pub.publish(conv.skeleton_to_msg(frame, frame_id or self.config["frame_id"]))
        self.published += 1

    def _waiting_for_subscribers(self) -> bool:
        """True until a subscriber is matched or the wait is over (then never again)."""
        if self._started:
            return False
        now = self.get_clock().now().nanoseconds
        if self._matched_ns is None and self.pub.get_subscription_count() > 0:
            self._matched_ns = now
        waited = (now - self._created_ns) * 1e-9
        settled = self._matched_ns is not None and (now - self._matched_ns) * 1e-9 >= self.config["match_settle_s"]
        self._started = settled or waited >= self.config["wait_for_subscribers_s"]
        return not self._started

    def _on_synthetic_tick(self) -> None:
        if self._done or self._waiting_for_subscribers():
            return
        sample = next(self._queue, None)
        if sample is None:
            if self._source is not None:   # a script ended
                if not self.config["loop"]:
                    self._done = True
                    self.get_logger().info(f"synthetic script done: {self.published} skeletons published")
                    return
                self._loops += 1
            self._start_script()
            sample = next(self._queue)
        truth = self._restamp(sample.truth)
        self._last_stamp_ns = truth.stamp_ns
        for frame in sample.noisy:
            self._publish(self._restamp(frame))
        assert self.truth_pub is not None  # _start creates it for the synthetic source
        self.truth_pub.publish(conv.skeleton_to_msg(truth, self.config["frame_id"]))

    def _start_script(self) -> None:
        """A (next) script anchored on the node clock now, strictly after the previous one's last stamp:
        a restarted publisher continues the running graph's timeline instead of going back to 1970."""
        anchor = self.get_clock().now().nanoseconds
        if self._last_stamp_ns is not None:
            anchor = max(anchor, self._last_stamp_ns + int(1e9 / (self.config["rate_hz"] * self.config["speed"])))
        self._source = self._synthetic(start_ns=anchor)
        self._queue = iter(self._source)

    def _restamp(self, frame: SkeletonFrame) -> SkeletonFrame:
        """Script time → node-clock time: at speed s the script's offsets from its start shrink by s, so
        the stamps keep pace with the clock that times the ticks (and never run ahead of it)."""
        speed = self.config["speed"]
        if speed == 1.0 or self._source is None:
            return frame
        start = self._source.start_ns
        return dataclasses.replace(frame, stamp_ns=start + int(round((frame.stamp_ns - start) / speed)))

    # --- bag --------------------------------------------------------------------------------------
    def _start_bag(self) -> None:
        from bubble_ros.io.bags import BagReader
        from bubble_ros.io.errors import BagError

        path = self.config["bag_path"]
        if not path:
            raise ParameterError("parameter 'bag_path' is empty; source=bag needs a bag directory or .mcap file")
        try:
            reader = BagReader(path)  # raises when a torn bag gives no message at all
            topic = self.config["bag_topic"]
            self._bag = [(m.stamp_ns, m.data) for m in reader if m.topic == topic]
        except BagError as exc:
            raise ParameterError(f"parameter 'bag_path' = {path!r}: {exc}") from exc
        torn = f" ({reader.truncation()})" if reader.truncated else ""
        if not self._bag:
            raise ParameterError(f"parameter 'bag_topic' = {self.config['bag_topic']!r}: no messages in {path}{torn}")
        if torn:
            self.get_logger().warning(f"bag {path} is {reader.truncation()}; replaying what was recovered")
        self._bag_pace = RecordedPacing([stamp for stamp, _ in self._bag])
        self.create_timer(0.002, self._on_bag_tick)
        self.get_logger().info(f"replaying {len(self._bag)} skeletons from {path}")

    def _on_bag_tick(self) -> None:
        if self._done or self._waiting_for_subscribers():
            return
        for index in self._bag_pace.take(self.get_clock().now().nanoseconds, self.config["speed"]):
            self.pub.publish(self._bag[index][1])
            self.published += 1
        if self._bag_pace.at_end(self.config["loop"]):
            self._done = True
            self.get_logger().info(f"bag done: {self.published} skeletons published")

    # --- live cameras -----------------------------------------------------------------------------
    def _on_markers(self, msg: MarkerArray) -> None:
        markers = [(m.id, m.pose.position.x, m.pose.position.y, m.pose.position.z, conv.stamp_to_ns(m.header.stamp),
                    m.action, m.header.frame_id) for m in msg.markers]  # DELETE/DELETEALL applied by the bridge
        for body in self._bridge.bodies(markers):
            self._publish(body.frame, body.frame_id)

    def _on_device_tick(self) -> None:
        for frame in self._device.poll(self.get_clock().now().nanoseconds):
            self._publish(frame)

    def finished(self) -> bool:
        """True once a finite source is exhausted and the node should exit."""
        return self._done and self.config["exit_when_done"] and not self.config["loop"]


def main(args: list[str] | None = None) -> int:
    return run_node(SkeletonPublisherNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
