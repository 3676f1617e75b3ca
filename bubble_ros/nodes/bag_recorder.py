"""bag_recorder node: raw subscriptions of chosen topics written to a crash-safe rosbag2 MCAP bag."""
from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import QoSProfile

from bubble_ros.io.bags import BagWriter
from bubble_ros.io.errors import BagError
from bubble_ros.nodes import qos
from bubble_ros.nodes.params import Param, ParameterError, declare
from bubble_ros.nodes.runner import run_node

DEFAULT_TOPICS = [qos.SKELETON, qos.SKELETON_TRUTH, qos.WANDS, qos.FILM_MESH, qos.FILM_TOPOLOGY, qos.DROPLETS,
                  qos.DIAGNOSTICS, qos.SCENE]
# Subscriptions match the publishers' QoS; unknown topics get best effort (matches any publisher).
TOPIC_QOS: dict[str, QoSProfile] = {
    qos.SKELETON: qos.SKELETON_QOS, qos.SKELETON_TRUTH: qos.SKELETON_QOS, qos.WANDS: qos.WANDS_QOS,
    qos.FILM_MESH: qos.MESH_QOS, qos.FILM_TOPOLOGY: qos.LATCHED_QOS, qos.DROPLETS: qos.MESH_QOS,
    qos.DIAGNOSTICS: qos.DIAGNOSTICS_QOS, qos.SCENE: qos.LATCHED_QOS,
}

PARAMS = (
    Param("output", "", "Bag directory to create ('' = bags/recording_<UTC time>)."),
    Param("topics", DEFAULT_TOPICS, "Topics to record (each is subscribed once its type is known)."),
    Param("flush_period_s", 0.5, "At most this much is lost if the recorder is killed.", low=0.05, high=1.0),
    Param("discovery_period_s", 0.5, "How often to look for the recorded topics' publishers.", low=0.05, high=10.0),
)


class BagRecorderNode(Node):
    """Subscribes raw (CDR bytes, no deserialisation) and appends every message to the bag."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("bag_recorder", **node_kwargs)
        self.config = declare(self, PARAMS)
        output = self.config["output"] or f"bags/recording_{datetime.now(timezone.utc):%Y%m%dT%H%M%SZ}"
        try:
            self.writer = BagWriter(Path(output), flush_period_s=self.config["flush_period_s"])
        except BagError as exc:
            raise ParameterError(f"parameter 'output' = {output!r}: {exc}") from exc
        self.skipped_types: set[str] = set()
        self._subscribed: dict[str, object] = {}
        self.create_timer(self.config["discovery_period_s"], self.discover)
        self.discover()
        self.get_logger().info(f"recording {', '.join(self.config['topics'])} to {output}")

    def discover(self) -> None:
        wanted = set(self.config["topics"])
        for topic, types in self.get_topic_names_and_types():
            if topic not in wanted or topic in self._subscribed or not types:
                continue
            ros_type = types[0]  # e.g. bubble_ros_msgs/msg/FilmMesh
            try:
                self.writer.add_topic(topic, ros_type)
                msg_class = _import_type(ros_type)
            except (BagError, ImportError, AttributeError) as exc:
                if ros_type not in self.skipped_types:
                    self.get_logger().warning(f"not recording {topic}: {exc}")
                    self.skipped_types.add(ros_type)
                continue
            self._subscribed[topic] = self.create_subscription(
                msg_class, topic, lambda raw, t=topic: self.on_message(t, raw),
                TOPIC_QOS.get(topic, qos.SKELETON_QOS), raw=True)

    def on_message(self, topic: str, raw: bytes) -> None:
        self.writer.write(topic, self.get_clock().now().nanoseconds, raw)

    def destroy_node(self) -> None:
        self.writer.close()
        super().destroy_node()


def _import_type(ros_type: str):
    package, _, name = ros_type.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    return getattr(module, name)


def main(args: list[str] | None = None) -> int:
    return run_node(BagRecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
