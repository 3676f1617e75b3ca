"""Soap film bursting (paper Algorithm 3) with a Taylor–Culick timed crack front.

A live particle ignites when its thickness falls below λ_thi (paper units mapped to nanometres, so the
paper's 20–50 means 20–50 nm: the black film at which real films rupture) or when a collision asks for it.
The paper advances the crack one ring per step; here each particle gets the arrival time T of a front with
|∇T| = 1/V(e), V = √(2γ/(ρe)) (Taylor–Culick), solved on the triangles (Kimmel & Sethian 1998: a vertex is
reached by a plane front crossing the opposite edge of one of its triangles, or along an edge) by repeated
per-vertex gathers until nothing before the end of the substep changes. An ignited particle dies
(`state.alive` False) at its ignition time; triangles whose last vertex died become droplets (paper sec. 6.1).
The front is state (`state.burst_ignite`, and the scheduled arrival times of live particles next to the
crack, `state.burst_scheduled`), so a compaction between frames loses none of it and a checkpoint holds it.
Topology is never compacted here. A film that starts to burst gets a deadline (`state.film_burst_deadline`,
see burst_bound_s); the simulator calls `finish_films` on one still bursting past it.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from bubble_ros.core import droplets
from bubble_ros.core.droplets import DropletParams, droplets_from_triangles
from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import Physics, check_fields, effect_params, ranged

LIQUID_DENSITY = 1000.0          # kg/m^3
PAPER_THICKNESS_UNIT = 1e-9      # m per paper thickness unit (λ_thi = 20–50 → 20–50 nm)
REL_TOL = 1e-12                  # a gather pass "changes" a time only if it drops by more than this, relative
MAX_PASSES = 256                 # gather passes per substep at most (hits counted in BurstingEffect.pass_cap_hits)
MIN_BURST_S = 0.1                # s: a film's burst deadline is never sooner than this after it started


@dataclass(frozen=True)
class Params:
    """λ_thi in paper units (nm), whether wire particles burst, droplet pool settings, and the burst deadline:
    `timeout_factor` × the time a Taylor–Culick front at the film's median thickness needs to cross the film's
    extent, at most `max_burst_s` (a film still bursting then is finished at once). γ and the floor: physics."""

    lambda_thi: float = ranged(30.0, 1.0, 1000.0, "λ_thi: a particle thinner than this many nm ignites "
                                                  "(Table 2: [20, 50])")
    burst_boundary: bool = ranged(True, description="Whether wire (boundary) particles burst too")
    spawn_droplets: bool = ranged(True, description="Whether burnt triangles become droplets")
    droplet_lifetime: float = ranged(3.0, 0.01, 60.0, "A droplet lives at most this long, s")
    timeout_factor: float = ranged(10.0, 1.0, 1000.0, "Burst deadline = this x the front's crossing time")
    max_burst_s: float = ranged(2.0, MIN_BURST_S, 600.0, "Longest burst deadline, s")

    def __post_init__(self) -> None:
        check_fields(self, "bursting")

    @property
    def threshold_m(self) -> float:
        return self.lambda_thi * PAPER_THICKNESS_UNIT


def rim_speed(gamma: float, thickness: float) -> float:
    """Taylor–Culick rim speed √(2γ/(ρe)) in m/s."""
    return math.sqrt(2.0 * gamma / (LIQUID_DENSITY * thickness))


def burst_bound_s(params: Params, gamma: float, x: np.ndarray, thickness: np.ndarray) -> float:
    """Longest a burst of the film with these live positions and thicknesses may take (s): timeout_factor × its
    extent (bounding-box diagonal) / the rim speed at its median thickness, within [MIN_BURST_S, max_burst_s]."""
    if x.shape[0] == 0:
        return MIN_BURST_S
    extent = float(np.linalg.norm(x.max(axis=0) - x.min(axis=0)))
    e = thickness[thickness > 0.0]
    e_ref = max(float(np.median(e)) if e.shape[0] else 0.0, params.threshold_m)
    crossing = extent / rim_speed(gamma, e_ref)
    return min(max(params.timeout_factor * crossing, MIN_BURST_S), params.max_burst_s)


@njit(cache=True)
def triangle_arrival(x, c, a, b, ta, tb, slowness):
    """Kimmel–Sethian arrival time at vertex c from a plane front crossing edge ab at times ta, tb; inf if not causal.

    The triangle is unfolded into 2D (a at the origin, b on the x axis, c above); the front's gradient g has
    gx = (tb − ta)/|ab| along ab and |g| = slowness. The update counts only if the characteristic through c
    (direction −g) crosses the segment ab, i.e. the front reaches c from inside the triangle's angle at c.
    """
    abx = x[b, 0] - x[a, 0]
    aby = x[b, 1] - x[a, 1]
    abz = x[b, 2] - x[a, 2]
    lab = math.sqrt(abx * abx + aby * aby + abz * abz)
    if not lab > 0.0:
        return np.inf
    gx = (tb - ta) / lab
    if not abs(gx) < slowness:
        return np.inf
    acx = x[c, 0] - x[a, 0]
    acy = x[c, 1] - x[a, 1]
    acz = x[c, 2] - x[a, 2]
    cx = (acx * abx + acy * aby + acz * abz) / lab
    cy = math.sqrt(max(acx * acx + acy * acy + acz * acz - cx * cx, 0.0))
    gy = math.sqrt(slowness * slowness - gx * gx)
    foot = cx - gx * cy / gy                  # where the characteristic through c meets the line ab
    if foot < 0.0 or foot > lab:
        return np.inf
    return ta + gx * cx + gy * cy


@njit(cache=True)
def _known_time(v, ignite, scheduled, alive, tentative):
    """Arrival time usable as a front source: ignited, or (tentative) a live particle's scheduled time."""
    t = ignite[v]
    if t == np.inf and tentative and alive[v]:
        t = scheduled[v]
    return t


@njit(cache=True)
def front_arrival(j, ignite, scheduled, x, ring_ptr, ring_nbr, vt_ptr, vt_tri, triangles, alive, slowness,
                  tentative):
    """Earliest front arrival at j over its edges (t_i + |x_j − x_i|·s) and its triangles (triangle_arrival).

    Sources are ignited particles (dead or not: a crack passes on from burned film), with `tentative` also
    the scheduled times of live particles. A particle that died without a time (a hole) is no source, so a
    triangle touching it gives nothing.
    """
    best = np.inf
    for k in range(ring_ptr[j], ring_ptr[j + 1]):
        i = ring_nbr[k]
        ti = _known_time(i, ignite, scheduled, alive, tentative)
        if ti == np.inf:
            continue
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        dz = x[j, 2] - x[i, 2]
        cand = ti + math.sqrt(dx * dx + dy * dy + dz * dz) * slowness
        if cand < best:
            best = cand
    for k in range(vt_ptr[j], vt_ptr[j + 1]):
        t = vt_tri[k]
        v0, v1, v2 = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        if v0 == j:
            a, b = v1, v2
        elif v1 == j:
            a, b = v2, v0
        else:
            a, b = v0, v1
        ta = _known_time(a, ignite, scheduled, alive, tentative)
        if ta == np.inf:
            continue
        tb = _known_time(b, ignite, scheduled, alive, tentative)
        if tb == np.inf:
            continue
        cand = triangle_arrival(x, j, a, b, ta, tb, slowness)
        if cand < best:
            best = cand
    return best


@njit(cache=True)
def _dropped(old, new):
    """Whether a time went down by more than REL_TOL (relative), or became finite."""
    if not new < old:
        return False
    return old == np.inf or old - new > REL_TOL * abs(old)


@njit(cache=True)
def relax_ignition(ignite, scheduled, x, ring_ptr, ring_nbr, vt_ptr, vt_tri, triangles, thickness, alive,
                   two_gamma_over_rho, e_min, t_end, out):
    """One gather pass over live j: out_j = min(ignite_j, scheduled_j, front_arrival_j from ignited), kept if ≤ t_end.

    Jacobi: reads `ignite`, writes only out_j. Returns how many particles' times dropped (see _dropped).
    """
    changed = 0
    for j in range(x.shape[0]):
        best = ignite[j]
        if alive[j]:
            if scheduled[j] < best and scheduled[j] <= t_end:
                best = scheduled[j]
            e = max(thickness[j], e_min)
            slowness = 1.0 / math.sqrt(two_gamma_over_rho / e)
            cand = front_arrival(j, ignite, scheduled, x, ring_ptr, ring_nbr, vt_ptr, vt_tri, triangles, alive,
                                 slowness, False)
            if cand < best and cand <= t_end:
                best = cand
            if _dropped(ignite[j], best):
                changed += 1
        out[j] = best
    return changed


@njit(cache=True)
def schedule_front(ignite, scheduled, x, ring_ptr, ring_nbr, vt_ptr, vt_tri, triangles, thickness, alive,
                   two_gamma_over_rho, e_min, out):
    """One gather pass for the band of live, unignited j with an ignited neighbour: their future arrival times.

    out_j = min(scheduled_j, front_arrival_j from ignited and scheduled neighbours); other entries are copied.
    Repeated to a fixed point, the band holds all the front's triangles through burned particles, so a
    compaction that drops those particles loses nothing. Jacobi like relax_ignition; returns the change count.
    """
    changed = 0
    for j in range(x.shape[0]):
        best = scheduled[j]
        if alive[j] and ignite[j] == np.inf:
            band = False
            for k in range(ring_ptr[j], ring_ptr[j + 1]):
                if ignite[ring_nbr[k]] != np.inf:
                    band = True
                    break
            if band:
                e = max(thickness[j], e_min)
                slowness = 1.0 / math.sqrt(two_gamma_over_rho / e)
                cand = front_arrival(j, ignite, scheduled, x, ring_ptr, ring_nbr, vt_ptr, vt_tri, triangles, alive,
                                     slowness, True)
                if cand < best:
                    if _dropped(best, cand):
                        changed += 1
                    best = cand
        out[j] = best
    return changed


class BurstingEffect(EffectBase):
    """Marks bursting particles dead along a timed crack front and spawns droplets; adds no force."""

    name = "bursting"
    per_substep = False

    def __init__(self, params: Params, model: Model, physics: Physics | None = None) -> None:
        self.params = params
        physics = physics or Physics()
        self.gamma = physics.gamma
        self.droplet_params = DropletParams(ground_z=physics.floor_z, g=physics.g,
                                            max_lifetime=params.droplet_lifetime)
        self.pass_cap_hits = 0                  # front relaxations stopped by MAX_PASSES (should stay 0)
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        """Per-topology caches (wire, kinematic and open-edge particles) and the gather workspace; the front
        itself is state (state.burst_ignite/burst_scheduled), carried through compactions by State.remapped."""
        n = model.n_particles
        self._scratch = np.empty(n)
        wire = np.zeros(n, dtype=bool)
        wire[model.boundary] = True
        self._wire = wire
        self._kinematic = model.inv_mass == 0.0
        # open-edge vertices: a manifold boundary vertex has one triangle fewer than neighbours
        self._open = (np.diff(model.vt_ptr) < np.diff(model.ring_ptr)) & ~wire

    def idle(self, state: State, dt: float) -> None:
        """No film left: the droplets fly on."""
        droplets.advance(state, self.droplet_params, dt)

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """Once per frame: ignite thin or collided particles, advance the front over [time, time + dt] (arrival
        times are exact, so the front speed does not depend on dt), kill the ignited, spawn droplets."""
        p = self.params
        droplets.advance(state, self.droplet_params, dt)
        t0 = state.time
        t_end = t0 + dt
        n = model.n_particles
        if state.burst_ignite.shape[0] != n:     # a State made without a front (by hand after a compaction):
            bursting_films = state.film_state == np.uint8(FilmState.BURSTING)    # restart cracks at hole rims
            ignite(state, np.flatnonzero(self._open & state.alive & bursting_films[model.film_of_vertex]), t0)
        if self._scratch.shape[0] != n:
            self._scratch = np.empty(n)
        fresh = state.alive & (state.rows("burst_ignite", n) == np.inf)
        # thickness 0 with water left means "no area" (an isolated vertex), not a drained film
        thin = fresh & (state.thickness < p.threshold_m) & ((state.thickness > 0.0) | (state.water <= 0.0))
        if state.burst_request.shape[0] == n:    # the collisions effect's requests (impacts faster than λ_col)
            thin |= fresh & state.burst_request
        if thin.any():
            ignite(state, np.flatnonzero(thin), t0)
        scheduled = state.rows("burst_scheduled", n)
        if not (np.isfinite(state.burst_ignite).any() or np.isfinite(scheduled).any()):
            return
        two_gamma_over_rho = 2.0 * self.gamma / LIQUID_DENSITY
        topo = (state.x, model.ring_ptr, model.ring_nbr, model.vt_ptr, model.vt_tri, model.triangles)
        for _ in range(MAX_PASSES):
            changed = relax_ignition(state.burst_ignite, state.burst_scheduled, *topo, state.thickness, state.alive,
                                     two_gamma_over_rho, p.threshold_m, t_end, self._scratch)
            state.burst_ignite, self._scratch = self._scratch, state.burst_ignite
            if changed == 0:
                break
        else:
            self.pass_cap_hits += 1
        for _ in range(MAX_PASSES):
            changed = schedule_front(state.burst_ignite, state.burst_scheduled, *topo, state.thickness, state.alive,
                                     two_gamma_over_rho, p.threshold_m, self._scratch)
            state.burst_scheduled, self._scratch = self._scratch, state.burst_scheduled
            if changed == 0:
                break
        else:
            self.pass_cap_hits += 1
        dying = state.alive & (state.burst_ignite <= t_end)
        if not p.burst_boundary:
            dying &= ~self._kinematic
        if not dying.any():
            return
        films = np.unique(model.film_of_vertex[dying])
        self._start_deadlines(model, state, films, t0)
        state.film_state[films] = np.uint8(FilmState.BURSTING)
        self._kill(model, state, dying)

    def finish_films(self, model: Model, state: State, films: np.ndarray) -> None:
        """End these films' bursts now (the simulator calls it past their deadline): every particle left burns
        at state.time and its triangles become droplets, as at the end of a crack front."""
        mine = np.zeros(model.n_films, dtype=bool)
        mine[np.asarray(films, dtype=np.int64)] = True
        left = state.alive & mine[model.film_of_vertex]
        ignite(state, np.flatnonzero(left), state.time)
        self._kill(model, state, left)

    def _start_deadlines(self, model: Model, state: State, films: np.ndarray, t0: float) -> None:
        """Films starting to burst at t0 get their deadline (state.film_burst_deadline) from burst_bound_s."""
        for k in films[state.film_burst_deadline[films] <= 0.0]:
            a, b = int(model.film_offsets[k]), int(model.film_offsets[k + 1])
            live = state.alive[a:b]
            bound = burst_bound_s(self.params, self.gamma, state.x[a:b][live], state.thickness[a:b][live])
            state.film_burst_deadline[k] = t0 + bound

    def _kill(self, model: Model, state: State, dying: np.ndarray) -> None:
        """Mark `dying` dead; triangles whose last vertex died now become droplets (paper sec. 6.1)."""
        dead_before = ~state.alive
        state.alive[dying] = False
        if self.params.spawn_droplets:
            pos, vel, mass = droplets_from_triangles(state.x, state.v, model.mass, model.triangles, model.vt_ptr,
                                                     dead_before, ~state.alive)
            droplets.spawn(state, self.droplet_params, pos, vel, mass)


def ignite(state: State, indices: np.ndarray, time: float) -> None:
    """Start a crack at these particles at `time` (s), e.g. a poke or a collision (State.ignite)."""
    state.ignite(indices, time)


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> BurstingEffect:
    """Build the bursting effect from scene parameters (see Params) and the shared physics (γ, floor, g)."""
    prm, physics = effect_params(Params, "bursting", params, physics)
    return BurstingEffect(prm, model, physics)
