"""metadata.yaml as Jazzy's rosbag2 writes it (version 9, the offered QoS per topic), old v8 bags still open,
and the skeleton offered reliable so that default-QoS subscribers (a recorder, `ros2 topic echo`) match."""

from __future__ import annotations

from pathlib import Path

import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2 import Reader

from bubble_ros.io.bags import METADATA_FILE, BagReader, BagWriter, default_typestore
from bubble_ros.nodes import qos
from conftest import REPO

T = default_typestore().types
INFINITE = {"sec": 9223372036, "nsec": 854775807}  # rmw's RMW_DURATION_INFINITE as rosbag2 writes it


def _header(i: int):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=i), frame_id="camera")


def _topic_metadata(bag: Path) -> tuple[int, dict[str, dict]]:
    info = yaml.safe_load((bag / METADATA_FILE).read_text())["rosbag2_bagfile_information"]
    topics = info["topics_with_message_count"]
    return info["version"], {t["topic_metadata"]["name"]: t["topic_metadata"] for t in topics}


def test_written_metadata_is_version_9_with_the_offered_qos_and_rosbags_parses_it(tmp_path):
    offered = {"/latched": [qos.bag_qos(qos.LATCHED_QOS)],
               "/two": [qos.bag_qos(qos.SKELETON_PUB_QOS), qos.bag_qos(qos.SKELETON_QOS)],
               "/none": []}
    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        for topic, profiles in offered.items():
            writer.add_topic(topic, "std_msgs/msg/Header", profiles)
            writer.write(topic, 1, _header(1))
    version, topics = _topic_metadata(bag)
    assert version == 9
    latched = topics["/latched"]["offered_qos_profiles"]
    assert latched == [{"history": "keep_last", "depth": 1, "reliability": "reliable", "durability": "transient_local",
                        "deadline": {"sec": 0, "nsec": 0}, "lifespan": {"sec": 0, "nsec": 0},
                        "liveliness": "system_default", "liveliness_lease_duration": {"sec": 0, "nsec": 0},
                        "avoid_ros_namespace_conventions": False}]
    assert [p["reliability"] for p in topics["/two"]["offered_qos_profiles"]] == ["reliable", "best_effort"]
    assert topics["/none"]["offered_qos_profiles"] == []
    with Reader(bag) as reader:  # rosbags' own reader takes the v9 form
        by_topic = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        assert sum(1 for _ in reader.messages()) == 3
    assert by_topic["/latched"][0].durability is QosDurability.TRANSIENT_LOCAL
    assert [p.reliability for p in by_topic["/two"]] == [QosReliability.RELIABLE, QosReliability.BEST_EFFORT]
    assert by_topic["/none"] == []
    assert BagReader(bag).offered_qos() == by_topic


def test_an_infinite_duration_is_written_as_rmw_writes_it():
    from rclpy.duration import Infinite

    profile = QoSProfile(depth=3, deadline=Infinite, lifespan=Infinite, liveliness_lease_duration=Infinite)
    bag_form = qos.bag_qos(profile)
    assert tuple(bag_form.deadline) == (INFINITE["sec"], INFINITE["nsec"])
    assert bag_form.history is QosHistory.KEEP_LAST and bag_form.depth == 3


def test_the_version_8_bags_in_bags_still_open(tmp_path):
    bag = REPO / "bags" / "straight"
    assert _topic_metadata(bag)[0] == 8
    reader = BagReader(bag)
    assert sum(1 for m in reader if m.topic == qos.SKELETON) > 0
    assert reader.offered_qos() == {qos.SKELETON: [], qos.SKELETON_TRUTH: []}
    with Reader(bag) as plain:
        assert plain.message_count > 0


def _spin(executor, predicate, timeout_s: float) -> bool:
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.02)
    return bool(predicate())


def test_recorder_asks_for_what_the_publishers_offer_and_records_it(ros_domain, tmp_path):
    """A reliable skeleton publisher gets a reliable recorder subscription (no message lost); a latched topic
    published before the recorder subscribed still arrives; metadata.yaml names both offers."""
    from bubble_ros_msgs.msg import Skeleton
    from std_msgs.msg import String

    from bubble_ros.nodes.bag_recorder import BagRecorderNode

    bag = tmp_path / "rec"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        helper = rclpy.create_node("offers", context=context)
        skeletons = helper.create_publisher(Skeleton, qos.SKELETON, qos.SKELETON_PUB_QOS)
        scene = helper.create_publisher(String, qos.SCENE, qos.LATCHED_QOS)
        scene.publish(String(data="default"))
        recorder = BagRecorderNode(context=context, parameter_overrides=[
            Parameter("output", value=str(bag)), Parameter("topics", value=[qos.SKELETON, qos.SCENE])])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(recorder)
        executor.add_node(helper)
        assert _spin(executor, lambda: (recorder.discover(), len(recorder._subscribed) == 2)[1], 20)
        assert _spin(executor, lambda: skeletons.get_subscription_count() > 0, 20)
        request = recorder._subscribed[qos.SKELETON].qos_profile
        assert request.reliability == ReliabilityPolicy.RELIABLE
        assert recorder._subscribed[qos.SCENE].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        for i in range(50):
            msg = Skeleton()
            msg.body_id = i
            skeletons.publish(msg)
        assert _spin(executor, lambda: recorder.writer.message_count >= 51, 20), recorder.writer.message_count
        recorder.destroy_node()
        helper.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    version, topics = _topic_metadata(bag)
    assert version == 9
    skeleton_offer = topics[qos.SKELETON]["offered_qos_profiles"]
    assert [(p["reliability"], p["durability"]) for p in skeleton_offer] == [("reliable", "volatile")]
    assert [p["durability"] for p in topics[qos.SCENE]["offered_qos_profiles"]] == ["transient_local"]
    recorded = [m for m in BagReader(bag) if m.topic == qos.SKELETON]
    assert len(recorded) == 50


def test_a_default_qos_subscriber_receives_the_skeleton_publishers_skeletons(ros_domain):
    """REP-2003: the driver offers reliable, so a subscriber with default QoS (reliable) matches; the
    stabilizer's sensor-data (best-effort) subscription matches it too."""
    from bubble_ros_msgs.msg import Skeleton

    from bubble_ros.nodes.skeleton_publisher import SkeletonPublisherNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = SkeletonPublisherNode(context=context, parameter_overrides=[
            Parameter("source", value="synthetic"), Parameter("duration_s", value=2.0),
            Parameter("match_settle_s", value=0.0)])
        listener = rclpy.create_node("echo", context=context)
        default_qos, sensor_data = [], []
        listener.create_subscription(Skeleton, qos.SKELETON, default_qos.append, QoSProfile(depth=10))
        listener.create_subscription(Skeleton, qos.SKELETON, sensor_data.append, qos.SKELETON_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(listener)
        assert _spin(executor, lambda: len(default_qos) >= 5 and len(sensor_data) >= 5, 30), \
            (len(default_qos), len(sensor_data))
        assert node.pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        node.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.shutdown(context=context)
