"""Film–air coupling: the film is dragged toward the local air velocity, the air never by the film.

Two parts, both relative to u_i = wind + state.air_velocity_i (the air the wands move, written each
frame by air_inflow / air_transfer / air_pressure):
- pressure drag on the normal relative speed w = (v_i − u_i)·n_i: ½ ρ_air C_d w² per area, i.e.
  dw/dt = −k w|w| with k = ρ_air C_d A_i / (2 m_i). It is stiff (τ ≈ 1–3 ms at 0.5 m/s), so each
  substep applies its exact solution w ← w / (1 + k|w|h): stable for any h, never overshooting u.
- linear drag at `rate` (skin friction and the slow fall of bubbles), v − u ← (v − u)·exp(−rate·h), also exact.
Both are fixed once per frame (targets, coefficients) and applied by the integration pass of every substep
(integrate.relaxed_euler), so the drag costs no force pass and adds nothing to the step bound.
The relative air of attached films is capped at the fastest wand speed (the air the wands drag cannot
outrun the wands), so the film moves about as fast as the air and the wands that push it.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.model import Control, FilmState, Model, Relaxation, State
from bubble_ros.core.params import Physics, effect_params, ranged

AIR_DENSITY = 1.2     # kg/m^3


@dataclass(frozen=True)
class Params:
    """Linear drag rate (1/s), wind (m/s), pressure-drag coefficient C_d and air density (kg/m³)."""

    rate: float = ranged(5.0, 0.0, 1000.0, "Linear drag rate toward the air (skin friction, slow fall), 1/s")
    wind: tuple[float, float, float] = ranged((0.0, 0.0, 0.0), -50.0, 50.0, "Uniform wind, m/s")
    drag_coefficient: float = ranged(1.2, 0.0, 10.0, "Pressure-drag coefficient C_d (1.2 flat plate, 2 cupped)")
    air_density: float = ranged(AIR_DENSITY, 0.0, 10.0, "Air density, kg/m^3")


@njit(cache=True)
def drag_targets(alive, inv_mass, area, air, film_of_vertex, capped, cap, wind, half_rho_cd, target, quadratic,
                 active):  # pragma: no cover - numba
    """Per frame: the air u_i = wind + air_i (|air_i| ≤ cap on films with capped[film]), the pressure-drag
    coefficient k_i = ½ρC_d A_i / m_i (1/m) and which particles the air drags (alive and free)."""
    for i in range(air.shape[0]):
        active[i] = alive[i] and inv_mass[i] > 0.0
        ax = air[i, 0]
        ay = air[i, 1]
        az = air[i, 2]
        if capped[film_of_vertex[i]]:
            speed = math.sqrt(ax * ax + ay * ay + az * az)
            if speed > cap:
                s = cap / speed
                ax *= s
                ay *= s
                az *= s
        target[i, 0] = wind[0] + ax
        target[i, 1] = wind[1] + ay
        target[i, 2] = wind[2] + az
        quadratic[i] = half_rho_cd * area[i] * inv_mass[i] if active[i] else 0.0


def fastest_wand_speed(control: Control) -> float:
    """The fastest tracked wand speed of this frame, m/s."""
    speeds = [float(np.linalg.norm(vel)) for vel, tracked in
              ((control.left_velocity, control.left_tracked), (control.right_velocity, control.right_tracked))
              if tracked]
    return max(speeds, default=0.0)


class AirDrag(EffectBase):
    """Exact-in-step pressure drag toward the air's velocity plus linear drag, fixed per frame and applied by
    the integrator's relaxation (model.Relaxation) in every substep: no force pass, no step bound."""

    name = "air_drag"
    per_substep = False

    def __init__(self, params: Params) -> None:
        self.params = params
        self.wind = np.array(params.wind, dtype=np.float64)
        self._half_rho_cd = 0.5 * params.air_density * params.drag_coefficient
        self._relaxation: Relaxation | None = None

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """This frame's air targets and drag coefficients (attached films' air no faster than the fastest wand)."""
        n = model.n_particles
        r = self._relaxation
        if r is None or r.target.shape[0] != n:
            r = Relaxation(np.zeros((n, 3)), state.normal, np.zeros(n), np.zeros(n, dtype=np.bool_),
                           float(self.params.rate))
        r.normal = state.normal
        capped = state.film_state == np.uint8(FilmState.ATTACHED)
        drag_targets(state.alive, model.inv_mass, state.area, state.air_velocity, model.film_of_vertex, capped,
                     fastest_wand_speed(control), self.wind, self._half_rho_cd, r.target, r.quadratic, r.active)
        self._relaxation = r

    def relaxation(self) -> Relaxation | None:
        return self._relaxation


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> AirDrag:
    """Air drag from its scene parameters (`rate`, `wind`, `drag_coefficient`, `air_density`)."""
    return AirDrag(effect_params(Params, "air_drag", params, physics)[0])
