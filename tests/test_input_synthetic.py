"""The synthetic source: determinism, script, and every part of the Kinect-like noise model."""
import numpy as np
import pytest

from bubble_ros.input.errors import InputError
from bubble_ros.input.skeleton import JOINT_INDEX, TrackingState
from bubble_ros.input.synthetic import Gesture, KinectNoise, SyntheticSource

WL = JOINT_INDEX["wrist_left"]
QUIET = KinectNoise(drop_probability=0.0, body_loss_probability=0.0, p_tracked_to_inferred=0.0,
                    crossing_outlier_probability=0.0)


def _dump(src):
    out = []
    for s in src:
        out.append((s.truth.stamp_ns, s.dropped, [(f.body_id, f.positions.tobytes(), f.tracking_state.tobytes())
                                                  for f in s.noisy]))
    return out


def test_same_seed_gives_identical_stream_and_reiteration_repeats():
    # bit-identical on purpose: the same computation twice in one process
    a = SyntheticSource(Gesture.BOTH_CIRCLE, seed=7, second_visitor=True)
    b = SyntheticSource(Gesture.BOTH_CIRCLE, seed=7, second_visitor=True)
    first = _dump(a)
    assert first == _dump(b)
    assert first == _dump(a)
    assert first != _dump(SyntheticSource(Gesture.BOTH_CIRCLE, seed=8, second_visitor=True))


def test_stamps_are_integer_ns_at_the_rate_and_truth_follows_the_script():
    src = SyntheticSource(Gesture.STRAIGHT, seed=0, rate_hz=30.0)
    samples = list(src)
    stamps = np.array([s.truth.stamp_ns for s in samples])
    assert all(isinstance(s.truth.stamp_ns, int) for s in samples)
    np.testing.assert_allclose(np.diff(stamps), 1e9 / 30.0, atol=1.0)
    assert len(samples) == len(src) == int(6.0 * 30) + 1
    # still for the first second, then the hands travel 0.25 m to the right
    wl0, _ = src.truth_wrists(0.0)
    wl1, _ = src.truth_wrists(0.9)
    wl2, _ = src.truth_wrists(2.5)
    np.testing.assert_allclose(wl0, wl1)
    assert wl2[0] - wl0[0] == pytest.approx(0.25, abs=1e-9)


@pytest.mark.parametrize("gesture", list(Gesture))
def test_every_gesture_keeps_the_wrists_within_arm_reach(gesture):
    src = SyntheticSource(gesture, seed=0)
    for s in list(src)[::5]:
        for side in ("left", "right"):
            d = np.linalg.norm(s.truth.position(f"wrist_{side}") - s.truth.position(f"shoulder_{side}"))
            assert d < 0.6
    moving = [np.linalg.norm(src.truth_wrists(t)[0] - src.truth_wrists(0.0)[0]) +
              np.linalg.norm(src.truth_wrists(t)[1] - src.truth_wrists(0.0)[1])
              for t in np.linspace(0, src.duration_s, 50)]
    assert max(moving) > 0.2


def test_sudden_gestures_list_their_redirections():
    for g in (Gesture.TWISTED_REDIRECTIONS, Gesture.UP_DOWN, Gesture.LIFT_FROM_BOTTOM):
        assert len(SyntheticSource(g, 0).events_s["left"]) >= 2
    assert SyntheticSource(Gesture.ONE_HAND_CIRCLE, 0).events_s["left"] == []


def _residual_rms(distance):
    src = SyntheticSource(Gesture.STRAIGHT, seed=3, distance_m=distance, noise=QUIET, duration_s=0.9)
    r = np.array([s.noisy[0].positions[WL] - s.truth.positions[WL] for s in src])
    return np.sqrt(np.mean(r ** 2, axis=0))


def test_jitter_grows_quadratically_with_depth():
    near, far = _residual_rms(1.0), _residual_rms(4.0)
    sigma = QUIET.sigma(np.array([1.0 - 0.35, 4.0 - 0.35]))   # wrists are 0.35 m in front of the body
    ratio = far[2] / near[2]
    assert ratio == pytest.approx(sigma[1] / sigma[0], rel=0.35)
    assert QUIET.sigma(np.array([5.0]))[0] == pytest.approx(0.039, abs=0.002)
    assert QUIET.sigma(np.array([0.8]))[0] < 0.005
    assert far[0] < far[2]   # lateral noise below axial


def test_noise_model_produces_states_outliers_and_drops():
    states, dropped, jumps = set(), 0, 0
    for seed in range(4):
        for s in SyntheticSource(Gesture.BOTH_CIRCLE, seed=seed):
            dropped += s.dropped
            for f in s.noisy:
                states.add(int(f.tracking_state[WL]))
                if f.tracking_state[WL] == TrackingState.TRACKED and \
                        np.linalg.norm(f.positions[WL] - s.truth.positions[WL]) > 0.06:
                    jumps += 1
    assert states == {0, 1, 2}
    assert dropped > 0
    assert jumps > 0


def test_second_visitor_stands_farther_away():
    s = next(iter(SyntheticSource(Gesture.STRAIGHT, seed=0, second_visitor=True, noise=QUIET)))
    ids = {f.body_id: f for f in s.noisy}
    assert set(ids) == {1, 2}
    assert ids[2].position("pelvis")[2] > ids[1].position("pelvis")[2] + 0.5


@pytest.mark.parametrize("kwargs, message", [
    (dict(gesture="straight"), "gesture must be a Gesture"),
    (dict(rate_hz=0.0), "rate_hz"),
    (dict(distance_m=10.0), "distance_m"),
    (dict(duration_s=-1.0), "duration_s"),
])
def test_bad_arguments_raise(kwargs, message):
    args = dict(gesture=Gesture.STRAIGHT, seed=0)
    args.update(kwargs)
    with pytest.raises(InputError, match=message):
        SyntheticSource(**args)


def test_blow_and_close_meets_the_closing_distance_three_times_and_reopens():
    src = SyntheticSource(Gesture.BLOW_AND_CLOSE, seed=0)
    assert src.duration_s <= 12.0
    t = np.arange(0.0, src.duration_s, 1.0 / 30.0)
    gap = np.array([np.linalg.norm(np.subtract(*src.truth_wrists(ti))) for ti in t])
    closed = gap < 0.15                                  # tool.closing_distance
    assert gap.min() > 0.09                              # wrists holding wands never meet
    assert int(np.sum(closed[1:] & ~closed[:-1])) == 3   # three separate closings
    opened = gap > 0.5                                   # tool.reopen_distance: a new film between closings
    starts = np.flatnonzero(closed[1:] & ~closed[:-1])
    assert all(opened[a:b].any() for a, b in zip(starts[:-1], starts[1:]))
    # the loop is swept forward (towards the camera, -z) before each closing: the film inflates
    z = np.array([src.truth_wrists(ti)[0][2] for ti in t])
    for s in starts:
        assert z[s] < z[max(s - 30, 0)] - 0.05
