"""Aerosol droplets of a bursting film (paper sec. 6.1): State.droplet_* arrays under gravity and Stokes drag.

Drag is integrated exactly (v relaxes exponentially to the terminal velocity), so any step h is stable.
Droplets are removed when they reach the ground plane or outlive `max_lifetime`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import State
from bubble_ros.core.params import Physics, check_fields, ranged

WATER_DENSITY = 1000.0      # kg/m^3
AIR_VISCOSITY = 1.8e-5      # Pa s
_PHYSICS = Physics()        # defaults of the shared constants (a scene passes its own)


@dataclass(frozen=True)
class DropletParams:
    """Ground height (m), gravity (m/s²), lifetime (s) and the pool capacity (droplets beyond it are dropped,
    oldest kept); ground and gravity are the scene's physics.floor_z and physics.g."""

    ground_z: float = ranged(_PHYSICS.floor_z, None, None, "Droplets end on this height, m (physics.floor_z)")
    g: tuple[float, float, float] = ranged(_PHYSICS.g, -100.0, 100.0, "Gravity on droplets, m/s^2 (physics.g)")
    max_lifetime: float = ranged(3.0, 0.0, 60.0, "A droplet lives at most this long, s", lo_open=True)
    capacity: int = ranged(200_000, 1, 10_000_000, "Pool capacity (droplets beyond it are dropped, oldest kept)")

    def __post_init__(self) -> None:
        check_fields(self, "droplets")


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


DROPLET_FIELDS = ("droplet_x", "droplet_v", "droplet_r", "droplet_mass", "droplet_age")


def spawn(state: State, params: DropletParams, positions: np.ndarray, velocities: np.ndarray,
          masses: np.ndarray) -> None:
    """Append droplets to the state's; radius from mass at water density. Zero-mass droplets are ignored, and
    those beyond params.capacity dropped (the oldest kept)."""
    keep = masses > 0.0
    add = int(keep.sum())
    if add == 0:
        return
    count = state.droplet_r.shape[0]
    room = params.capacity - count
    if add > room:
        keep &= np.cumsum(keep) <= room
        add = room
    if add <= 0:
        return
    m = np.asarray(masses, dtype=np.float64)[keep]
    state.droplet_x = np.concatenate([state.droplet_x, np.asarray(positions, dtype=np.float64)[keep]])
    state.droplet_v = np.concatenate([state.droplet_v, np.asarray(velocities, dtype=np.float64)[keep]])
    state.droplet_mass = np.concatenate([state.droplet_mass, m])
    state.droplet_r = np.concatenate([state.droplet_r, np.cbrt(3.0 * m / (4.0 * np.pi * WATER_DENSITY))])
    state.droplet_age = np.concatenate([state.droplet_age, np.zeros(m.shape[0])])


def advance(state: State, params: DropletParams, h: float) -> None:
    """Advance the state's droplets by h seconds and drop those on the ground or too old (order preserved)."""
    n = state.droplet_r.shape[0]
    if n == 0:
        return
    if not (h > 0.0 and np.isfinite(h)):
        raise FilmError(f"droplet step h = {h} must be a positive finite number of seconds")
    keep = np.empty(n, dtype=np.bool_)
    _advance(state.droplet_x, state.droplet_v, state.droplet_r, state.droplet_age, n, h,
             np.asarray(params.g, dtype=np.float64),
             AIR_VISCOSITY, WATER_DENSITY, params.ground_z, params.max_lifetime, keep)
    if not keep.all():
        idx = np.flatnonzero(keep)
        for name in DROPLET_FIELDS:
            setattr(state, name, getattr(state, name)[idx])


class DropletPool:
    """The droplets of one State (its own empty one when none is given) with spawn/step: core.droplets'
    functions as methods, for standalone use."""

    def __init__(self, params: DropletParams | None = None, state: State | None = None) -> None:
        self.params = params or DropletParams()
        self.state = state if state is not None else _no_film()

    @property
    def count(self) -> int:
        return int(self.state.droplet_r.shape[0])

    @property
    def positions(self) -> np.ndarray:
        return self.state.droplet_x

    @property
    def velocities(self) -> np.ndarray:
        return self.state.droplet_v

    @property
    def radii(self) -> np.ndarray:
        return self.state.droplet_r

    @property
    def masses(self) -> np.ndarray:
        return self.state.droplet_mass

    @property
    def total_mass(self) -> float:
        return float(self.state.droplet_mass.sum())

    def spawn(self, positions: np.ndarray, velocities: np.ndarray, masses: np.ndarray) -> None:
        """Append droplets (see spawn)."""
        spawn(self.state, self.params, positions, velocities, masses)

    def step(self, h: float) -> None:
        """Advance all droplets by h seconds (see advance)."""
        advance(self.state, self.params, h)

    def clear(self) -> None:
        for name in DROPLET_FIELDS:
            setattr(self.state, name, getattr(self.state, name)[:0])


def _no_film() -> State:
    """A State without film particles, to hold droplets only."""
    z = np.zeros(0)
    return State(x=np.zeros((0, 3)), v=np.zeros((0, 3)), water=z, thickness=z.copy(), air=np.zeros((0, 3)),
                 alive=np.zeros(0, bool), film_state=np.zeros(0, np.uint8), film_age=z.copy(), film_volume0=z.copy())
