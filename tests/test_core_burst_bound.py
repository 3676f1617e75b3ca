"""A burst always ends: no film is meshed in pieces a crack cannot cross, and a film still bursting past its
deadline (a Taylor–Culick crossing × timeout_factor, at most max_burst_s) is finished, so the tool is free.

The defect (a 12-minute soak of random gestures): a film meshed on a tangled rope fell apart into pieces
sharing no edge; the crack burned one, the other kept the film BURSTING and the wire held, for good.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pytest

from bubble_ros.core import simulation as simulation_module
from bubble_ros.core.effects import bursting
from bubble_ros.core.errors import FilmError
from bubble_ros.core.hard_cases import scene_variant
from bubble_ros.core.model import Control, FilmState
from bubble_ros.core.params import Physics
from bubble_ros.core.simulation import Simulation
from bubble_ros.core.tools import FilmArrays, film_arrays, film_mesh
from bubble_ros.core.topology import edges_of, surface_pieces
from bubble_ros.input.pipeline import HandInput
from bubble_ros.input.synthetic import SyntheticSource, gesture_for_loop

DT = 0.02


def _tangled_wire(sag: float = 0.05) -> np.ndarray:
    """A rope loop whose bottom strand crosses the top one mid-span (a shallow figure-eight, lobes unequal)."""
    w = 64
    top = np.linspace(0.0, 1.0, w // 2 + 1)
    back = np.linspace(1.0, 0.0, w // 2 + 1)[1:-1]
    y = -sag * np.sin(2.0 * np.pi * back) * np.where(back > 0.5, 0.5, 1.0)
    p = np.concatenate([np.stack([top, np.zeros_like(top)], 1), np.stack([back, y], 1)])
    return np.stack([0.8 * p[:, 0] - 0.4, np.zeros(w), 1.3 + p[:, 1]], axis=1)


def _at_rest(sim: Simulation) -> Control:
    return Control(left=np.array(sim.tool.left0), right=np.array(sim.tool.right0))


def test_a_tangled_loop_is_not_meshed_into_pieces_and_a_plain_one_is_one_piece():
    with pytest.raises(FilmError, match="tangled or pinched: its film would fall apart into 2 pieces"):
        film_mesh(_tangled_wire(), 1000)
    sim = Simulation(scene_variant("default", particles=1000))
    mesh = film_mesh(sim.wire.points, 1000)
    assert surface_pieces(mesh.x.shape[0], mesh.triangles).tolist() == [mesh.x.shape[0]]


def _two_pieces(f: FilmArrays) -> tuple[FilmArrays, np.ndarray]:
    """The film cut across its middle: triangles straddling the cut dropped, so the halves share no edge
    (what the mesher made of a tangled loop before it refused one). Returns the film and its left half."""
    across = f.x[f.boundary].max(axis=0) - f.x[f.boundary].min(axis=0)
    left = (f.x - f.x.mean(axis=0)) @ across < 0.0
    tri = f.triangles[left[f.triangles].all(axis=1) | (~left[f.triangles]).all(axis=1)]
    si, sj = edges_of(tri)
    n = f.x.shape[0]
    rest = f.rest_length[np.searchsorted(f.spring_i.astype(np.int64) * n + f.spring_j, si.astype(np.int64) * n + sj)]
    return dataclasses.replace(f, triangles=tri, spring_i=si, spring_j=sj, rest_length=rest), left


def test_a_film_in_two_pieces_burst_completes_and_a_new_film_forms(monkeypatch):
    cut: dict[str, np.ndarray] = {}

    def first_film_in_two_pieces(wire, params, level):
        f = film_arrays(wire, params, level)
        if cut:
            return f
        f, cut["left"] = _two_pieces(f)
        return f

    monkeypatch.setattr(simulation_module, "film_arrays", first_film_in_two_pieces)
    sim = Simulation(scene_variant("default", particles=600))
    m = sim.model
    assert len(surface_pieces(m.n_particles, m.triangles)) == 2
    for _ in range(5):
        sim.step(_at_rest(sim))
    left = cut["left"]
    sim.state.water[left] *= 1e-6                        # the left piece thins below the burst threshold
    effect = dict(sim.effects)["bursting"]
    params = effect.params
    burst_at, deadline, front_out, frames = None, None, None, 0
    while sim.attached_film() is None or burst_at is None:
        sim.step(_at_rest(sim))
        frames += 1
        s = sim.state
        if burst_at is None and s.film_state.shape[0] and s.film_state[0] == FilmState.BURSTING:
            burst_at, deadline = sim.time, float(s.film_burst_deadline[0])
        if front_out is None and burst_at is not None and sim.counters["bursts_finished_by_timeout"] == 0:
            if s.alive.any() and not np.isfinite(s.burst_scheduled[s.alive]).any():
                front_out = sim.time                     # the crack is out but the right piece is left
        assert frames < 200, "no new film on the tool"
    assert burst_at is not None and front_out is not None and front_out < deadline
    assert burst_at < deadline <= burst_at + params.max_burst_s + 1e-9
    assert sim.counters["bursts_finished_by_timeout"] == 1 and sim.counters["films"] == 2
    # the film went at its deadline, the next one came respawn_delay later
    assert sim.time <= deadline + sim.tool.respawn_delay + 3 * DT
    assert sim.state.droplet_r.shape[0] > 0
    assert sim.state.film_state.tolist() == [FilmState.ATTACHED]


def test_the_deadline_is_a_generous_taylor_culick_crossing_within_the_cap():
    p = bursting.Params()
    x = np.array([[0.0, 0.0, 0.0], [0.6, 0.0, 0.8]])                 # 1 m across
    e = np.full(2, 1e-6)
    gamma = Physics().gamma
    crossing = 1.0 / bursting.rim_speed(gamma, 1e-6)
    assert bursting.burst_bound_s(p, gamma, x, e) == pytest.approx(p.timeout_factor * crossing, rel=1e-12)
    assert bursting.burst_bound_s(p, gamma, x, np.full(2, 1e-4)) == p.max_burst_s      # a thick film: the cap
    assert bursting.burst_bound_s(p, gamma, x[:1], e) == bursting.MIN_BURST_S          # a point: the floor
    with pytest.raises(FilmError, match="max_burst_s"):
        bursting.Params(max_burst_s=0.0)


def test_a_film_bursting_with_nothing_burning_it_is_finished_at_the_fallback_deadline():
    scene = scene_variant("default", particles=300)
    scene = dataclasses.replace(scene, effects={k: v for k, v in scene.effects.items() if k != "bursting"})
    sim = Simulation(scene)
    sim.step(_at_rest(sim))
    sim.state.film_state[0] = FilmState.BURSTING        # some cause other than a crack, and no crack to end it
    sim.step(_at_rest(sim))
    deadline = float(sim.state.film_burst_deadline[0])
    assert deadline == pytest.approx(sim.time + simulation_module.BURST_BOUND_S, abs=1e-9)
    while sim.counters["bursts_finished_by_timeout"] == 0:
        assert sim.time < deadline + DT, "the film outlived its deadline"
        sim.step(_at_rest(sim))
    assert sim.time >= deadline and FilmState.BURSTING not in sim.state.film_state.tolist()


# ------------------------------------------------------------------------------------------ random visitors
def _visitor(seed: int, seconds: float, hold: int) -> Iterator[Control]:
    """The soak's visitor: a new seeded gesture every loop, noisy skeletons through the stabilizer; each wand
    estimate held for `hold` frames (a simulator stepping to the newest message jumps the tips)."""
    hands = HandInput()
    stamp, loop, k = 1_000_000_000, 0, 0
    while True:
        for sample in SyntheticSource(gesture_for_loop("random", seed, loop), seed=seed + loop, start_ns=stamp):
            stamp = sample.truth.stamp_ns
            est = hands.step(sample.noisy, stamp)
            k += 1
            if est is None or k % hold:
                continue
            ctl = Control(left=est.left.position, right=est.right.position, left_velocity=est.left.velocity,
                          right_velocity=est.right.velocity, left_tracked=est.left.tracked,
                          right_tracked=est.right.tracked)
            for _ in range(hold):
                yield ctl
                seconds -= DT
                if seconds <= 0.0:
                    return
        stamp += 33_333_333
        loop += 1


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3, 5])     # seeds whose minute of gestures bursts films (1, 4, 6 only pinch)
def test_random_visitors_never_leave_a_film_bursting_or_the_tool_without_one(seed):
    sim = Simulation(scene_variant("default", particles=300))
    params = dict(sim.effects)["bursting"].params
    tool = sim.tool
    started: dict[int, float] = {}
    longest_burst = 0.0
    waiting = longest_wait = 0.0    # presentable seconds (soap, wands open) without an attached film
    for ctl in _visitor(seed, 60.0, hold=2):
        sim.step(ctl)
        s = sim.state
        keys = np.round((s.time - s.film_age) / DT).astype(np.int64)
        for k in np.flatnonzero(s.film_state == FilmState.BURSTING):
            t0 = started.setdefault(int(keys[k]), sim.time - DT)
            assert sim.time <= s.film_burst_deadline[k] + DT
            longest_burst = max(longest_burst, sim.time - t0)
        if sim.attached_film() is not None:
            waiting = 0.0
        elif sim.solution.can_make_film() and sim.wire.tip_distance() >= tool.reopen_distance:
            waiting += DT
            longest_wait = max(longest_wait, waiting)
    assert started, "no film burst: the case tests nothing"
    assert longest_burst <= params.max_burst_s + 2 * DT
    # at most: a burst to its deadline, the respawn delay, and a tangled rope's few refused frames
    assert longest_wait <= params.max_burst_s + tool.respawn_delay + 0.5
