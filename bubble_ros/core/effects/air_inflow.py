"""Air inflow from the two wands (paper Eq. 5–6), as the velocity of the air at the film (Eq. 9, second term).

air_i = −gain · V_wm · max(cos θ, 0) · (v_L/(d_L + 1) + v_R/(d_R + 1)),  V_wm = H_wire · Area_wm (m³,
read per unit volume), θ the angle between the wand velocities (cos θ := 1 when one wand is still, so a
single moving wand blows; an untracked wand has zero velocity), distances in metres. The paper pushes the
film with proj_n(air_i) as a force; here air_i is the air's velocity at particle i (capped at the
fastest wand speed, since the air the wands drag cannot outrun them), added once per frame into
`state.air_velocity` of the free particles of attached films; air_drag drags the film toward it.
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
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import Physics, check_fields, effect_params, ranged


class InflowTarget(Enum):
    """Which free particles feel the inflow air."""

    ALL = "all"              # every free particle, as Eq. 5 is written per particle
    END_PARTICLES = "end_particles"   # only free particles next to the wire (the paper's "end particles")


@dataclass(frozen=True)
class Params:
    """Area_wm (m²), a dimensionless gain on the inflow air, and which particles feel it (H_wire: physics)."""

    area_wm: float = ranged(0.5, 1e-3, 20.0, "Area_wm of paper Eq. 6: V_wm = H_wire * Area_wm, m^2")
    gain: float = ranged(1.0, 0.0, 10.0, "Dimensionless gain on the inflow air")
    target: InflowTarget = ranged(InflowTarget.ALL, description="Which free particles feel it: all or "
                                                               "end_particles (next to the wire)")

    def __post_init__(self) -> None:
        check_fields(self, "air_inflow")

    def v_wm(self, h_wire: float) -> float:
        """Eq. 6: the air volume the wands move, m³, for a wire of height H_wire (physics.h_wire)."""
        return h_wire * self.area_wm


def wand_gate(control: Control) -> tuple[np.ndarray, np.ndarray, float]:
    """Wand velocities (zero when untracked) and max(cos θ, 0) between them (1 if one is still)."""
    vl = np.asarray(control.left_velocity, dtype=np.float64) if control.left_tracked else np.zeros(3)
    vr = np.asarray(control.right_velocity, dtype=np.float64) if control.right_tracked else np.zeros(3)
    nl, nr = float(np.linalg.norm(vl)), float(np.linalg.norm(vr))
    if nl < 1e-9 or nr < 1e-9:
        cos_theta = 1.0
    else:
        cos_theta = float(np.dot(vl, vr)) / (nl * nr)
    return vl, vr, max(cos_theta, 0.0)


@njit(cache=True, inline="always")
def _eq5_air(x, i, left, right, vl, vr, scale, cap):  # pragma: no cover - numba
    """scale · (v_L/(|x_i − L| + 1) + v_R/(|x_i − R| + 1)) at particle i, its magnitude capped at `cap` (m/s)."""
    dl = math.sqrt((x[i, 0] - left[0]) ** 2 + (x[i, 1] - left[1]) ** 2 + (x[i, 2] - left[2]) ** 2)
    dr = math.sqrt((x[i, 0] - right[0]) ** 2 + (x[i, 1] - right[1]) ** 2 + (x[i, 2] - right[2]) ** 2)
    wl = scale / (dl + 1.0)
    wr = scale / (dr + 1.0)
    ax = wl * vl[0] + wr * vr[0]
    ay = wl * vl[1] + wr * vr[1]
    az = wl * vl[2] + wr * vr[2]
    speed = math.sqrt(ax ** 2 + ay ** 2 + az ** 2)
    if speed > cap:
        s = cap / speed
        ax *= s
        ay *= s
        az *= s
    return ax, ay, az


@njit(cache=True)
def inflow_air(x, indices, left, right, vl, vr, scale, cap, out):  # pragma: no cover - numba
    """out_k = scale · (v_L/(|x_i − L| + 1) + v_R/(|x_i − R| + 1)) for i = indices[k] (Eq. 5 with
    scale = −V_wm·max(cos θ,0)), its magnitude capped at `cap` (m/s)."""
    for k in range(indices.shape[0]):
        out[k, 0], out[k, 1], out[k, 2] = _eq5_air(x, indices[k], left, right, vl, vr, scale, cap)


@njit(cache=True, parallel=True)
def add_inflow_air(x, target, film_of_vertex, attached, alive, left, right, vl, vr, scale, cap, air,
                   air_velocity):  # pragma: no cover - numba
    """air_i = the capped Eq. 5 air at every particle; air_velocity_i += air_i where target_i, alive_i and
    attached[film of i]. One write per particle (a prange gather: the same bits on any thread count)."""
    for i in prange(x.shape[0]):
        ax, ay, az = _eq5_air(x, i, left, right, vl, vr, scale, cap)
        air[i, 0] = ax
        air[i, 1] = ay
        air[i, 2] = az
        if target[i] and alive[i] and attached[film_of_vertex[i]]:
            air_velocity[i, 0] += ax
            air_velocity[i, 1] += ay
            air_velocity[i, 2] += az


def end_particles(model: Model) -> np.ndarray:
    """Free particles in the one-ring of the wire-attached boundary particles."""
    mask = np.zeros(model.n_particles, dtype=bool)
    for b in model.boundary:
        mask[model.ring_nbr[model.ring_ptr[b]:model.ring_ptr[b + 1]]] = True
    return mask & (model.inv_mass > 0.0)


class AirInflowEffect(EffectBase):
    """The wand-driven air at the film (Eq. 5, 6): written per frame into state.air_velocity, no force of its own."""

    name = "air_inflow"
    per_substep = False

    def __init__(self, params: Params, model: Model, physics: Physics | None = None) -> None:
        self.params = params
        self.h_wire = (physics or Physics()).h_wire
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        n = model.n_particles
        self.air = np.zeros((n, 3))                  # last Eq. 5 air per particle, m/s (diagnostics)
        target = end_particles(model) if self.params.target is InflowTarget.END_PARTICLES else model.inv_mass > 0.0
        self._target = target

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """Add the Eq. 5 air (capped at the fastest wand speed) to the free particles of attached films."""
        p = self.params
        vl, vr, gate = wand_gate(control)
        attached = state.film_state == np.uint8(FilmState.ATTACHED)
        if gate == 0.0 or (not vl.any() and not vr.any()) or p.gain == 0.0 or not attached.any():
            self.air[:] = 0.0
            return
        cap = max(float(np.linalg.norm(vl)), float(np.linalg.norm(vr)))
        add_inflow_air(state.x, self._target, model.film_of_vertex, attached, state.alive,
                       np.asarray(control.left, dtype=np.float64), np.asarray(control.right, dtype=np.float64), vl,
                       vr, -p.gain * p.v_wm(self.h_wire) * gate, cap, self.air, state.air_velocity)

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """No force: air_drag turns the air velocity into the film's motion."""

    def omega_sq_bound(self, model: Model, state: State) -> float:
        return 0.0

    def damping_rate(self, model: Model, state: State) -> float:
        return 0.0


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> AirInflowEffect:
    """Build the air inflow effect from scene parameters (see Params) and the shared physics (H_wire)."""
    prm, physics = effect_params(Params, "air_inflow", params, physics)
    return AirInflowEffect(prm, model, physics)
