"""Film–air coupling: the film is dragged toward the local air velocity, the air never by the film.

Two parts, both relative to u_i = wind + state.air_velocity_i (the air the wands move, written each
frame by air_inflow / air_transfer / air_pressure):
- pressure drag on the normal relative speed w = (v_i − u_i)·n_i: ½ ρ_air C_d w² per area, i.e.
  dw/dt = −k w|w| with k = ρ_air C_d A_i / (2 m_i). It is stiff (τ ≈ 1–3 ms at 0.5 m/s), so each
  substep applies its exact solution w ← w / (1 + k|w|h): stable for any h, never overshooting u.
- linear drag −rate m_i (v_i − u_i) (skin friction and the slow fall of bubbles); `rate` enters the
  step bound as a damping rate.
The relative air of attached films is capped at the fastest wand speed (the air the wands drag cannot
outrun the wands), so the film moves about as fast as the air and the wands that push it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numba import njit

from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import from_mapping, ranged

AIR_DENSITY = 1.2     # kg/m^3


@dataclass(frozen=True)
class Params:
    """Linear drag rate (1/s), wind (m/s), pressure-drag coefficient C_d and air density (kg/m³)."""

    rate: float = ranged(5.0, 0.0, 1000.0)
    wind: tuple[float, float, float] = ranged((0.0, 0.0, 0.0), -50.0, 50.0)
    drag_coefficient: float = ranged(1.2, 0.0, 10.0)    # ≈ 1.2 flat plate, ≈ 2 cupped film
    air_density: float = ranged(AIR_DENSITY, 0.0, 10.0)


@njit(cache=True)
def air_coupling_forces(v, mass, inv_mass, alive, area, normal, air, film_of_vertex, capped, cap, wind, rate,
                        half_rho_cd, h, f):  # pragma: no cover - numba
    """f_i += m_i Δv_i / h with Δv_i the exact pressure-drag relaxation of this substep, plus linear drag.

    The air u_i = wind + air_i (|air_i| ≤ cap on films with capped[film]) and the normal n_i are per frame.
    """
    for i in range(v.shape[0]):
        if inv_mass[i] <= 0.0 or not alive[i]:
            continue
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
        ux = wind[0] + ax
        uy = wind[1] + ay
        uz = wind[2] + az
        m = 1.0 / inv_mass[i]
        rx = v[i, 0] - ux
        ry = v[i, 1] - uy
        rz = v[i, 2] - uz
        fx = -rate * mass[i] * rx
        fy = -rate * mass[i] * ry
        fz = -rate * mass[i] * rz
        nx = normal[i, 0]
        ny = normal[i, 1]
        nz = normal[i, 2]
        w = rx * nx + ry * ny + rz * nz
        k = half_rho_cd * area[i] * inv_mass[i]
        if k > 0.0 and w != 0.0:
            dw = w / (1.0 + k * abs(w) * h) - w       # exact step of dw/dt = -k w|w|
            c = m * dw / h
            fx += c * nx
            fy += c * ny
            fz += c * nz
        f[i, 0] += fx
        f[i, 1] += fy
        f[i, 2] += fz


def fastest_wand_speed(control: Control) -> float:
    """The fastest tracked wand speed of this frame, m/s."""
    speeds = [float(np.linalg.norm(vel)) for vel, tracked in
              ((control.left_velocity, control.left_tracked), (control.right_velocity, control.right_tracked))
              if tracked]
    return max(speeds, default=0.0)


class AirDrag:
    """Exact-in-step pressure drag toward the air's velocity plus linear drag; the latter sets its damping rate."""

    name = "air_drag"

    def __init__(self, params: Params) -> None:
        self.params = params
        self.wind = np.array(params.wind, dtype=np.float64)
        self._half_rho_cd = 0.5 * params.air_density * params.drag_coefficient
        self._capped = np.zeros(0, dtype=np.bool_)
        self._cap = 0.0

    def rebuild(self, model: Model) -> None:
        """Nothing depends on topology."""

    def frame(self, model: Model, state: State, control: Control, dt: float) -> None:
        """This frame's air cap: attached films' air is no faster than the fastest wand."""
        self._capped = state.film_state == np.uint8(FilmState.ATTACHED)
        self._cap = fastest_wand_speed(control)

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        n = model.n_particles
        if state.air_velocity.shape != (n, 3) or state.normal.shape != (n, 3) or state.area.shape != (n,) \
                or self._capped.shape[0] != model.n_films:
            self.frame(model, state, control, h)          # called outside Simulation: per-frame fields missing
            state.air_velocity = np.zeros((n, 3)) if state.air_velocity.shape != (n, 3) else state.air_velocity
            state.normal = np.zeros((n, 3)) if state.normal.shape != (n, 3) else state.normal
            state.area = np.zeros(n) if state.area.shape != (n,) else state.area
        air_coupling_forces(state.v, model.mass, model.inv_mass, state.alive, state.area, state.normal,
                            state.air_velocity, model.film_of_vertex, self._capped, self._cap, self.wind,
                            float(self.params.rate), self._half_rho_cd, float(h), forces)

    def omega_sq_bound(self, model: Model, state: State) -> float:
        return 0.0

    def damping_rate(self, model: Model, state: State) -> float:
        return float(self.params.rate)      # the pressure drag is integrated exactly: no bound needed


def build(params: Mapping[str, Any], model: Model) -> AirDrag:
    """Air drag from its scene parameters (`rate`, `wind`, `drag_coefficient`, `air_density`)."""
    return AirDrag(from_mapping(Params, params, "effects.air_drag"))
