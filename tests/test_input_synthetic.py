"""The synthetic source: determinism, script, and every part of the Kinect-like noise model."""
import itertools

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
    assert len(samples) == len(src) == int(np.floor(src.duration_s * 30)) + 1
    # still for the first second, then the hands are drawn back (+z) and stroked forward (-z, the film normal)
    wl0, _ = src.truth_wrists(0.0)
    wl1, _ = src.truth_wrists(0.9)
    wl2, _ = src.truth_wrists(2.5)
    wl3, _ = src.truth_wrists(3.5)
    np.testing.assert_allclose(wl0, wl1)
    assert wl2[2] - wl0[2] == pytest.approx(0.18, abs=1e-9)
    assert wl2[2] - wl3[2] == pytest.approx(0.36, abs=1e-9)


def _wrists(src, rate=120.0):
    """Noise-free wrists (2, T, 3) in camera axes at `rate`, and their velocities (2, T-1, 3)."""
    t = np.arange(0.0, src.duration_s + 1e-9, 1.0 / rate)
    w = np.array([[src.truth_wrists(ti)[h] for ti in t] for h in (0, 1)])
    return t, w, np.diff(w, axis=1) * rate


FIG10 = [Gesture.STRAIGHT, Gesture.ONE_HAND_CIRCLE, Gesture.BOTH_CIRCLE, Gesture.TWISTED_REDIRECTIONS,
         Gesture.UP_DOWN, Gesture.LIFT_FROM_BOTTOM]
CLOSING_M, REOPEN_M = 0.15, 0.5   # tool.closing_distance, tool.reopen_distance


@pytest.mark.parametrize("gesture", FIG10)
def test_fig10_gestures_stroke_forward_at_walking_pace(gesture):
    """Camera -z is forward, the two-wand film's normal: the wands travel forward at 0.3-1.2 m/s."""
    src = SyntheticSource(gesture, seed=0)
    assert src.duration_s <= 12.0                                   # the scenes' input.duration_s
    t, w, v = _wrists(src)
    still = t <= 1.0
    for h in (0, 1):
        assert np.ptp(w[h][still], axis=0).max() < 1e-12                        # still for the first second
        assert np.ptp(w[h][t >= src.duration_s - 1.0], axis=0).max() < 1e-12    # ... and the last
        speed = np.linalg.norm(v[h], axis=1)
        assert 0.3 <= speed.max() <= 1.2
        forward = np.maximum(-np.diff(w[h][:, 2]), 0.0)
        assert forward.sum() > 0.5                                 # net forward travel over the strokes
        assert (-v[h][:, 2]).max() >= 0.3                          # at walking pace
        stroking = -v[h][:, 2] > 0.15                              # while stroking forward: more forward
        assert np.sum(forward[stroking]) > np.sum(np.abs(np.diff(w[h][:, 0]))[stroking])   # than sideways
        assert np.ptp(w[h][:, 2]) > 0.25


def test_straight_strokes_grow_the_bag_straight_on_the_open_loop():
    src = SyntheticSource(Gesture.STRAIGHT, seed=0)
    t, w, v = _wrists(src)
    assert np.linalg.norm(w[0] - w[1], axis=1).min() > REOPEN_M   # the film stays on the wire (fig8 drains it)
    np.testing.assert_allclose(w[0][:, 1:], w[1][:, 1:])          # both hands together, mirrored in x
    assert np.ptp(w[0][:, 0]) < 1e-12                               # no sideways motion at all
    fast = -v[0][:, 2] > 0.3
    starts = np.flatnonzero(fast[1:] & ~fast[:-1]) + 1
    assert len(starts) == 2                                        # two forward strokes ...
    for a in starts:
        b = a + int(np.argmax(~fast[a:]))
        seg = w[0][a - 40:b + 40]                                  # ... each 0.36 m, nearly straight
        assert seg[0, 2] - seg[-1, 2] > 0.3
        assert np.ptp(seg[:, 1]) < 0.1
    assert np.all(-v[0][:, 2] < 0.7) and np.all(v[0][:, 2] < 0.35)   # returns slower than the strokes


@pytest.mark.parametrize("gesture", [g for g in FIG10 if g not in (Gesture.STRAIGHT, Gesture.TWISTED_REDIRECTIONS)])
def test_fig10_bubble_gestures_close_the_loop_after_each_forward_stroke(gesture):
    src = SyntheticSource(gesture, seed=0)
    t, w, _ = _wrists(src, rate=30.0)
    gap = np.linalg.norm(w[0] - w[1], axis=1)
    closed = gap < CLOSING_M
    starts = np.flatnonzero(closed[1:] & ~closed[:-1]) + 1
    assert gap.min() > 0.09                                       # wrists holding wands never meet
    assert len(starts) == 2                                       # two bubbles pinch off
    assert all((gap[a:b] > REOPEN_M).any() for a, b in itertools.pairwise(starts))   # a new film between
    assert gap[-1] > REOPEN_M                                     # and the loop ends open
    for s in starts:   # each closing ends a forward stroke: the bag is full when it pinches off
        assert w[:, s, 2].mean() < w[:, max(s - 30, 0), 2].mean() - 0.15


def test_twisted_redirections_twist_the_open_loop_ever_wider():
    src = SyntheticSource(Gesture.TWISTED_REDIRECTIONS, seed=0)
    ev = src.events_s
    assert len(ev["left"]) == len(ev["right"]) >= 10
    t, w, _ = _wrists(src)
    assert np.linalg.norm(w[0] - w[1], axis=1).min() > REOPEN_M  # never closed: no bubble, the film bursts
    corners = [np.argmin(np.abs(t - tc)) for tc in ev["left"]]
    dy = np.array([w[0, k, 1] - w[1, k, 1] for k in corners])      # one hand up while the other is down
    dz = np.array([w[0, k, 2] - w[1, k, 2] for k in corners])      # ... and one ahead of the other
    assert np.all(np.sign(dy[1:]) == -np.sign(dy[:-1]))            # the twist flips at every corner
    assert np.all(np.sign(dz) == -np.sign(dy))
    assert abs(dy[-1]) > 2.5 * abs(dy[0])                          # increasingly twisted


def test_up_down_goes_up_and_down_many_times_while_going_forward():
    src = SyntheticSource(Gesture.UP_DOWN, seed=0)
    t, w, v = _wrists(src)
    vy = v[0][:, 1][np.abs(v[0][:, 1]) > 0.05]
    assert np.sum(np.diff(np.sign(vy)) != 0) >= 8                  # many up-and-down reversals
    for tc in src.events_s["left"][:4]:                            # each stroke also goes forward
        k = int(np.argmin(np.abs(t - tc)))
        assert v[0][k - 3, 2] < -0.3


def test_lift_from_bottom_strokes_rise_from_low_to_high_and_forward():
    src = SyntheticSource(Gesture.LIFT_FROM_BOTTOM, seed=0)
    rest = src.truth_wrists(0.0)[0]
    ev = src.events_s["left"]
    assert len(ev) == 6                                            # two strokes of three sudden legs
    for start in (0, 3):
        t0 = ev[start] - 0.25                                      # on the first leg, just after the start
        t1 = ev[start + 2]                                         # the top of the stroke
        low, high = src.truth_wrists(t0)[0] - rest, src.truth_wrists(t1)[0] - rest
        assert low[1] < -0.15 and high[1] > 0.1                    # up from the bottom ...
        assert high[2] < low[2] - 0.2                              # ... and forward


@pytest.mark.parametrize("gesture", [Gesture.ONE_HAND_CIRCLE, Gesture.BOTH_CIRCLE])
def test_circling_hands_circle_in_a_plane_holding_the_forward_direction(gesture):
    src = SyntheticSource(gesture, seed=0)
    t, w, v = _wrists(src)
    stroke = (t > 2.0) & (t < 3.0)                                 # the first stroke, before the hands close
    for h, circles in ((0, True), (1, gesture is Gesture.BOTH_CIRCLE)):
        vz, vy = v[h][stroke[:-1], 2], v[h][stroke[:-1], 1]
        if circles:   # the hand goes up and down and, on the circle's back side, even backwards
            assert vz.max() > 0.1 and vz.min() < -0.5 and vy.max() > 0.3 and vy.min() < -0.3
            assert np.ptp(w[h][stroke, 0]) < 1e-9                   # in the sagittal (y-z) plane
        else:         # straight forward
            p = w[h][stroke]
            chord = (p[-1] - p[0]) / np.linalg.norm(p[-1] - p[0])
            off = (p - p[0]) - np.outer((p - p[0]) @ chord, chord)
            assert vz.max() <= 0.0 and np.abs(off).max() < 1e-9 and chord[2] < -0.8


def test_single_wand_lift_dips_the_ring_and_lifts_it_out():
    src = SyntheticSource(Gesture.SINGLE_WAND_LIFT, seed=0)
    t, w, v = _wrists(src)
    y = w[1][:, 1] - w[1][0, 1]
    low = int(np.argmin(y))
    assert y[low] < -0.3                                           # down in the solution
    assert y[low:].max() - y[low] > 0.7                            # lifted out of it
    speed = np.linalg.norm(v[1], axis=1)
    assert 0.3 <= speed.max() <= 1.2
    assert np.linalg.norm(v[1][:low], axis=1).max() < 0.5          # the dip is slow, the lift brisk
    assert w[0][:, 1].max() <= w[0][0, 1] + 1e-9                   # the free left hand only hangs down


@pytest.mark.parametrize("gesture", list(Gesture))
def test_every_gesture_keeps_the_wrists_within_arm_reach(gesture):
    src = SyntheticSource(gesture, seed=0)
    for s in list(src)[::5]:
        for side in ("left", "right"):
            d = np.linalg.norm(s.truth.position(f"wrist_{side}") - s.truth.position(f"shoulder_{side}"))
            assert d < 0.56
    moving = [np.linalg.norm(src.truth_wrists(t)[0] - src.truth_wrists(0.0)[0]) +
              np.linalg.norm(src.truth_wrists(t)[1] - src.truth_wrists(0.0)[1])
              for t in np.linspace(0, src.duration_s, 50)]
    assert max(moving) > 0.2


def test_sudden_gestures_list_their_redirections():
    for g in (Gesture.TWISTED_REDIRECTIONS, Gesture.UP_DOWN, Gesture.LIFT_FROM_BOTTOM):
        assert len(SyntheticSource(g, 0).events_s["left"]) >= 2
    for g in (Gesture.STRAIGHT, Gesture.ONE_HAND_CIRCLE, Gesture.BOTH_CIRCLE):   # gentle (Fig. 10 a-c)
        assert SyntheticSource(g, 0).events_s == {"left": [], "right": []}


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
    assert all(opened[a:b].any() for a, b in itertools.pairwise(starts))
    # the loop is swept forward (towards the camera, -z) before each closing: the film inflates
    z = np.array([src.truth_wrists(ti)[0][2] for ti in t])
    for s in starts:
        assert z[s] < z[max(s - 30, 0)] - 0.05
