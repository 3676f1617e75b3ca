"""BodySelector: nearest visitor drives, hysteresis against switching, timeouts."""
import numpy as np
import pytest

from bubble_ros.input.bodies import BodySelector, BodySelectorConfig
from bubble_ros.input.errors import InputError
from bubble_ros.input.skeleton import JOINT_INDEX, JOINT_NAMES, make_frame

PERIOD_NS = 33_333_333


def body(body_id, x, z, k):
    pos = np.zeros((len(JOINT_NAMES), 3))
    pos[:] = [x, 0.0, z]
    return make_frame(k * PERIOD_NS, body_id, pos)


def sel(**kw):
    return BodySelector(BodySelectorConfig(sweet_spot_m=(0.0, 0.0, 2.5), switch_margin_m=0.3,
                                           switch_time_s=0.5, timeout_s=0.5, **kw))


def test_nearest_body_is_chosen_first():
    s = sel()
    f = s.update([body(1, 1.0, 3.5, 0), body(2, 0.1, 2.6, 0)], 0)
    assert f.body_id == 2 and s.active_body == 2


def test_challenger_must_be_nearer_by_the_margin_for_the_switch_time():
    s = sel()
    s.update([body(1, 0.5, 2.5, 0)], 0)
    # challenger 0.45 m nearer, but only for 10 frames (0.33 s) → no switch
    for k in range(1, 11):
        assert s.update([body(1, 0.5, 2.5, k), body(2, 0.05, 2.5, k)], k * PERIOD_NS).body_id == 1
    # it steps back out for one frame: the timer restarts
    s.update([body(1, 0.5, 2.5, 11), body(2, 0.4, 2.5, 11)], 11 * PERIOD_NS)
    ids = [s.update([body(1, 0.5, 2.5, k), body(2, 0.05, 2.5, k)], k * PERIOD_NS).body_id for k in range(12, 40)]
    first_switch = ids.index(2)
    assert 14 <= first_switch <= 16          # 0.5 s = 15 frames after frame 12
    assert all(i == 2 for i in ids[first_switch:])
    assert s.counters["switch"] == 1


def test_challenger_within_the_margin_never_takes_over():
    s = sel()
    s.update([body(1, 0.3, 2.5, 0)], 0)
    for k in range(1, 100):
        assert s.update([body(1, 0.3, 2.5, k), body(2, 0.05, 2.5, k)], k * PERIOD_NS).body_id == 1


def test_missing_driver_holds_until_timeout_then_another_body_drives():
    s = sel()
    s.update([body(1, 0.0, 2.5, 0), body(2, 1.0, 2.5, 0)], 0)
    for k in range(1, 15):                        # 0.47 s without body 1: wands hold
        assert s.update([body(2, 1.0, 2.5, k)], k * PERIOD_NS) is None
    assert s.active_body == 1
    f = s.update([body(2, 1.0, 2.5, 20)], 20 * PERIOD_NS)
    assert f.body_id == 2 and s.counters["timeout"] == 1
    assert sel().update([], 0) is None


def test_body_without_a_finite_anchor_is_ignored():
    s = sel()
    bad = body(3, 0.0, 2.5, 0)
    bad.positions[JOINT_INDEX["pelvis"]] = np.nan
    assert s.update([bad, body(1, 1.0, 3.0, 0)], 0).body_id == 1
    assert s.counters["no_anchor"] == 1


def test_config_validation():
    with pytest.raises(InputError, match="switch_margin_m"):
        BodySelectorConfig(switch_margin_m=-1.0)
    with pytest.raises(InputError, match="sweet_spot_m"):
        BodySelectorConfig(sweet_spot_m=(0.0, 1.0))


def test_offer_one_frame_at_a_time_picks_the_nearest_of_the_same_camera_frame():
    s = sel()
    assert s.offer(body(1, 1.0, 3.5, 0))            # alone: drives
    assert s.offer(body(2, 0.0, 2.5, 0))            # same stamp and nearer: takes over at once
    assert not s.offer(body(1, 1.0, 3.5, 0)) and s.active_body == 2
    # later, body 1 walks to the sweet spot: it needs the margin for the switch time
    drives = []
    for k in range(1, 30):
        drives.append(s.offer(body(1, 0.0, 2.5, k)))
        s.offer(body(2, 0.5, 2.5, k))
    # challenger from k=2 (body 2 still stood at the spot in k=1) + 0.5 s = 15 frames of 33.33 ms
    assert s.active_body == 1 and drives.index(True) == 17 and all(drives[drives.index(True):])
    assert s.counters["switch"] == 1
