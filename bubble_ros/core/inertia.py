"""Air-loaded inertia: a real film drags the air next to it, so it moves as if heavier (not weightier).

A transverse wave of wavenumber k on a film carries a potential flow decaying as exp(-k|z|) on both
sides, i.e. 2 rho_air / k of air per unit area (physics-references: sigma_eff = rho e + 2 rho_air / k).
A lumped particle cannot carry a k-dependent mass, so one k is chosen per particle:

- `wavenumber = 0` (mesh): k_i = pi / dx_i, the shortest wave the mesh holds (dx_i = sqrt(2 A_i / sqrt 3),
  the hex spacing of its Voronoi area). Those waves set the step bound and get exactly their air; longer
  waves get less air than real (they stay faster than a real film, slower than in vacuum).
- `wavenumber = k > 0`: one k for every particle (e.g. j01 / a to get the fundamental of a disc of radius a
  exactly; shorter waves then carry too much air).

The inertia enters only `Model.inv_mass` (1 / (m_water + m_air)); weights use `Model.mass` and the pressure
drag's force (½ rho_air C_d A w²) does not depend on the inertia. The linear drag (air_drag `rate`) relaxes the
velocity at its rate whatever the inertia, so with the air its force is rate (m_water + m_air) |v - u|.

The air load follows the areas, so it changes every frame. `reload_air_inertia` changes it as a variable-mass
body must, in the frame of the film the air comes with. Air a particle takes on is the air over the film area its
cell gains, and that air moves with that film (the entrained flow is set by the film's own motion): it comes in at
the film's local velocity u_i, the area-weighted mean velocity of the particle's triangles, so the particle keeps
its momentum relative to its film (v - u scaled by m_old / m_new; a film moving as one keeps its speed). Air it
sheds leaves at its speed (v kept). Keeping v when the inertia grows would add ½ Δm |v - u|² per frame to a particle
that outruns its film — a parametric pump (a fast particle in a stretching patch gets heavier and so gains energy,
and stretches the patch further) that blows fig8 / fig12a / fig12b up once the air drag is off. Taking
the air on at rest in the world (the rule before) is the same pump's cure but stops the rim dead: next to a wire
moving at 15 m/s the first free particle's cell grew 6× and then 4× per frame (fig10a teleport, flick, lost), its
air load as A^1.5 (m_eff/m 12 → 149 → 1184), and each reload cut its speed by that factor, so the rim stayed put
while the wire ran on and rim edges reached 54-63 × their rest length.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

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


@njit(cache=True, parallel=True)
def _patch_velocity(x, v, triangles, vt_ptr, vt_tri, out):  # pragma: no cover - numba
    """out_i = area-weighted mean over vertex i's triangles of their vertex-mean velocity (v_i without triangles)."""
    n_tri = triangles.shape[0]
    weight = np.empty(n_tri)
    moment = np.empty((n_tri, 3))          # weight x the sum of the triangle's three vertex velocities
    for t in prange(n_tri):
        a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        e0, e1, e2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        f0, f1, f2 = x[c, 0] - x[a, 0], x[c, 1] - x[a, 1], x[c, 2] - x[a, 2]
        w = math.sqrt((e1 * f2 - e2 * f1) ** 2 + (e2 * f0 - e0 * f2) ** 2 + (e0 * f1 - e1 * f0) ** 2)
        weight[t] = w
        for d in range(3):
            moment[t, d] = w * (v[a, d] + v[b, d] + v[c, d])
    for i in prange(x.shape[0]):
        wsum = 0.0
        u0 = u1 = u2 = 0.0
        for p in range(vt_ptr[i], vt_ptr[i + 1]):
            t = vt_tri[p]
            wsum += weight[t]
            u0 += moment[t, 0]
            u1 += moment[t, 1]
            u2 += moment[t, 2]
        if wsum > 0.0:
            s = 1.0 / (3.0 * wsum)
            out[i, 0], out[i, 1], out[i, 2] = u0 * s, u1 * s, u2 * s
        else:
            out[i, 0], out[i, 1], out[i, 2] = v[i, 0], v[i, 1], v[i, 2]


@njit(cache=True)
def _reload(mass, inv_mass, area, v, u, wavenumber, rho_air):  # pragma: no cover - numba
    """inv_mass_i ← 1 / (m_i + m_air,i) in place; an air-loaded particle whose inertia grows keeps its momentum
    relative to its film's velocity u_i (the air it takes on comes in at u_i)."""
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
            v[i, 0] = s * v[i, 0] + (1.0 - s) * u[i, 0]
            v[i, 1] = s * v[i, 1] + (1.0 - s) * u[i, 1]
            v[i, 2] = s * v[i, 2] + (1.0 - s) * u[i, 2]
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


def film_velocity(x: np.ndarray, v: np.ndarray, triangles: np.ndarray, vt_ptr: np.ndarray,
                  vt_tri: np.ndarray) -> np.ndarray:
    """(N, 3) velocity of each particle's film: the area-weighted mean of its triangles' vertex-mean velocities
    (its own velocity where it has no triangle of positive area)."""
    xs = np.ascontiguousarray(x, dtype=np.float64)
    vs = np.ascontiguousarray(v, dtype=np.float64)
    n = xs.shape[0]
    tri, ptr, vt = (np.ascontiguousarray(a) for a in (triangles, vt_ptr, vt_tri))
    if not all(np.issubdtype(a.dtype, np.integer) for a in (tri, ptr, vt)) or tri.ndim != 2 or tri.shape[1] != 3:
        raise FilmError(f"air_mass: triangles {tri.shape} ({tri.dtype}), vt_ptr and vt_tri must be integer index "
                        f"arrays, triangles (T, 3)")
    if xs.shape != (n, 3) or vs.shape != (n, 3) or ptr.shape != (n + 1,) or (vt.shape[0] and (
            vt.min() < 0 or vt.max() >= tri.shape[0])) or (tri.shape[0] and (tri.min() < 0 or tri.max() >= n)):
        raise FilmError(f"air_mass: x {xs.shape}, v {vs.shape}, vt_ptr {ptr.shape} and the triangles must describe "
                        f"one mesh of {n} particles")
    out = np.empty_like(vs)
    _patch_velocity(xs, vs, tri, ptr, vt, out)
    return out


def reload_air_inertia(mass: np.ndarray, inv_mass: np.ndarray, area: np.ndarray, v: np.ndarray,
                       wavenumber: float = 0.0, rho_air: float = AIR_DENSITY, *, x: np.ndarray,
                       triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray) -> None:
    """Per frame, in place: inv_mass ← 1 / (m + m_air(area)) of free particles and, where an air-loaded particle's
    inertia grows, v ← u + (v - u) m_old / m_new with u its film's velocity (`film_velocity` of the mesh x,
    triangles, vt_ptr, vt_tri): the air comes in with its film, the motion relative to the film never gains
    kinetic energy (see module docstring)."""
    _check(wavenumber, rho_air)
    n = np.shape(mass)[0]
    if np.shape(inv_mass) != (n,) or np.shape(area) != (n,) or np.shape(v) != (n, 3):
        raise FilmError(f"air_mass: inv_mass {np.shape(inv_mass)}, area {np.shape(area)} and v {np.shape(v)} "
                        f"must match mass ({n},) / ({n}, 3)")
    for name, arr in (("inv_mass", inv_mass), ("v", v)):
        if not (isinstance(arr, np.ndarray) and arr.dtype == np.float64 and arr.flags.c_contiguous):
            raise FilmError(f"air_mass: {name} must be a C-contiguous float64 array (updated in place)")
    u = film_velocity(x, v, triangles, vt_ptr, vt_tri)
    _reload(np.ascontiguousarray(mass, dtype=np.float64), inv_mass, np.ascontiguousarray(area, dtype=np.float64), v,
            u, float(wavenumber), float(rho_air))


def _check(wavenumber: float, rho_air: float) -> None:
    check_range("tool.air_wavenumber (1/m, 0 = mesh pi/dx)", float(wavenumber), 0.0, 1e5)
    check_range("air density (kg/m^3)", float(rho_air), 0.0, 10.0)
