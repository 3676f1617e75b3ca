"""SkeletonFrame validation, joint naming and the tracking-state constants."""
import re
from pathlib import Path

import numpy as np
import pytest

from bubble_ros.input.errors import InputError
from bubble_ros.input.skeleton import JOINT_NAMES, SkeletonFrame, TrackingState, make_frame

MSG = Path(__file__).resolve().parents[1] / "msg" / "Skeleton.msg"


def test_tracking_state_matches_message_constants():
    text = MSG.read_text()
    consts = {m.group(1): int(m.group(2)) for m in re.finditer(r"uint8 TRACKING_(\w+)=(\d+)", text)}
    assert consts == {"NOT_TRACKED": TrackingState.NOT_TRACKED, "INFERRED": TrackingState.INFERRED,
                      "TRACKED": TrackingState.TRACKED}


def test_joint_names_follow_k4abt_order_and_cover_the_arms():
    assert len(JOINT_NAMES) == 32
    assert JOINT_NAMES.index("wrist_left") == 7 and JOINT_NAMES.index("wrist_right") == 14
    for name in ("hand_left", "hand_right", "elbow_left", "elbow_right", "shoulder_left", "shoulder_right",
                 "pelvis", "spine_chest", "head"):
        assert name in JOINT_NAMES


def test_frame_lookup_by_name():
    pos = np.arange(32 * 3, dtype=np.float32).reshape(32, 3)
    f = make_frame(5, 1, pos)
    assert f.index("wrist_right") == 14
    np.testing.assert_array_equal(f.position("wrist_left"), pos[7])   # exact: a lookup
    assert f.state("head") is TrackingState.TRACKED
    with pytest.raises(InputError, match="'elbow_middle' not in frame"):
        f.index("elbow_middle")


@pytest.mark.parametrize("kwargs, message", [
    (dict(positions=np.zeros((31, 3))), "positions must have shape"),
    (dict(confidence=np.zeros(3)), "confidence and tracking_state"),
    (dict(tracking_state=np.full(32, 3)), "tracking_state values"),
    (dict(stamp_ns=1.5), "stamp_ns must be an int"),
    (dict(body_id=-1), "body_id"),
])
def test_frame_rejects_malformed_input(kwargs, message):
    args = dict(stamp_ns=1, body_id=0, joint_names=JOINT_NAMES, positions=np.zeros((32, 3)),
                confidence=np.ones(32), tracking_state=np.full(32, 2))
    args.update(kwargs)
    with pytest.raises(InputError, match=message):
        SkeletonFrame(**args)
