"""Air-loaded inertia: a real film drags the air next to it, so it moves as if heavier (not weightier).

A transverse wave of wavenumber k on a film carries a potential flow decaying as exp(-k|z|) on both
sides, i.e. 2 rho_air / k of air per unit area (physics-references: sigma_eff = rho e + 2 rho_air / k).
A lumped particle cannot carry a k-dependent mass, so one k is chosen per particle:

- `wavenumber = 0` (mesh): k_i = pi / dx_i, the shortest wave the mesh holds (dx_i = sqrt(2 A_i / sqrt 3),
  the hex spacing of its Voronoi area). Those waves set the step bound and get exactly their air; longer
  waves get less air than real (they stay faster than a real film, slower than in vacuum).
- `wavenumber = k > 0`: one k for every particle (e.g. j01 / a to get the fundamental of a disc of radius a
  exactly; shorter waves then carry too much air).

The inertia enters only `Model.inv_mass` (1 / (m_water + m_air)); weights and drag use `Model.mass`.

The air load follows the areas, so it changes every frame. `reload_air_inertia` changes it as a variable-mass
body must: air a particle takes on starts at rest, so its momentum is kept (v scaled by m_old / m_new); air it
sheds leaves at its speed (v kept). Keeping v when the inertia grows would add ½ Δm v² of kinetic energy per
frame — a parametric pump (a fast particle in a stretching patch gets heavier and so gains energy, and stretches
the patch further) that blew fig8 / fig12a / fig12b up before the pressure drag (effects/air_drag.py) masked it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from bubble_ros.core.errors import FilmError
from bubble_ros.core.params import check_range

AIR_DENSITY = 1.2                               # kg/m^3
HEX_SPACING = math.sqrt(2.0 / math.sqrt(3.0))   # dx = HEX_SPACING * sqrt(A) on a hex lattice


@njit(cache=True)
def _air_of(area, wavenumber, rho_air):  # pragma: no cover - numba
    """2 rho_air A / k of one particle, k = wavenumber or the mesh's pi / dx."""
    a = max(area, 0.0)
    if wavenumber > 0.0:
        return 2.0 * rho_air * a / wavenumber
    return 2.0 * rho_air * a * (HEX_SPACING * math.sqrt(a)) / math.pi


@njit(cache=True)
def _air_loaded(mass, inv_mass, area, wavenumber, rho_air, out):  # pragma: no cover - numba
    """out_i = 1 / (m_i + 2 rho_air A_i / k_i) for free particles (inv_mass > 0), 0 for kinematic ones."""
    for i in range(mass.shape[0]):
        if inv_mass[i] == 0.0:
            out[i] = 0.0
            continue
        out[i] = 1.0 / (mass[i] + _air_of(area[i], wavenumber, rho_air))


@njit(cache=True)
def _reload(mass, inv_mass, area, v, wavenumber, rho_air):  # pragma: no cover - numba
    """inv_mass_i ← 1 / (m_i + m_air,i) in place; an air-loaded particle whose inertia grows keeps its momentum."""
    for i in range(mass.shape[0]):
        w = inv_mass[i]
        if w == 0.0:
            continue
        new = mass[i] + _air_of(area[i], wavenumber, rho_air)
        old = 1.0 / w
        # old == mass (inv_mass = 1 / m exactly): a new, freed or refilled particle, whose air the topology
        # code dropped, not the film: it gets its air back at its speed
        if new > old and w < 1.0 / mass[i]:
            s = old / new
            v[i, 0] *= s
            v[i, 1] *= s
            v[i, 2] *= s
        inv_mass[i] = 1.0 / new


def air_mass(area: np.ndarray, wavenumber: float = 0.0, rho_air: float = AIR_DENSITY) -> np.ndarray:
    """Entrained air mass per particle, kg (see module docstring for the choice of k)."""
    _check(wavenumber, rho_air)
    a = np.maximum(np.asarray(area, dtype=np.float64), 0.0)
    k = wavenumber if wavenumber > 0.0 else math.pi / (HEX_SPACING * np.sqrt(np.maximum(a, 1e-300)))
    return 2.0 * rho_air * a / k


def air_loaded_inv_mass(mass: np.ndarray, inv_mass: np.ndarray, area: np.ndarray, wavenumber: float = 0.0,
                        rho_air: float = AIR_DENSITY, out: np.ndarray | None = None) -> np.ndarray:
    """1 / (m + m_air) per free particle (kinematic ones, inv_mass 0, stay 0); `out` may alias inv_mass."""
    _check(wavenumber, rho_air)
    m = np.ascontiguousarray(mass, dtype=np.float64)
    a = np.ascontiguousarray(area, dtype=np.float64)
    if a.shape != m.shape or np.asarray(inv_mass).shape != m.shape:
        raise FilmError(f"air_mass: area {a.shape} and inv_mass must match mass {m.shape}")
    res = np.empty_like(m) if out is None else out
    _air_loaded(m, np.ascontiguousarray(inv_mass, dtype=np.float64), a, float(wavenumber), float(rho_air), res)
    return res


def reload_air_inertia(mass: np.ndarray, inv_mass: np.ndarray, area: np.ndarray, v: np.ndarray,
                       wavenumber: float = 0.0, rho_air: float = AIR_DENSITY) -> None:
    """Per frame, in place: inv_mass ← 1 / (m + m_air(area)) of free particles and, where an air-loaded particle's
    inertia grows, v ← v m_old / m_new (momentum kept, kinetic energy never raised; see module docstring)."""
    _check(wavenumber, rho_air)
    n = np.shape(mass)[0]
    if np.shape(inv_mass) != (n,) or np.shape(area) != (n,) or np.shape(v) != (n, 3):
        raise FilmError(f"air_mass: inv_mass {np.shape(inv_mass)}, area {np.shape(area)} and v {np.shape(v)} "
                        f"must match mass ({n},) / ({n}, 3)")
    for name, arr in (("inv_mass", inv_mass), ("v", v)):
        if not (isinstance(arr, np.ndarray) and arr.dtype == np.float64 and arr.flags.c_contiguous):
            raise FilmError(f"air_mass: {name} must be a C-contiguous float64 array (updated in place)")
    _reload(np.ascontiguousarray(mass, dtype=np.float64), inv_mass, np.ascontiguousarray(area, dtype=np.float64), v,
            float(wavenumber), float(rho_air))


def _check(wavenumber: float, rho_air: float) -> None:
    check_range("tool.air_wavenumber (1/m, 0 = mesh pi/dx)", float(wavenumber), 0.0, 1e5)
    check_range("air density (kg/m^3)", float(rho_air), 0.0, 10.0)
