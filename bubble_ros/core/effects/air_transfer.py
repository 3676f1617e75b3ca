"""Air flow transfer (paper Algorithm 2, Eq. 7–8) written as a gather; the transferred air is a velocity.

Once per frame: the Eq. 5 inflow (capped at the fastest wand speed) is assigned to the wire-attached end
particles, then each particle j collects from its one-ring neighbours i whose air points toward it,
a_dir = max((x_j − x_i)·air_i / (|x_j − x_i||air_i|), 0) > λ_air, the weighted mean
air_j = decay · Σ a_dir air_i / Σ a_dir (Eq. 8), and the senders' air is deleted (Algorithm 2, line 9).
A weighted mean never exceeds its largest input and decay = exp(−dt/decay_time) < 1, so the field never
outruns the wands. It lives in `state.air` (m/s); on attached films `gain · air_j` is added to
`state.air_velocity` (Eq. 9, first term, as the air's velocity: air_drag moves the film); on bubbles
it keeps circulating and air_pressure (Eq. 10) uses it.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit, prange

from bubble_ros.core.effects.air_inflow import inflow_air, wand_gate
from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import Physics, check_fields, effect_params, ranged


@dataclass(frozen=True)
class Params:
    """λ_air, hop decay time (s), Eq. 5 seed Area_wm and a dimensionless gain on the transferred air (H_wire:
    physics)."""

    lambda_air: float = ranged(0.6, 0.0, 0.99, "λ_air: a neighbour's air passes on when a_dir exceeds it (Eq. 7)")
    decay_time: float = ranged(0.5, 1e-3, 1e3, "Time constant of the air's decay over the hops, s")
    area_wm: float = ranged(0.5, 1e-3, 20.0, "Area_wm of the Eq. 5 seed at the end particles, m^2")
    gain: float = ranged(1.0, 0.0, 10.0, "Dimensionless gain on the transferred air")

    def __post_init__(self) -> None:
        check_fields(self, "air_transfer")

    def decay(self, dt: float) -> float:
        """Fraction of the air kept over one hop of dt seconds."""
        return math.exp(-dt / self.decay_time)


@njit(cache=True, inline="always")
def _gathered_air(x, air, ring_ptr, ring_nbr, alive, lambda_air, decay, j):  # pragma: no cover - numba
    """decay · Σ_i a_dir(i→j) air_i / Σ a_dir over j's live neighbours with a_dir > λ_air; 0 if none (Eq. 7–8)."""
    sx = 0.0
    sy = 0.0
    sz = 0.0
    wsum = 0.0
    if alive[j]:
        for k in range(ring_ptr[j], ring_ptr[j + 1]):
            i = ring_nbr[k]
            if not alive[i]:
                continue
            ax = air[i, 0]
            ay = air[i, 1]
            az = air[i, 2]
            an = math.sqrt(ax * ax + ay * ay + az * az)
            if an == 0.0:
                continue
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            dn = math.sqrt(dx * dx + dy * dy + dz * dz)
            if dn == 0.0:
                continue
            a_dir = (dx * ax + dy * ay + dz * az) / (dn * an)
            if a_dir > lambda_air:
                sx += a_dir * ax
                sy += a_dir * ay
                sz += a_dir * az
                wsum += a_dir
    if wsum > 0.0:
        return decay * (sx / wsum), decay * (sy / wsum), decay * (sz / wsum)
    return 0.0, 0.0, 0.0


@njit(cache=True, parallel=True)
def transfer_air(x, air, ring_ptr, ring_nbr, alive, lambda_air, decay, out):  # pragma: no cover - numba
    """out_j = decay · Σ_i a_dir(i→j) air_i / Σ a_dir over live neighbours with a_dir > λ_air (Eq. 7–8 gather)."""
    for j in prange(x.shape[0]):
        out[j, 0], out[j, 1], out[j, 2] = _gathered_air(x, air, ring_ptr, ring_nbr, alive, lambda_air, decay, j)


@njit(cache=True, parallel=True)
def transfer_and_add_air(x, air, ring_ptr, ring_nbr, alive, lambda_air, decay, gain, feels, film_of_vertex, attached,
                         out, air_velocity):  # pragma: no cover - numba
    """transfer_air into `out`, and air_velocity_j += gain · out_j where feels_j, alive_j and attached[film of j]
    (Eq. 9, first term), in one prange gather: one write per particle, the same bits on any thread count."""
    for j in prange(x.shape[0]):
        ax, ay, az = _gathered_air(x, air, ring_ptr, ring_nbr, alive, lambda_air, decay, j)
        out[j, 0] = ax
        out[j, 1] = ay
        out[j, 2] = az
        if feels[j] and alive[j] and attached[film_of_vertex[j]]:
            air_velocity[j, 0] += gain * ax
            air_velocity[j, 1] += gain * ay
            air_velocity[j, 2] += gain * az


class AirTransferEffect(EffectBase):
    """Propagates state.air one ring per frame from the wire inward; attached films feel it as air velocity."""

    name = "air_transfer"
    per_substep = False

    def __init__(self, params: Params, model: Model, physics: Physics | None = None) -> None:
        self.params = params
        self.h_wire = (physics or Physics()).h_wire
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        n = model.n_particles
        self._ends = np.asarray(model.boundary, dtype=np.int64)
        self._seed = np.zeros((self._ends.shape[0], 3))
        self._next = np.zeros((n, 3))
        self._free = model.inv_mass > 0.0

    def propagate(self, model: Model, state: State, control: Control, dt: float) -> None:
        """One Algorithm 2 pass: seed the end particles from Eq. 5, then gather one ring (state.air in place)."""
        self._pass(model, state, control, dt, 0.0, np.zeros(model.n_films, dtype=np.bool_))

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """Propagate once, adding gain · air to the air velocity of free particles of attached films."""
        attached = state.film_state == np.uint8(FilmState.ATTACHED)
        if self.params.gain == 0.0:
            attached[:] = False
        self._pass(model, state, control, dt, self.params.gain, attached)

    def _pass(self, model: Model, state: State, control: Control, dt: float, gain: float,
              attached: np.ndarray) -> None:
        """Seed the end particles from Eq. 5, gather one ring into state.air and add gain · air to the air
        velocity of the free live particles of the `attached` films."""
        p = self.params
        vl, vr, gate = wand_gate(control)
        if self._ends.shape[0] and gate > 0.0 and (vl.any() or vr.any()):
            cap = max(float(np.linalg.norm(vl)), float(np.linalg.norm(vr)))
            inflow_air(state.x, self._ends, np.asarray(control.left, dtype=np.float64),
                       np.asarray(control.right, dtype=np.float64), vl, vr, -self.h_wire * p.area_wm * gate, cap,
                       self._seed)
            state.air[self._ends] = self._seed
        transfer_and_add_air(state.x, state.air, model.ring_ptr, model.ring_nbr, state.alive, p.lambda_air,
                             p.decay(dt), gain, self._free, model.film_of_vertex, attached, self._next,
                             state.air_velocity)
        state.air[:] = self._next

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """No force: air_drag turns the air velocity into the film's motion."""

    def omega_sq_bound(self, model: Model, state: State) -> float:
        return 0.0

    def damping_rate(self, model: Model, state: State) -> float:
        return 0.0


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> AirTransferEffect:
    """Build the air transfer effect from scene parameters (see Params) and the shared physics (H_wire)."""
    prm, physics = effect_params(Params, "air_transfer", params, physics)
    return AirTransferEffect(prm, model, physics)
