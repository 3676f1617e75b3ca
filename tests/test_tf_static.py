"""Frames on the ROS side (issue 12): the stabilizer's camera pose on /tf_static for late joiners, the
visualizer's Rerun camera following it, ground truth on its own entity, and the bag player offering the
QoS recorded in metadata.yaml."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from scipy.spatial.transform import Rotation as SciRotation

from bubble_ros.io import messages as conv
from bubble_ros.io.bags import BagWriter, default_typestore
from bubble_ros.io.frames import pose_of
from bubble_ros.nodes import qos
from bubble_ros.nodes.runner import spin_until
from bubble_ros.nodes.tf_static import PoseSource
from bubble_ros.viz.scene import CameraPose
from conftest import REPO
from test_rerun_scene import TRACKED, TRUTH, _latest_static

pytestmark = pytest.mark.ros

# A camera pose unlike the default, given as a quaternion (ROS fixed-axis rpy 90°, 0.05, 90° + 0.1).
QUATERNION = tuple(float(v) for v in SciRotation.from_euler("xyz", [np.pi / 2, 0.05, np.pi / 2 + 0.1]).as_quat())
TRANSLATION = (-2.4, 0.15, 1.1)
CAMERA_PARAMS = [Parameter("camera_translation_m", value=list(TRANSLATION)),
                 Parameter("camera_rotation", value="quaternion"),
                 Parameter("camera_quaternion_xyzw", value=list(QUATERNION))]


@pytest.fixture
def context(ros_domain):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.shutdown(context=ctx)


def _executor(context, *nodes) -> SingleThreadedExecutor:
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor


def test_a_late_subscriber_gets_the_stabilizers_camera_pose_on_tf_static(context):
    """The transform is latched (a subscriber made after it was sent still gets it), world → the skeleton
    publisher's frame, maps camera points as the stabilizer does, and has Jazzy's tf2_msgs type hash."""
    from tf2_msgs.msg import TFMessage

    from bubble_ros.nodes.skeleton_publisher import PARAMS as SKELETON_PARAMS
    from bubble_ros.nodes.stabilizer import StabilizerNode

    stabilizer = StabilizerNode(context=context, parameter_overrides=CAMERA_PARAMS)
    executor = _executor(context, stabilizer)
    spin_until(executor, lambda: False, 0.3)  # sent and done before anyone listens
    late = rclpy.create_node("late_tf_listener", context=context)
    received: list[TFMessage] = []
    late.create_subscription(TFMessage, qos.TF_STATIC, received.append, qos.TF_STATIC_QOS)  # tf2's listener QoS
    executor.add_node(late)
    assert spin_until(executor, lambda: received, 20.0), "no /tf_static for a late subscriber"

    (transform,) = received[0].transforms
    skeleton_frame = next(p.default for p in SKELETON_PARAMS if p.name == "frame_id")
    assert (transform.header.frame_id, transform.child_frame_id) == ("world", skeleton_frame)
    translation, rotation = pose_of(transform)
    np.testing.assert_allclose(translation, TRANSLATION, atol=1e-12)
    q = transform.transform.rotation
    assert abs(abs(np.dot([q.x, q.y, q.z, q.w], QUATERNION)) - 1.0) < 1e-9  # the same rotation (q or -q)
    points = np.array([[0.1, 0.2, 2.5], [-0.4, 1.1, 3.0], [0.0, 0.0, 0.0]])
    expected = np.array([stabilizer.hands.stabilizer.camera_to_world(p) for p in points])
    np.testing.assert_allclose(points @ rotation.T + translation, expected, atol=1e-9)

    (offer,) = late.get_publishers_info_by_topic(qos.TF_STATIC)
    assert offer.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert offer.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    jazzy = default_typestore().hash_rihs01("tf2_msgs/msg/TFMessage")  # rosbags' copy of the Jazzy definitions
    assert str(offer.topic_type_hash) == jazzy, (str(offer.topic_type_hash), jazzy)
    late.destroy_node()
    stabilizer.destroy_node()


def _transform(parent: str, child: str, translation, quaternion):
    from geometry_msgs.msg import TransformStamped

    msg = TransformStamped()
    msg.header.frame_id, msg.child_frame_id = parent, child
    t, r = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = translation
    r.x, r.y, r.z, r.w = quaternion
    return msg


def test_the_visualizers_camera_follows_tf_static_and_falls_back_to_the_default(context, tmp_path):
    """Before any transform: the default pose. A latched world→camera sent before the visualizer started
    moves world/camera in the recording; a zero quaternion is rejected (counted), another child ignored."""
    from tf2_msgs.msg import TFMessage

    from bubble_ros.nodes.visualizer import VisualizerNode

    rrd = tmp_path / "tf.rrd"
    broadcaster = rclpy.create_node("some_static_broadcaster", context=context)
    pub = broadcaster.create_publisher(TFMessage, qos.TF_STATIC, qos.TF_STATIC_PUB_QOS)
    visualizer = VisualizerNode(context=context, parameter_overrides=[
        Parameter("rrd_path", value=str(rrd)), Parameter("rrd_naming", value="exact")])
    assert visualizer.camera_tf.source is PoseSource.DEFAULT
    assert visualizer.logger.camera == CameraPose.from_stabilizer()

    bad = _transform("world", "camera", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    other = _transform("world", "lidar", (5.0, 5.0, 5.0), (0.0, 0.0, 0.0, 1.0))
    visualizer.camera_tf.on_tf_static(TFMessage(transforms=[bad, other]))
    assert visualizer.camera_tf.counters["tf_rejected"] == 1 and visualizer.camera_tf.source is PoseSource.DEFAULT

    pub.publish(TFMessage(transforms=[other, _transform("world", "camera", TRANSLATION, QUATERNION)]))
    executor = _executor(context, broadcaster, visualizer)
    assert spin_until(executor, lambda: visualizer.camera_tf.source is PoseSource.TF_STATIC, 20.0)
    assert visualizer.camera_tf.counters["tf_applied"] == 1
    np.testing.assert_allclose(visualizer.logger.camera.translation, TRANSLATION, atol=1e-12)
    np.testing.assert_allclose(visualizer.logger.camera.rotation,
                               SciRotation.from_quat(QUATERNION).as_matrix(), atol=1e-12)
    visualizer.destroy_node()  # closes the recording
    broadcaster.destroy_node()
    np.testing.assert_allclose(_latest_static(rrd, "world/camera", "Transform3D:translation").reshape(3),
                               TRANSLATION, atol=1e-6)
    matrix = _latest_static(rrd, "world/camera", "Transform3D:mat3x3").reshape(3, 3, order="F")  # column-major
    np.testing.assert_allclose(matrix, SciRotation.from_quat(QUATERNION).as_matrix(), atol=1e-6)


def test_ground_truth_skeletons_go_to_their_own_entity(context, tmp_path):
    """The synthetic source's /bubble/skeleton/ground_truth is subscribed and drawn apart from the tracked body."""
    from bubble_ros_msgs.msg import Skeleton

    from bubble_ros.input.synthetic import Gesture, SyntheticSource
    from bubble_ros.nodes.visualizer import VisualizerNode

    visualizer = VisualizerNode(context=context, parameter_overrides=[
        Parameter("rrd_path", value=str(tmp_path / "truth.rrd")), Parameter("rrd_naming", value="exact")])
    source = rclpy.create_node("skeletons", context=context)
    tracked = source.create_publisher(Skeleton, qos.SKELETON, qos.SKELETON_PUB_QOS)
    truth = source.create_publisher(Skeleton, qos.SKELETON_TRUTH, qos.SKELETON_PUB_QOS)
    executor = _executor(context, source, visualizer)
    assert spin_until(executor, lambda: tracked.get_subscription_count() and truth.get_subscription_count(), 20.0)
    samples = list(SyntheticSource(Gesture.STRAIGHT, seed=3, duration_s=0.5))
    for sample in samples:
        truth.publish(conv.skeleton_to_msg(sample.truth, "camera"))
    counters = visualizer.logger.counters
    assert spin_until(executor, lambda: counters[f"logged:{TRUTH}"] == len(samples), 20.0), counters[f"logged:{TRUTH}"]
    assert counters[f"logged:{TRACKED}"] == 0
    for frame in samples[0].noisy:
        tracked.publish(conv.skeleton_to_msg(frame, "camera"))
    assert spin_until(executor, lambda: counters[f"logged:{TRACKED}"] == len(samples[0].noisy), 20.0)
    assert counters[f"logged:{TRUTH}"] == len(samples)
    source.destroy_node()
    visualizer.destroy_node()


def _bag_with_offers(path: Path) -> Path:
    """A v9 bag whose skeleton was offered best effort (a driver's sensor-data profile) and whose scene latched;
    the diagnostics topic had two publishers that disagreed."""
    types = default_typestore().types
    with BagWriter(path) as writer:
        writer.add_topic(qos.SKELETON, "bubble_ros_msgs/msg/Skeleton", [qos.bag_qos(qos.SKELETON_QOS)])
        writer.add_topic(qos.SCENE, "std_msgs/msg/String", [qos.bag_qos(qos.LATCHED_QOS)])
        writer.add_topic(qos.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray",
                         [qos.bag_qos(qos.DIAGNOSTICS_QOS), qos.bag_qos(qos.SKELETON_QOS)])
        header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=0),
                                              frame_id="camera")
        writer.write(qos.SKELETON, 1, types["bubble_ros_msgs/msg/Skeleton"](
            header=header, body_id=1, joint_names=[], positions=np.zeros(0, np.float32),
            confidence=np.zeros(0, np.float32), tracking_state=np.zeros(0, np.uint8)))
        writer.write(qos.SCENE, 2, types["std_msgs/msg/String"](data="default"))
        writer.write(qos.DIAGNOSTICS, 3, types["diagnostic_msgs/msg/DiagnosticArray"](header=header, status=[]))
    return path


def test_the_bag_player_offers_the_recorded_qos_and_falls_back_for_old_bags(context, tmp_path):
    from bubble_ros.nodes.bag_player import BagPlayerNode, OfferSource
    from bubble_ros.nodes.bag_recorder import TOPIC_QOS

    bag = _bag_with_offers(tmp_path / "offers")
    player = BagPlayerNode(context=context, parameter_overrides=[Parameter("bag", value=str(bag))])
    probe = rclpy.create_node("qos_probe", context=context)
    assert player.offer_sources == {qos.SKELETON: OfferSource.RECORDED, qos.SCENE: OfferSource.RECORDED,
                                    qos.DIAGNOSTICS: OfferSource.MIXED}

    def offered(topic: str):
        infos = probe.get_publishers_info_by_topic(topic)
        return infos[0].qos_profile if infos else None

    assert spin_until(_executor(context, probe), lambda: all(offered(t) for t in player.offer_sources), 20.0)
    skeleton, scene, diagnostics = offered(qos.SKELETON), offered(qos.SCENE), offered(qos.DIAGNOSTICS)
    # The recorded best effort, not the reliable profile bubble_ros' own skeleton publisher offers.
    assert skeleton.reliability == ReliabilityPolicy.BEST_EFFORT != TOPIC_QOS[qos.SKELETON].reliability
    assert scene.durability == DurabilityPolicy.TRANSIENT_LOCAL and scene.reliability == ReliabilityPolicy.RELIABLE
    assert player.publishers_by_topic[qos.SKELETON].qos_profile.depth == qos.SKELETON_QOS.depth
    assert diagnostics.reliability == TOPIC_QOS[qos.DIAGNOSTICS].reliability  # disagreeing offers: our own
    player.destroy_node()

    straight = REPO / "bags" / "straight"
    old = BagPlayerNode(context=context, parameter_overrides=[Parameter("bag", value=str(straight))])
    assert set(old.offer_sources.values()) == {OfferSource.NONE_RECORDED}  # v8: offered_qos_profiles ''
    assert old.publishers_by_topic[qos.SKELETON].qos_profile.reliability == TOPIC_QOS[qos.SKELETON].reliability
    old.destroy_node()
    probe.destroy_node()


def test_an_offer_rclpy_cannot_make_falls_back():
    from rosbags.interfaces import QosReliability

    from bubble_ros.nodes.bag_player import OfferSource, offer_for_topic

    recorded = qos.bag_qos(qos.LATCHED_QOS)
    unknown = recorded._replace(reliability=QosReliability.UNKNOWN)
    assert offer_for_topic([unknown], qos.MESH_QOS) == (qos.MESH_QOS, OfferSource.UNUSABLE)
    assert offer_for_topic([], qos.MESH_QOS) == (qos.MESH_QOS, OfferSource.NONE_RECORDED)
    assert offer_for_topic([recorded, recorded], qos.MESH_QOS) == (qos.LATCHED_QOS, OfferSource.RECORDED)


# --- a chain of static transforms -----------------------------------------------------------------------

# A camera driver's own static tree below the stabilizer's camera frame (the Azure Kinect driver publishes
# camera_base → depth_camera_link, and its body markers are in depth_camera_link).
DRIVER_T = (0.0, -0.032, 0.0019)
DRIVER_Q = tuple(float(v) for v in SciRotation.from_euler("xyz", [-0.1, 0.02, 0.3]).as_quat())


def _composed(points: np.ndarray) -> np.ndarray:
    """world ← camera_base ← depth_camera_link applied by hand, one transform after the other."""
    inner = points @ SciRotation.from_quat(DRIVER_Q).as_matrix().T + DRIVER_T
    return inner @ SciRotation.from_quat(QUATERNION).as_matrix().T + TRANSLATION


def test_static_frames_compose_a_chain_and_say_when_they_cannot_link():
    """parent→child transforms compose to the frame asked for; a missing link, a cycle or a transform to its
    own frame give no pose; the newest transform of a child replaces the old one (tf2's buffer)."""
    from bubble_ros.io.frames import StaticFrames

    frames = StaticFrames()
    assert frames.pose("world", "world") is not None and frames.pose("world", "depth_camera_link") is None
    frames.add(_transform("camera_base", "depth_camera_link", DRIVER_T, DRIVER_Q))
    assert frames.pose("world", "depth_camera_link") is None  # camera_base not linked to the world yet
    frames.add(_transform("/world", "camera_base", (9.0, 9.0, 9.0), (0.0, 0.0, 0.0, 1.0)))
    frames.add(_transform("world", "camera_base", TRANSLATION, QUATERNION))  # replaces the one above
    pose = frames.pose("world", "/depth_camera_link")
    points = np.array([[0.1, 0.2, 2.5], [-0.4, 1.1, 3.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(points @ pose.rotation.T + pose.translation, _composed(points), atol=1e-12)
    assert frames.pose("camera_base", "world") is None  # the world is not below the camera

    refused = frames.add_all([_transform("lidar", "lidar", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
                              _transform("world", "mast", (0.0, 0.0, np.nan), (0.0, 0.0, 0.0, 1.0)),
                              _transform("depth_camera_link", "world", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))])
    assert len(refused) == 2 and len(frames) == 3  # the third is kept: it closes a cycle
    assert frames.pose("base_link", "depth_camera_link") is None  # depth → camera_base → world → depth …: ends
    np.testing.assert_allclose(frames.pose("world", "depth_camera_link").translation, pose.translation, atol=1e-12)


def test_the_visualizer_places_skeletons_of_a_drivers_frame_through_the_chain(context, tmp_path):
    """Two broadcasters (the stabilizer's world→camera_base, a driver's camera_base→depth_camera_link): once
    skeletons arrive in depth_camera_link, world/camera is the composition, and a later link change moves it."""
    from tf2_msgs.msg import TFMessage

    from bubble_ros.input.synthetic import Gesture, SyntheticSource
    from bubble_ros.nodes.visualizer import VisualizerNode

    visualizer = VisualizerNode(context=context, parameter_overrides=[
        Parameter("rrd_path", value=str(tmp_path / "chain.rrd")), Parameter("rrd_naming", value="exact"),
        Parameter("camera_frame_id", value="camera_base")])
    tf = visualizer.camera_tf
    tf.on_tf_static(TFMessage(transforms=[_transform("world", "camera_base", TRANSLATION, QUATERNION)]))
    assert tf.source is PoseSource.TF_STATIC and tf.counters["tf_applied"] == 1
    np.testing.assert_allclose(visualizer.logger.camera.translation, TRANSLATION, atol=1e-12)

    frame = next(iter(SyntheticSource(Gesture.STRAIGHT, seed=3, duration_s=0.1))).truth
    visualizer.on_skeleton(conv.skeleton_to_msg(frame, "depth_camera_link"))
    assert tf.counters["tf_applied"] == 1  # no link to depth_camera_link yet: the camera_base pose stays
    tf.on_tf_static(TFMessage(transforms=[_transform("camera_base", "depth_camera_link", DRIVER_T, DRIVER_Q)]))
    assert tf.counters["tf_applied"] == 2 and tf.frames.target == "depth_camera_link"
    points = np.array([[0.1, 0.2, 2.5], [-0.4, 1.1, 3.0]])
    np.testing.assert_allclose(visualizer.logger.camera.to_world(points), _composed(points), atol=1e-9)
    visualizer.on_skeleton(conv.skeleton_to_msg(frame, "depth_camera_link"))  # the same frame again: nothing
    tf.on_tf_static(TFMessage(transforms=[_transform("camera_base", "depth_camera_link", DRIVER_T, DRIVER_Q)]))
    assert tf.counters["tf_applied"] == 2 and tf.counters["tf_rejected"] == 0
    visualizer.destroy_node()


def test_a_recorded_bag_replays_tf_static_latched_and_places_the_skeleton(context, tmp_path):
    """The recorder records /tf_static by default with the stabilizer's transient-local offer; the player
    offers it latched, so a visualizer started after the bag was played still gets the camera pose; and
    bubble_bag_to_rrd's conversion places the skeletons from the same transform."""
    from bubble_ros.io.bags import BagReader
    from bubble_ros.nodes.bag_player import BagPlayerNode
    from bubble_ros.nodes.bag_recorder import DEFAULT_TOPICS, BagRecorderNode
    from bubble_ros.nodes.stabilizer import StabilizerNode
    from bubble_ros.nodes.visualizer import VisualizerNode
    from bubble_ros.viz.from_bag import bag_to_rerun
    from bubble_ros.viz.rerun_logger import RerunLogger, RerunOptions

    assert qos.TF_STATIC in DEFAULT_TOPICS
    bag = tmp_path / "tf_bag"
    stabilizer = StabilizerNode(context=context, parameter_overrides=CAMERA_PARAMS)
    recorder = BagRecorderNode(context=context, parameter_overrides=[Parameter("output", value=str(bag))])
    written: list[str] = []
    record = recorder.on_message
    recorder.on_message = lambda topic, raw: (written.append(topic), record(topic, raw))[1]  # what it records
    executor = _executor(context, stabilizer, recorder)
    assert spin_until(executor, lambda: qos.TF_STATIC in written, 20.0), recorder.get_topic_names_and_types()
    executor.remove_node(recorder)
    recorder.destroy_node()  # closes the bag
    stabilizer.destroy_node()
    executor.shutdown()

    reader = BagReader(bag)
    (offer,) = reader.offered_qos()[qos.TF_STATIC]
    assert offer.durability.name == "TRANSIENT_LOCAL" and offer.reliability.name == "RELIABLE"

    player = BagPlayerNode(context=context, parameter_overrides=[
        Parameter("bag", value=str(bag)), Parameter("topics", value=[qos.TF_STATIC]),
        Parameter("wait_for_subscribers_s", value=0.0)])
    executor = _executor(context, player)
    assert spin_until(executor, player.finished, 20.0)  # played before anyone listens
    assert player.publishers_by_topic[qos.TF_STATIC].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    visualizer = VisualizerNode(context=context, parameter_overrides=[
        Parameter("rrd_path", value=str(tmp_path / "late.rrd")), Parameter("rrd_naming", value="exact")])
    executor.add_node(visualizer)
    assert spin_until(executor, lambda: visualizer.camera_tf.source is PoseSource.TF_STATIC, 20.0)
    np.testing.assert_allclose(visualizer.logger.camera.translation, TRANSLATION, atol=1e-12)
    visualizer.destroy_node()
    player.destroy_node()

    logger = RerunLogger(RerunOptions(rrd_path=tmp_path / "converted.rrd"))
    counters = bag_to_rerun(bag, logger)
    logger.close()
    assert counters["tf_applied"] == 1 and counters["tf_rejected"] == 0, counters
    np.testing.assert_allclose(logger.camera.translation, TRANSLATION, atol=1e-12)



def test_tf_static_plays_latched_deep_enough_for_every_recorded_broadcaster():
    from bubble_ros.nodes.bag_player import keep_every_static_transform

    played = keep_every_static_transform(qos.TF_STATIC_PUB_QOS, 3)  # three broadcasters' latched messages
    assert played.depth == 3 and played.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert played.reliability == qos.TF_STATIC_PUB_QOS.reliability and qos.TF_STATIC_PUB_QOS.depth == 1
    assert keep_every_static_transform(qos.TF_STATIC_PUB_QOS, 10_000).depth == qos.TF_STATIC_QOS.depth
    assert keep_every_static_transform(qos.TF_STATIC_PUB_QOS, 1) is qos.TF_STATIC_PUB_QOS
    assert keep_every_static_transform(qos.MESH_QOS, 50) is qos.MESH_QOS  # volatile: nothing to keep
