"""The benchmark's metrics recover known lag, jitter and overshoot on constructed runs."""
import numpy as np
import pytest

from bubble_ros.apps.bench_input import Run, Truth, jitter_mm, lag_ms, overshoot_mm, settings
from bubble_ros.input.stabilizer import StabilizerConfig, WandStabilizer
from bubble_ros.input.synthetic import Gesture, SyntheticSource


@pytest.fixture(scope="module")
def truth_and_source():
    src = SyntheticSource(Gesture.UP_DOWN, seed=0)
    return Truth(src, WandStabilizer(StabilizerConfig())), src


def _run(truth, src, delay_s=0.0, noise_m=0.0, seed=0):
    t = np.arange(len(src)) / src.rate_hz
    rng = np.random.default_rng(seed)
    est = np.stack([truth.at(h, t - delay_s) + rng.normal(0, noise_m, (t.size, 3)) for h in (0, 1)])
    return Run(t, est, np.ones((2, t.size), bool))


def test_lag_is_recovered_from_a_delayed_copy_of_the_truth(truth_and_source):
    truth, src = truth_and_source
    assert lag_ms(_run(truth, src), truth) == pytest.approx(0.0, abs=1.0)
    assert lag_ms(_run(truth, src, delay_s=0.080, noise_m=0.01), truth) == pytest.approx(80.0, abs=4.0)


def test_jitter_is_the_rms_of_the_added_noise(truth_and_source):
    truth, src = truth_and_source
    sigma = 0.01
    still, moving, both = jitter_mm(_run(truth, src, delay_s=0.05, noise_m=sigma), truth, 50.0)
    expected = sigma * np.sqrt(3) * 1000
    assert both == pytest.approx(expected, rel=0.1)
    assert still == pytest.approx(expected, rel=0.25) and moving == pytest.approx(expected, rel=0.15)


def test_overshoot_is_zero_for_the_truth_and_positive_for_a_run_past_the_corner(truth_and_source):
    truth, src = truth_and_source
    assert overshoot_mm(_run(truth, src), truth, src.events_s) == pytest.approx(0.0, abs=1e-6)
    # a lagging copy never passes the corner (up to micrometres where the legs curve as the hands close at the
    # end of a stroke); a 0.1 s linear extrapolation runs on by up to 0.1 s × 0.8 m/s
    assert overshoot_mm(_run(truth, src, delay_s=0.1), truth, src.events_s) == pytest.approx(0.0, abs=0.1)
    now, before = _run(truth, src), _run(truth, src, delay_s=0.1)
    ahead = Run(now.t, 2 * now.est - before.est, now.measured)
    assert 40.0 < overshoot_mm(ahead, truth, src.events_s) <= 80.0 + 1e-6   # frames sample the peak


def test_settings_cover_raw_the_three_filters_and_mark_one_default():
    labels = [s.label for s in settings()]
    assert labels[0] == "raw"
    assert {lab.split()[0] for lab in labels} == {"raw", "bspline", "one_euro", "holt"}
    assert sum("[DEFAULT]" in lab for lab in labels) == 1


def test_gated_rows_share_the_default_gate_and_raw_is_ungated():
    gate = StabilizerConfig().gate
    rows = settings()
    assert not rows[0].config.gate.enabled                      # the ÷raw reference is the bare measurement
    for s in rows:
        if "+gate" in s.label:
            assert s.config.gate == gate and gate.enabled
        else:
            assert not s.config.gate.enabled
