"""All evolving data is on State: a State.copy() is a complete checkpoint, and a topology change re-indexes
every array in one place (State.remapped / State.appended, by each field's Per/Carry metadata)."""
from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from bubble_ros.core import integrate
from bubble_ros.core.effects import bursting
from bubble_ros.core.hard_cases import scene_variant
from bubble_ros.core.model import Control, FilmState, Per, State
from bubble_ros.core.simulation import Simulation
from bubble_ros.core.topology import compact

FRAME = 0.02


def _at_rest(sim: Simulation) -> Control:
    return Control(left=np.array(sim.tool.left0), right=np.array(sim.tool.right0))


def _mid_burst() -> Simulation:
    """The default scene (every paper effect) a few frames into a crack poked at the film's middle."""
    sim = Simulation(scene_variant("default", particles=1500))
    for _ in range(3):
        sim.step(_at_rest(sim))
    centre = sim.state.x.mean(axis=0)
    inner = np.setdiff1d(np.arange(sim.model.n_particles), sim.model.boundary)
    poke = inner[np.argmin(np.linalg.norm(sim.state.x[inner] - centre, axis=1))]
    bursting.ignite(sim.state, np.array([poke]), sim.time)
    sim.step(_at_rest(sim))
    s = sim.state
    assert s.film_state[0] == FilmState.BURSTING and s.alive.sum() > 500 and s.droplet_r.shape[0] > 0
    return sim


def _advance(sim: Simulation, state: State, frames: int) -> State:
    """`frames` frames of the scene's effects through integrate.advance_frame on one topology (as the guard's
    attempt and its redo do), from `state` (advanced in place)."""
    effects = [e for _, e in sim.effects]
    for _ in range(frames):
        integrate.advance_frame(sim.model, state, _at_rest(sim), effects, FRAME)
    return state


def _same(a: State, b: State) -> None:
    for f in fields(State):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y, equal_nan=True), f.name
        else:
            assert x == y, f.name


def test_a_state_copy_taken_mid_burst_replays_the_burst_exactly():
    # the effects are not restored: an ignition time, droplet pool or drainage clock kept on an effect would
    # make the replay differ (a doubled droplet spawn, an already-advanced front)
    sim = _mid_burst()
    saved = sim.state.copy()
    first = _advance(sim, sim.state, 2)
    dead = saved.alive & ~first.alive
    assert dead.any() and first.droplet_r.shape[0] > saved.droplet_r.shape[0]   # the crack ran, droplets came
    again = _advance(sim, saved.copy(), 2)
    _same(first, again)


def test_a_compaction_mid_burst_keeps_the_front_and_the_droplets():
    sim = _mid_burst()
    s = sim.state
    s.alive[np.isfinite(s.burst_ignite)] = False                      # what the next frame compacts away
    model, state, index = compact(sim.model, s, sim.model.generation + 1)
    kept = index >= 0
    assert np.isfinite(state.burst_scheduled).any()                       # the band ahead of the crack
    assert np.array_equal(state.burst_scheduled[index[kept]], s.burst_scheduled[kept])
    assert np.array_equal(state.droplet_x, s.droplet_x) and state.droplet_x is not s.droplet_x
    assert not state.burst_request.any() and np.isnan(state.contact_x_frame).all()   # per-topology: afresh


def _tiny(n: int = 4, films: int = 2) -> State:
    z = np.zeros(n)
    return State(x=np.arange(3.0 * n).reshape(n, 3), v=np.ones((n, 3)), water=np.arange(1.0, n + 1),
                 thickness=z + 1e-6, air=np.zeros((n, 3)), alive=np.ones(n, bool),
                 film_state=np.full(films, FilmState.BURSTING, np.uint8), film_age=np.arange(films, dtype=float),
                 film_volume0=np.zeros(films))


def test_remapped_merges_by_each_fields_rule_and_appended_fills_new_rows():
    s = _tiny()
    s.burst_ignite = np.array([3.0, np.inf, 1.0, 2.0])
    s.burst_request = np.array([True, False, True, True])
    s.droplet_x, s.droplet_r = np.ones((2, 3)), np.full(2, 1e-4)
    keep = np.array([0, 3])                      # particle 1 dropped, 2 merged into 0 (a zipped seam)
    old_to_new = np.array([0, -1, 0, 1])
    r = s.remapped(keep, old_to_new, np.array([1]))
    assert np.array_equal(r.x, s.x[keep])                                      # TAKE: the survivor's own
    assert np.array_equal(r.water, [1.0 + 3.0, 4.0])                           # SUM: liquid adds up
    assert np.array_equal(r.burst_ignite, [1.0, 2.0])                          # MIN: the earliest burns
    assert not r.burst_request.any()                                           # RESET
    assert np.array_equal(r.film_age, [1.0]) and r.droplet_r.shape == (2,)     # films taken, droplets kept
    a = r.appended(3, 1, x=np.zeros((3, 3)), water=np.ones(3))
    assert a.n_particles == 5 and a.film_state.shape == (2,) and a.film_state[1] == FilmState.ATTACHED
    assert np.array_equal(a.burst_ignite, [1.0, 2.0, np.inf, np.inf, np.inf]) and a.alive.all()
    assert np.array_equal(a.water, [4.0, 4.0, 1.0, 1.0, 1.0]) and np.isnan(a.contact_x_frame).all()


def test_every_state_array_declares_its_axis_and_copies_independently():
    s = _tiny()
    s.burst_ignite = np.zeros(4)
    c = s.copy()
    c.burst_ignite[0] = 1.0
    c.x[0, 0] = -1.0
    assert s.burst_ignite[0] == 0.0 and s.x[0, 0] == 0.0
    for f in fields(State):
        if isinstance(getattr(s, f.name), np.ndarray):
            assert isinstance(f.metadata.get("per"), Per), f.name


def test_all_finite_accepts_the_sentinels_only():
    s = _tiny()
    s.burst_ignite, s.contact_x_frame = np.full(4, np.inf), np.full((4, 3), np.nan)   # not ignited, no frame yet
    assert s.all_finite()
    s.burst_ignite[1] = -np.inf
    assert not s.all_finite()
    s.burst_ignite[1] = 0.0
    s.v[2, 1] = np.inf
    assert not s.all_finite()


def test_a_state_without_a_front_restarts_the_crack_at_the_hole_rims():
    # a State built by hand after a compaction (no burst_ignite rows): bursting re-seeds its bursting films
    sim = _mid_burst()
    s = sim.state
    model, state, _ = compact(sim.model, s, sim.model.generation + 1)
    state.burst_ignite, state.burst_scheduled = np.zeros(0), np.zeros(0)
    effect = dict(sim.effects)["bursting"]
    effect.rebuild(model)
    alive = state.alive.sum()
    effect.frame(model, state, _at_rest(sim), np.zeros_like(state.x), FRAME)
    assert state.burst_ignite.shape == (model.n_particles,) and state.alive.sum() < alive
    with pytest.raises(IndexError):
        bursting.ignite(state, np.array([model.n_particles]), 0.0)
