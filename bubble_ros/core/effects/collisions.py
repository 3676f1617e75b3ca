"""Collisions (paper sec. 8): film/bubble self-collision, wand tips and the ground plane, by penalty forces.

Broad phase is a uniform-grid spatial hash (Teschner et al. 2003) filled by a serial counting sort, instead
of the paper's BVH: O(N), no tree refit, and the candidate order is fixed, so results are bitwise
deterministic. From it each particle gathers a Verlet list (CSR) of non-neighbours within contact
distance + skin over the 27 cells around it; the list is rebuilt only when some particle has moved more
than skin/2 relative to the mean displacement (a common translation changes no distance), so no contact
is missed and most substeps only evaluate the list. The penalty acts along the contact normal only,
with normal damping, so colliding particles slip tangentially (as the paper's collision forces).
An approach speed above λ_col (m/s; the paper's 1.5–2.0) sets `burst_requests[i]`, which the bursting
effect reads (see bursting.link). Wand tips collide only with bubbles (an attached film hangs from them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from bubble_ros.core.effects.film_kernels import check_range, reject_unknown
from bubble_ros.core.model import Control, FilmState, Model, State

P1, P2, P3 = 73856093, 19349663, 83492791


@dataclass(frozen=True)
class Params:
    """Contact distance (fraction of the mean rest length), penalty ω (rad/s), damping ratio, λ_col (m/s), obstacles."""

    contact_fraction: float = 0.5
    contact_omega: float = 300.0
    damping_ratio: float = 0.5
    lambda_col: float = 1.75
    self_collision: bool = True
    wand_radius: float = 0.02
    ground: bool = True
    ground_z: float = 0.0

    def __post_init__(self) -> None:
        check_range("collisions.contact_fraction", self.contact_fraction, 0.05, 1.0)
        check_range("collisions.contact_omega", self.contact_omega, 1.0, 1e5)
        check_range("collisions.damping_ratio", self.damping_ratio, 0.0, 2.0)
        check_range("collisions.lambda_col", self.lambda_col, 0.01, 50.0)
        check_range("collisions.wand_radius", self.wand_radius, 0.0, 0.5)
        check_range("collisions.ground_z", self.ground_z, -100.0, 100.0)


@njit(cache=True)
def build_hash(x, alive, cell, table_size, cell_coord, bucket_start, sorted_idx):
    """Counting sort of live particles into hash buckets of their grid cell (serial, stable, deterministic)."""
    n = x.shape[0]
    bucket = np.empty(n, dtype=np.int64)
    bucket_start[:] = 0
    for i in range(n):
        cx = int(math.floor(x[i, 0] / cell))
        cy = int(math.floor(x[i, 1] / cell))
        cz = int(math.floor(x[i, 2] / cell))
        cell_coord[i, 0] = cx
        cell_coord[i, 1] = cy
        cell_coord[i, 2] = cz
        if alive[i]:
            b = ((cx * P1) ^ (cy * P2) ^ (cz * P3)) & (table_size - 1)
            bucket[i] = b
            bucket_start[b + 1] += 1
        else:
            bucket[i] = -1
    for b in range(table_size):
        bucket_start[b + 1] += bucket_start[b]
    fill = bucket_start[:-1].copy()
    for i in range(n):
        b = bucket[i]
        if b >= 0:
            sorted_idx[fill[b]] = i
            fill[b] += 1


@njit(cache=True)
def candidate_pairs(x, alive, ring_ptr, ring_nbr, cell_coord, bucket_start, sorted_idx, table_size, reach,
                    count_only, cand_ptr, cand):
    """Per particle, the live non-neighbours within `reach` from the 27 cells around it (CSR).

    With count_only the counts go to cand_ptr[i + 1] (prefix-summed by the caller); else cand is filled.
    Each i writes only its own slots (a prange-able gather; serial here: faster on this shared 2-core box).
    """
    n = x.shape[0]
    for i in range(n):
        c = 0
        start = 0 if count_only else cand_ptr[i]
        if alive[i]:
            for ox in range(-1, 2):
                for oy in range(-1, 2):
                    for oz in range(-1, 2):
                        cx = cell_coord[i, 0] + ox
                        cy = cell_coord[i, 1] + oy
                        cz = cell_coord[i, 2] + oz
                        b = ((cx * P1) ^ (cy * P2) ^ (cz * P3)) & (table_size - 1)
                        for s in range(bucket_start[b], bucket_start[b + 1]):
                            j = sorted_idx[s]
                            if j == i or cell_coord[j, 0] != cx or cell_coord[j, 1] != cy or cell_coord[j, 2] != cz:
                                continue
                            dx = x[i, 0] - x[j, 0]
                            dy = x[i, 1] - x[j, 1]
                            dz = x[i, 2] - x[j, 2]
                            if dx * dx + dy * dy + dz * dz >= reach * reach:
                                continue
                            neighbour = False
                            for k in range(ring_ptr[i], ring_ptr[i + 1]):
                                if ring_nbr[k] == j:
                                    neighbour = True
                                    break
                            if neighbour:
                                continue
                            if not count_only:
                                cand[start + c] = j
                            c += 1
        if count_only:
            cand_ptr[i + 1] = c


@njit(cache=True)
def self_contacts(x, v, mass, alive, cand_ptr, cand, d_contact, omega_sq, damping, forces, impact, contacts):
    """Per particle: penalty + normal damping from every live candidate closer than d_contact (gather)."""
    for i in range(x.shape[0]):
        contacts[i] = 0
        if not alive[i]:
            continue
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for s in range(cand_ptr[i], cand_ptr[i + 1]):
            j = cand[s]
            if not alive[j]:
                continue
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            dz = x[i, 2] - x[j, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 >= d_contact * d_contact or d2 == 0.0:
                continue
            msum = mass[i] + mass[j]
            if msum <= 0.0:
                continue
            d = math.sqrt(d2)
            ux = dx / d
            uy = dy / d
            uz = dz / d
            mu = 2.0 * mass[i] * mass[j] / msum
            vn = (v[i, 0] - v[j, 0]) * ux + (v[i, 1] - v[j, 1]) * uy + (v[i, 2] - v[j, 2]) * uz
            push = mu * (omega_sq * (d_contact - d) - damping * vn)
            fx += push * ux
            fy += push * uy
            fz += push * uz
            contacts[i] += 1
            if -vn > impact[i]:
                impact[i] = -vn
        forces[i, 0] += fx
        forces[i, 1] += fy
        forces[i, 2] += fz


@njit(cache=True)
def obstacle_contacts(x, v, mass, alive, free, centers, center_v, radii, ground_on, ground_z, omega_sq, damping,
                      forces, impact):
    """Penalty against spheres (wand tips, radius > 0) and the ground plane z = ground_z, normal only."""
    for i in range(x.shape[0]):
        if not (alive[i] and free[i]):
            continue
        for c in range(centers.shape[0]):
            r = radii[c]
            if r <= 0.0:
                continue
            dx = x[i, 0] - centers[c, 0]
            dy = x[i, 1] - centers[c, 1]
            dz = x[i, 2] - centers[c, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d >= r or d == 0.0:
                continue
            ux = dx / d
            uy = dy / d
            uz = dz / d
            vn = (v[i, 0] - center_v[c, 0]) * ux + (v[i, 1] - center_v[c, 1]) * uy + (v[i, 2] - center_v[c, 2]) * uz
            push = mass[i] * (omega_sq * (r - d) - damping * vn)
            forces[i, 0] += push * ux
            forces[i, 1] += push * uy
            forces[i, 2] += push * uz
            if -vn > impact[i]:
                impact[i] = -vn
        if ground_on and x[i, 2] < ground_z:
            vn = v[i, 2]
            forces[i, 2] += mass[i] * (omega_sq * (ground_z - x[i, 2]) - damping * vn)
            if -vn > impact[i]:
                impact[i] = -vn


class CollisionsEffect:
    """Penalty contacts; `impact` (m/s) and `burst_requests` (impact > λ_col) per particle after each apply."""

    name = "collisions"

    def __init__(self, params: Params, model: Model) -> None:
        self.params = params
        self.max_contacts = 1
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        n = model.n_particles
        mean_rest = float(model.rest_length.mean()) if model.rest_length.size else 0.01
        self.contact_distance = self.params.contact_fraction * mean_rest
        self.skin = self.contact_distance            # Verlet-list margin
        self._table = 1 << max(4, int(math.ceil(math.log2(max(2 * n, 2)))))
        self._cell_coord = np.zeros((n, 3), dtype=np.int64)
        self._bucket_start = np.zeros(self._table + 1, dtype=np.int64)
        self._sorted = np.zeros(n, dtype=np.int64)
        self._contacts = np.zeros(n, dtype=np.int64)
        self.impact = np.zeros(n)
        self.burst_requests = np.zeros(n, dtype=bool)
        self._free = model.inv_mass > 0.0
        self._cand_ptr = np.zeros(n + 1, dtype=np.int64)
        self._cand = np.zeros(0, dtype=np.int64)
        self._x_at_build = np.full((n, 3), np.inf)
        self.list_builds = 0

    def _refresh_candidates(self, model: Model, state: State) -> None:
        """Rebuild the Verlet list when a particle moved more than skin/2 relative to the mean motion since the last build."""
        # pair distances ignore a common translation, so measure motion relative to the mean displacement
        moved = state.x - self._x_at_build
        if np.all(np.isfinite(moved)):
            moved -= moved.mean(axis=0)
            if np.einsum("ij,ij->i", moved, moved).max(initial=0.0) <= (0.5 * self.skin) ** 2:
                return
        reach = self.contact_distance + self.skin
        build_hash(state.x, state.alive, reach, self._table, self._cell_coord, self._bucket_start, self._sorted)
        args = (state.x, state.alive, model.ring_ptr, model.ring_nbr, self._cell_coord, self._bucket_start,
                self._sorted, self._table, reach)
        candidate_pairs(*args, True, self._cand_ptr, self._cand)
        self._cand_ptr[0] = 0
        np.cumsum(self._cand_ptr, out=self._cand_ptr)
        self._cand = np.empty(int(self._cand_ptr[-1]), dtype=np.int64)
        candidate_pairs(*args, False, self._cand_ptr, self._cand)
        self._x_at_build[:] = state.x
        self.list_builds += 1

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Add contact forces and flag particles hit faster than λ_col."""
        p = self.params
        w2 = p.contact_omega ** 2
        damping = 2.0 * p.damping_ratio * p.contact_omega
        self.impact[:] = 0.0
        if p.self_collision and self.contact_distance > 0.0:
            self._refresh_candidates(model, state)
            self_contacts(state.x, state.v, model.mass, state.alive, self._cand_ptr, self._cand,
                          self.contact_distance, w2, damping, forces, self.impact, self._contacts)
            self.max_contacts = max(1, int(self._contacts.max(initial=0)))
        bubble = state.film_state == np.uint8(FilmState.BUBBLE)
        radius = p.wand_radius
        centers = np.array([control.left, control.right], dtype=np.float64)
        center_v = np.array([control.left_velocity, control.right_velocity], dtype=np.float64)
        radii = np.array([radius if control.left_tracked else 0.0, radius if control.right_tracked else 0.0])
        on_bubble = self._free & bubble[model.film_of_vertex]
        if radius > 0.0 and on_bubble.any():
            obstacle_contacts(state.x, state.v, model.mass, state.alive, on_bubble, centers, center_v, radii,
                              False, p.ground_z, w2, damping, forces, self.impact)
        if p.ground:
            obstacle_contacts(state.x, state.v, model.mass, state.alive, self._free, centers, center_v,
                              np.zeros(2), True, p.ground_z, w2, damping, forces, self.impact)
        np.greater(self.impact, p.lambda_col, out=self.burst_requests)

    def omega_sq_bound(self, model: Model, state: State) -> float:
        """Gershgorin: each pair adds ≤ 2ω²·m_j/(m_i+m_j) < 2ω² per side; obstacles add ω²; all times
        max_i m_i·inv_mass_i (contacts are sized by the film's mass, the inertia may carry air too)."""
        return self.params.contact_omega ** 2 * (4.0 * self.max_contacts + 2.0) * inertia_ratio(model)

    def damping_rate(self, model: Model, state: State) -> float:
        c = 2.0 * self.params.damping_ratio * self.params.contact_omega
        return c * (2.0 * self.max_contacts + 1.0) * inertia_ratio(model)


def inertia_ratio(model: Model) -> float:
    """max_i m_i / inertia_i over free particles: 1 without air mass, < 1 with it (1 if none is free)."""
    free = model.inv_mass > 0.0
    return float(np.max(model.mass[free] * model.inv_mass[free])) if np.any(free) else 1.0


def build(params: dict, model: Model) -> CollisionsEffect:
    """Build the collisions effect from scene parameters (see Params)."""
    reject_unknown("collisions", params, set(Params.__dataclass_fields__))
    return CollisionsEffect(Params(**params), model)
