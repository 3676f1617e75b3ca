"""Soap for the whole day (issue 9): refills by a dip, by the visitor leaving and by a trickle; no input,
however absurd, empties the tool for good. Reduced resolutions, seeded, bounded, no wall-clock checks."""
from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from bubble_ros.core.driver import SimulationDriver
from bubble_ros.core.errors import FilmError
from bubble_ros.core.hard_cases import Track, controls_from_tracks, scene_variant, tool_frame
from bubble_ros.core.model import Control, FilmState
from bubble_ros.core.scene import available_scenes, load_scene
from bubble_ros.core.simulation import FilmSnapshot, Simulation
from bubble_ros.core.tools import RefillCause, SolutionControl, ToolParams, _clamp_span, _follow_pair, _pair_gap
from solution_day import day_controls, run_day, without_refill

DT = 0.02
PARTICLES = 80
DAY_S = 40.0               # looped blow_and_close: 12 closes
GESTURE_S = 10.0           # one blow_and_close script (3 closes), wands back at rest at its end
HIGH_USE = {"solution_per_bubble": 0.5}   # dry after two bubbles without a refill


def _low(z: float = 0.3, tracked: bool = True, left_z: float | None = None) -> Control:
    return Control(left=np.array([-0.35, 0.0, z if left_z is None else left_z]), right=np.array([0.35, 0.0, z]),
                   left_tracked=tracked, right_tracked=tracked)


def _frames(sc: SolutionControl, ctl: Control, n: int) -> list[RefillCause | None]:
    return [sc.update(ctl, DT) for _ in range(n)]


def _solution(**kw) -> SolutionControl:
    base = dict(level=0.1, per_bubble=0.25, minimum=0.2, refill_z=0.6, refill_hold_s=0.5)
    return SolutionControl(**{**base, **kw})


# ------------------------------------------------------------------------------------------ the rules
def test_dip_refills_once_held_for_the_hold_time_and_once_per_dip():
    sc = _solution()
    hold = round(0.5 / DT)
    assert _frames(sc, _low(), hold - 1) == [None] * (hold - 1)
    _frames(sc, _low(z=1.3), 1)                                   # up again: the hold starts over
    assert set(_frames(sc, _low(), hold - 1)) == {None} and sc.level == pytest.approx(0.1)
    assert sc.update(_low(), DT) is RefillCause.DIP and sc.level == 1.0 and sc.refills == 1
    sc.use_for_bubble()
    assert set(_frames(sc, _low(), 3 * hold)) == {None}           # still the same dip: no second refill
    _frames(sc, _low(z=1.3), 1)
    assert _frames(sc, _low(), hold)[-1] is RefillCause.DIP and sc.refills == 2


def test_dip_needs_every_wand_of_the_tool_tracked_and_low():
    for ctl in (_low(left_z=1.3), _low(tracked=False), dataclasses.replace(_low(), right_tracked=False)):
        sc = _solution()
        assert set(_frames(sc, ctl, 100)) == {None} and sc.level == pytest.approx(0.1)
    ring = _solution(two_wands=False)                             # the ring is on the right wand only
    assert _frames(ring, _low(left_z=1.3), 25)[-1] is RefillCause.DIP
    assert set(_frames(_solution(refill_z=None), _low(z=-50.0), 100)) == {None}


def test_absence_refills_after_the_visitor_left_and_not_before():
    sc = _solution(refill_z=None, refill_after_absent_s=5.0)
    away, one_hand = _low(z=1.3, tracked=False), dataclasses.replace(_low(z=1.3, tracked=False), left_tracked=True)
    assert set(_frames(sc, one_hand, 400)) == {None}              # one wand still tracked: still here
    assert set(_frames(sc, away, 249)) == {None}
    _frames(sc, _low(z=1.3), 1)                                   # back for a frame: the absence starts over
    causes = _frames(sc, away, 250)
    assert causes[:-1] == [None] * 249 and causes[-1] is RefillCause.ABSENT and sc.level == 1.0
    sc.use_for_bubble()
    assert set(_frames(sc, away, 500)) == {None} and sc.refills == 1   # one refill per absence
    assert set(_frames(_solution(refill_after_absent_s=None), away, 500)) == {None}


def test_trickle_fills_at_its_rate_up_to_one_and_is_no_counted_refill():
    sc = _solution(level=0.0, refill_z=None, refill_rate=0.05)
    _frames(sc, _low(z=1.3), 200)                                 # 4 s
    assert sc.level == pytest.approx(0.2) and sc.can_make_film() and sc.refills == 0
    _frames(sc, _low(z=1.3), 2000)
    assert sc.level == 1.0


def test_refill_keys_are_range_checked_and_every_shipped_scene_refills():
    for key, value in (("refill_hold_s", -1.0), ("refill_rate", 2.0), ("refill_after_absent_s", -5.0),
                       ("refill_z", math.inf), ("refill_rate", "fast")):
        with pytest.raises(FilmError, match=f"tool.{key}"):
            scene_variant("default", tool={key: value})
    defaults = ToolParams()
    assert defaults.refill_z is None and defaults.refill_after_absent_s is None and defaults.refill_rate == 0.0
    for name in available_scenes():
        tool = load_scene(name).tool
        assert tool.refill_z is not None and tool.refill_hold_s > 0.0, name
        assert tool.refill_after_absent_s is not None, name
    assert load_scene("default").tool.refill_rate > 0.0           # the museum scene trickles
    assert load_scene("fig9").tool.refill_rate == 0.0             # Figure 9 runs dry after three films


# ------------------------------------------------------------------------------------------ a looping day
def _day_scene(**tool):
    return scene_variant("default", particles=PARTICLES, tool={**HIGH_USE, **tool})


def test_a_looping_day_runs_dry_for_good_without_refills():
    scene = without_refill(_day_scene())
    rep = run_day(Simulation(scene), day_controls(scene, 0.75 * DAY_S))
    assert rep.bubbles == 2 and rep.refills == 0
    assert rep.first_dry_s is not None and rep.first_dry_s < 0.5 * DAY_S
    assert rep.dry_at_end and rep.longest_dry_s == pytest.approx(0.75 * DAY_S - rep.first_dry_s, abs=2 * DT)
    assert rep.films_after_first_dry == 0


def test_a_looping_day_never_stays_dry_with_the_shipped_trickle():
    scene = _day_scene()
    tool = scene.tool
    assert tool.refill_rate > 0.0
    sim = Simulation(scene)
    first = run_day(sim, day_controls(scene, DAY_S - GESTURE_S))
    rest = run_day(sim, day_controls(scene, GESTURE_S))            # the same loop, its last script
    assert first.first_dry_s is not None                           # 0.5 a bubble outruns the trickle ...
    # ... but a dry tool is wet again within min_solution / rate, and films and bubbles keep coming
    bound = tool.min_solution / tool.refill_rate + 2 * DT
    assert max(first.longest_dry_s, rest.longest_dry_s) <= bound
    assert first.films_after_first_dry >= 3 and rest.films > first.films and rest.bubbles > first.bubbles
    # no film for at most: the dry spell, the respawn delay, and the closed wands' hold (0.4 s) and reopening (0.7 s)
    no_film = bound + tool.respawn_delay + 1.1
    assert max(first.longest_without_film_s, rest.longest_without_film_s) <= no_film
    assert sim.counters["solution_dry_frames"] > 0


def _copy(sim: Simulation) -> Simulation:
    """A deep copy of a simulation (its integrator module shared, not copied)."""
    return copy.deepcopy(sim)


@pytest.fixture(scope="module")
def _dry_base() -> Simulation:
    scene = _day_scene(solution_per_bubble=1.0, refill_rate=0.0)
    sim = Simulation(scene)
    for ctl in day_controls(scene, GESTURE_S):
        sim.step(ctl)
    return sim


@pytest.fixture
def dry_sim(_dry_base) -> Simulation:
    """A default-scene variant, no trickle, one bubble empties it: one gesture script later the tool is dry,
    without a film, wands open at rest."""
    sim = _copy(_dry_base)
    assert sim.counters["bubbles"] >= 1 and sim.attached_film() is None and not sim.solution.can_make_film()
    assert sim.counters["solution_refills"] == 0 and sim.counters["solution_dry_frames"] > 0
    return sim


def _dip(sim: Simulation, hold_s: float) -> list[Control]:
    """Both wands down 0.8 m (min-jerk 0.6 s), held hold_s, back up."""
    f = tool_frame(sim.tool)
    tr = Track(DT).hold(0.1).min_jerk(-0.8 * f.up, 0.6).hold(hold_s).min_jerk(np.zeros(3), 0.6).hold(0.6)
    return list(controls_from_tracks(f, tr, tr, DT))


def _longest_low(controls: list[Control], z: float) -> int:
    run = best = 0
    for c in controls:
        run = run + 1 if max(c.left[2], c.right[2]) < z else 0
        best = max(best, run)
    return best


def test_a_dip_held_long_enough_refills_a_dry_tool_and_a_film_forms(dry_sim):
    sim = dry_sim
    hold_frames = round(sim.tool.refill_hold_s / DT)
    short, long = _dip(sim, 0.0), _dip(sim, 1.0)
    assert _longest_low(short, sim.tool.refill_z) < hold_frames <= _longest_low(long, sim.tool.refill_z)
    for ctl in short:
        sim.step(ctl)
    assert sim.counters["solution_refills"] == 0 and sim.attached_film() is None
    formed_low = False
    for ctl in long:
        sim.step(ctl)
        k = sim.attached_film()
        formed_low |= k is not None and float(sim.wire.points[:, 2].max()) < sim.tool.refill_z + 0.2
    assert sim.counters["solution_refills"] == 1 and formed_low and sim.attached_film() is not None


def test_the_visitor_leaving_refills_a_dry_tool_and_a_film_waits_on_it(dry_sim):
    sim = dry_sim
    here = Control(left=sim.wire.left.copy(), right=sim.wire.right.copy())
    away = dataclasses.replace(here, left_tracked=False, right_tracked=False)
    absent = round(sim.tool.refill_after_absent_s / DT)
    for _ in range(absent - 1):
        sim.step(away)
    sim.step(here)
    for _ in range(absent - 1):
        sim.step(away)
    assert sim.counters["solution_refills"] == 0 and sim.attached_film() is None
    sim.step(away)
    assert sim.counters["solution_refills"] == 1 and sim.solution.level == 1.0
    for _ in range(round(sim.tool.respawn_delay / DT) + 2):
        sim.step(away)
    assert sim.attached_film() is not None


# ------------------------------------------------------------------------------------------ values fuzz
FUZZ_SCENE = scene_variant("default", particles=PARTICLES)
ABSURD = (1e30, -1e30, 1e300, math.nan, math.inf, -math.inf)
FIELDS = ("left", "right", "left_velocity", "right_velocity")


def _rest(scene) -> tuple[np.ndarray, np.ndarray]:
    return np.array(scene.tool.left0, float), np.array(scene.tool.right0, float)


@st.composite
def _control(draw) -> Control:
    """Valid near the rest pose, valid but extreme (19.9 m away, 999 m/s), a teleport, coinciding wands,
    beyond the workspace (25 m), or an absurd value (1e30, 1e300, NaN, inf) in one or all of a field."""
    left0, right0 = _rest(FUZZ_SCENE)
    vec = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)
    kind = draw(st.sampled_from(["valid", "far", "fast", "teleport", "coincide", "beyond", "absurd", "absurd"]))
    ctl = Control(left=left0 + 0.3 * draw(vec), right=right0 + 0.3 * draw(vec),
                  left_velocity=2.0 * draw(vec), right_velocity=2.0 * draw(vec),
                  left_tracked=draw(st.booleans()), right_tracked=draw(st.booleans()))
    if kind == "far":
        u = draw(vec)
        change = {draw(st.sampled_from(FIELDS[:2])): 19.9 * u / max(float(np.linalg.norm(u)), 1e-3)}
    elif kind == "fast":
        change = {draw(st.sampled_from(FIELDS[2:])): 999.0 * np.array([0.0, 0.6, 0.8])}
    elif kind == "teleport":
        change = {"right": right0 + 3.0 * draw(vec)}
    elif kind == "coincide":
        change = {"left": ctl.right.copy()}
    elif kind == "beyond":
        change = {draw(st.sampled_from(FIELDS[:2])): np.array([25.0, 0.0, 1.3])}
    elif kind == "absurd":
        name, value = draw(st.sampled_from(FIELDS)), draw(st.sampled_from(ABSURD))
        field_value = np.array(getattr(ctl, name), float)
        if draw(st.booleans()):
            field_value[:] = value
        else:
            field_value[draw(st.sampled_from([0, 1, 2]))] = value
        change = {name: field_value}
    else:
        change = {}
    return dataclasses.replace(ctl, **change)


def _finite(snap: FilmSnapshot) -> bool:
    for fld in dataclasses.fields(snap):
        value = getattr(snap, fld.name)
        if isinstance(value, np.ndarray) and value.dtype.kind == "f" and not np.all(np.isfinite(value)):
            return False
        if isinstance(value, float) and not math.isfinite(value):
            return False
    return True


def _same(a: FilmSnapshot, b: FilmSnapshot) -> bool:
    return (a.topology_generation == b.topology_generation and a.solution_level == b.solution_level
            and np.array_equal(a.positions, b.positions) and np.array_equal(a.wire, b.wire))


_BASE = Simulation(FUZZ_SCENE)


def _fresh() -> Simulation:
    return _copy(_BASE)


def _recovery_bound(tool) -> int:
    """Frames for the wire to come back from the workspace edge, the respawn delay and a dry tool's trickle."""
    back = (tool.workspace_radius + 2.0) / tool.max_tip_speed
    return round((back + tool.respawn_delay + tool.min_solution / tool.refill_rate) / DT) + 10


def _at_rest() -> Control:
    left0, right0 = _rest(FUZZ_SCENE)
    return Control(left=left0, right=right0)


def _recover(step, sim: Simulation) -> int:
    """Valid open wands at rest until a film is on the tool and the wire is back; frames it took."""
    left0, right0 = _rest(FUZZ_SCENE)
    for n in range(1, _recovery_bound(sim.tool) + 1):
        snap = step(_at_rest())
        assert snap is None or _finite(snap)
        back = np.linalg.norm(sim.wire.left - left0) < 1e-6 and np.linalg.norm(sim.wire.right - right0) < 1e-6
        if back and sim.attached_film() is not None:
            return n
    raise AssertionError(f"no film within {_recovery_bound(sim.tool)} frames: {sim.counters}")


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.lists(_control(), min_size=1, max_size=40))
def test_no_control_sequence_empties_the_film_for_good_or_puts_out_a_non_finite_value(controls):
    sim = _fresh()
    for ctl in controls:
        before = sim.snapshot()
        solution = dict(sim.solution.__dict__)
        try:
            sim.step(ctl)
        except FilmError:
            assert _same(before, sim.snapshot()) and sim.solution.__dict__ == solution   # untouched
        assert _finite(sim.snapshot())

    def step(ctl: Control) -> FilmSnapshot:
        sim.step(ctl)
        return sim.snapshot()

    _recover(step, sim)
    assert sim.snapshot().film_states.tolist().count(FilmState.ATTACHED) == 1


@settings(max_examples=8, deadline=None, derandomize=True)
@given(st.lists(_control(), min_size=1, max_size=30))
def test_the_driver_puts_out_finite_frames_and_a_film_after_any_controls(controls):
    sim = _fresh()
    driver = SimulationDriver(sim)
    frame_ns = round(DT * 1e9)
    stamp = [10**9]

    def step(ctl: Control):
        stamp[0] += frame_ns
        try:
            result = driver.on_control(stamp_ns=stamp[0], control=ctl)
        except FilmError:
            return None
        return None if result is None else result.snapshot

    for ctl in controls:
        snap = step(ctl)
        assert snap is None or _finite(snap)
    _recover(step, sim)
    assert FilmState.ATTACHED in driver.on_control(stamp_ns=stamp[0] + frame_ns,
                                                   control=_at_rest()).snapshot.film_states


def test_absurd_wand_values_are_rejected_and_leave_the_film_as_it_was():
    sim = _fresh()
    left0, right0 = _rest(FUZZ_SCENE)
    n = sim.model.n_particles
    for bad in (Control(left=np.full(3, 1e30), right=right0), Control(left=left0, right=right0 + [20.5, 0, 0]),
                Control(left=left0, right=right0, left_velocity=np.full(3, 1e30)),
                Control(left=left0, right=right0, right_velocity=np.array([np.nan, 0.0, 0.0]))):
        before = sim.snapshot()
        with pytest.raises(FilmError):
            sim.step(bad)
        assert _same(before, sim.snapshot())
    assert sim.model.n_particles == n and sim.attached_film() is not None


# ------------------------------------------------------------------------------------------ the wire comes back
def _frames_to_reach(a, b, ta, tb, span, step, limit):
    for n in range(1, limit + 1):
        a, b = _follow_pair(a, b, ta, tb, span, step)
        assert np.linalg.norm(b - a) <= span * (1 + 1e-9)
        if max(np.linalg.norm(a - ta), np.linalg.norm(b - tb)) <= 1e-12 * (1.0 + np.linalg.norm(ta)):
            return n
    return None


def test_swapped_tips_at_the_span_far_away_come_back_to_the_wands():
    # found by the fuzz above: a 19.9 m excursion left the tips crossed, at the span (to rounding), 9 m
    # away; the straight back-off could not move them at all, so the wire never followed the wands again
    a, b = np.array([8.42780617, -0.09378569, 5.20511309]), np.array([7.69692195, -0.09969211, 4.84230547])
    span, step = 0.816, 15.0 * DT
    b = a + (b - a) * (span / np.linalg.norm(b - a)) * (1.0 + 1e-15)
    ta, tb = np.array([-0.35, 0.0, 1.3]), np.array([0.35, 0.0, 1.3])
    limit = math.ceil(2.0 * _pair_gap(a, b, ta, tb) / step) + 2
    assert _frames_to_reach(a, b, ta, tb, span, step, limit) is not None


_point = st.tuples(*[st.floats(-10.0, 10.0)] * 3).map(np.array)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(a=_point, offset=_point, ta=_point, tb=_point, span=st.floats(0.05, 2.0), step=st.floats(0.01, 1.0),
       at_span=st.booleans())
def test_tips_reach_any_still_targets_in_a_bounded_number_of_frames(a, offset, ta, tb, span, step, at_span):
    size = max(float(np.linalg.norm(offset)), 1e-9)
    b = a + (offset * (span / size) if at_span or size > span else offset)
    ta, tb = _clamp_span(ta, tb, span)
    limit = math.ceil(4.0 * _pair_gap(a, b, ta, tb) / step) + 4
    assert _frames_to_reach(a, b, ta, tb, span, step, limit) is not None
