"""bag_recorder node: raw subscriptions of chosen topics written to a crash-safe rosbag2 MCAP bag.

The bag opens in plain rosbags / mcap readers (Foxglove) at every moment: each flush commits to a file
that stays valid MCAP and rewrites metadata.yaml. Long recordings split into `<name>_<k>.mcap` files by
size or duration (rosbag2's max_bag_size / max_bag_duration). /diagnostics says when recording stalls.
"""
from __future__ import annotations

import time
from datetime import datetime, timezone
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

from bubble_ros.io.bags import BagWriter, Split
from bubble_ros.io.errors import BagError
from bubble_ros.nodes import qos
from bubble_ros.nodes.health import Health
from bubble_ros.nodes.params import Param, ParameterError, declare
from bubble_ros.nodes.runner import run_node
from bubble_ros.nodes.throttle import ThrottledLog

DEFAULT_TOPICS = [qos.SKELETON, qos.SKELETON_TRUTH, qos.WANDS, qos.FILM_MESH, qos.FILM_TOPOLOGY, qos.DROPLETS,
                  qos.DIAGNOSTICS, qos.SCENE, qos.TF_STATIC]
# What the graph's publishers offer on each topic (the player offers the same). The recorder asks for what
# matches the offers it sees (qos.request_for_offers), with the depth given by record_depth.
TOPIC_QOS: dict[str, QoSProfile] = {
    qos.SKELETON: qos.SKELETON_PUB_QOS, qos.SKELETON_TRUTH: qos.SKELETON_PUB_QOS, qos.WANDS: qos.WANDS_QOS,
    qos.FILM_MESH: qos.MESH_QOS, qos.FILM_TOPOLOGY: qos.LATCHED_QOS, qos.DROPLETS: qos.MESH_QOS,
    qos.DIAGNOSTICS: qos.DIAGNOSTICS_QOS, qos.SCENE: qos.LATCHED_QOS, qos.TF_STATIC: qos.TF_STATIC_PUB_QOS,
}
# Readers that keep more than one publisher offers: /tf_static has a latched sample per broadcaster, and
# tf2's listener keeps 100 of them (a depth of 1 would keep only the last broadcaster's).
_RECORD_DEPTH = {qos.TF_STATIC: qos.TF_STATIC_QOS.depth}
_UNKNOWN_TOPIC_DEPTH = 100


def record_depth(topic: str) -> int:
    """The queue depth the recorder subscribes a topic with (that of its readers in the graph)."""
    if topic in _RECORD_DEPTH:
        return _RECORD_DEPTH[topic]
    profile = TOPIC_QOS.get(topic)
    return profile.depth if profile is not None else _UNKNOWN_TOPIC_DEPTH


HEALTH_NAME = "bubble_ros/bag_recorder"

PARAMS = (
    Param("output", "", "Bag directory to create ('' = bags/recording_<UTC time>). If it exists (a restart), "
          "the bag goes to <output>_<UTC time> instead: a recording is never overwritten."),
    Param("topics", DEFAULT_TOPICS, "Topics to record (each is subscribed once its type is known)."),
    Param("flush_period_s", 0.5, "At most this much is lost if the recorder is killed; metadata.yaml is "
          "rewritten with each flush.", low=0.05, high=1.0),
    Param("max_bag_size_mb", 0.0, "Start the next file <name>_<k>.mcap once the current one holds this many MB "
          "(rosbag2 max_bag_size; 0 = one file).", low=0.0, high=1e7),
    Param("max_bag_duration_s", 0.0, "Start the next file once the current one spans this many seconds of "
          "log time (rosbag2 max_bag_duration; 0 = no limit).", low=0.0, high=1e7),
    Param("discovery_period_s", 0.5, "How often to look for the recorded topics' publishers.", low=0.05, high=10.0),
    Param("diagnostics_period_s", 1.0, "Period of this node's health on /diagnostics.", low=0.1, high=60.0),
    Param("stall_warn_s", 5.0, "WARN when no message (other than /diagnostics) was written for this long while "
          "topics are subscribed.", low=0.1, high=3600.0, runtime=True),
)


class BagRecorderNode(Node):
    """Subscribes raw (CDR bytes, no deserialisation) and appends every message to the bag; metadata.yaml
    records the QoS each topic's publishers offered (rosbag2 v9 form)."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("bag_recorder", **node_kwargs)
        self.config = declare(self, PARAMS)
        stamp = f"{datetime.now(timezone.utc):%Y%m%dT%H%M%SZ}"
        output = Path(self.config["output"] or f"bags/recording_{stamp}")
        if self.config["output"] and (output.exists() or output.is_symlink()):
            self.get_logger().warning(f"{output} exists: recording to {output}_{stamp} instead")
            output = Path(f"{output}_{stamp}")
        split = Split(max_bytes=int(self.config["max_bag_size_mb"] * 1e6),
                      max_duration_ns=int(self.config["max_bag_duration_s"] * 1e9))
        try:
            self.writer = BagWriter(output, flush_period_s=self.config["flush_period_s"], split=split,
                                    ordered_log_time=True)
        except BagError as exc:
            raise ParameterError(f"parameter 'output' = {str(output)!r}: {exc}") from exc
        self.skipped_types: set[str] = set()
        self._subscribed: dict[str, Subscription] = {}
        self.rejected = 0  # messages the writer refused (write errors)
        self._error_log = ThrottledLog(self.get_logger())
        self._last_data_s = time.monotonic()  # last message written on a topic other than /diagnostics
        self._last_errors = 0
        self.health = Health(HEALTH_NAME)
        self.diag_pub = self.create_publisher(DiagnosticArray, qos.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        self.create_timer(self.config["discovery_period_s"], self.discover)
        self.create_timer(self.config["diagnostics_period_s"], self.on_health)
        self.discover()
        self.get_logger().info(f"recording {', '.join(self.config['topics'])} to {output}")

    def discover(self) -> None:
        wanted = set(self.config["topics"])
        for topic, types in self.get_topic_names_and_types():
            if topic not in wanted or topic in self._subscribed or not types:
                continue
            offers = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
            if not offers:  # subscribed once a publisher offers its QoS, as rosbag2 does
                continue
            ros_type = types[0]  # e.g. bubble_ros_msgs/msg/FilmMesh
            try:
                self.writer.add_topic(topic, ros_type, [qos.bag_qos(o) for o in offers])
                msg_class = _import_type(ros_type)
            except (BagError, ImportError, AttributeError) as exc:
                if ros_type not in self.skipped_types:
                    self.get_logger().warning(f"not recording {topic}: {exc}")
                    self.skipped_types.add(ros_type)
                continue

            def record(raw: bytes, topic: str = topic) -> None:
                self.on_message(topic, raw)
            request = qos.request_for_offers(offers, record_depth(topic))
            self._subscribed[topic] = self.create_subscription(msg_class, topic, record, request, raw=True)

    def on_message(self, topic: str, raw: bytes) -> None:
        try:
            self.writer.write(topic, self.get_clock().now().nanoseconds, raw)
        except BagError as exc:  # disk full, file gone: counted, reported as ERROR, never a crash
            self.rejected += 1
            self._error_log.error(f"not recorded: {exc}")
            return
        if topic != qos.DIAGNOSTICS:
            self._last_data_s = time.monotonic()

    def on_health(self) -> None:
        """ERROR on write errors, WARN when recording stalled; the current file and its size in the values."""
        writer = self.writer
        errors = writer.write_errors
        if errors > self._last_errors:
            self.health.error(f"{errors - self._last_errors} write errors in the last period ({writer.last_error}); "
                              f"{writer.lost_messages} messages lost so far")
        self._last_errors = errors
        data_topics = [t for t in self._subscribed if t != qos.DIAGNOSTICS]
        quiet_s = time.monotonic() - self._last_data_s
        if data_topics and quiet_s >= self.config["stall_warn_s"]:
            publishers = sum(self._subscribed[t].get_publisher_count() for t in data_topics)
            if publishers:
                self.health.warn(f"recording stalled: no message written for {quiet_s:.0f} s although "
                                 f"{len(data_topics)} subscribed topics have {publishers} publishers")
            else:
                self.health.warn(f"nothing to record for {quiet_s:.0f} s: no publisher on the recorded topics")
        values: dict[str, float | int | str] = {
            "bag": str(writer.path), "file": writer.file_path.name, "file_mb": round(writer.file_bytes / 1e6, 3),
            "files": len(writer.files), "messages": writer.message_count, "flushes": writer.flush_count,
            "write_errors": errors, "lost_messages": writer.lost_messages, "clamped_stamps": writer.clamped_stamps,
            "topics": len(self._subscribed), "seconds_since_message": round(quiet_s, 3)}
        self.diag_pub.publish(self.health.report(self.get_clock().now().nanoseconds, values, ok_text="recording"))

    def destroy_node(self) -> None:
        try:
            self.writer.close()
        except BagError as exc:
            self.get_logger().error(f"bag not finished: {exc} (it stays readable as last flushed)")
        super().destroy_node()


def _import_type(ros_type: str) -> type:
    """The rclpy message class of a type name (e.g. bubble_ros_msgs/msg/FilmMesh); ImportError, AttributeError."""
    package, _, name = ros_type.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    return getattr(module, name)


def main(args: list[str] | None = None) -> int:
    return run_node(BagRecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
