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
from numba import njit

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


@njit(cache=True)
def transfer_air(x, air, ring_ptr, ring_nbr, alive, lambda_air, decay, out):
    """out_j = decay · Σ_i a_dir(i→j) air_i / Σ a_dir over live neighbours with a_dir > λ_air (Eq. 7–8 gather)."""
    for j in range(x.shape[0]):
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
            out[j, 0] = decay * (sx / wsum)
            out[j, 1] = decay * (sy / wsum)
            out[j, 2] = decay * (sz / wsum)
        else:
            out[j, 0] = 0.0
            out[j, 1] = 0.0
            out[j, 2] = 0.0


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
        p = self.params
        vl, vr, gate = wand_gate(control)
        if self._ends.shape[0] and gate > 0.0 and (vl.any() or vr.any()):
            cap = max(float(np.linalg.norm(vl)), float(np.linalg.norm(vr)))
            inflow_air(state.x, self._ends, np.asarray(control.left, dtype=np.float64),
                       np.asarray(control.right, dtype=np.float64), vl, vr, -self.h_wire * p.area_wm * gate, cap,
                       self._seed)
            state.air[self._ends] = self._seed
        transfer_air(state.x, state.air, model.ring_ptr, model.ring_nbr, state.alive, p.lambda_air, p.decay(dt),
                     self._next)
        state.air[:] = self._next

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """Propagate once, then add gain · air to the air velocity of free particles of attached films."""
        self.propagate(model, state, control, dt)
        if self.params.gain == 0.0:
            return
        attached = state.film_state == np.uint8(FilmState.ATTACHED)
        mask = self._free & attached[model.film_of_vertex] & state.alive
        if mask.any():
            state.air_velocity[mask] += self.params.gain * state.air[mask]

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
