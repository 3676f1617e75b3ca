"""WandStabilizer: configuration, camera→world, gating and every bad-input rule."""
import math

import numpy as np
import pytest

from bubble_ros.input.errors import InputError
from bubble_ros.input.filters import FilterMethod, GateParams, OneEuroParams
from bubble_ros.input.skeleton import JOINT_INDEX, JOINT_NAMES, TrackingState, make_frame
from bubble_ros.input.stabilizer import COUNTER_REASONS, RotationInput, StabilizerConfig, WandStabilizer
from bubble_ros.input.synthetic import Gesture, SyntheticSource

PERIOD_NS = 33_333_333
WL, WR = JOINT_INDEX["wrist_left"], JOINT_INDEX["wrist_right"]
LEFT_CAM = np.array([-0.3, 0.25, 2.15])
RIGHT_CAM = np.array([0.3, 0.25, 2.15])


def frame(k, left=LEFT_CAM, right=RIGHT_CAM, left_state=TrackingState.TRACKED, body=1, stamp=None):
    pos = np.zeros((len(JOINT_NAMES), 3))
    pos[:, 2] = 2.5
    pos[WL], pos[WR] = left, right
    states = np.full(len(JOINT_NAMES), TrackingState.TRACKED, np.uint8)
    states[WL] = left_state
    return make_frame(stamp if stamp is not None else 10**9 + k * PERIOD_NS, body, pos, states)


def stab(**kw):
    return WandStabilizer(StabilizerConfig(**kw))


@pytest.mark.parametrize("field, value", [
    ("scale", 0.0), ("scale", float("nan")), ("max_speed_mps", -1.0), ("max_accel_mps2", 0.0),
    ("max_gap_s", 0.0), ("inferred_weight", 0.0), ("inferred_weight", 1.5),
    ("camera_translation_m", (0.0, 1.0)), ("camera_rpy_rad", (0.0, float("inf"), 0.0)),
    ("camera_quaternion_xyzw", (0.0, 0.0, 0.0, 0.0)), ("volume_min_m", (3.0, 0.0, -2.0)),
    ("method", "one_euro"), ("rest_left_m", (0.0, 0.0, float("nan"))), ("camera_rotation", "rpy"),
])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(InputError, match=field.split("_m")[0] if field == "volume_min_m" else field):
        StabilizerConfig(**{field: value})


def test_camera_to_world_applies_rotation_translation_and_scale():
    s = stab(camera_rpy_rad=(0.0, 0.0, math.pi / 2), camera_translation_m=(1.0, 2.0, 3.0), scale=2.0)
    np.testing.assert_allclose(s.camera_to_world([1.0, 0.0, 0.0]), [1.0, 4.0, 3.0], atol=1e-12)
    q = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
    sq = stab(camera_rotation=RotationInput.QUATERNION, camera_quaternion_xyzw=q,
              camera_translation_m=(1.0, 2.0, 3.0), scale=2.0)
    for p in ([1.0, 0.0, 0.0], [0.2, -0.3, 2.0]):
        np.testing.assert_allclose(sq.camera_to_world(p), s.camera_to_world(p), atol=1e-12)


def test_default_camera_puts_the_visitor_at_the_world_origin():
    s = stab()
    np.testing.assert_allclose(s.camera_to_world([0.0, -0.1, 2.5]), [0.0, 0.0, 0.95], atol=1e-12)
    # Kinect space (x to the sensor's left) -> REP-103 world (z up): the sensor's left is world +y.
    np.testing.assert_allclose(s.camera_to_world([0.3, 0.25, 2.15]), [-0.35, 0.3, 1.3], atol=1e-12)


def test_counters_have_a_fixed_layout():
    assert set(stab().counters) == set(COUNTER_REASONS)


def _steady(s, n=5):
    for k in range(n):
        e = s.update(frame(k))
    return e


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nonfinite_wrist_holds_that_wand(bad):
    s = stab(method=FilterMethod.NONE)
    before = _steady(s)
    e = s.update(frame(5, left=np.array([bad, 0.2, 2.0])))
    assert s.counters["nonfinite"] == 1
    assert not e.left.tracked and e.right.tracked
    np.testing.assert_array_equal(e.left.position, before.left.position)   # exact: held = copied,
    np.testing.assert_array_equal(e.left.velocity, 0.0)                   # velocity set to zeros


def test_out_of_volume_is_held_and_counted():
    s = stab(method=FilterMethod.NONE)
    before = _steady(s)
    e = s.update(frame(5, left=np.array([-0.3, 0.25, 7.0])))     # 4.5 m behind the visitor
    assert s.counters["out_of_volume"] == 1
    assert not e.left.tracked
    np.testing.assert_array_equal(e.left.position, before.left.position)


def test_duplicate_and_backwards_stamps_are_rejected():
    s = stab()
    _steady(s)
    assert s.update(frame(4)) is None
    assert s.counters["stamp_duplicate"] == 1
    assert s.update(frame(2)) is None
    assert s.counters["stamp_backwards"] == 1
    assert s.update(frame(5)) is not None


def test_long_gap_resets_the_filter():
    s = stab(method=FilterMethod.ONE_EURO, one_euro=OneEuroParams(0.1, 0.0), max_gap_s=0.5)
    _steady(s, 30)
    moved = LEFT_CAM + np.array([0.3, 0.0, 0.0])
    e = s.update(frame(30 + 30, left=moved))                       # 1 s later
    assert s.counters["gap_reset"] == 2                            # counted per hand
    target = s.camera_to_world(moved.astype(np.float32))
    np.testing.assert_allclose(e.left.smoothed_position, target, atol=1e-9)   # the filter restarted there
    held = s.camera_to_world(LEFT_CAM.astype(np.float32))
    glide = s.config.reacquire_speed_mps * 0.1                       # the wand glides there (0.1 s clamp window)
    assert np.linalg.norm(e.left.position - held) == pytest.approx(glide, rel=1e-6)
    # without a gap the same jump is smoothed
    s2 = stab(method=FilterMethod.ONE_EURO, one_euro=OneEuroParams(0.1, 0.0))
    _steady(s2, 30)
    e2 = s2.update(frame(30, left=moved))
    assert s2.counters["gap_reset"] == 0
    assert np.linalg.norm(e2.left.position - s2.camera_to_world(moved)) > 0.2


def test_not_tracked_joint_does_not_move_the_wand():
    s = stab(method=FilterMethod.NONE)
    before = _steady(s)
    e = s.update(frame(5, left=LEFT_CAM + 0.2, left_state=TrackingState.NOT_TRACKED))
    assert s.counters["not_tracked"] == 1 and not e.left.tracked
    np.testing.assert_array_equal(e.left.position, before.left.position)


def test_inferred_joint_weighs_less_than_a_tracked_one():
    jump = LEFT_CAM + np.array([0.1, 0.0, 0.0])
    moves = {}
    for state in (TrackingState.TRACKED, TrackingState.INFERRED):
        s = stab(method=FilterMethod.ONE_EURO, one_euro=OneEuroParams(1.0, 0.0))
        before = _steady(s, 10)
        e = s.update(frame(10, left=jump, left_state=state))
        moves[state] = np.linalg.norm(e.left.position - before.left.position)
        assert e.left.tracked
    assert s.counters["inferred"] == 1
    assert 0.0 < moves[TrackingState.INFERRED] < 0.5 * moves[TrackingState.TRACKED]


def test_lost_body_holds_both_wands():
    s = stab()
    assert s.hold(10**9) is None                                  # nothing to hold yet
    before = _steady(s)
    e = s.hold(10**9 + 5 * PERIOD_NS)
    assert not e.left.tracked and not e.right.tracked
    np.testing.assert_array_equal(e.left.position, before.left.position)
    np.testing.assert_array_equal(e.right.velocity, 0.0)
    assert s.hold(10**9 + 5 * PERIOD_NS) is None and s.counters["stamp_duplicate"] == 1


def test_speed_clamp_limits_the_step_of_a_jump():
    s = stab(method=FilterMethod.NONE, max_speed_mps=3.0, gate=GateParams(enabled=False))   # clamp alone
    before = _steady(s)
    e = s.update(frame(5, left=LEFT_CAM + np.array([1.0, 0.0, 0.0])))
    step = np.linalg.norm(e.left.position - before.left.position)
    assert step == pytest.approx(3.0 * PERIOD_NS * 1e-9, rel=1e-6)
    assert np.linalg.norm(e.left.velocity) <= 3.0 + 1e-9
    assert s.counters["speed_clamped"] >= 1


def test_returning_hand_glides_instead_of_jumping():
    s = stab(method=FilterMethod.NONE, max_speed_mps=2.0, reacquire_speed_mps=1.0)
    before = _steady(s)
    far = LEFT_CAM + np.array([1.0, 0.0, 0.0])
    e = s.update(frame(5 + 60, left=far))                           # back after 2 s, 1 m away
    assert s.counters["gap_reset"] == 2
    assert np.linalg.norm(e.left.position - before.left.position) == pytest.approx(0.1, rel=1e-6)   # 1 m/s × 0.1 s
    for k in range(66, 100):                                        # then 1 m/s × 33 ms per frame
        e = s.update(frame(k, left=far))
    np.testing.assert_allclose(e.left.position, s.camera_to_world(far.astype(np.float32)), atol=1e-9)


@pytest.mark.parametrize("lost_frames", [3, 6, 12])
def test_a_hand_lost_while_moving_glides_back_at_the_reacquire_speed(lost_frames):
    """The visitor's hand moves on at 0.6 m/s while its wrist is not tracked (the wand holds); when it is seen
    again the wand glides onto it at most reacquire_speed + the hand's speed, never jumping the held gap, and
    then follows the hand again. Each output step is timed from the previous output (held ones included)."""
    reacquire = 1.0
    s = stab(reacquire_speed_mps=reacquire)
    hand_speed = 0.6
    dx = hand_speed * PERIOD_NS * 1e-9                               # camera x is world y (metres per frame)
    pos = [LEFT_CAM + np.array([k * dx, 0.0, 0.0]) for k in range(120)]
    outputs = []
    for k in range(120):
        lost = 30 <= k < 30 + lost_frames
        e = s.update(frame(k, left=pos[k], left_state=TrackingState.NOT_TRACKED if lost else TrackingState.TRACKED))
        outputs.append((k, e.left.position.copy(), e.left.tracked))
    limit = (reacquire + 1.5 * hand_speed) * PERIOD_NS * 1e-9 + 1e-9   # the filter's speed may overshoot a little
    steps = [np.linalg.norm(b[1] - a[1]) for a, b in zip(outputs[30:-1], outputs[31:], strict=True)]
    assert max(steps) <= limit
    held_gap = lost_frames * dx
    assert max(steps) < held_gap or lost_frames <= 1                  # the held gap was not jumped in one frame
    truth_end = s.camera_to_world(pos[-1])
    assert np.linalg.norm(outputs[-1][1] - truth_end) < 0.05          # caught up and following again
def test_acceleration_clamp_limits_the_velocity_change():
    s = stab(method=FilterMethod.NONE, max_accel_mps2=10.0)
    _steady(s)
    e = s.update(frame(5, left=LEFT_CAM + np.array([0.05, 0.0, 0.0])))
    assert np.linalg.norm(e.left.velocity) == pytest.approx(10.0 * PERIOD_NS * 1e-9, rel=1e-6)
    assert s.counters["accel_clamped"] == 1


def test_missing_wrist_joint_and_body_switch_are_counted():
    s = stab()
    _steady(s)
    names = tuple(n for n in JOINT_NAMES if n != "wrist_left")
    f = make_frame(10**9 + 5 * PERIOD_NS, 1, np.zeros((len(names), 3)) + [0, 0, 2.2], joint_names=names)
    e = s.update(f)
    assert s.counters["missing_joint"] == 1 and not e.left.tracked
    s.update(frame(6, body=2))
    assert s.counters["body_switch"] == 1


@pytest.mark.parametrize("method", list(FilterMethod))
def test_synthetic_stream_gives_finite_wands_inside_the_volume(method):
    s = stab(method=method)
    lo, hi = np.array(s.config.volume_min_m), np.array(s.config.volume_max_m)
    for sample in SyntheticSource(Gesture.TWISTED_REDIRECTIONS, seed=2):
        e = s.update(sample.noisy[0]) if sample.noisy else s.hold(sample.truth.stamp_ns)
        if e is None:
            continue
        for w in (e.left, e.right):
            assert np.all(np.isfinite(w.position)) and np.all(np.isfinite(w.velocity))
            assert np.all(w.position >= lo) and np.all(w.position <= hi)


# --- outlier gate in front of the filter ---------------------------------------------------------------

def _moves(s, n, jump, state=TrackingState.TRACKED):
    before = _steady(s, n)
    e = s.update(frame(n, left=LEFT_CAM + jump, left_state=state))
    return np.linalg.norm(e.left.position - before.left.position), e


@pytest.mark.parametrize("method", list(FilterMethod))
def test_inferred_snap_toward_the_torso_is_rejected_or_fused_for_every_method(method):
    snap = np.array([0.0, 0.0, 0.12])
    gated, _ = _moves(stab(method=method), 30, snap, TrackingState.INFERRED)
    ungated, _ = _moves(stab(method=method, gate=GateParams(enabled=False)), 30, snap, TrackingState.INFERRED)
    assert gated < 0.02 and gated <= ungated + 1e-12


def test_tracked_wrist_that_breaks_the_forearm_length_is_suspect_and_held_near_the_prediction():
    s = stab(method=FilterMethod.NONE)
    step, e = _moves(s, 30, np.array([0.0, 0.0, 0.12]))        # elbow stays: forearm 7 cm shorter
    assert s.counters["forearm_inconsistent"] == 1
    assert s.counters["gate_rejected"] + s.counters["gate_fused"] == 1
    assert step < 0.01 and e.left.tracked
    raw = stab(method=FilterMethod.NONE, gate=GateParams(enabled=False))
    assert _moves(raw, 30, np.array([0.0, 0.0, 0.12]))[0] == pytest.approx(0.12, abs=1e-6)


def test_tracked_sudden_reversal_with_a_consistent_forearm_passes_the_gate_unchanged():
    s = stab(method=FilterMethod.NONE)
    xs = [LEFT_CAM + np.array([0.02 * k, 0.0, 0.0]) for k in range(20)]
    xs += [xs[-1] - np.array([0.02 * k, 0.0, 0.0]) for k in range(1, 10)]
    for k, x in enumerate(xs):
        pos = np.zeros((len(JOINT_NAMES), 3))
        pos[:, 2] = 2.5
        pos[WL], pos[WR] = x, RIGHT_CAM
        pos[JOINT_INDEX["elbow_left"]] = x + np.array([0.0, -0.25, 0.1])   # the forearm moves with the wrist
        e = s.update(make_frame(10**9 + k * PERIOD_NS, 1, pos))
        np.testing.assert_allclose(e.left.position, s.camera_to_world(x.astype(np.float32)), atol=1e-6)
    assert s.counters["gate_rejected"] == 0 and s.counters["forearm_inconsistent"] == 0


def test_trusted_teleport_is_rejected_then_reacquired():
    s = stab(method=FilterMethod.NONE, gate=GateParams(reject_at=20.0, max_rejected=2, forearm_tolerance_m=0.0))
    before = _steady(s, 30)
    far = LEFT_CAM + np.array([1.0, 0.0, 0.0])
    for k in range(30, 32):
        e = s.update(frame(k, left=far))
        assert np.linalg.norm(e.left.position - before.left.position) < 0.01
    assert s.counters["gate_rejected"] == 2
    s.update(frame(32, left=far))
    assert s.counters["gate_reacquired"] == 1


def test_config_rejects_a_gate_of_the_wrong_type():
    with pytest.raises(InputError, match="gate"):
        StabilizerConfig(gate={"enabled": True})  # type: ignore[arg-type]


def test_a_dropped_frame_is_caught_up_at_once_not_glided():
    """A hold no longer than glide_after_s (one dropped frame) snaps back under the speed clamp as before, so
    the frequent single dropouts of a Kinect add no lag; only longer holds glide."""
    s = stab(method=FilterMethod.NONE, reacquire_speed_mps=0.5, glide_after_s=0.1)
    dx = 2.0 * PERIOD_NS * 1e-9                                        # a fast hand: 2 m/s
    for k in range(12):
        lost = k == 8
        e = s.update(frame(k, left=LEFT_CAM + np.array([k * dx, 0.0, 0.0]),
                           left_state=TrackingState.NOT_TRACKED if lost else TrackingState.TRACKED))
    np.testing.assert_allclose(e.left.position, s.camera_to_world((LEFT_CAM + [11 * dx, 0.0, 0.0]).astype(np.float32)),
                               atol=1e-6)
