"""Each filter against closed-form signals, the B-spline basis, FOAW, and a no-NaN property."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from bubble_ros.input.errors import InputError
from bubble_ros.input.filters import (
    BSPLINE_M,
    BSplineFoawFilter,
    BSplineFoawParams,
    FilterMethod,
    ForearmCheck,
    GateParams,
    GateVerdict,
    HoltFilter,
    HoltParams,
    InnovationGate,
    OneEuroFilter,
    OneEuroParams,
    _foaw,
    bspline_weights,
    make_filter,
    one_euro_alpha,
)

DT = 1.0 / 30.0


def _run(f, xs, dt=DT, weight=1.0):
    out = [f.update(k * dt, np.asarray(x, float), weight) for k, x in enumerate(xs)]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def test_bspline_weights_partition_unity_and_end_of_segment_lags_one_sample():
    for u in np.linspace(0.0, 1.0, 11):
        assert bspline_weights(u).sum() == pytest.approx(1.0)
        assert np.all(bspline_weights(u) >= -1e-12)
    np.testing.assert_allclose(bspline_weights(1.0), [0.0, 1 / 6, 4 / 6, 1 / 6], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(BSPLINE_M.sum(axis=1), [0, 0, 0, 1], atol=1e-12)
    # control points on a ramp P_i = i: the newest segment's end sits at the previous sample
    ctrl = np.array([0.0, 1.0, 2.0, 3.0])
    assert bspline_weights(1.0) @ ctrl == pytest.approx(2.0)


def _foaw_slope(ts, xs, d, max_n):
    size = max_n + 1
    ht, hx = np.zeros(size), np.zeros((size, 3))
    n = min(len(ts), size)
    for j in range(n):
        ht[j], hx[j] = ts[len(ts) - n + j], xs[len(ts) - n + j]
    out, line = np.zeros(3), np.zeros(3)
    window = _foaw(ht, hx, n - 1, n, d, max_n, out, line)
    return out, window


def test_foaw_on_a_noisy_ramp_uses_a_long_window_and_a_short_one_after_a_corner():
    rng = np.random.default_rng(1)
    ts = np.arange(17) * DT
    v = np.array([0.5, -0.2, 0.1])
    xs = ts[:, None] * v + rng.uniform(-0.004, 0.004, (17, 3))
    slope, window = _foaw_slope(ts, xs, d=0.015, max_n=16)
    assert window == 16
    np.testing.assert_allclose(slope, v, atol=0.05)
    # single-difference velocity is far noisier than the long window
    fd = (xs[-1] - xs[-2]) / DT
    assert np.linalg.norm(fd - v) > np.linalg.norm(slope - v)
    # a sudden reversal 4 samples ago: the window shrinks and the slope follows the new direction
    corner = xs.copy()
    corner[-4:] = corner[-5] - (ts[-4:, None] - ts[-5]) * v * 2.0
    slope2, window2 = _foaw_slope(ts, corner, d=0.015, max_n=16)
    assert window2 <= 5
    assert slope2 @ v < 0


def test_one_euro_alpha_formula():
    tau = 1.0 / (2 * math.pi * 1.0)
    assert one_euro_alpha(DT, 1.0) == pytest.approx(1.0 / (1.0 + tau / DT))
    assert one_euro_alpha(DT, 1e6) == pytest.approx(1.0, abs=1e-4)


def test_one_euro_ramp_lag_matches_the_first_order_closed_form():
    v = 1.0
    f = OneEuroFilter(OneEuroParams(1.0, 0.0, 1.0))
    xs = [(k * DT * v, 0.0, 0.0) for k in range(300)]
    pos, vel = _run(f, xs)
    a = one_euro_alpha(DT, 1.0)
    expected_lag = v * DT * (1 - a) / a
    assert xs[-1][0] - pos[-1, 0] == pytest.approx(expected_lag, rel=1e-3)
    assert vel[-1, 0] == pytest.approx(v, rel=1e-3)


def test_one_euro_beta_cuts_the_ramp_lag():
    xs = [(k * DT, 0.0, 0.0) for k in range(200)]
    lag0 = xs[-1][0] - _run(OneEuroFilter(OneEuroParams(1.0, 0.0)), xs)[0][-1, 0]
    lag5 = xs[-1][0] - _run(OneEuroFilter(OneEuroParams(1.0, 5.0)), xs)[0][-1, 0]
    assert lag5 < 0.3 * lag0


@pytest.mark.parametrize("method", list(FilterMethod))
def test_constant_input_converges(method):
    f = make_filter(method)
    target = np.array([0.3, 1.2, -0.4])
    rng = np.random.default_rng(0)
    xs = [target + rng.normal(0, 0.01, 3) for _ in range(5)] + [target] * 300
    pos, vel = _run(f, xs)
    np.testing.assert_allclose(pos[-1], target, atol=1e-3)
    np.testing.assert_allclose(vel[-1], 0.0, atol=1e-2)


@pytest.mark.parametrize("method", [FilterMethod.BSPLINE_FOAW, FilterMethod.HOLT, FilterMethod.NONE])
def test_ramp_is_followed_without_steady_lag_by_predictive_filters(method):
    xs = [(k * DT * 0.8, 0.0, 0.0) for k in range(120)]
    pos, vel = _run(make_filter(method), xs)
    assert abs(pos[-1, 0] - xs[-1][0]) < 0.02      # under one 30 Hz sample of travel (27 mm)
    assert vel[-1, 0] == pytest.approx(0.8, rel=0.05)


def test_foaw_tests_inner_samples_against_the_line_through_the_newest_sample():
    # Janabi-Sharifi et al. 2000: the window is accepted while every inner sample lies within d of the line
    # (LSQ slope) through the NEWEST sample. A newest sample 1.5 d off an exact ramp ends the window within
    # two samples; the unanchored LSQ line used before absorbed it and kept 9 (the velocity then lagged).
    ts = np.arange(17) * DT
    v = np.array([0.5, 0.0, 0.0])
    xs = ts[:, None] * v
    xs[-1, 1] += 1.5 * 0.015
    _, window = _foaw_slope(ts, xs, d=0.015, max_n=16)
    assert window <= 2
    xs[-1, 1] -= 0.7 * 0.015                               # 0.8 d: inside the bound, full window
    _, window = _foaw_slope(ts, xs, d=0.015, max_n=16)
    assert window == 16


def test_bspline_stabiliser_reduces_still_jitter():
    rng = np.random.default_rng(4)
    noise = rng.normal(0, 0.01, (400, 3))
    # FOAW's d must bound the sample noise (here 17 mm RMS in 3-D) for the window to grow while still
    pos, _ = _run(BSplineFoawFilter(BSplineFoawParams(foaw_noise_m=0.05)), noise)
    assert np.sqrt(np.mean(pos[50:] ** 2)) < 0.6 * np.sqrt(np.mean(noise[50:] ** 2))


def test_bspline_smoothed_point_is_the_spline_of_lead_compensated_control_points():
    f = BSplineFoawFilter(BSplineFoawParams(foaw_max_window=4, pull_time_s=0.0))
    xs = [(k * DT, 0.0, 0.0) for k in range(20)]
    pos, _ = _run(f, xs)
    # with velocity added to the control points, the segment end sits on the newest sample
    assert f.smoothed[0] == pytest.approx(xs[-1][0], abs=1e-9)
    assert pos[-1, 0] == pytest.approx(xs[-1][0], abs=1e-9)


def test_holt_output_stays_within_max_deviation_of_the_raw_input():
    p = HoltParams()
    f = HoltFilter(p)
    rng = np.random.default_rng(2)
    xs = np.cumsum(rng.normal(0, 0.03, (200, 3)), axis=0)
    pos, _ = _run(f, xs)
    assert np.all(np.linalg.norm(pos - xs, axis=1) <= p.max_deviation_m + 1e-9)


def test_holt_damps_a_small_step_inside_the_jitter_radius():
    f = HoltFilter()
    xs = [(0.0, 0.0, 0.0)] * 10 + [(0.01, 0.0, 0.0)]
    pos, _ = _run(f, xs)
    assert 0.0 < pos[-1, 0] < 0.005


@pytest.mark.parametrize("method", [FilterMethod.BSPLINE_FOAW, FilterMethod.ONE_EURO])
def test_inferred_weight_moves_the_output_less(method):
    xs = [(0.0, 0.0, 0.0)] * 20 + [(0.1, 0.0, 0.0)]
    full = make_filter(method)
    part = make_filter(method)
    p_full = _run(full, xs)[0][-1, 0]
    for k, x in enumerate(xs[:-1]):
        part.update(k * DT, np.asarray(x, float), 1.0)
    p_part = part.update((len(xs) - 1) * DT, np.asarray(xs[-1], float), 0.3)[0][0]
    assert 0.0 < p_part < p_full


def test_reset_forgets_history():
    f = OneEuroFilter()
    _run(f, [(1.0, 1.0, 1.0)] * 10)
    f.reset()
    pos, _ = f.update(10.0, np.array([5.0, 0.0, 0.0]))
    np.testing.assert_allclose(pos, [5.0, 0.0, 0.0])   # the first sample after reset is copied as is


def test_parameter_validation_names_the_field():
    with pytest.raises(InputError, match="min_cutoff_hz"):
        OneEuroParams(min_cutoff_hz=0.0)
    with pytest.raises(InputError, match="foaw_noise_m"):
        BSplineFoawParams(foaw_noise_m=-1.0)
    with pytest.raises(InputError, match="smoothing"):
        HoltParams(smoothing=1.5)
    with pytest.raises(InputError, match="ONE_EURO takes OneEuroParams"):
        make_filter(FilterMethod.ONE_EURO, HoltParams())
    with pytest.raises(InputError, match="FilterMethod"):
        make_filter("one_euro")  # type: ignore[arg-type]


finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(list(FilterMethod)),
       st.lists(st.tuples(finite, finite, finite, st.floats(0.001, 0.5), st.sampled_from([1.0, 0.3])),
                min_size=1, max_size=40))
def test_no_nan_for_any_finite_input(method, samples):
    f = make_filter(method)
    t = 0.0
    for x, y, z, dt, w in samples:
        t += dt
        pos, vel = f.update(t, np.array([x, y, z]), w)
        assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))


# --- outlier stage (InnovationGate, ForearmCheck) on its own -------------------------------------------

def _gate_feed(gate, xs, dt=DT, suspect=None):
    return [gate.update(k * dt, np.asarray(x, float), bool(suspect[k]) if suspect is not None else False)
            for k, x in enumerate(xs)]


def _ramp(n, v=(0.3, 0.0, 0.0), start=(0.0, 0.2, 2.2)):
    return [np.asarray(start) + np.asarray(v) * k * DT for k in range(n)]


def test_gate_passes_trusted_samples_unchanged_even_through_a_sudden_reversal():
    gate = InnovationGate()
    xs = _ramp(30) + [p for p in reversed(_ramp(30))]
    out = _gate_feed(gate, xs)
    assert out[0][1] is GateVerdict.STARTED
    assert all(v is GateVerdict.ACCEPTED for _, v in out[1:])
    np.testing.assert_array_equal(np.array([o for o, _ in out]), np.array(xs))   # exact: accepted = copied


def test_gate_predictor_learns_the_ramp_velocity():
    gate = InnovationGate()
    _gate_feed(gate, _ramp(60))
    np.testing.assert_allclose(gate.velocity, [0.3, 0.0, 0.0], atol=0.01)


def test_gate_replaces_a_suspect_jump_by_the_prediction_and_reacquires_after_max_rejected():
    p = GateParams(accel_sigma_mps2=5.0, suspect_sigma_m=0.03, suspect_reject_at=3.0, max_rejected=2)
    gate = InnovationGate(p)
    xs = _ramp(40)
    _gate_feed(gate, xs)
    k0 = len(xs)
    jump = np.array([0.0, 0.0, 0.15])                     # body-crossing snap toward the torso
    for i in range(p.max_rejected):
        t = (k0 + i) * DT
        truth = xs[0] + np.array([0.3, 0.0, 0.0]) * t
        out, verdict = gate.update(t, truth + jump, True)
        assert verdict is GateVerdict.REJECTED
        np.testing.assert_allclose(out, truth, atol=0.005)  # the constant-velocity prediction
    t = (k0 + p.max_rejected) * DT
    z = xs[0] + np.array([0.3, 0.0, 0.0]) * t + jump
    out, verdict = gate.update(t, z, True)
    assert verdict is GateVerdict.REACQUIRED
    np.testing.assert_array_equal(out, z)               # exact: reacquired = the sample copied


def test_gate_fuses_a_mildly_biased_suspect_sample_with_the_prediction():
    gate = InnovationGate(GateParams(accel_sigma_mps2=5.0, suspect_sigma_m=0.05))
    still = [np.array([0.0, 0.2, 2.2])] * 40
    _gate_feed(gate, still)
    z = still[0] + np.array([0.03, 0.0, 0.0])
    out, verdict = gate.update(40 * DT, z, True)
    assert verdict is GateVerdict.FUSED
    assert 0.0 < out[0] < 0.3 * 0.03                      # mostly the prediction
    # the same sample marked trusted passes as is
    gate2 = InnovationGate(GateParams(accel_sigma_mps2=5.0, suspect_sigma_m=0.05))
    _gate_feed(gate2, still)
    out2, verdict2 = gate2.update(40 * DT, z, False)
    assert verdict2 is GateVerdict.ACCEPTED and out2[0] == pytest.approx(0.03)


def test_gate_rejects_a_trusted_teleport_beyond_reject_at_and_restarts_after_reset():
    gate = InnovationGate(GateParams(reject_at=20.0))
    _gate_feed(gate, [np.array([0.0, 0.2, 2.2])] * 20)
    out, verdict = gate.update(20 * DT, np.array([1.0, 0.2, 2.2]), False)   # 1 m in one frame
    assert verdict is GateVerdict.REJECTED and abs(out[0]) < 0.01
    gate.reset()
    out, verdict = gate.update(21 * DT, np.array([1.0, 0.2, 2.2]), False)
    assert verdict is GateVerdict.STARTED and out[0] == 1.0   # exact: started = the sample copied


def test_gate_measurement_noise_grows_with_depth():
    # the same 4 cm suspect offset is rejected near the camera and fused far from it
    verdicts = {}
    for z in (1.0, 4.0):
        gate = InnovationGate(GateParams(accel_sigma_mps2=1.0, suspect_sigma_m=0.005, suspect_reject_at=3.0))
        p0 = np.array([0.0, 0.0, z])
        _gate_feed(gate, [p0] * 40)
        verdicts[z] = gate.update(40 * DT, p0 + np.array([0.0, 0.0, 0.04]), True)[1]
    assert verdicts[1.0] is GateVerdict.REJECTED and verdicts[4.0] is GateVerdict.FUSED


def test_gate_parameter_validation_names_the_field():
    for name, value in (("accel_sigma_mps2", 0.0), ("lateral_ratio", -1.0), ("suspect_reject_at", 0.0),
                        ("max_rejected", -1), ("forearm_tolerance_m", 2.0), ("axial_sigma_m", float("nan"))):
        with pytest.raises(InputError, match=name):
            GateParams(**{name: value})
    with pytest.raises(InputError, match="enabled"):
        GateParams(enabled="yes")  # type: ignore[arg-type]


def test_forearm_check_learns_the_length_and_flags_a_wrist_that_breaks_it():
    check = ForearmCheck(0.04)
    elbow = np.array([0.0, 0.0, 2.4])
    rng = np.random.default_rng(3)
    for _ in range(40):
        assert check.consistent(elbow + np.array([0.0, 0.0, -0.27]) + rng.normal(0, 0.005, 3), elbow)
    assert check.length_m == pytest.approx(0.27, abs=0.005)
    assert not check.consistent(elbow + np.array([0.0, 0.0, -0.17]), elbow)   # wrist snapped 10 cm back
    assert check.consistent(elbow + np.array([0.0, 0.27, 0.0]), elbow)        # arm rotated, same length
    assert ForearmCheck(0.0).consistent(elbow, elbow)                          # tolerance 0: off
    # a lasting change (the tracker's arm model changed) is relearned after RELEARN samples, not flagged forever
    longer = elbow + np.array([0.0, 0.0, -0.35])
    flags = [check.consistent(longer, elbow) for _ in range(ForearmCheck.RELEARN + 5)]
    assert not any(flags[:ForearmCheck.RELEARN - 2]) and all(flags[ForearmCheck.RELEARN:])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(finite, finite, st.floats(0.5, 6.0), st.floats(0.001, 0.5), st.booleans()),
                min_size=1, max_size=40))
def test_gate_never_outputs_nan_for_finite_input(samples):
    gate = InnovationGate()
    t = 0.0
    for x, y, z, dt, suspect in samples:
        t += dt
        out, verdict = gate.update(t, np.array([x, y, z]), suspect)
        assert np.all(np.isfinite(out)) and isinstance(verdict, GateVerdict)
