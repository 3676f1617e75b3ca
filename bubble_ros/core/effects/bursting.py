"""Soap film bursting (paper Algorithm 3) with a Taylor–Culick timed crack front.

A live particle ignites when its thickness falls below λ_thi (paper units mapped to nanometres, so the
paper's 20–50 means 20–50 nm: the black film at which real films rupture) or when a collision asks for it.
The paper advances the crack one ring per step; here each ring is timed: neighbour j of an ignited i
ignites at t_i + |x_j − x_i| / V(e_j), V = √(2γ/(ρe)) (Taylor–Culick), found by repeated per-vertex
gathers until nothing before the end of the substep changes. An ignited particle dies (`state.alive`
False) at its ignition time; triangles whose last vertex died become droplets (paper sec. 6.1).
Topology is never compacted here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numba import njit

from bubble_ros.core.droplets import DropletParams, DropletPool, droplets_from_triangles
from bubble_ros.core.effects.film_kernels import check_range, reject_unknown
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control, FilmState, Model, State

LIQUID_DENSITY = 1000.0          # kg/m^3
PAPER_THICKNESS_UNIT = 1e-9      # m per paper thickness unit (λ_thi = 20–50 → 20–50 nm)


@dataclass(frozen=True)
class Params:
    """λ_thi in paper units (nm), surface tension γ (N/m), whether wire particles burst, droplet pool settings."""

    lambda_thi: float = 30.0
    gamma: float = 0.03
    burst_boundary: bool = True
    spawn_droplets: bool = True
    droplet_lifetime: float = 3.0
    ground_z: float = 0.0

    def __post_init__(self) -> None:
        check_range("bursting.lambda_thi", self.lambda_thi, 1.0, 1000.0)
        check_range("bursting.gamma", self.gamma, 0.01, 0.08)
        check_range("bursting.droplet_lifetime", self.droplet_lifetime, 0.01, 60.0)
        check_range("bursting.ground_z", self.ground_z, -100.0, 100.0)

    @property
    def threshold_m(self) -> float:
        return self.lambda_thi * PAPER_THICKNESS_UNIT


def rim_speed(gamma: float, thickness: float) -> float:
    """Taylor–Culick rim speed √(2γ/(ρe)) in m/s."""
    return math.sqrt(2.0 * gamma / (LIQUID_DENSITY * thickness))


@njit(cache=True)
def relax_ignition(ignite, scheduled, x, ring_ptr, ring_nbr, thickness, alive, two_gamma_over_rho, e_min, t_end, out):
    """One Bellman–Ford gather pass over live j: out_j = min(ignite_j, scheduled_j, min_i ignite_i + l_ij/V(e_j)), kept if ≤ t_end.

    Returns how many particles changed.
    """
    changed = 0
    for j in range(x.shape[0]):
        best = ignite[j]
        if alive[j]:
            if scheduled[j] < best and scheduled[j] <= t_end:
                best = scheduled[j]
            e = max(thickness[j], e_min)
            inv_speed = 1.0 / math.sqrt(two_gamma_over_rho / e)
            for k in range(ring_ptr[j], ring_ptr[j + 1]):
                i = ring_nbr[k]
                ti = ignite[i]
                if ti == np.inf:
                    continue
                dx = x[j, 0] - x[i, 0]
                dy = x[j, 1] - x[i, 1]
                dz = x[j, 2] - x[i, 2]
                cand = ti + math.sqrt(dx * dx + dy * dy + dz * dz) * inv_speed
                if cand < best and cand <= t_end:
                    best = cand
            if best < ignite[j]:
                changed += 1
        out[j] = best
    return changed


@njit(cache=True)
def schedule_front(ignite, x, ring_ptr, ring_nbr, thickness, alive, two_gamma_over_rho, e_min, scheduled):
    """For live, unignited j next to ignited particles: the future time the front reaches j (kept over compaction)."""
    for j in range(x.shape[0]):
        if not alive[j] or ignite[j] != np.inf:
            continue
        e = max(thickness[j], e_min)
        inv_speed = 1.0 / math.sqrt(two_gamma_over_rho / e)
        best = scheduled[j]
        for k in range(ring_ptr[j], ring_ptr[j + 1]):
            i = ring_nbr[k]
            ti = ignite[i]
            if ti == np.inf:
                continue
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            cand = ti + math.sqrt(dx * dx + dy * dy + dz * dz) * inv_speed
            if cand < best:
                best = cand
        scheduled[j] = best


class BurstingEffect:
    """Marks bursting particles dead along a timed crack front and spawns droplets; adds no force."""

    name = "bursting"

    def __init__(self, params: Params, model: Model) -> None:
        self.params = params
        self.droplets = DropletPool(DropletParams(ground_z=params.ground_z, max_lifetime=params.droplet_lifetime))
        self.collision_source: Any = None       # object with a bool `burst_requests` (N,), see link()
        self._pending_remap: np.ndarray | None = None
        self._reseed_rims = False
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        """Resize per-particle ignition times; carry them over if `remap` was called, else re-seed hole rims."""
        n = model.n_particles
        ignite = np.full(n, np.inf)
        scheduled = np.full(n, np.inf)
        old = getattr(self, "ignite_time", None)
        remap = self._pending_remap
        if old is not None and remap is not None and remap.shape[0] == old.shape[0]:
            moved = (remap >= 0) & (remap < n)
            np.minimum.at(ignite, remap[moved], old[moved])
            np.minimum.at(scheduled, remap[moved], self.scheduled[moved])
        elif old is not None and old.shape[0] <= n:      # a film appended after the old particles
            ignite[: old.shape[0]] = old
            scheduled[: old.shape[0]] = self.scheduled
        elif old is not None:                            # compacted without a map: restart the cracks at hole rims
            self._reseed_rims = True
        self._pending_remap = None
        self.ignite_time = ignite
        self.scheduled = scheduled                       # front arrival times at live particles beside a crack
        self._scratch = np.empty(n)
        wire = np.zeros(n, dtype=bool)
        wire[model.boundary] = True
        self._wire = wire
        self._kinematic = model.inv_mass == 0.0
        # open-edge vertices: a manifold boundary vertex has one triangle fewer than neighbours
        self._open = (np.diff(model.vt_ptr) < np.diff(model.ring_ptr)) & ~wire

    def remap(self, new_index: np.ndarray) -> None:
        """Old→new particle index of the coming compaction (-1 dropped, as topology.compact returns); call before rebuild."""
        self._pending_remap = np.asarray(new_index, dtype=np.int64)

    def ignite(self, indices: np.ndarray, time: float) -> None:
        """Start a crack at these particles at `time` (s), e.g. a poke or a collision."""
        idx = np.asarray(indices, dtype=np.int64)
        self.ignite_time[idx] = np.minimum(self.ignite_time[idx], time)

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Ignite thin or collided particles, advance the front to state.time + h, kill ignited, spawn droplets."""
        p = self.params
        self.droplets.step(h)
        t0 = state.time
        t_end = t0 + h
        if self._reseed_rims:
            self._reseed_rims = False
            bursting_films = state.film_state == np.uint8(FilmState.BURSTING)
            rims = np.flatnonzero(self._open & state.alive & bursting_films[model.film_of_vertex])
            self.ignite(rims, t0)
        fresh = state.alive & (self.ignite_time == np.inf)
        # thickness 0 with water left means "no area" (an isolated vertex), not a drained film
        thin = fresh & (state.thickness < p.threshold_m) & ((state.thickness > 0.0) | (state.water <= 0.0))
        src = self.collision_source
        if src is not None and getattr(src, "burst_requests", None) is not None:
            req = src.burst_requests
            if req.shape[0] == fresh.shape[0]:
                thin |= fresh & req
        if thin.any():
            self.ignite(np.flatnonzero(thin), t0)
        if not (np.isfinite(self.ignite_time).any() or np.isfinite(self.scheduled).any()):
            return
        two_gamma_over_rho = 2.0 * p.gamma / LIQUID_DENSITY
        while True:
            changed = relax_ignition(self.ignite_time, self.scheduled, state.x, model.ring_ptr, model.ring_nbr,
                                     state.thickness, state.alive, two_gamma_over_rho, p.threshold_m, t_end,
                                     self._scratch)
            self.ignite_time, self._scratch = self._scratch, self.ignite_time
            if changed == 0:
                break
        schedule_front(self.ignite_time, state.x, model.ring_ptr, model.ring_nbr, state.thickness, state.alive,
                       two_gamma_over_rho, p.threshold_m, self.scheduled)
        dying = state.alive & (self.ignite_time <= t_end)
        if not p.burst_boundary:
            dying &= ~self._kinematic
        if not dying.any():
            return
        films = np.unique(model.film_of_vertex[dying])
        state.film_state[films] = np.uint8(FilmState.BURSTING)
        dead_before = ~state.alive
        state.alive[dying] = False
        if p.spawn_droplets:
            pos, vel, mass = droplets_from_triangles(state.x, state.v, model.mass, model.triangles, model.vt_ptr,
                                                     dead_before, ~state.alive)
            self.droplets.spawn(pos, vel, mass)

    def omega_sq_bound(self, model: Model, state: State) -> float:
        return 0.0

    def damping_rate(self, model: Model, state: State) -> float:
        return 0.0


def link(effects: Mapping[str, Any]) -> None:
    """Connect the collisions effect's burst requests to the bursting effect, if both are in the scene."""
    bursting = effects.get("bursting")
    collisions = effects.get("collisions")
    if bursting is not None and collisions is not None:
        bursting.collision_source = collisions


def build(params: dict, model: Model) -> BurstingEffect:
    """Build the bursting effect from scene parameters (see Params)."""
    reject_unknown("bursting", params, set(Params.__dataclass_fields__))
    try:
        prm = Params(**params)
    except TypeError as exc:
        raise FilmError(f"bursting: bad parameters: {exc}") from None
    return BurstingEffect(prm, model)
