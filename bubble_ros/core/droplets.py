"""Aerosol droplets of a bursting film (paper sec. 6.1): a structure-of-arrays pool under gravity and Stokes drag.

Drag is integrated exactly (v relaxes exponentially to the terminal velocity), so any step h is stable.
Droplets are removed when they reach the ground plane or outlive `max_lifetime`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from bubble_ros.core.errors import FilmError

WATER_DENSITY = 1000.0      # kg/m^3
AIR_VISCOSITY = 1.8e-5      # Pa s
GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class DropletParams:
    """Ground height (m), lifetime (s) and the pool capacity (droplets beyond it are dropped, oldest kept)."""

    ground_z: float = 0.0
    max_lifetime: float = 3.0
    capacity: int = 200_000

    def __post_init__(self) -> None:
        if not (0.0 < self.max_lifetime <= 60.0):
            raise FilmError(f"droplets.max_lifetime = {self.max_lifetime} is outside (0, 60] s")
        if not (1 <= self.capacity <= 10_000_000):
            raise FilmError(f"droplets.capacity = {self.capacity} is outside [1, 1e7]")


@njit(cache=True)
def _advance(x, v, radius, age, n, h, g, mu_air, rho, ground_z, max_lifetime, keep):
    """Exact Stokes-drag update of the first n droplets; keep[i] says whether droplet i survives."""
    for i in range(n):
        r = radius[i]
        c = 4.5 * mu_air / (rho * r * r)          # 6 pi mu r / m, 1/s
        decay = np.exp(-c * h)
        grow = (1.0 - decay) / c                  # ∫0^h e^{-c s} ds
        for k in range(3):
            vt = g[k] / c
            v0 = v[i, k]
            x[i, k] += vt * h + (v0 - vt) * grow
            v[i, k] = vt + (v0 - vt) * decay
        age[i] += h
        keep[i] = x[i, 2] > ground_z and age[i] < max_lifetime


@njit(cache=True)
def droplets_from_triangles(x, v, mass, triangles, vt_ptr, dead_before, dead_now):
    """Droplets at the centroids of triangles whose last vertex died now: (centroids, velocities, masses).

    Each vertex's mass is shared evenly among its incident triangles, so the droplets of a fully burst
    mesh carry exactly the film's mass; velocity is the mass-weighted mean of the three vertices.
    """
    n_tri = triangles.shape[0]
    chosen = np.zeros(n_tri, dtype=np.bool_)
    count = 0
    for t in range(n_tri):
        a = triangles[t, 0]
        b = triangles[t, 1]
        c = triangles[t, 2]
        if dead_now[a] and dead_now[b] and dead_now[c] and not (dead_before[a] and dead_before[b] and dead_before[c]):
            chosen[t] = True
            count += 1
    pos = np.empty((count, 3))
    vel = np.empty((count, 3))
    m = np.empty(count)
    k = 0
    for t in range(n_tri):
        if not chosen[t]:
            continue
        mt = 0.0
        for s in range(3):
            p = triangles[t, s]
            mt += mass[p] / max(vt_ptr[p + 1] - vt_ptr[p], 1)
        for d in range(3):
            cx = 0.0
            cv = 0.0
            mv = 0.0
            for s in range(3):
                p = triangles[t, s]
                w = mass[p] / max(vt_ptr[p + 1] - vt_ptr[p], 1)
                cx += x[p, d] / 3.0
                cv += w * v[p, d]
                mv += w
            pos[k, d] = cx
            vel[k, d] = cv / mv if mv > 0.0 else 0.0
        m[k] = mt
        k += 1
    return pos, vel, m


class DropletPool:
    """Positions, velocities, radii, masses and ages of live droplets (first `count` rows are valid)."""

    def __init__(self, params: DropletParams | None = None) -> None:
        self.params = params or DropletParams()
        self.count = 0
        self._x = np.zeros((0, 3))
        self._v = np.zeros((0, 3))
        self._radius = np.zeros(0)
        self._mass = np.zeros(0)
        self._age = np.zeros(0)

    @property
    def positions(self) -> np.ndarray:
        return self._x[: self.count]

    @property
    def velocities(self) -> np.ndarray:
        return self._v[: self.count]

    @property
    def radii(self) -> np.ndarray:
        return self._radius[: self.count]

    @property
    def masses(self) -> np.ndarray:
        return self._mass[: self.count]

    @property
    def total_mass(self) -> float:
        return float(self._mass[: self.count].sum())

    def spawn(self, positions: np.ndarray, velocities: np.ndarray, masses: np.ndarray) -> None:
        """Append droplets; radius from mass at water density. Zero-mass droplets are ignored."""
        keep = masses > 0.0
        add = int(keep.sum())
        if add == 0:
            return
        room = self.params.capacity - self.count
        if add > room:
            keep &= np.cumsum(keep) <= room
            add = room
        if add <= 0:
            return
        need = self.count + add
        if need > self._x.shape[0]:
            cap = min(max(need, 2 * self._x.shape[0], 64), self.params.capacity)
            self._x = _grow(self._x, cap)
            self._v = _grow(self._v, cap)
            self._radius = _grow(self._radius, cap)
            self._mass = _grow(self._mass, cap)
            self._age = _grow(self._age, cap)
        s = slice(self.count, need)
        m = np.asarray(masses, dtype=np.float64)[keep]
        self._x[s] = np.asarray(positions, dtype=np.float64)[keep]
        self._v[s] = np.asarray(velocities, dtype=np.float64)[keep]
        self._mass[s] = m
        self._radius[s] = np.cbrt(3.0 * m / (4.0 * np.pi * WATER_DENSITY))
        self._age[s] = 0.0
        self.count = need

    def step(self, h: float) -> None:
        """Advance all droplets by h seconds and drop those on the ground or too old (order preserved)."""
        if self.count == 0:
            return
        if not (h > 0.0 and np.isfinite(h)):
            raise FilmError(f"droplet step h = {h} must be a positive finite number of seconds")
        n = self.count
        keep = np.empty(n, dtype=np.bool_)
        g = GRAVITY
        _advance(self._x, self._v, self._radius, self._age, n, h, g,
                 AIR_VISCOSITY, WATER_DENSITY, self.params.ground_z, self.params.max_lifetime, keep)
        if not keep.all():
            idx = np.flatnonzero(keep)
            m = idx.shape[0]
            for arr in (self._x, self._v, self._radius, self._mass, self._age):
                arr[:m] = arr[idx]
            self.count = m

    def clear(self) -> None:
        self.count = 0


def _grow(a: np.ndarray, cap: int) -> np.ndarray:
    out = np.zeros((cap,) + a.shape[1:], dtype=a.dtype)
    out[: a.shape[0]] = a
    return out
