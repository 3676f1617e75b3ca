"""Paper Eq. 3-4: springs along mesh edges with per-particle Marangoni/Gibbs elasticity E_i, plus
damping along the spring direction (Algorithm 1).

Units (SI, see docs/integration.md): E_i is a spring constant in N/m,
`E = ELASTICITY_UNIT * 2 w_E s/(s+2)` (Marangoni) or `ELASTICITY_UNIT * 4 w_E s/(s+2)^2` (Gibbs) with
s = e/k, i.e. the paper's formulas divided by k. ELASTICITY_UNIT = 0.025 N/m, so at w_E = 12.3 and
e = 1 um, E = 0.068 N/m (Marangoni) / 0.061 N/m (Gibbs), the size of the real film tension 2*gamma.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numba import njit, prange

from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.integrate import SpringJacobian, SubstepRun, glide, relaxed_velocity
from bubble_ros.core.model import Control, Model, State
from bubble_ros.core.params import Physics, check_fields, effect_params, ranged
from bubble_ros.core.spectral import power_lambda_max, start_vector

ELASTICITY_UNIT = 0.025       # N/m: E per unit of the paper's dimensionless w_E * s/(s+2)
SURFACTANT_K = 4.0e-6         # m, the paper's k = 4 um
WATER_UNIT = 1.0e-9           # m^3 of liquid per unit of the paper's area weight w_e (w_e in mm^3)
MAX_GEOMETRIC = 1.0e6         # cap of |l - l0|/l in the bound, so a collapsed spring stays finite


class BoundMethod(Enum):
    """How omega_sq_bound estimates λ_max of the springs."""

    GERSHGORIN = "gershgorin"    # row sums: a true upper bound, ~2.7x λ_max on the scene films
    POWER = "power"              # warm-started power iteration × margin, never above Gershgorin


@dataclass(frozen=True)
class Params:
    """Surface-tension spring parameters (Table 2 ranges where the paper gives them; w_e: physics.w_e)."""

    w_E: float = ranged(12.3, 12.0, 13.0, "Varying elasticity coefficient w_E (Table 2)")
    kd: float = ranged(1.0e-7, 0.0, 1.0e-4, "Damping along springs, kg/s")
    marangoni_lifetime: float = ranged(10.0, 0.0, 1.0e6, "Marangoni elasticity before this film age, Gibbs "
                                                         "after, s")
    rest_fraction: float = ranged(1.0, 1.0e-3, 1.0, "Rest length = fraction x initial length (1 = paper)")
    bound: BoundMethod = ranged(BoundMethod.GERSHGORIN, description="Step bound of the springs: gershgorin "
                                                                    "or power (iteration)")
    power_iterations: int = ranged(8, 1, 1000, "Power iterations per bound evaluation (warm start)")
    power_cold_iterations: int = ranged(48, 1, 10000, "Power iterations after a topology change")
    power_margin: float = ranged(1.15, 1.0, 10.0, "λ used = margin x Rayleigh estimate (a lower bound)")
    power_decay: float = ranged(0.9, 0.0, 1.0, "λ used never drops below decay x the last one")
    power_floor: float = ranged(3.0, 1.0, 1.0e3, "λ used >= Gershgorin / floor: at most sqrt(floor) fewer "
                                                 "substeps")

    def __post_init__(self) -> None:
        check_fields(self, "surface_tension")


def parse_params(params: Mapping[str, Any] | Params, physics: Physics | None = None) -> Params:
    """Params from a scene mapping (FilmError naming a bad key); an old `w_e` is checked as physics.w_e."""
    return effect_params(Params, "surface_tension", params, physics)[0]


def elasticity(thickness: np.ndarray, age: np.ndarray | float, params: Params) -> np.ndarray:
    """Paper Eq. 4 per particle in N/m: Marangoni while age < marangoni_lifetime, then Gibbs."""
    e = np.nan_to_num(np.asarray(thickness, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    s = np.maximum(e, 0.0) / SURFACTANT_K
    marangoni = 2.0 * params.w_E * s / (s + 2.0)
    gibbs = 4.0 * params.w_E * s / ((s + 2.0) * (s + 2.0))
    young = np.asarray(age, dtype=np.float64) < params.marangoni_lifetime
    return ELASTICITY_UNIT * np.where(young, marangoni, gibbs)


def water_per_particle(w_e: float) -> float:
    """Liquid volume (m^3) one particle carries for area weight w_e, so e_i = w_e / A_Vor(p_i)."""
    return w_e * WATER_UNIT


@njit(cache=True, inline="always")
def _ring_force(i, x, v, ring_ptr, ring_nbr, ring_rest, Ei, kd):  # pragma: no cover - numba
    """Σ_j (E_i (l − l0) + kd (v_j − v_i)·u) u over the one-ring of i (one division per spring)."""
    fx = 0.0
    fy = 0.0
    fz = 0.0
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    vi0 = v[i, 0]
    vi1 = v[i, 1]
    vi2 = v[i, 2]
    for p in range(ring_ptr[i], ring_ptr[i + 1]):
        j = ring_nbr[p]
        dx = x[j, 0] - xi0
        dy = x[j, 1] - xi1
        dz = x[j, 2] - xi2
        l2 = dx * dx + dy * dy + dz * dz
        if l2 <= 0.0:
            continue
        length = np.sqrt(l2)
        inv = 1.0 / length
        dvu = ((v[j, 0] - vi0) * dx + (v[j, 1] - vi1) * dy + (v[j, 2] - vi2) * dz) * inv
        c = (Ei * (length - ring_rest[p]) + kd * dvu) * inv
        fx += c * dx
        fy += c * dy
        fz += c * dz
    return fx, fy, fz


@njit(cache=True, parallel=True)
def spring_forces(x, v, ring_ptr, ring_nbr, ring_rest, E, kd, f):  # pragma: no cover - numba
    """f_i += E_i Σ_j (|x_j−x_i| − l_ij) u_ij + kd Σ_j ((v_j−v_i)·u_ij) u_ij, gathered per vertex."""
    for i in prange(x.shape[0]):
        fx, fy, fz = _ring_force(i, x, v, ring_ptr, ring_nbr, ring_rest, E[i], kd)
        f[i, 0] += fx
        f[i, 1] += fy
        f[i, 2] += fz


@njit(cache=True, inline="always")
def _elasticity_one(e, young, w_E):  # pragma: no cover - numba
    """Eq. 4 for one particle, the same arithmetic as `elasticity` (non-finite or negative e → 0)."""
    if not np.isfinite(e):
        e = 0.0
    s = max(e, 0.0) / SURFACTANT_K
    if young:
        return ELASTICITY_UNIT * (2.0 * w_E * s / (s + 2.0))
    return ELASTICITY_UNIT * (4.0 * w_E * s / ((s + 2.0) * (s + 2.0)))


SPRING_TERMS = 6      # per spring: dx, dy, dz (x_j − x_i, i < j), 1/l, l − l0, kd (v_j − v_i)·u


@njit(cache=True, parallel=True)
def spring_terms_range(x, v, spring_i, spring_j, rest, kd, terms, first, last):  # pragma: no cover - numba
    """Each spring's square root and division once (spring_i < spring_j) for springs first..last-1, for
    `gather_film_forces`; a collapsed spring gets zero terms (no force, as `_ring_force` skips it)."""
    for k in prange(last - first):
        s = first + k
        i = spring_i[s]
        j = spring_j[s]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        dz = x[j, 2] - x[i, 2]
        l2 = dx * dx + dy * dy + dz * dz
        if l2 <= 0.0:
            for c in range(SPRING_TERMS):
                terms[s, c] = 0.0
            continue
        length = np.sqrt(l2)
        inv = 1.0 / length
        terms[s, 0] = dx
        terms[s, 1] = dy
        terms[s, 2] = dz
        terms[s, 3] = inv
        terms[s, 4] = length - rest[s]
        terms[s, 5] = kd * (((v[j, 0] - v[i, 0]) * dx + (v[j, 1] - v[i, 1]) * dy + (v[j, 2] - v[i, 2]) * dz) * inv)


@njit(cache=True)
def spring_terms(x, v, spring_i, spring_j, rest, kd, terms):  # pragma: no cover - numba
    """spring_terms_range over every spring."""
    spring_terms_range(x, v, spring_i, spring_j, rest, kd, terms, 0, spring_i.shape[0])


@njit(cache=True, inline="always")
def _gathered_force(i, ring_ptr, ring_nbr, ring_spring, terms, Ei):  # pragma: no cover - numba
    """Σ_j (E_i (l − l0) + kd (v_j − v_i)·u) (x_j − x_i)/l over the one-ring of i, from the spring terms
    (x_i − x_j is exactly −(x_j − x_i), so each spring's terms serve both ends)."""
    fx = 0.0
    fy = 0.0
    fz = 0.0
    for p in range(ring_ptr[i], ring_ptr[i + 1]):
        s = ring_spring[p]
        c = (Ei * terms[s, 4] + terms[s, 5]) * terms[s, 3]
        if i < ring_nbr[p]:
            fx += c * terms[s, 0]
            fy += c * terms[s, 1]
            fz += c * terms[s, 2]
        else:
            fx -= c * terms[s, 0]
            fy -= c * terms[s, 1]
            fz -= c * terms[s, 2]
    return fx, fy, fz


@njit(cache=True, parallel=True)
def gather_film_forces(ring_ptr, ring_nbr, ring_spring, terms, thickness, film_age, film_of_vertex, w_E, lifetime,
                       f):  # pragma: no cover - numba
    """f_i += Σ_j (E_i (l − l0) + kd (v_j − v_i)·u) (x_j − x_i)/l from the spring terms, E_i = Eq. 4 of
    thickness_i and its film's age: the same bits as `_ring_force` (x_i − x_j is exactly −(x_j − x_i))."""
    for i in prange(ring_ptr.shape[0] - 1):
        Ei = _elasticity_one(thickness[i], film_age[film_of_vertex[i]] < lifetime, w_E)
        fx, fy, fz = _gathered_force(i, ring_ptr, ring_nbr, ring_spring, terms, Ei)
        f[i, 0] += fx
        f[i, 1] += fy
        f[i, 2] += fz


def film_spring_forces(x: np.ndarray, v: np.ndarray, model: Model, rest: np.ndarray, thickness: np.ndarray,
                       film_age: np.ndarray, w_E: float, lifetime: float, kd: float, terms: np.ndarray,
                       f: np.ndarray) -> None:
    """spring_forces with E_i = Eq. 4 of thickness_i and its film's age, each spring's root and division done
    once (per spring, then gathered per vertex): about 1.15× the per-vertex pass, bit-identical to it.
    `rest` is per spring, `terms` a (S, SPRING_TERMS) scratch array."""
    spring_terms(x, v, model.spring_i, model.spring_j, rest, kd, terms)
    gather_film_forces(model.ring_ptr, model.ring_nbr, model.ring_spring, terms, thickness, film_age,
                       model.film_of_vertex, w_E, lifetime, f)


@njit(cache=True, parallel=True)
def gather_kick_drift(ring_ptr, ring_nbr, ring_spring, terms, thickness, film_age, film_of_vertex, w_E, lifetime,
                      frame_forces, inv_mass, h, x, v, relax_on, target, normal, quadratic, active, decay, first,
                      last):  # pragma: no cover - numba
    """`gather_film_forces` into the frame-constant forces, then `integrate.relaxed_euler` of the same particle in
    the same pass (the gather reads only the spring terms, so x and v can change under it), for particles
    first..last-1: the same bits as f = frame_forces; gather_film_forces; relaxed_euler (symplectic_euler when
    relax_on is False)."""
    for k in prange(last - first):
        i = first + k
        w = inv_mass[i]
        if w == 0.0:
            continue
        Ei = _elasticity_one(thickness[i], film_age[film_of_vertex[i]] < lifetime, w_E)
        fx, fy, fz = _gathered_force(i, ring_ptr, ring_nbr, ring_spring, terms, Ei)
        vx = v[i, 0]
        vy = v[i, 1]
        vz = v[i, 2]
        if relax_on and active[i]:
            vx, vy, vz = relaxed_velocity(vx, vy, vz, target[i, 0], target[i, 1], target[i, 2], normal[i, 0],
                                          normal[i, 1], normal[i, 2], quadratic[i], h, decay)
        vx += h * w * (frame_forces[i, 0] + fx)
        vy += h * w * (frame_forces[i, 1] + fy)
        vz += h * w * (frame_forces[i, 2] + fz)
        v[i, 0] = vx
        v[i, 1] = vy
        v[i, 2] = vz
        x[i, 0] += h * vx
        x[i, 1] += h * vy
        x[i, 2] += h * vz


@njit(cache=True)
def film_substeps(n, h, decay, x, v, frame_forces, inv_mass, spring_i, spring_j, rest, kd, terms, ring_ptr,
                  ring_nbr, ring_spring, thickness, film_age, film_of_vertex, w_E, lifetime, relax_on, target, normal,
                  quadratic, active, boundary, boundary_start, boundary_target, vertex_offsets, spring_offsets,
                  boundary_offsets):  # pragma: no cover - numba
    """Each part's n[k] substeps of h[k] (parts: vertex_offsets, spring_offsets and boundary_offsets ranges, no
    spring across two) of springs + frame forces + relaxed semi-implicit Euler (decay[k] per substep) + the
    kinematic glide, in one call: two parallel passes per substep and no Python between them. With one part it
    gives the same bits as advance_frame's loop."""
    for part in range(n.shape[0]):
        v0, v1 = vertex_offsets[part], vertex_offsets[part + 1]
        s0, s1 = spring_offsets[part], spring_offsets[part + 1]
        b0, b1 = boundary_offsets[part], boundary_offsets[part + 1]
        steps = n[part]
        for step in range(1, steps + 1):
            spring_terms_range(x, v, spring_i, spring_j, rest, kd, terms, s0, s1)
            gather_kick_drift(ring_ptr, ring_nbr, ring_spring, terms, thickness, film_age, film_of_vertex, w_E,
                              lifetime, frame_forces, inv_mass, h[part], x, v, relax_on, target, normal, quadratic,
                              active, decay[part], v0, v1)
            glide(x, boundary[b0:b1], boundary_start[b0:b1], boundary_target[b0:b1], step / steps)


@njit(cache=True, parallel=True)
def spring_bound_rows(x, ring_ptr, ring_nbr, ring_rest, E, inv_mass, plain, scaled):  # pragma: no cover - numba
    """The two block-Gershgorin rows of each particle (spring_omega_sq): `plain` d_i (λ(L_ii) + Σ_j ‖C_ij‖) and
    `scaled` d_i λ(L_ii) + Σ_j √(d_i d_j) ‖C_ij‖, d_i = E_i inv_m_i (0 for kinematic particles)."""
    n = x.shape[0]
    d = np.empty(n)
    for i in prange(n):
        d[i] = E[i] * inv_mass[i]
    for i in prange(n):
        plain[i] = 0.0
        scaled[i] = 0.0
        if d[i] == 0.0:
            continue
        off = 0.0
        off_scaled = 0.0
        a00 = 0.0
        a01 = 0.0
        a02 = 0.0
        a11 = 0.0
        a12 = 0.0
        a22 = 0.0
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[p]
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            length = np.sqrt(dx * dx + dy * dy + dz * dz)
            inv = 1.0 / max(length, 1e-300)
            g = min(max((length - ring_rest[p]) * inv, -MAX_GEOMETRIC), MAX_GEOMETRIC)    # signed: the exact block
            norm = max(1.0, abs(g))
            off += norm
            off_scaled += np.sqrt(d[j]) * norm
            ux = dx * inv                    # a collapsed spring has u = 0: its block is g I, g capped
            uy = dy * inv
            uz = dz * inv
            c = 1.0 - g                      # block = g I + (1 − g) u uᵀ
            a00 += g + c * ux * ux
            a01 += c * ux * uy
            a02 += c * ux * uz
            a11 += g + c * uy * uy
            a12 += c * uy * uz
            a22 += g + c * uz * uz
        # λ_max(L_ii) ≤ the block's largest absolute row sum (Gershgorin inside the 3×3 block: no trigonometry)
        diag = min(max(abs(a00) + abs(a01) + abs(a02), abs(a01) + abs(a11) + abs(a12),
                       abs(a02) + abs(a12) + abs(a22)), off)
        plain[i] = d[i] * (diag + off)
        scaled[i] = d[i] * diag + np.sqrt(d[i]) * off_scaled


@njit(cache=True)
def spring_omega_sq(x, ring_ptr, ring_nbr, ring_rest, E, inv_mass):  # pragma: no cover - numba
    """Block-Gershgorin bound of λ_max(M⁻¹K) of the springs, the smaller of two true upper bounds.

    K_ij = −E_i C_ij per spring, C_ij = u uᵀ + g (I − u uᵀ) (axial and geometric, g = (l − l0)/l capped, signed:
    the exact block), ‖C_ij‖ = max(1, |g|), and K_ii = E_i Σ_j C_ij, whose largest eigenvalue is bounded by its
    largest absolute row sum (Feingold–Varga: a flat valence-6 star gives 3–4E + 6E instead of 12E). With
    d_i = E_i inv_m_i, M⁻¹K = D L has the eigenvalues of the symmetric D^½ L D^½, so the rows are
    d_i λ(L_ii) + Σ_j √(d_i d_j) ‖C_ij‖: a light or thick vertex among ordinary ones (a seam sliver) no longer
    counts its neighbours at its own d, and a kinematic neighbour (d_j = 0, not part of the free system) adds
    nothing. The unscaled rows d_i (λ(L_ii) + Σ_j ‖C_ij‖) are the other bound; the smaller maximum is used
    (each is a Gershgorin bound of one matrix; a row-wise minimum would not be)."""
    n = x.shape[0]
    if n == 0:
        return 0.0
    plain = np.empty(n)
    scaled = np.empty(n)
    spring_bound_rows(x, ring_ptr, ring_nbr, ring_rest, E, inv_mass, plain, scaled)
    return min(plain.max(), scaled.max())


@njit(cache=True)
def valence_damping_rate(ring_ptr, inv_mass, kd):  # pragma: no cover - numba
    """Gershgorin bound of the damping rate: max_i 2 kd valence_i inv_m_i (1/s)."""
    c = 0.0
    for i in range(inv_mass.shape[0]):
        c = max(c, 2.0 * kd * (ring_ptr[i + 1] - ring_ptr[i]) * inv_mass[i])
    return c


@njit(cache=True, parallel=True)
def symmetric_ring_stiffness(ring_ptr, ring_nbr, E):  # pragma: no cover - numba
    """Per CSR entry k_ij = (E_i + E_j)/2: the symmetric stiffness the implicit solver uses."""
    k = np.empty(ring_nbr.shape[0])
    for i in prange(ring_ptr.shape[0] - 1):
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            k[p] = 0.5 * (E[i] + E[ring_nbr[p]])
    return k


class SurfaceTension(EffectBase):
    """The paper's spring surface tension with Marangoni/Gibbs elasticity and spring damping."""

    name = "surface_tension"

    def __init__(self, params: Params, model: Model) -> None:
        self.params = params
        self._vector = np.zeros((0, 3))     # power-iteration vector (warm start), per particle
        self._cold = True
        self._remapped = False
        self._remapped_once = False
        self._refresh = 0
        self._last_used = 0.0
        self.lambda_estimate = 0.0          # last Rayleigh estimate of λ_max (POWER), rad²/s²
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        """Rest lengths (scaled by rest_fraction) for the new topology; the power vector is re-seeded."""
        self.ring_rest = np.ascontiguousarray(model.ring_rest * self.params.rest_fraction, dtype=np.float64)
        self.spring_rest = np.ascontiguousarray(model.rest_length * self.params.rest_fraction, dtype=np.float64)
        self._terms = np.zeros((model.n_springs, SPRING_TERMS))
        n = model.n_particles
        old = self._vector
        vector = start_vector(n, seed=int(model.generation))
        k = min(old.shape[0], n)
        vector[:k] = old[:k]                # appended films keep the old particles first
        self._vector = vector
        self._cold = not (self._remapped and k == n)
        self._remapped_once = self._remapped and k == n
        self._remapped = False

    def remap(self, old_to_new: np.ndarray) -> None:
        """Carry the power vector through a compaction (old index -> new, -1 dropped)."""
        keep = old_to_new >= 0
        n = int(old_to_new[keep].max()) + 1 if np.any(keep) else 0
        vector = np.zeros((n, 3))
        if self._vector.shape[0] == old_to_new.shape[0]:
            vector[old_to_new[keep]] = self._vector[keep]
            self._remapped = True
        self._vector = vector

    def elasticity_of(self, model: Model, state: State) -> np.ndarray:
        """E_i for the current thickness and film ages."""
        return elasticity(state.thickness, state.film_age[model.film_of_vertex], self.params)

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Add spring and damping forces into `forces`."""
        p = self.params
        film_spring_forces(state.x, state.v, model, self.spring_rest, state.thickness, state.film_age, p.w_E,
                           p.marangoni_lifetime, p.kd, self._terms, forces)

    def run_substeps(self, model: Model, state: State, run: SubstepRun) -> bool:
        """All of the frame's substeps in one kernel call (film_substeps), part by part; with one part the same
        bits as advance_frame's loop."""
        p = self.params
        r = run.relaxation
        empty3, empty1 = np.zeros((0, 3)), np.zeros(0)
        film_substeps(run.n, run.h, run.decay, state.x, state.v, run.frame_forces, model.inv_mass, model.spring_i,
                      model.spring_j, self.spring_rest, p.kd, self._terms, model.ring_ptr, model.ring_nbr,
                      model.ring_spring, state.thickness, state.film_age, model.film_of_vertex, p.w_E,
                      p.marangoni_lifetime, r is not None, empty3 if r is None else r.target,
                      empty3 if r is None else r.normal, empty1 if r is None else r.quadratic,
                      np.zeros(0, np.bool_) if r is None else r.active, run.boundary, run.boundary_start,
                      run.boundary_target, run.vertex_offsets, run.spring_offsets, run.boundary_offsets)
        return True

    def film_bounds(self, model: Model, state: State) -> tuple[np.ndarray, np.ndarray] | None:
        """(ω², damping rate) of each film's springs alone: omega_sq_bound's and damping_rate's bounds taken over
        one film's particles (films share no spring). None with the power bound (its estimate is global)."""
        offsets = model.film_offsets
        if self.params.bound is not BoundMethod.GERSHGORIN or np.any(offsets[1:] <= offsets[:-1]):
            return None
        E = self.elasticity_of(model, state)
        plain, scaled = np.empty(model.n_particles), np.empty(model.n_particles)
        spring_bound_rows(state.x, model.ring_ptr, model.ring_nbr, self.ring_rest, E, model.inv_mass, plain, scaled)
        starts = offsets[:-1]
        omega_sq = np.minimum(np.maximum.reduceat(plain, starts), np.maximum.reduceat(scaled, starts))
        rate = 2.0 * self.params.kd * np.diff(model.ring_ptr) * model.inv_mass
        return omega_sq, np.maximum.reduceat(rate, starts)

    def omega_sq_bound(self, model: Model, state: State) -> float:
        """ω² of the springs: Gershgorin (axial + geometric), or min(Gershgorin, margin × power estimate)."""
        E = self.elasticity_of(model, state)
        gershgorin = float(spring_omega_sq(state.x, model.ring_ptr, model.ring_nbr, self.ring_rest, E,
                                           model.inv_mass))
        if self.params.bound is BoundMethod.GERSHGORIN or model.n_particles == 0:
            return gershgorin
        p = self.params
        if self._vector.shape[0] != model.n_particles or not np.any(self._vector):
            self._vector, self._cold = start_vector(model.n_particles, seed=int(model.generation)), True
        # after a compaction the carried vector is warm but the boundary may have changed (pinch-off)
        iterations = p.power_cold_iterations if self._cold else p.power_iterations
        if not self._cold and self._remapped_once:
            iterations = max(p.power_cold_iterations // 4, p.power_iterations)
        self._cold = self._remapped_once = False
        # keep every part of the film in the vector: a top mode that moves (a thick or light patch
        # travelling with the film) is found again within a few evaluations
        self._refresh += 1
        fresh = start_vector(model.n_particles, seed=self._refresh)
        scale = 0.05 * np.sqrt(np.sum(self._vector * self._vector) / max(np.sum(fresh * fresh), 1e-300))
        self._vector += scale * fresh
        self.lambda_estimate = power_lambda_max(state.x, model.ring_ptr, model.ring_nbr, self.ring_rest, E,
                                                model.inv_mass, self._vector, iterations)
        if not self.lambda_estimate > 0.0:        # nothing to estimate from: keep the true bound
            return gershgorin
        used = max(p.power_margin * self.lambda_estimate, p.power_decay * self._last_used,
                   gershgorin / p.power_floor)
        self._last_used = min(gershgorin, used)
        return self._last_used

    def omega_sq_rows(self, model: Model, state: State) -> np.ndarray:
        """The scaled block-Gershgorin row of each particle (spring_bound_rows) for this model's rest lengths."""
        E = self.elasticity_of(model, state)
        plain, scaled = np.empty(model.n_particles), np.empty(model.n_particles)
        spring_bound_rows(state.x, model.ring_ptr, model.ring_nbr, model.ring_rest * self.params.rest_fraction, E,
                          model.inv_mass, plain, scaled)
        return scaled

    def damping_rate(self, model: Model, state: State) -> float:
        """Gershgorin bound of the spring-damping rate (1/s)."""
        return float(valence_damping_rate(model.ring_ptr, model.inv_mass, self.params.kd))

    def jacobian(self, model: Model, state: State) -> SpringJacobian:
        """Symmetrised spring stiffness for implicit Euler."""
        E = self.elasticity_of(model, state)
        return SpringJacobian(self.ring_rest, symmetric_ring_stiffness(model.ring_ptr, model.ring_nbr, E),
                              self.params.kd)


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> SurfaceTension:
    """Build the effect from scene parameters (the physics' w_e sets the film's water, not the springs)."""
    return SurfaceTension(parse_params(params, physics), model)
