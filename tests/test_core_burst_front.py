"""Crack front of the bursting effect on the simulator's own meshes: isotropic at the Taylor–Culick speed."""
from __future__ import annotations

import numpy as np
import pytest

from _effect_meshes import model_from_mesh
from bubble_ros.apps.accuracy_cases import circular_wire, front_speeds
from bubble_ros.core import tools
from bubble_ros.core.effects import bursting
from bubble_ros.core.model import Control
from bubble_ros.core.topology import compact

GAMMA = 0.03
THICKNESS = 1e-6                         # m: V = sqrt(2γ/(ρe)) ≈ 7.75 m/s
RADIUS = 0.5                             # m, flat circular wire
DIRECTIONS = np.arange(0.0, 106.0, 15.0)  # degrees from the hex lattice's x axis (0° and 60° are lattice rows)
FIT_RANGE = (0.15, 0.40)                 # m from the ignition point: past the point-source start-up
H = 1e-3                                 # s per substep: the front crosses about one lattice spacing


def _film(particles: int):
    wire = circular_wire(radius=RADIUS)
    model, state = tools.build_film_model(wire, tools.ToolParams(particles=particles, thickness0=THICKNESS))
    centre, axes, _ = tools.loop_plane(wire)     # film_mesh lays the lattice rows along axes[0]
    return model, state, centre, axes


def _run_front(model, state, centre, compact_every: int | None = None):
    """Ignite the particle nearest the centre at t=0 and run until the film is gone; arrival time per particle.

    With `compact_every`, dead particles are compacted away every so many substeps (topology.compact carries
    the front in the state, then rebuild), as the simulator does once per frame.
    """
    effect = bursting.build({"gamma": GAMMA, "spawn_droplets": False}, model)
    start = int(np.argmin(np.linalg.norm(state.x - centre, axis=1)))
    bursting.ignite(state, np.array([start]), 0.0)
    arrival = np.full(model.n_particles, np.inf)
    original = np.arange(model.n_particles)
    t_stop = 2.0 * RADIUS / bursting.rim_speed(GAMMA, THICKNESS)
    k = 0
    while state.alive.any() and state.time < t_stop:
        if compact_every and k and k % compact_every == 0 and not state.alive.all():
            model, state, index = compact(model, state, model.generation + 1)
            original = original[np.flatnonzero(index >= 0)]
            effect.remap(index)
            effect.rebuild(model)
        alive_before = state.alive.copy()
        effect.frame(model, state, Control(), np.zeros_like(state.x), H)
        died = alive_before & ~state.alive
        arrival[original[died]] = state.burst_ignite[died]
        state.time += H
        k += 1
    return arrival, effect


def _ratios(particles: int, compact_every: int | None = None) -> tuple[np.ndarray, int]:
    """Fitted front speed / Taylor–Culick speed per direction, and the effect's pass-cap hits."""
    model, state, centre, axes = _film(particles)
    x = state.x.copy()
    arrival, effect = _run_front(model, state, centre, compact_every)
    origin = x[np.argmin(arrival)]
    speeds = front_speeds(x, arrival, centre, axes, origin, DIRECTIONS, FIT_RANGE)
    assert np.all(np.isfinite(speeds)), dict(zip(DIRECTIONS.tolist(), speeds.tolist(), strict=True))
    return speeds / bursting.rim_speed(GAMMA, THICKNESS), effect.pass_cap_hits


@pytest.mark.parametrize("particles", [3000, 10000])
def test_front_is_isotropic_at_taylor_culick_speed(particles):
    # edge-only timing gave 1.0 along the lattice rows (0°, 60°) and 0.866 at 30° and 90°
    ratios, cap_hits = _ratios(particles)
    by_direction = dict(zip(DIRECTIONS.tolist(), np.round(ratios, 4).tolist(), strict=True))
    assert np.all(np.abs(ratios - 1.0) < 0.05), by_direction
    assert cap_hits == 0


def test_front_stays_isotropic_when_the_simulator_compacts_every_frame():
    # 20 substeps of 1 ms = one 0.02 s frame: burned particles (and their triangles) vanish once per frame
    ratios, cap_hits = _ratios(3000, compact_every=20)
    by_direction = dict(zip(DIRECTIONS.tolist(), np.round(ratios, 4).tolist(), strict=True))
    assert np.all(np.abs(ratios - 1.0) < 0.05), by_direction
    assert cap_hits == 0


def test_triangle_update_reproduces_a_plane_front_and_rejects_non_causal_ones():
    rng = np.random.default_rng(7)
    slowness = 0.3
    x = np.zeros((3, 3))
    causal = rejected = 0
    for _ in range(400):
        x[:] = rng.normal(size=(3, 3))
        c, a, b = 0, 1, 2
        e1 = x[b] - x[a]
        e1 /= np.linalg.norm(e1)
        ac = x[c] - x[a]
        up = ac - (ac @ e1) * e1                       # in-plane normal of ab towards c
        if np.linalg.norm(up) < 1e-3:
            continue
        up /= np.linalg.norm(up)
        th = rng.uniform(-0.49 * np.pi, 0.49 * np.pi)
        n = np.cos(th) * up + np.sin(th) * e1          # front direction, with a component towards c
        t = slowness * (x @ n)
        got = bursting.triangle_arrival(x, c, a, b, t[a], t[b], slowness)
        s_along = ((x[c] - (x[c] @ up - x[a] @ up) / (n @ up) * n) - x[a]) @ e1   # foot of the ray c − λn on ab
        if 0.0 <= s_along <= np.linalg.norm(x[b] - x[a]):
            causal += 1
            assert got == pytest.approx(t[c], rel=1e-10, abs=1e-12)
        else:
            rejected += 1
            assert got == np.inf
    assert causal > 50 and rejected > 50


def _kernel_case(d_alive: bool, d_ignite: float, d_scheduled: float):
    """Triangle (a, d, j) with a ignited at 0, V = 1 m/s: j's arrival from relax_ignition and schedule_front."""
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.5, 0.0]])       # a, d, j
    model = model_from_mesh(x, np.array([[0, 1, 2]]))
    ignite = np.array([0.0, d_ignite, np.inf])
    scheduled = np.array([np.inf, d_scheduled, np.inf])
    alive = np.array([False, d_alive, True])
    thickness = np.ones(3)
    args = (x, model.ring_ptr, model.ring_nbr, model.vt_ptr, model.vt_tri, model.triangles, thickness, alive,
            1.0, 1e-9)
    out = np.empty(3)
    bursting.relax_ignition(ignite, scheduled, *args, 10.0, out)
    relaxed = out[2]
    bursting.schedule_front(ignite, scheduled, *args, out)
    return relaxed, out[2]


def test_a_triangle_with_a_dead_particle_relays_only_a_burned_one():
    edge, plane = np.sqrt(0.5), 0.5                # along edge a→j, plane front along ad
    # d is a hole (dead, never ignited) even with a stale scheduled time: only the edge from a counts
    assert _kernel_case(False, np.inf, 0.0) == pytest.approx((edge, edge), rel=1e-12)
    # d burned at 0 (dead, ignited): the crack crosses the triangle as a plane front
    assert _kernel_case(False, 0.0, np.inf) == pytest.approx((plane, plane), rel=1e-12)
    # d live and scheduled at 0: not ignited yet for the substep, but the schedule already uses it
    assert _kernel_case(True, np.inf, 0.0) == pytest.approx((edge, plane), rel=1e-12)


def test_front_stops_at_a_cut_of_dead_particles():
    model, state, centre, axes = _film(3000)
    p = (state.x - centre) @ axes.T
    spacing = float(np.median(model.rest_length))
    left, right = p[:, 0] < -1.6 * spacing, p[:, 0] > 1.6 * spacing
    cut = ~left & ~right
    si, sj = model.spring_i, model.spring_j
    assert not np.any((left[si] & right[sj]) | (right[si] & left[sj]))   # only the cut joins the two halves
    state.alive[cut] = False
    effect = bursting.build({"gamma": GAMMA, "spawn_droplets": False}, model)
    state.burst_scheduled = np.where(cut, 0.0, np.inf)   # stale arrival times on dead particles relay nothing
    bursting.ignite(state, np.array([np.argmin(np.linalg.norm(p - [-0.25, 0.0], axis=1))]), 0.0)
    t_stop = 3.0 * RADIUS / bursting.rim_speed(GAMMA, THICKNESS)   # the far side of its half is < 0.8 m away
    while state.time < t_stop:
        effect.frame(model, state, Control(), np.zeros_like(state.x), H)
        state.time += H
    assert not state.alive[left].any()             # the crack ran through its own half ...
    assert state.alive[right].all()                # ... and not past the cut
    assert np.all(np.isinf(state.burst_ignite[right])) and np.all(np.isinf(state.burst_scheduled[right]))
    assert np.all(np.isinf(state.burst_ignite[cut]))
