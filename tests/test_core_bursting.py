"""Bursting (Algorithm 3 with a Taylor–Culick timed front) and the droplet pool."""
from __future__ import annotations

import numpy as np
import pytest

from _effect_meshes import barycentric_areas, disc, model_from_mesh, state_for
from bubble_ros.core.droplets import DropletParams, DropletPool
from bubble_ros.core.effects import bursting
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control, FilmState

GAMMA = 0.03


def _burst_history(e: float, h: float = 2e-4, radius: float = 0.2, rings: int = 24, height: float = 1.0):
    x, tri, boundary = disc(radius, rings)
    x[:, 2] = height
    model = model_from_mesh(x, tri, boundary)
    state = state_for(model, x, e)
    effect = bursting.build({"gamma": GAMMA}, model)
    bursting.ignite(state, np.array([0]), 0.0)
    area = barycentric_areas(x, tri)
    forces = np.zeros_like(x)
    times, radii = [], []
    while state.alive.any() and state.time < 1.0:
        effect.frame(model, state, Control(), forces, h)
        state.time += h
        times.append(state.time)
        radii.append(np.sqrt(area[~state.alive].sum() / np.pi))
    return np.array(times), np.array(radii), model, state, effect


@pytest.mark.parametrize("e", [1e-6, 4e-6])
def test_rim_speed_follows_taylor_culick(e):
    t, r, *_ = _burst_history(e)
    sel = (r > 0.05) & (r < 0.15)
    speed = np.polyfit(t[sel], r[sel], 1)[0]
    expected = bursting.rim_speed(GAMMA, e)
    # the front crosses triangles (edge-only timing measured 0.95 here)
    assert 0.96 * expected < speed < 1.02 * expected, (speed, expected)


def test_thick_film_does_not_burst_and_thin_spot_starts_a_crack():
    x, tri, boundary = disc(0.1, 8)
    model = model_from_mesh(x, tri, boundary)
    state = state_for(model, x, 1e-6)
    effect = bursting.build({"lambda_thi": 30.0}, model)
    forces = np.zeros_like(x)
    for _ in range(20):
        effect.frame(model, state, Control(), forces, 1e-3)
        state.time += 1e-3
    assert state.alive.all()
    assert state.film_state[0] == FilmState.ATTACHED
    state.thickness[5] = 25e-9          # below λ_thi = 30 nm
    effect.frame(model, state, Control(), forces, 1e-3)
    assert not state.alive[5]
    assert state.film_state[0] == FilmState.BURSTING
    assert np.all(forces == 0.0)


def test_droplets_carry_the_film_mass_and_fall_to_the_ground():
    _, _, model, state, effect = _burst_history(1e-6, h=1e-3, radius=0.1, rings=8)
    assert not state.alive.any()
    pool = DropletPool(effect.droplet_params, state)      # the droplets are the state's
    assert pool.count == model.triangles.shape[0]
    assert pool.total_mass == pytest.approx(model.mass.sum(), rel=1e-12)
    assert np.all(np.isfinite(pool.positions)) and np.all(pool.radii > 0)
    z0 = pool.positions[:, 2].copy()
    pool.step(0.02)
    assert np.all(pool.positions[:, 2] < z0)          # gravity pulls every droplet down
    for _ in range(3000):
        pool.step(0.02)
    assert pool.count == 0                              # below the ground or too old


def test_droplet_terminal_velocity_is_stokes():
    pool = DropletPool(DropletParams(ground_z=-1e9, max_lifetime=60.0))
    mass = np.array([4.0 / 3.0 * np.pi * (20e-6) ** 3 * 1000.0])
    pool.spawn(np.zeros((1, 3)), np.array([[0.0, 0.0, 5.0]]), mass)
    for _ in range(100):
        pool.step(0.02)                                 # h·c ≈ 0.4: exact drag update stays stable
    r = pool.radii[0]
    v_stokes = 2.0 / 9.0 * (1000.0 * 9.81 * r * r) / 1.8e-5
    assert pool.velocities[0, 2] == pytest.approx(-v_stokes, rel=1e-6)


def test_crack_continues_after_compaction_without_remap():
    x, tri, boundary = disc(0.2, 20)
    model = model_from_mesh(x, tri, boundary)
    state = state_for(model, x, 1e-6)
    effect = bursting.build({}, model)
    bursting.ignite(state, np.array([0]), 0.0)
    forces = np.zeros_like(x)
    h = 5e-4
    for _ in range(10):
        effect.frame(model, state, Control(), forces, h)
        state.time += h
    keep = np.flatnonzero(state.alive)
    new_index = -np.ones(len(x), dtype=np.int64)
    new_index[keep] = np.arange(len(keep))
    tri_keep = tri[np.all(state.alive[tri], axis=1)]
    model2 = model_from_mesh(x[keep], new_index[tri_keep], new_index[np.intersect1d(boundary, keep)])
    state2 = state_for(model2, x[keep], 1e-6)
    state2.film_state[:] = state.film_state
    state2.time = state.time
    effect.rebuild(model2)
    n_before = int((~state2.alive).sum())
    for _ in range(10):
        effect.frame(model2, state2, Control(), np.zeros_like(state2.x), h)
        state2.time += h
    assert int((~state2.alive).sum()) > n_before + 20


def test_parameters_are_validated():
    x, tri, boundary = disc(0.1, 3)
    model = model_from_mesh(x, tri, boundary)
    with pytest.raises(FilmError, match="lambda_thi"):
        bursting.build({"lambda_thi": 0.0}, model)
    with pytest.raises(FilmError, match="unknown"):
        bursting.build({"speed": 3.0}, model)


def test_state_remap_carries_a_running_crack_through_compaction_exactly():
    x, tri, boundary = disc(0.2, 16)
    h = 5e-4

    def run(compact_at: int | None):
        model = model_from_mesh(x, tri, boundary)
        state = state_for(model, x, 1e-6)
        effect = bursting.build({"spawn_droplets": False}, model)
        bursting.ignite(state, np.array([0]), 0.0)
        original = np.arange(len(x))
        for k in range(20):
            if k == compact_at:
                keep = np.flatnonzero(state.alive)
                new_index = -np.ones(model.n_particles, dtype=np.int64)
                new_index[keep] = np.arange(len(keep))
                t = model.triangles[np.all(state.alive[model.triangles], axis=1)]
                model = model_from_mesh(state.x[keep], new_index[t], new_index[np.intersect1d(model.boundary, keep)])
                old, state = state, state_for(model, x[original[keep]], 1e-6)
                state.time, state.film_state[:] = old.time, old.film_state
                carried = old.remapped(keep, new_index, np.arange(old.film_state.shape[0]))   # the one re-index
                state.burst_ignite, state.burst_scheduled = carried.burst_ignite, carried.burst_scheduled
                original = original[keep]
                effect.rebuild(model)
            effect.frame(model, state, Control(), np.zeros_like(state.x), h)
            state.time += h
        return set(original[state.alive].tolist())

    assert run(compact_at=8) == run(compact_at=None)


def test_droplet_pool_respects_its_capacity_and_ignores_massless_drops():
    pool = DropletPool(DropletParams(capacity=5))
    pool.spawn(np.ones((4, 3)), np.zeros((4, 3)), np.array([1e-9, 0.0, 1e-9, 1e-9]))
    assert pool.count == 3
    pool.spawn(np.ones((4, 3)) * 2, np.zeros((4, 3)), np.full(4, 2e-9))
    assert pool.count == 5
    assert np.array_equal(pool.masses, [1e-9, 1e-9, 1e-9, 2e-9, 2e-9])
    with pytest.raises(FilmError, match="capacity"):
        DropletParams(capacity=0)
