"""The plausibility guard: an exploding frame is redone from a checkpoint or its film bursts, never kept."""
from __future__ import annotations

import numpy as np
import pytest

from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control
from bubble_ros.core.plausibility import GuardParams, WandSpeedHistory, check_frame
from bubble_ros.core.scene import scene_from_mapping
from bubble_ros.core.simulation import Simulation

LEFT0, RIGHT0 = np.array([-0.35, 0.0, 1.3]), np.array([0.35, 0.0, 1.3])


def _scene(guard=None):
    data = {"name": "guard", "tool": {"particles": 300, "w_e": 0.03},
            "effects": {"surface_tension": {"w_E": 12.3, "w_e": 0.03}, "gravity": {}, "air_drag": {},
                        "air_inflow": {"h_wire": 0.6, "area_wm": 0.5}}}
    if guard is not None:
        data["guard"] = guard
    return scene_from_mapping(data)


def _sweep(sim, frames, speed=0.5):
    v = np.array([0.0, speed, 0.0])
    for _ in range(frames):
        t = sim.time + sim.scene.frame_dt
        sim.step(Control(left=LEFT0 + v * t, right=RIGHT0 + v * t, left_velocity=v, right_velocity=v))
        yield sim


def _underestimate_the_bound(sim, factor):
    """Make the springs report factor × too small an ω²: too few substeps, the film would explode."""
    effect = dict(sim.effects)["surface_tension"]
    honest = effect.omega_sq_bound
    effect.omega_sq_bound = lambda model, state: honest(model, state) / factor


def test_check_frame_finds_the_fastest_particle_and_the_longest_edge():
    x = np.array([[0.0, 0, 0], [2.0, 0, 0], [0.0, 1, 0]])
    v = np.array([[0.0, 0, 3.0], [0.0, 4.0, 0], [9.0, 0, 0]])
    inv_mass = np.array([1.0, 1.0, 0.0])                     # the fast third particle is kinematic
    ring_ptr = np.array([0, 2, 3, 4], np.int32)
    ring_nbr = np.array([1, 2, 0, 0], np.int32)
    rest = np.array([0.5, 1.0, 0.5, 1.0])
    check = check_frame(x, v, inv_mass, np.ones(3, bool), ring_ptr, ring_nbr, rest)
    assert check.max_speed == pytest.approx(4.0) and check.max_stretch == pytest.approx(4.0) and check.finite
    v[0, 0] = np.nan
    assert not check_frame(x, v, inv_mass, np.ones(3, bool), ring_ptr, ring_nbr, rest).finite
    history = WandSpeedHistory(window_s=0.04, frame_dt=0.02)
    assert [history.push(s) for s in (1.0, 0.2, 0.1, 0.1)] == [1.0, 1.0, 1.0, 0.2]


def test_ordinary_sweep_needs_no_guard():
    sim = Simulation(_scene())
    for s in _sweep(sim, 40):
        assert s.last_check.finite and s.last_check.max_speed < 2.0
    assert sim.counters["guard_frames_redone"] == 0 and sim.counters["guard_films_burst"] == 0


@pytest.mark.parametrize("factor", [30.0, 1e6])
def test_an_exploding_step_is_redone_or_burst_and_never_kept(factor):
    sim = Simulation(_scene())
    _underestimate_the_bound(sim, factor)
    for s in _sweep(sim, 40):
        limit = s.guard.speed_factor * 0.5 + s.guard.speed_margin + 1e-9
        snap = s.snapshot()
        assert np.all(np.isfinite(snap.positions)) and np.all(np.isfinite(s.state.v))
        free = (s.model.inv_mass > 0) & s.state.alive
        assert not free.any() or np.linalg.norm(s.state.v[free], axis=1).max() <= limit
    acted = sim.counters["guard_frames_redone"]
    assert acted > 0
    if factor > 1e3:                                       # 4× the substeps cannot save it: the film bursts
        assert sim.counters["guard_films_burst"] > 0 and sim.counters["films"] > 1


def test_without_the_guard_the_same_explosion_gets_through():
    """What the guard is for: a finite but absurd state (no non-finite check would flag it)."""
    sim = Simulation(_scene(guard={"enabled": False}))
    _underestimate_the_bound(sim, 1e6)
    fastest = 0.0
    with np.errstate(all="ignore"):
        try:
            for s in _sweep(sim, 40):
                fastest = max(fastest, float(np.abs(s.state.v).max()))
        except FilmError as exc:                       # went non-finite: the last resort without a guard
            assert "non-finite" in str(exc)
            fastest = np.inf
    assert fastest > 100.0                             # 200× the wand speed


def test_guard_parameters_are_validated():
    with pytest.raises(FilmError, match="guard.speed_factor"):
        _scene(guard={"speed_factor": 0.1})
    with pytest.raises(FilmError, match="guard: unknown key"):
        _scene(guard={"speed": 3})
    assert GuardParams().max_stretch == 100.0


def test_air_without_air_drag_is_rejected():
    with pytest.raises(FilmError, match="air_drag"):
        scene_from_mapping({"name": "x", "effects": {"surface_tension": {}, "air_inflow": {}}})
