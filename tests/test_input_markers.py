"""Azure Kinect ROS driver MarkerArray (as plain tuples) → SkeletonFrames."""
import numpy as np
import pytest

from bubble_ros.input.markers import MarkerAction, MarkerAxes, MarkerBridge
from bubble_ros.input.skeleton import JOINT_INDEX, TrackingState


def test_ids_map_to_bodies_and_k4abt_joints_rotated_from_optical():
    markers = [(107, 0.3, -0.2, 2.1, 500), (114, -0.3, -0.25, 2.2, 500), (100, 0.0, 0.1, 2.5, 499),
               (207, -1.0, 0.0, 3.0, 600)]
    c = MarkerBridge()
    frames = c.convert(markers)
    assert [f.body_id for f in frames] == [1, 2]
    f1 = frames[0]
    np.testing.assert_allclose(f1.position("wrist_left"), [-0.3, 0.2, 2.1], rtol=1e-6)
    np.testing.assert_allclose(f1.position("wrist_right"), [0.3, 0.25, 2.2], rtol=1e-6)
    np.testing.assert_allclose(f1.position("pelvis"), [0.0, -0.1, 2.5], rtol=1e-6)
    assert f1.stamp_ns == 500
    assert f1.state("wrist_left") is TrackingState.TRACKED
    assert f1.state("head") is TrackingState.NOT_TRACKED and f1.confidence[JOINT_INDEX["head"]] == 0.0   # 0/1 flag
    assert frames[1].position("wrist_left")[0] == 1.0          # exact: -1.0 only negated


def test_y_up_axes_are_kept():
    f = MarkerBridge(MarkerAxes.Y_UP).convert([(7, 0.0, 0.5, 2.0, 1)])[0]
    assert f.body_id == 0
    np.testing.assert_allclose(f.position("wrist_left"), [0.0, 0.5, 2.0])


def test_bad_markers_are_counted_not_raised():
    c = MarkerBridge()
    frames = c.convert([(132, 0.0, 0.0, 2.0, 1), (-5, 0.0, 0.0, 2.0, 1), (107, np.nan, 0.0, 2.0, 1),
                        (114, 0.1, 0.0, 2.0, 1)])
    assert c.counters == {"bad_joint_index": 1, "nonfinite": 1, "negative_id": 1}
    assert len(frames) == 1
    assert frames[0].state("wrist_left") is TrackingState.NOT_TRACKED
    assert c.convert([]) == []


def test_frame_id_of_the_markers_is_kept_per_body():
    markers = [(107, 0.3, -0.2, 2.1, 500, 0, "depth_camera_link"), (207, -1.0, 0.0, 3.0, 600, 0, "other_camera"),
               (114, -0.3, -0.25, 2.2, 500, 0, "depth_camera_link")]
    bodies = MarkerBridge().bodies(markers)
    assert [(b.frame.body_id, b.frame_id) for b in bodies] == [(1, "depth_camera_link"), (2, "other_camera")]
    assert MarkerBridge().bodies([(107, 0.3, -0.2, 2.1, 500)])[0].frame_id == ""  # unset: the node's parameter


def test_delete_removes_that_body_and_deleteall_every_body_so_far():
    add = MarkerAction.ADD
    c = MarkerBridge()
    frames = c.convert([(107, 0.3, 0.0, 2.0, 1, add, "cam"), (207, 0.1, 0.0, 2.0, 1, add, "cam"),
                        (114, 0.0, 0.0, 0.0, 1, MarkerAction.DELETE, "cam")])  # any joint of body 1 deletes it
    assert [f.body_id for f in frames] == [2]
    assert c.convert([(107, 0.3, 0.0, 2.0, 1, add, "cam"), (0, 0.0, 0.0, 0.0, 1, MarkerAction.DELETEALL, "")]) == []
    after = c.convert([(107, 0.3, 0.0, 2.0, 1, add, "cam"), (0, 0.0, 0.0, 0.0, 1, MarkerAction.DELETEALL, ""),
                       (307, 0.2, 0.0, 2.5, 2, add, "cam")])
    assert [f.body_id for f in after] == [3]  # markers after a DELETEALL count again
    np.testing.assert_allclose(after[0].position("wrist_left"), [-0.2, 0.0, 2.5], rtol=1e-6)
    assert c.actions == {"deleted_bodies": 1, "delete_all": 2}
    assert c.convert([(0, 0.0, 0.0, 0.0, 1, MarkerAction.DELETEALL, "")]) == []  # never a body at the origin
    assert c.convert([(5, 0.0, 0.0, 0.0, 1, 7, "cam")]) == [] and c.actions["unknown_action"] == 1
    assert c.counters == {"bad_joint_index": 0, "nonfinite": 0, "negative_id": 0}


@pytest.mark.ros
def test_markers_node_keeps_frame_id_and_publishes_nothing_for_a_deleteall(ros_domain):
    import time

    import rclpy
    from bubble_ros_msgs.msg import Skeleton
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from visualization_msgs.msg import Marker, MarkerArray

    from bubble_ros.nodes import qos
    from bubble_ros.nodes.skeleton_publisher import SkeletonPublisherNode

    def array(action: int, ids: list[int]) -> MarkerArray:
        msg = MarkerArray()
        for marker_id in ids:
            m = Marker()
            m.header.frame_id, m.id, m.action = "depth_camera_link", marker_id, action
            m.header.stamp.sec, m.pose.position.z = 100, 2.0
            msg.markers.append(m)
        return msg

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = SkeletonPublisherNode(context=context, parameter_overrides=[
            Parameter("source", value="markers"), Parameter("markers_topic", value="/markers")])
        helper = rclpy.create_node("driver", context=context)
        got: list[Skeleton] = []
        helper.create_subscription(Skeleton, qos.SKELETON, got.append, qos.SKELETON_QOS)
        pub = helper.create_publisher(MarkerArray, "/markers", 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(helper)

        def spin(seconds: float, until=lambda: False) -> None:
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline and not until():
                executor.spin_once(timeout_sec=0.02)

        spin(10, lambda: pub.get_subscription_count() > 0 and node.pub.get_subscription_count() > 0)
        pub.publish(array(Marker.ADD, [107, 114]))
        spin(10, lambda: len(got) >= 1)
        assert [(m.body_id, m.header.frame_id) for m in got] == [(1, "depth_camera_link")]
        pub.publish(array(Marker.DELETEALL, [0]))
        pub.publish(array(Marker.DELETE, [107]))
        pub.publish(array(Marker.ADD, [207]))  # published after the two: once it is here, they were handled
        spin(10, lambda: len(got) >= 2)
        assert [m.body_id for m in got] == [1, 2]
        assert node._bridge.actions == {"delete_all": 1}  # DELETE of a body absent from its array removes nothing
        node.destroy_node()
        helper.destroy_node()
    finally:
        rclpy.shutdown(context=context)
