"""Hard wand gestures (core.hard_cases) on the default scene and a paper scene: the film stays finite, no
faster than the wands and gravity allow, not over-stretched; bad input is rejected; sweeps billow the film;
the looped blow_and_close gesture makes bubbles. Reduced resolutions keep the file fast; no wall-clock checks."""
from __future__ import annotations

import dataclasses
import functools
import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings, strategies as hs

from bubble_ros.core.errors import FilmError
from bubble_ros.core.hard_cases import (
    BAD_VALUES,
    CONTROL_VECTORS,
    CaseReport,
    HardCase,
    bad_values,
    blow_and_close_schedule,
    case_controls,
    crossing,
    figure_eight,
    flick,
    is_bad_control,
    lost,
    prepare_scene,
    pull_apart,
    random_smooth,
    run_case,
    scene_variant,
    sweep,
    teleport,
    tool_frame,
)
from bubble_ros.core.model import Control
from bubble_ros.core.scene import load_scene
from bubble_ros.core.simulation import Simulation

SPEED_FACTOR = 3.0        # p99 film speed ≤ SPEED_FACTOR × (trailing 0.5 s wand or wire max + gravity allowance)
MAX_STRETCH = 8.0         # edge length / rest length for what a visitor does (sweeps ≤ 1 m/s, blow_and_close)
MAX_STRETCH_HARD = 50.0   # for the abuse cases (teleports, flicks, crossing wands): bounded, below the guard's 100
SETTLE_S = 0.2            # s at the start the speed check skips
BILLOW_MIN_M = 0.03       # a sweep pushes the film's centre at least this far behind the wire
SCENES = ("default", "fig10a")
# fig10a differs from default by its resolution and its air-loaded inertia (tool.air_mass), so it runs finer.
PARTICLES = {"default": 600, "fig10a": 1200}         # the short cases
LONG_PARTICLES = {"default": 250, "fig10a": 400}     # the figure-eight and the blow_and_close loop
# Sweeps stretch the film more the finer it is and the longer they last (1 m/s: 2.6× at 1200 particles
# for 1 s, 4.7× at 3000 for 2 s), so fig10a sweeps at the default scene's own resolution for 2 s.
SWEEP_PARTICLES = {"default": 600, "fig10a": 3000}
SWEEP_S = {"default": 1.0, "fig10a": 2.0}
SWEEP_SPEEDS = (0.25, 0.5, 1.0, 2.0)
ORDINARY_SPEEDS = (0.25, 0.5, 1.0)
# The core costs ~30 ms a frame whatever the resolution (2-core CI), so the long cases are shortened here;
# bench_plausibility --cases all runs them at full length (20 s figure-eight, 120 s loop).
LONG_S = {("default", HardCase.FIGURE_EIGHT): 20.0, ("fig10a", HardCase.FIGURE_EIGHT): 6.0,
          ("default", HardCase.BLOW_AND_CLOSE_LOOP): 30.0, ("fig10a", HardCase.BLOW_AND_CLOSE_LOOP): 15.0}
FRAME = 0.02

CASES = [f"sweep:{s:g}" for s in SWEEP_SPEEDS] + [c.value for c in HardCase if c is not HardCase.SWEEP]
LONG_CASES = {HardCase.FIGURE_EIGHT, HardCase.BLOW_AND_CLOSE_LOOP}
ORDINARY = {f"sweep:{s:g}" for s in ORDINARY_SPEEDS} | {HardCase.BLOW_AND_CLOSE_LOOP.value}


@pytest.fixture(autouse=True, scope="module")
def _one_numba_thread():
    """Small films gain nothing from threads, and the CI machine is shared."""
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(old)


def _parse(spec: str) -> tuple[HardCase, float]:
    name, _, speed = spec.partition(":")
    return HardCase(name), float(speed or 0.5)


@functools.cache
def report(scene: str, spec: str) -> CaseReport:
    """Run one case once per test session (several tests assert on the same run)."""
    case, speed = _parse(spec)
    by_scene = SWEEP_PARTICLES if case is HardCase.SWEEP else LONG_PARTICLES if case in LONG_CASES else PARTICLES
    sc = prepare_scene(scene, case, particles=by_scene[scene])
    sim = Simulation(sc)
    duration = SWEEP_S[scene] if case is HardCase.SWEEP else LONG_S.get((scene, case))
    controls = case_controls(case, sim.tool, frame_dt=sc.frame_dt, speed=speed, duration=duration, seed=7)
    return run_case(sim, controls, frame_dt=sc.frame_dt, case=spec, settle_s=SETTLE_S)


def _why(rep: CaseReport) -> str:
    return (f"{rep.scene} {rep.case}: {rep.frames} frames, error {rep.error!r} at frame {rep.error_frame}, "
            f"p99 {rep.p99_speed_max:.3g} m/s, ratio {rep.ratio_max:.3g} at t={rep.ratio_time:.2f} s, "
            f"stretch {rep.stretch_max:.3g}, bursts {rep.bursts}, bubbles {rep.bubbles}, guards {rep.guards}")


def assert_plausible(rep: CaseReport) -> None:
    """Finite throughout, film no faster than SPEED_FACTOR × allowance after SETTLE_S, stretch ≤ MAX_STRETCH."""
    assert rep.error is None, _why(rep)
    assert rep.all_finite, _why(rep)
    assert rep.ratio_after(SETTLE_S) <= SPEED_FACTOR, _why(rep)
    assert rep.stretch_max <= MAX_STRETCH, _why(rep)


# ------------------------------------------------------------------------------ gestures (no simulation)
@pytest.fixture(scope="module")
def tool():
    return load_scene("default").tool


def _arrays(controls):
    cs = list(controls)
    p = np.array([[c.left, c.right] for c in cs])
    v = np.array([[c.left_velocity, c.right_velocity] for c in cs])
    tracked = np.array([[c.left_tracked, c.right_tracked] for c in cs])
    return p, v, tracked


@pytest.mark.parametrize("make", [
    lambda t: sweep(t, speed=1.0, duration=2.0), lambda t: sweep(t, speed=0.5, duration=2.0, back_and_forth=True),
    lambda t: figure_eight(t, duration=4.0), lambda t: crossing(t), lambda t: pull_apart(t),
    lambda t: case_controls(HardCase.BLOW_AND_CLOSE_LOOP, t, duration=12.0),
    lambda t: random_smooth(t, seed=5, peak_speed=2.0, duration=1.5)],
    ids=["sweep", "sweep_back_and_forth", "figure_eight", "crossing", "pull_apart", "blow_and_close", "random"])
def test_smooth_gesture_velocities_are_the_derivative_of_positions(tool, make):
    p, v, _ = _arrays(make(tool))
    dp = np.diff(p, axis=0) / FRAME
    trapezoid = 0.5 * (v[1:] + v[:-1])
    scale = max(float(np.abs(v).max()), 1e-9)
    assert np.abs(dp - trapezoid).max() <= 0.05 * scale      # O(dt²) error of the trapezoid rule
    assert np.linalg.norm(p[0] - np.array([tool.left0, tool.right0]), axis=1).max() <= 0.05   # starts at rest


def test_gestures_are_deterministic(tool):
    for case in HardCase:
        a, b = (_arrays(case_controls(case, tool, seed=3, duration=4.0)) for _ in range(2))
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
    pa, _, _ = _arrays(teleport(tool, seed=1))
    pb, _, _ = _arrays(teleport(tool, seed=2))
    assert not np.array_equal(pa, pb)


def test_sweep_runs_at_the_given_speed_along_the_film_normal(tool):
    f = tool_frame(tool)
    np.testing.assert_allclose(f.normal, [0.0, 1.0, 0.0], atol=1e-12)
    p, v, _ = _arrays(sweep(tool, speed=0.5, duration=2.0))
    assert p.shape[0] == 100
    np.testing.assert_allclose(v[10:, 0], v[10:, 1])
    np.testing.assert_allclose(v[10:, 0] @ f.normal, 0.5, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(v, axis=-1).max(), 0.5, rtol=1e-9)


def test_teleport_jumps_one_wand_one_to_two_metres_in_one_frame(tool):
    for seed in range(5):
        p, v, _ = _arrays(teleport(tool, seed=seed))
        step = np.linalg.norm(np.diff(p, axis=0), axis=-1)
        jumps = np.flatnonzero(step[:, 1] > 1e-9)
        assert jumps.shape[0] == 1 and np.all(step[:, 0] == 0.0)
        assert 1.0 <= step[jumps[0], 1] <= 2.0
        np.testing.assert_allclose(np.linalg.norm(v[jumps[0] + 1, 1]), step[jumps[0], 1] / FRAME)
        assert np.all(v[jumps[0] + 2:] == 0.0)


def test_flick_is_ten_metres_per_second_for_a_tenth_then_a_dead_stop(tool):
    _, v, _ = _arrays(flick(tool))
    speed = np.linalg.norm(v[:, 0], axis=-1)
    fast = np.flatnonzero(speed > 0.0)
    np.testing.assert_allclose(speed[fast], 10.0)
    assert fast.shape[0] == 5 and np.all(np.diff(fast) == 1) and np.all(speed[fast[-1] + 1:] == 0.0)


def test_figure_eight_peaks_at_two_metres_per_second_for_twenty_seconds(tool):
    p, v, _ = _arrays(figure_eight(tool))
    assert p.shape[0] == 1000
    np.testing.assert_allclose(np.linalg.norm(v, axis=-1).max(), 2.0, rtol=2e-3)
    assert np.ptp(p[:, 0, 1]) > 0.5 and np.ptp(p[:, 0, 2]) > 0.2      # both lobes traced


def test_crossing_wands_coincide_and_swap(tool):
    p, _, _ = _arrays(crossing(tool))
    gap = np.linalg.norm(p[:, 1] - p[:, 0], axis=-1)
    assert (gap < 1e-12).sum() * FRAME >= 1.0
    np.testing.assert_allclose(p[np.argmax(p[:, 0, 0]), 0], tool.right0, atol=1e-9)   # left reaches right's place


def test_pull_apart_reaches_three_metres(tool):
    p, _, _ = _arrays(pull_apart(tool))
    np.testing.assert_allclose(np.linalg.norm(p[:, 1] - p[:, 0], axis=-1).max(), 3.0, rtol=1e-9)


def test_lost_freezes_for_five_seconds_then_regains_one_and_a_half_metres_away(tool):
    p, v, tracked = _arrays(lost(tool))
    off = np.flatnonzero(~tracked[:, 0])
    assert np.all(tracked[:, 0] == tracked[:, 1])
    np.testing.assert_allclose(off.shape[0] * FRAME, 5.0)
    assert np.all(np.diff(off) == 1)
    assert np.all(p[off] == p[off[0] - 1]) and np.all(v[off] == 0.0)
    np.testing.assert_allclose(np.linalg.norm(p[off[-1] + 1, 0] - p[off[0] - 1, 0]), 1.5, rtol=1e-9)


def test_bad_values_put_each_value_in_each_field_between_valid_frames(tool):
    cs = list(bad_values(tool))
    bad = [i for i, c in enumerate(cs) if is_bad_control(c)]
    assert len(bad) == len(CONTROL_VECTORS) * len(BAD_VALUES)
    assert np.all(np.diff(bad) == 4) and not is_bad_control(cs[-1])
    seen = set()
    for i in bad:
        for name in CONTROL_VECTORS:
            a = np.asarray(getattr(cs[i], name))
            for x in a[~np.isfinite(a) | (np.abs(np.nan_to_num(a, posinf=1e308, neginf=-1e308)) > 1e6)]:
                seen.add((name, "nan" if math.isnan(x) else float(x)))
    assert seen == {(n, "nan" if math.isnan(x) else x) for n in CONTROL_VECTORS for x in BAD_VALUES}


def test_blow_and_close_loop_closes_below_the_pinch_distance_and_dips_into_the_solution(tool):
    scene = prepare_scene("default", HardCase.BLOW_AND_CLOSE_LOOP)
    p, _, _ = _arrays(case_controls(HardCase.BLOW_AND_CLOSE_LOOP, scene.tool))
    assert p.shape[0] == 6000
    gap = np.linalg.norm(p[:, 1] - p[:, 0], axis=-1)
    closes = np.flatnonzero((gap[1:] < scene.tool.closing_distance) & (gap[:-1] >= scene.tool.closing_distance))
    assert closes.shape[0] == len(blow_and_close_schedule(120.0))
    assert (np.diff((p[:, :, 2].max(axis=1) < scene.tool.refill_z).astype(int)) == 1).sum() >= 10


# ------------------------------------------------------------------------------ the film under each case
@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("spec", CASES)
def test_film_stays_finite(scene, spec):
    rep = report(scene, spec)
    assert rep.error is None, _why(rep)
    assert rep.all_finite and rep.frames > 0, _why(rep)


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("spec", CASES)
def test_film_is_no_faster_than_the_wands_and_gravity_allow(scene, spec):
    rep = report(scene, spec)
    assert rep.error is None, _why(rep)
    assert rep.ratio_after(SETTLE_S) <= SPEED_FACTOR, _why(rep)


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("spec", CASES)
def test_film_edges_stretch_at_most_max_stretch(scene, spec):
    rep = report(scene, spec)
    assert rep.error is None, _why(rep)
    assert rep.stretch_max <= (MAX_STRETCH if spec in ORDINARY else MAX_STRETCH_HARD), _why(rep)


@pytest.mark.parametrize("scene", SCENES)
def test_bad_values_are_rejected_and_later_valid_frames_step(scene):
    rep = report(scene, HardCase.BAD_VALUES.value)
    n_bad = len(CONTROL_VECTORS) * len(BAD_VALUES)
    assert rep.bad_frames == n_bad and rep.bad_rejected == n_bad and rep.bad_accepted == 0, _why(rep)
    assert rep.error is None and rep.frames == len(list(bad_values(load_scene(scene).tool))) - n_bad, _why(rep)


@pytest.mark.parametrize("scene", SCENES)
def test_each_bad_value_raises_film_error_and_leaves_the_film_steppable(scene):
    sim = Simulation(prepare_scene(scene, particles=200))
    left, right = np.array(sim.tool.left0), np.array(sim.tool.right0)
    good = Control(left=left, right=right)
    sim.step(good)
    accepted = []
    for name in CONTROL_VECTORS:
        for value in BAD_VALUES:
            arr = np.array(getattr(good, name), float)
            arr[1] = value
            t, x = sim.time, sim.state.x.copy()
            try:
                sim.step(dataclasses.replace(good, **{name: arr}))
                accepted.append((name, value))
            except FilmError:
                assert sim.time == t
                np.testing.assert_array_equal(sim.state.x, x)
            sim.step(good)
            assert np.all(np.isfinite(sim.state.x)) and sim.time == pytest.approx(t + FRAME)
    assert accepted == [], f"accepted without FilmError: {accepted}"


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("speed", ORDINARY_SPEEDS)
def test_ordinary_sweeps_never_trip_a_guard(scene, speed):
    rep = report(scene, f"sweep:{speed:g}")
    assert rep.error is None, _why(rep)
    assert all(v == 0 for v in rep.guards.values()), _why(rep)


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("speed", ORDINARY_SPEEDS)
def test_sweep_billows_the_film_without_bursting_it(scene, speed):
    rep = report(scene, f"sweep:{speed:g}")
    assert rep.error is None, _why(rep)
    assert rep.max_lag_m >= BILLOW_MIN_M, f"{_why(rep)}, lag {100 * rep.max_lag_m:.1f} cm"
    assert rep.bursts == 0, _why(rep)


@pytest.mark.parametrize("scene", SCENES)
def test_blow_and_close_loop_makes_a_bubble_for_at_least_half_the_closes(scene):
    rep = report(scene, HardCase.BLOW_AND_CLOSE_LOOP.value)
    closes = len(blow_and_close_schedule(LONG_S[(scene, HardCase.BLOW_AND_CLOSE_LOOP)]))
    assert rep.error is None, _why(rep)
    assert rep.bubbles >= closes / 2, f"{_why(rep)}; {closes} closes"


# ------------------------------------------------------------------------------ random gestures and parameters
@settings(max_examples=10, deadline=None, derandomize=True)
@given(seed=hs.integers(0, 2**31 - 1), peak=hs.floats(0.2, 2.0), particles=hs.integers(400, 1500),
       w_E=hs.floats(12.0, 13.0), w_e=hs.floats(0.02, 0.05), lambda_air=hs.floats(0.5, 0.7),
       sticky=hs.floats(20.0, 30.0), lambda_thi=hs.floats(20.0, 50.0))
def test_random_smooth_gestures_with_table2_parameters_stay_plausible(seed, peak, particles, w_E, w_e, lambda_air,
                                                                       sticky, lambda_thi):
    scene = scene_variant("default", particles=particles, tool={"w_e": w_e},
                          effects={"surface_tension": {"w_E": w_E, "w_e": w_e},
                                   "air_transfer": {"lambda_air": lambda_air}, "drainage": {"sticky": sticky},
                                   "bursting": {"lambda_thi": lambda_thi}})
    sim = Simulation(scene)
    controls = list(random_smooth(sim.tool, seed=seed, peak_speed=peak, duration=1.0, frame_dt=scene.frame_dt))
    hands = max(float(np.linalg.norm(v)) for c in controls for v in (c.left_velocity, c.right_velocity))
    assert hands <= peak * (1 + 1e-6) + 1e-9           # the gesture itself (the report also counts the wire)
    rep = run_case(sim, controls, frame_dt=scene.frame_dt, case=f"random seed={seed} peak={peak:.2f}")
    assert_plausible(rep)
