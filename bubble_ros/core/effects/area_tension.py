"""Physically based surface tension: f = -2 gamma grad(Area), the film's two surfaces.

Per vertex i, gathered over its triangles (vt_ptr/vt_tri): grad_i A_t = 1/2 n_t x (x_c - x_b) for
the triangle (i, b, c) in its cyclic order; summed over the one-ring this is the cotangent formula
1/2 Σ_j (cot a_ij + cot b_ij)(x_i - x_j).

Two forms (AreaForm): EXACT evaluates -2γ∇A every substep. FROZEN_COTANGENT (default) takes the signed
cotangent weights k_ij = γ(cot a + cot b) from the configuration every `refresh_s` seconds (checked when
the frame's bound or Jacobian is asked for) and applies zero-rest springs f_i = Σ_j k_ij (x_j - x_i) in
between: equal to -2γ∇A at each refresh on any one-ring without slivers, and linear inside a frame with a
positive semidefinite stiffness (the cotangent Laplacian), so the frozen springs are passive and the
Gershgorin bound 2 inv_m Σ|k| taken at the frame start holds for the whole frame. The negative weights of
obtuse (non-Delaunay) corners must be kept: clipping them to 0 leaves the large positive weights of a
needle's small angles unbalanced, a force many times -2γ∇A (up to ~150× on the stretched, needle-rich
mesh of a blown film and at the pinch-off seam). Slivers (twice-area < sliver_sine × longest edge²) have
their three weights scaled down together, which bounds |k| ≤ γ/sliver_sine per triangle and keeps each
triangle's block semidefinite.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numba import njit, prange

from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.geometry import _corner, add_area_gradient
from bubble_ros.core.integrate import SpringJacobian
from bubble_ros.core.model import Control, Model, State
from bubble_ros.core.params import Physics, check_fields, effect_params, ranged

MIN_SINE = 1.0e-6   # floor of sin(angle) in the cotangent bound, so a degenerate triangle stays finite
SLIVER_SINE = 0.05   # frozen weights: floor of twice-area / longest edge² (~ sine of a 2.9° corner)


class AreaForm(Enum):
    """How the area gradient is evaluated between refreshes."""

    EXACT = "exact"
    FROZEN_COTANGENT = "frozen_cotangent"


@dataclass(frozen=True)
class Params:
    """Area-tension parameters (γ: physics.gamma)."""

    form: AreaForm = ranged(AreaForm.FROZEN_COTANGENT, description="exact (-2γ∇A every substep) or "
                                                                   "frozen_cotangent (weights per refresh_s)")
    refresh_s: float = ranged(0.1, 1e-6, 1.0, "Time between cotangent-weight refreshes, s")
    sliver_sine: float = ranged(SLIVER_SINE, 1e-6, 0.5, "Frozen weights: slivers below this sine are softened")

    def __post_init__(self) -> None:
        check_fields(self, "area_tension")


def parse_params(params: Mapping[str, Any]) -> Params:
    """Params from a scene mapping (FilmError naming a bad key); an old `gamma` is checked as physics.gamma."""
    return effect_params(Params, "area_tension", params)[0]


def area_tension_forces(x: np.ndarray, triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray, gamma: float,
                        f: np.ndarray) -> None:
    """f_i += -2 gamma grad_i(Area) = -gamma Σ_t n_t x (x_c - x_b), gathered per vertex (geometry's kernel)."""
    add_area_gradient(x, triangles, vt_ptr, vt_tri, -gamma, f)


@njit(cache=True, inline="always")
def _cot(px, py, pz, qx, qy, qz):  # pragma: no cover - numba
    """cot of the angle between p and q, sine floored at MIN_SINE."""
    dot = px * qx + py * qy + pz * qz
    cx = py * qz - pz * qy
    cy = pz * qx - px * qz
    cz = px * qy - py * qx
    cross = np.sqrt(cx * cx + cy * cy + cz * cz)
    scale = np.sqrt(px * px + py * py + pz * pz) * np.sqrt(qx * qx + qy * qy + qz * qz)
    return dot / max(cross, MIN_SINE * scale, 1e-300)


@njit(cache=True, parallel=True)
def area_omega_sq(x, triangles, vt_ptr, vt_tri, gamma, inv_mass):  # pragma: no cover - numba
    """Gershgorin bound of ω² for -2γ∇A: max_i 2γ inv_m_i Σ_t (|cot b| + |cot c| + 1)."""
    n = x.shape[0]
    row = np.zeros(n)
    for i in prange(n):
        s = 0.0
        for q in range(vt_ptr[i], vt_ptr[i + 1]):
            b, c = _corner(triangles, vt_tri[q], i)
            cot_b = _cot(x[i, 0] - x[b, 0], x[i, 1] - x[b, 1], x[i, 2] - x[b, 2],
                         x[c, 0] - x[b, 0], x[c, 1] - x[b, 1], x[c, 2] - x[b, 2])
            cot_c = _cot(x[i, 0] - x[c, 0], x[i, 1] - x[c, 1], x[i, 2] - x[c, 2],
                         x[b, 0] - x[c, 0], x[b, 1] - x[c, 1], x[b, 2] - x[c, 2])
            s += abs(cot_b) + abs(cot_c) + 1.0
        row[i] = 2.0 * gamma * inv_mass[i] * s
    return row.max() if n > 0 else 0.0


@njit(cache=True, inline="always")
def _tri_cot(px, py, pz, qx, qy, qz, lmax2, floor):  # pragma: no cover - numba
    """cot of the angle between p and q, |p x q| (twice the triangle's area) floored at floor * lmax2."""
    dot = px * qx + py * qy + pz * qz
    cx = py * qz - pz * qy
    cy = pz * qx - px * qz
    cz = px * qy - py * qx
    cross = np.sqrt(cx * cx + cy * cy + cz * cz)
    return dot / max(cross, floor * lmax2, 1e-300)


@njit(cache=True, parallel=True)
def cotangent_ring_stiffness(x, triangles, vt_ptr, vt_tri, ring_ptr, ring_nbr, gamma,
                             floor=SLIVER_SINE):  # pragma: no cover - numba
    """Per CSR entry k_ij = γ (cot a_ij + cot b_ij), signed: zero-rest springs with -2γ∇A's Laplacian.

    Negative weights (obtuse, non-Delaunay corners) are kept: they balance the large positive weights of a
    needle's small angles, and the cotangent Laplacian of any triangulation is positive semidefinite (its
    energy is Σ_t A_t |∇u|²), so the frozen springs stay passive. A sliver whose twice-area is below
    floor × (its longest edge)² has all three of its cotangents divided by that floor instead: the triangle's
    weights are scaled down together, which keeps its 3×3 block semidefinite (Σ cot cot = 1 per triangle)
    and its stiffness bounded (|cot| ≤ 1/floor), at the price of less tension in such slivers.
    """
    k = np.zeros(ring_nbr.shape[0])
    for i in prange(ring_ptr.shape[0] - 1):
        for q in range(vt_ptr[i], vt_ptr[i + 1]):
            b, c = _corner(triangles, vt_tri[q], i)
            ibx = x[b, 0] - x[i, 0]
            iby = x[b, 1] - x[i, 1]
            ibz = x[b, 2] - x[i, 2]
            icx = x[c, 0] - x[i, 0]
            icy = x[c, 1] - x[i, 1]
            icz = x[c, 2] - x[i, 2]
            bcx = x[c, 0] - x[b, 0]
            bcy = x[c, 1] - x[b, 1]
            bcz = x[c, 2] - x[b, 2]
            lmax2 = max(ibx * ibx + iby * iby + ibz * ibz, icx * icx + icy * icy + icz * icz,
                        bcx * bcx + bcy * bcy + bcz * bcz)
            cot_c = _tri_cot(x[i, 0] - x[c, 0], x[i, 1] - x[c, 1], x[i, 2] - x[c, 2],
                             x[b, 0] - x[c, 0], x[b, 1] - x[c, 1], x[b, 2] - x[c, 2], lmax2, floor)
            cot_b = _tri_cot(x[i, 0] - x[b, 0], x[i, 1] - x[b, 1], x[i, 2] - x[b, 2],
                             x[c, 0] - x[b, 0], x[c, 1] - x[b, 1], x[c, 2] - x[b, 2], lmax2, floor)
            for p in range(ring_ptr[i], ring_ptr[i + 1]):
                if ring_nbr[p] == b:
                    k[p] += gamma * cot_c
                elif ring_nbr[p] == c:
                    k[p] += gamma * cot_b
    return k


@njit(cache=True, parallel=True)
def zero_rest_spring_forces(x, ring_ptr, ring_nbr, ring_k, f):  # pragma: no cover - numba
    """f_i += Σ_j k_ij (x_j - x_i), gathered per vertex."""
    for i in prange(x.shape[0]):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[p]
            fx += ring_k[p] * (x[j, 0] - x[i, 0])
            fy += ring_k[p] * (x[j, 1] - x[i, 1])
            fz += ring_k[p] * (x[j, 2] - x[i, 2])
        f[i, 0] += fx
        f[i, 1] += fy
        f[i, 2] += fz


@njit(cache=True, parallel=True)
def zero_rest_omega_sq(ring_ptr, ring_k, inv_mass):  # pragma: no cover - numba
    """Gershgorin bound max_i 2 inv_m_i Σ_j k_ij of zero-rest springs (stiffness blocks k I)."""
    n = inv_mass.shape[0]
    row = np.zeros(n)
    for i in prange(n):
        s = 0.0
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            s += abs(ring_k[p])
        row[i] = 2.0 * inv_mass[i] * s
    return row.max() if n > 0 else 0.0


class AreaTension(EffectBase):
    """-2γ∇Area surface tension, with its Gershgorin stability bound and an implicit Jacobian."""

    name = "area_tension"

    def __init__(self, params: Params, model: Model, physics: Physics | None = None) -> None:
        self.params = params
        self.gamma = (physics or Physics()).gamma
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        """Zero rest lengths for the implicit Jacobian; weights are refreshed on next use."""
        self.zero_rest = np.zeros(model.ring_nbr.shape[0])
        self.ring_k = np.zeros(model.ring_nbr.shape[0])
        self.next_refresh = -math.inf

    def weights(self, model: Model, state: State, refresh: bool = True) -> np.ndarray:
        """Cotangent spring weights, refreshed every refresh_s of state.time (only when `refresh`, i.e.
        from omega_sq_bound / jacobian, so a frame's bound always sees the weights its substeps use)."""
        due = state.time >= self.next_refresh - 1e-9 * self.params.refresh_s
        if self.next_refresh == -math.inf or (refresh and due):
            self.ring_k = cotangent_ring_stiffness(state.x, model.triangles, model.vt_ptr, model.vt_tri,
                                                   model.ring_ptr, model.ring_nbr, self.gamma,
                                                   self.params.sliver_sine)
            self.next_refresh = state.time + self.params.refresh_s
        return self.ring_k

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Add -2γ∇Area (exact, or frozen cotangent springs) into `forces`."""
        if self.params.form is AreaForm.EXACT:
            area_tension_forces(state.x, model.triangles, model.vt_ptr, model.vt_tri, self.gamma, forces)
        else:
            zero_rest_spring_forces(state.x, model.ring_ptr, model.ring_nbr, self.weights(model, state, False),
                                    forces)

    def omega_sq_bound(self, model: Model, state: State) -> float:
        """Gershgorin bound of ω²: of the frozen springs, or of the cotangent + in-plane area Hessian."""
        if self.params.form is AreaForm.EXACT:
            return float(area_omega_sq(state.x, model.triangles, model.vt_ptr, model.vt_tri,
                                       self.gamma, model.inv_mass))
        return float(zero_rest_omega_sq(model.ring_ptr, self.weights(model, state), model.inv_mass))

    def damping_rate(self, model: Model, state: State) -> float:
        """Area tension adds no damping."""
        return 0.0

    def jacobian(self, model: Model, state: State) -> SpringJacobian:
        """Zero-rest springs with the positive part k⁺ of the cotangent stiffness: the implicit solver needs SPD
        spring blocks; K⁺ ≥ K (the dropped negative weights form a positive semidefinite Laplacian), and a
        Newton matrix that overestimates the stiffness only damps more. Exact for Delaunay one-rings."""
        if self.params.form is AreaForm.EXACT:
            k = cotangent_ring_stiffness(state.x, model.triangles, model.vt_ptr, model.vt_tri,
                                         model.ring_ptr, model.ring_nbr, self.gamma,
                                         self.params.sliver_sine)
        else:
            k = self.weights(model, state)
        return SpringJacobian(self.zero_rest, np.maximum(k, 0.0), 0.0)


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> AreaTension:
    """Build the effect from scene parameters and the shared physics (γ)."""
    prm, physics = effect_params(Params, "area_tension", params, physics)
    return AreaTension(prm, model, physics)

