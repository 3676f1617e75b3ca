"""Air flow transfer (paper Algorithm 2, Eq. 7–8) written as a gather, and its force (first term of Eq. 9).

Every `interval` seconds (the paper's frame, 0.02 s): the Eq. 5 inflow is assigned to the wire-attached
end particles, then each particle j collects from its one-ring neighbours i whose air points toward it,
a_dir = max((x_j − x_i)·air_i / (|x_j − x_i||air_i|), 0) > λ_air, the weighted mean
air_j = decay · Σ a_dir air_i / Σ a_dir (Eq. 8), and the senders' air is deleted (Algorithm 2, line 9).
decay = exp(−interval/decay_time) < 1 keeps the air bounded by max|seed|/(1 − decay). The field lives in
`state.air` and drives f_i = gain · w_i · proj_n_i(air_i) on free particles of attached films; on bubbles
it keeps circulating and air_pressure (Eq. 10) turns it into force.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from bubble_ros.core.effects.air_inflow import (ForceWeighting, inflow_air, parse_common, wand_gate)
from bubble_ros.core.effects.film_kernels import check_range, frame_area_vectors, normal_projection_force
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control, FilmState, Model, State


@dataclass(frozen=True)
class Params:
    """λ_air, hop decay time (s), propagation interval (s), Eq. 5 seed parameters, force gain and weighting."""

    lambda_air: float = 0.6
    decay_time: float = 0.5
    interval: float = 0.02
    h_wire: float = 0.5
    area_wm: float = 0.5
    gain: float = 0.1
    weighting: ForceWeighting = ForceWeighting.AREA

    def __post_init__(self) -> None:
        check_range("air_transfer.lambda_air", self.lambda_air, 0.0, 0.99)
        check_range("air_transfer.decay_time", self.decay_time, 1e-3, 1e3)
        check_range("air_transfer.interval", self.interval, 1e-4, 1.0)
        check_range("air_transfer.h_wire", self.h_wire, 0.01, 5.0)
        check_range("air_transfer.area_wm", self.area_wm, 1e-3, 20.0)
        check_range("air_transfer.gain", self.gain, 0.0, 1e4)
        if not isinstance(self.weighting, ForceWeighting):
            raise FilmError("air_transfer.weighting must be a ForceWeighting member")

    @property
    def decay(self) -> float:
        return math.exp(-self.interval / self.decay_time)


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


class AirTransferEffect:
    """Propagates state.air one ring per interval from the wire inward and pushes attached films with it."""

    name = "air_transfer"

    def __init__(self, params: Params, model: Model) -> None:
        self.params = params
        self._clock = 0.0
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        n = model.n_particles
        self._ends = np.asarray(model.boundary, dtype=np.int64)
        self._seed = np.zeros((self._ends.shape[0], 3))
        self._next = np.zeros((n, 3))
        self._area_vec = np.empty((n, 3))
        self._area = np.empty(n)
        self._free = model.inv_mass > 0.0
        self._force = np.zeros((n, 3))          # the force of this frame, reused by its substeps
        self._force_key: tuple = ()

    def propagate(self, model: Model, state: State, control: Control) -> None:
        """One Algorithm 2 pass: seed the end particles from Eq. 5, then gather one ring (state.air in place)."""
        p = self.params
        vl, vr, gate = wand_gate(control)
        if self._ends.shape[0] and gate > 0.0 and (vl.any() or vr.any()):
            inflow_air(state.x, self._ends, np.asarray(control.left, dtype=np.float64),
                       np.asarray(control.right, dtype=np.float64), vl, vr, -p.h_wire * p.area_wm * gate, self._seed)
            state.air[self._ends] = self._seed
        transfer_air(state.x, state.air, model.ring_ptr, model.ring_nbr, state.alive, p.lambda_air, p.decay,
                     self._next)
        state.air[:] = self._next
        self._force_key = ()

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Advance the transfer clock (propagating once per interval) and add the Eq. 9 transferred-air force."""
        p = self.params
        self._clock += h
        while self._clock >= p.interval * (1.0 - 1e-9):
            self._clock -= p.interval
            self.propagate(model, state, control)
        if p.gain == 0.0:
            return
        attached = state.film_state == np.uint8(FilmState.ATTACHED)
        mask = self._free & attached[model.film_of_vertex]
        if not mask.any():
            return
        if self._force_valid(model, state):   # same air, normals, areas, alive and film states: same force
            forces += self._force
            return
        frame_area_vectors(model, state, self._area_vec, self._area)
        self._force[:] = 0.0
        normal_projection_force(self._area_vec, state.air, state.alive, p.gain,
                                p.weighting is ForceWeighting.AREA, mask, self._force)
        forces += self._force
        normal, area = getattr(state, "normal", None), getattr(state, "area", None)
        per_frame = normal is not None and area is not None and normal.shape == (model.n_particles, 3)
        # x-dependent normals (no per-frame state.normal) are never reused
        self._force_key = (state, normal, area, state.alive.copy(), state.film_state.copy()) if per_frame else ()

    def _force_valid(self, model: Model, state: State) -> bool:
        """Whether the stored force was computed from this state's current air, normals, areas and masks."""
        if not self._force_key or self._force.shape[0] != model.n_particles:
            return False
        st, normal, area, alive, film_state = self._force_key
        return (st is state and state.normal is normal and state.area is area
                and np.array_equal(state.alive, alive) and np.array_equal(state.film_state, film_state))

    def omega_sq_bound(self, model: Model, state: State) -> float:
        return 0.0       # follower load, no stiffness

    def damping_rate(self, model: Model, state: State) -> float:
        return 0.0


def build(params: dict, model: Model) -> AirTransferEffect:
    """Build the air transfer effect from scene parameters (see Params)."""
    return AirTransferEffect(Params(**parse_common("air_transfer", params, set(Params.__dataclass_fields__))), model)
