"""Paper Eq. 3-4: springs along mesh edges with per-particle Marangoni/Gibbs elasticity E_i, plus
damping along the spring direction (Algorithm 1).

Units (SI, see docs/integration.md): E_i is a spring constant in N/m,
`E = ELASTICITY_UNIT * 2 w_E s/(s+2)` (Marangoni) or `ELASTICITY_UNIT * 4 w_E s/(s+2)^2` (Gibbs) with
s = e/k, i.e. the paper's formulas divided by k. ELASTICITY_UNIT = 0.025 N/m, so at w_E = 12.3 and
e = 1 um, E = 0.068 N/m (Marangoni) / 0.061 N/m (Gibbs), the size of the real film tension 2*gamma.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np
from numba import njit, prange

from bubble_ros.core.errors import FilmError
from bubble_ros.core.integrate import SpringJacobian
from bubble_ros.core.model import Control, Model, State

ELASTICITY_UNIT = 0.025       # N/m: E per unit of the paper's dimensionless w_E * s/(s+2)
SURFACTANT_K = 4.0e-6         # m, the paper's k = 4 um
WATER_UNIT = 1.0e-9           # m^3 of liquid per unit of the paper's area weight w_e (w_e in mm^3)
MAX_GEOMETRIC = 1.0e6         # cap of |l - l0|/l in the bound, so a collapsed spring stays finite


@dataclass(frozen=True)
class Params:
    """Surface-tension spring parameters (Table 2 ranges where the paper gives them)."""

    w_E: float = 12.3                 # [12, 13] varying elasticity coefficient
    w_e: float = 0.03                 # [0.02, 0.05] area weight: liquid per particle in mm^3
    kd: float = 1.0e-7                # [0, 1e-4] kg/s damping along springs
    marangoni_lifetime: float = 10.0  # [0, 1e6] s: Marangoni before, Gibbs after
    rest_fraction: float = 1.0        # (0, 1] rest length = fraction * initial length (1 = paper)

    def __post_init__(self) -> None:
        _check_range("w_E", self.w_E, 12.0, 13.0)
        _check_range("w_e", self.w_e, 0.02, 0.05)
        _check_range("kd", self.kd, 0.0, 1.0e-4)
        _check_range("marangoni_lifetime", self.marangoni_lifetime, 0.0, 1.0e6)
        _check_range("rest_fraction", self.rest_fraction, 1.0e-3, 1.0)


def _check_range(name: str, value: float, low: float, high: float) -> None:
    if not isinstance(value, (int, float)) or not np.isfinite(value) or not low <= value <= high:
        raise FilmError(f"surface_tension.{name} = {value!r} outside [{low:g}, {high:g}]")


def parse_params(params: Mapping[str, Any]) -> Params:
    """Params from a scene mapping; unknown keys raise FilmError."""
    known = {f.name for f in fields(Params)}
    unknown = set(params) - known
    if unknown:
        raise FilmError(f"surface_tension: unknown parameter(s) {sorted(unknown)}; known: {sorted(known)}")
    values: dict[str, float] = {}
    for key, value in params.items():
        try:
            values[key] = float(value)
        except (TypeError, ValueError):
            raise FilmError(f"surface_tension.{key} = {value!r} is not a number") from None
    return Params(**values)


def elasticity(thickness: np.ndarray, age: np.ndarray | float, params: Params) -> np.ndarray:
    """Paper Eq. 4 per particle in N/m: Marangoni while age < marangoni_lifetime, then Gibbs."""
    e = np.nan_to_num(np.asarray(thickness, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    s = np.maximum(e, 0.0) / SURFACTANT_K
    marangoni = 2.0 * params.w_E * s / (s + 2.0)
    gibbs = 4.0 * params.w_E * s / (s + 2.0) ** 2
    young = np.asarray(age, dtype=np.float64) < params.marangoni_lifetime
    return ELASTICITY_UNIT * np.where(young, marangoni, gibbs)


def water_per_particle(w_e: float) -> float:
    """Liquid volume (m^3) one particle carries for area weight w_e, so e_i = w_e / A_Vor(p_i)."""
    return w_e * WATER_UNIT


@njit(cache=True, parallel=True)
def spring_forces(x, v, ring_ptr, ring_nbr, ring_rest, E, kd, f):  # pragma: no cover - numba
    """f_i += E_i Σ_j (|x_j−x_i| − l_ij) u_ij + kd Σ_j ((v_j−v_i)·u_ij) u_ij, gathered per vertex."""
    n = x.shape[0]
    for i in prange(n):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[p]
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            length = np.sqrt(dx * dx + dy * dy + dz * dz)
            if length <= 0.0:
                continue
            ux = dx / length
            uy = dy / length
            uz = dz / length
            dvu = (v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy + (v[j, 2] - v[i, 2]) * uz
            coef = E[i] * (length - ring_rest[p]) + kd * dvu
            fx += coef * ux
            fy += coef * uy
            fz += coef * uz
        f[i, 0] += fx
        f[i, 1] += fy
        f[i, 2] += fz


@njit(cache=True, parallel=True)
def spring_omega_sq(x, ring_ptr, ring_nbr, ring_rest, E, inv_mass):  # pragma: no cover - numba
    """Gershgorin bound max_i 2 inv_m_i Σ_j E_i max(1, |l−l0|/l) (axial and geometric, capped)."""
    n = x.shape[0]
    row = np.zeros(n)
    for i in prange(n):
        s = 0.0
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[p]
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            length = np.sqrt(dx * dx + dy * dy + dz * dz)
            geometric = min(abs(length - ring_rest[p]) / max(length, 1e-300), MAX_GEOMETRIC)
            s += E[i] * max(1.0, geometric)
        row[i] = 2.0 * inv_mass[i] * s
    return row.max() if n > 0 else 0.0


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


class SurfaceTension:
    """The paper's spring surface tension with Marangoni/Gibbs elasticity and spring damping."""

    name = "surface_tension"

    def __init__(self, params: Params, model: Model) -> None:
        self.params = params
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        """Rest lengths (scaled by rest_fraction) for the new topology."""
        self.ring_rest = np.ascontiguousarray(model.ring_rest * self.params.rest_fraction, dtype=np.float64)

    def elasticity_of(self, model: Model, state: State) -> np.ndarray:
        """E_i for the current thickness and film ages."""
        return elasticity(state.thickness, state.film_age[model.film_of_vertex], self.params)

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Add spring and damping forces into `forces`."""
        E = self.elasticity_of(model, state)
        spring_forces(state.x, state.v, model.ring_ptr, model.ring_nbr, self.ring_rest, E,
                      self.params.kd, forces)

    def omega_sq_bound(self, model: Model, state: State) -> float:
        """Gershgorin bound of ω² from axial (E_i) and geometric (T/l) spring stiffness."""
        E = self.elasticity_of(model, state)
        return float(spring_omega_sq(state.x, model.ring_ptr, model.ring_nbr, self.ring_rest, E,
                                     model.inv_mass))

    def damping_rate(self, model: Model, state: State) -> float:
        """Gershgorin bound of the spring-damping rate (1/s)."""
        return float(valence_damping_rate(model.ring_ptr, model.inv_mass, self.params.kd))

    def jacobian(self, model: Model, state: State) -> SpringJacobian:
        """Symmetrised spring stiffness for implicit Euler."""
        E = self.elasticity_of(model, state)
        return SpringJacobian(self.ring_rest, symmetric_ring_stiffness(model.ring_ptr, model.ring_nbr, E),
                              self.params.kd)


def build(params: Mapping[str, Any], model: Model) -> SurfaceTension:
    """Build the effect from scene parameters."""
    return SurfaceTension(parse_params(params), model)
