"""Azure Kinect ROS driver MarkerArray (as plain tuples) → SkeletonFrames."""
import numpy as np

from bubble_ros.input.markers import MarkerAxes, MarkerBridge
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
