"""bag_player node: publishes a bag's topics at recorded timing, scaled, or as fast as subscribers take them.

Each topic is offered with the QoS its publishers offered when it was recorded (metadata.yaml v9), so a
latched topic stays latched and a best-effort one best effort; old bags get bubble_ros' own profile.
"""
from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from enum import Enum

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosbags.interfaces import Qos

from bubble_ros.io.bags import BagReader
from bubble_ros.io.errors import BagError
from bubble_ros.nodes import qos
from bubble_ros.nodes.bag_recorder import TOPIC_QOS, _import_type
from bubble_ros.nodes.params import Param, ParameterError, declare
from bubble_ros.nodes.rates import RecordedPacing
from bubble_ros.nodes.runner import run_node

_FAST_BATCH = 20  # messages per tick with pacing=fast, then wait until the readers acknowledged them


class Pacing(Enum):
    """How the player spaces messages."""

    RECORDED = "recorded"   # recorded timing times `rate`
    FAST = "fast"           # as fast as the matched subscribers acknowledge (reliable topics)


class OfferSource(Enum):
    """Where a played topic's QoS comes from."""

    RECORDED = "recorded"   # the offer metadata.yaml (v9) records for it
    NONE_RECORDED = "none_recorded"  # an old (v8) bag or a bare .mcap: bubble_ros' own profile for the topic
    MIXED = "mixed"         # publishers that offered different reliability/durability: bubble_ros' own profile
    UNUSABLE = "unusable"   # a recorded policy no publisher can offer (UNKNOWN): bubble_ros' own profile


def offer_for_topic(recorded: Sequence[Qos], fallback: QoSProfile) -> tuple[QoSProfile, OfferSource]:
    """The profile to publish a topic with, as rosbag2's player chooses it: the recorded offer when its
    publishers agreed on reliability and durability (the policies that decide matching), else `fallback`."""
    if not recorded:
        return fallback, OfferSource.NONE_RECORDED
    if len({(o.reliability, o.durability) for o in recorded}) > 1:
        return fallback, OfferSource.MIXED
    try:
        return qos.profile_from_bag(recorded[0]), OfferSource.RECORDED
    except ValueError:
        return fallback, OfferSource.UNUSABLE


def keep_every_static_transform(profile: QoSProfile, recorded: int) -> QoSProfile:
    """/tf_static as played: latched deep enough for every recorded TFMessage (up to tf2's listener depth).
    Each came from a broadcaster of its own and a tf listener keeps them all; from one publisher of depth 1 a
    late joiner would get only the last."""
    if profile.durability != DurabilityPolicy.TRANSIENT_LOCAL or profile.depth >= recorded:
        return profile
    played = copy.copy(profile)  # every other policy as offered
    played.depth = min(recorded, qos.TF_STATIC_QOS.depth)
    return played


PARAMS = (
    Param("bag", "", "Bag directory or .mcap file to play."),
    Param("topics", [""], "Topics to publish ([''] = every topic in the bag)."),
    Param("pacing", Pacing.RECORDED.value, "Message spacing.", choices=[p.value for p in Pacing]),
    Param("rate", 1.0, "Speed factor for recorded pacing.", low=0.01, high=1000.0),
    Param("wait_for_subscribers_s", 2.0, "Wait this long for a subscriber on each topic before starting.",
          low=0.0, high=60.0),
    Param("loop", False, "Play again from the start when the bag ends.", runtime=True),
)


class BagPlayerNode(Node):
    """Publishes raw CDR bytes with the bag's types, paced from the bag's log times."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("bag_player", **node_kwargs)
        self.config = declare(self, PARAMS)
        path = self.config["bag"]
        if not path:
            raise ParameterError("parameter 'bag' is empty; give a bag directory or .mcap file")
        try:
            reader = BagReader(path)  # raises when a torn bag gives no message at all
            wanted = {t for t in self.config["topics"] if t}
            self.messages = [m for m in reader if not wanted or m.topic in wanted]
            if reader.truncated and not self.messages:
                raise BagError(f"{reader.truncation()}, none on the topics asked for")
            types = {m.topic: m.msgtype for m in self.messages}
            recorded = self._recorded_offers(reader)
            self.offer_sources: dict[str, OfferSource] = {}
            self.publishers_by_topic = {}
            for topic, msgtype in types.items():
                profile, self.offer_sources[topic] = offer_for_topic(recorded.get(topic, []),
                                                                     TOPIC_QOS.get(topic, qos.MESH_QOS))
                if topic == qos.TF_STATIC:
                    profile = keep_every_static_transform(profile, sum(m.topic == topic for m in self.messages))
                self.publishers_by_topic[topic] = self.create_publisher(_import_type(msgtype), topic, profile)
        except (BagError, ImportError, AttributeError) as exc:
            raise ParameterError(f"parameter 'bag' = {path!r}: {exc}") from exc
        fallback = sorted(t for t, source in self.offer_sources.items() if source is not OfferSource.RECORDED)
        if fallback:
            self.get_logger().info(f"no usable recorded QoS for {', '.join(fallback)}: offering bubble_ros' own")
        self.skipped = dict(reader.counters)
        if reader.truncated:  # play what could be read, and say the rest is lost
            self.get_logger().warning(f"bag {path} is {reader.truncation()}")
        self.pacing = Pacing(self.config["pacing"])
        self.pace = RecordedPacing([m.stamp_ns for m in self.messages])
        self._done = not self.messages
        self._started = False
        self._waited_since = time.monotonic()
        self.create_timer(0.002, self.on_tick)
        self.get_logger().info(f"playing {len(self.messages)} messages from {path} ({self.pacing.value})")

    def _recorded_offers(self, reader: BagReader) -> dict[str, list[Qos]]:
        """The offers metadata.yaml records per topic; {} (with a warning) when they do not parse."""
        try:
            return reader.offered_qos()
        except BagError as exc:
            self.get_logger().warning(f"{exc}: offering bubble_ros' own QoS on every topic")
            return {}

    def _subscribers_ready(self) -> bool:
        if time.monotonic() - self._waited_since >= self.config["wait_for_subscribers_s"]:
            return True
        return all(pub.get_subscription_count() > 0 for pub in self.publishers_by_topic.values())

    def on_tick(self) -> None:
        if self._done:
            return
        if not self._started:
            if not self._subscribers_ready():
                return
            self._started = True
        if self.pacing is Pacing.FAST:
            batch = self.pace.take_next(_FAST_BATCH)
        else:
            batch = self.pace.take(time.monotonic_ns(), self.config["rate"])
        used = set()
        for index in batch:
            message = self.messages[index]
            self.publishers_by_topic[message.topic].publish(message.data)
            used.add(message.topic)
        if self.pacing is Pacing.FAST:  # next batch only once the readers have these
            for topic in used:
                self.publishers_by_topic[topic].wait_for_all_acked(Duration(seconds=1.0))
        if self.pace.at_end(self.config["loop"]):
            self._done = True
            self.get_logger().info(f"bag done: {self.pace.index} messages published")

    def finished(self) -> bool:
        return self._done


def main(args: list[str] | None = None) -> int:
    return run_node(BagPlayerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
