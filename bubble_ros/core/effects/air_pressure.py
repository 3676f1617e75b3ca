"""Air pressure inside closed bubbles (paper Eq. 10–11, Boyle's law), in two forms (`PressureForm`).

- PAPER: the bubble's circulating air (state.air, from air_transfer) scaled by how compressed the bubble
  is, gain · (P_cur/P0) · air_i^f with P_cur = P0·V0/V_cur (Eq. 10–11, P0 = 1.01 kPa), is added once per
  frame to `state.air_velocity`; air_drag drags the film toward it. No force or stiffness of its own.
- PHYSICAL: the gas obeys P·V = P_in0·V0 with P_in0 = P_atm + 4γ/R0 (Young–Laplace at pinch-off),
  and f_i = (P − P_atm) · ∂V/∂x_i, ∂V/∂x_i = (1/3)Σ_t A_t n_t (exact on a closed mesh, outward).
  Its stiffness dP/dV = −P/V is a rank-one term: ω² ≤ (P/V)·Σ_i |∂V/∂x_i|²/m_i (+ |ΔP| geometric term),
  which `omega_sq_bound` reports; near atmospheric pressure it is very stiff (see docs/effects.md).
Acts on films in FilmState.BUBBLE. V0 is state.film_volume0; if it is 0 the current volume is stored there.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numba import njit

from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.geometry import live_film_volumes, vertex_area_vectors
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import Physics, check_fields, effect_params, ranged

PAPER_P0 = 1010.0       # Pa, the paper's "atmospheric pressure coefficient"


class PressureForm(Enum):
    """Which pressure model acts on closed bubbles."""

    PAPER = "paper"
    PHYSICAL = "physical"


@dataclass(frozen=True)
class Params:
    """Form, gain of the paper form, atmospheric pressure (Pa) of the physical form (γ: physics.gamma)."""

    form: PressureForm = ranged(PressureForm.PAPER, description="paper (Eq. 10-11 air) or physical (Boyle force)")
    gain: float = ranged(1.0, 0.0, 10.0, "Paper form: gain on the compressed bubble's air")
    p0: float = ranged(PAPER_P0, 1.0, 2e5, "Paper form: the atmospheric pressure coefficient P0, Pa")
    atmospheric_pressure: float = ranged(101325.0, 10.0, 2e5, "Physical form: outside pressure P_atm, Pa")

    def __post_init__(self) -> None:
        check_fields(self, "air_pressure")


@njit(cache=True)
def pressure_forces(area_vec, film_of_vertex, alive, delta_p, sign, forces):
    """forces_i += ΔP_f · sign_f · area_vec_i for live particles of films with a nonzero ΔP_f."""
    for i in range(area_vec.shape[0]):
        if not alive[i]:
            continue
        f = film_of_vertex[i]
        s = delta_p[f] * sign[f]
        if s == 0.0:
            continue
        forces[i, 0] += s * area_vec[i, 0]
        forces[i, 1] += s * area_vec[i, 1]
        forces[i, 2] += s * area_vec[i, 2]


@njit(cache=True)
def pressure_stiffness(area_vec, area, mass, ring_ptr, film_of_vertex, alive, bubble, p_over_v, abs_dp):
    """max over films of (P/V)·Σ|g_i|²/m_i, plus max_i |ΔP|·(one-ring edge area scale)/m_i (geometric part)."""
    n_films = p_over_v.shape[0]
    rank_one = np.zeros(n_films)
    geometric = 0.0
    for i in range(area_vec.shape[0]):
        f = film_of_vertex[i]
        if not (alive[i] and bubble[f]) or mass[i] <= 0.0:
            continue
        g2 = area_vec[i, 0] ** 2 + area_vec[i, 1] ** 2 + area_vec[i, 2] ** 2
        rank_one[f] += g2 / mass[i]
        # |∂²V/∂x_i∂x_j| ≤ l_ij/6 ≈ √A_i/6 per neighbour; Gershgorin over the ring (and the diagonal)
        valence = ring_ptr[i + 1] - ring_ptr[i]
        geo = abs_dp[f] * 2.0 * valence * math.sqrt(max(area[i], 0.0)) / 6.0 / mass[i]
        if geo > geometric:
            geometric = geo
    best = 0.0
    for f in range(n_films):
        if bubble[f]:
            best = max(best, p_over_v[f] * rank_one[f])
    return best + geometric


class AirPressureEffect(EffectBase):
    """Boyle pressure on closed bubbles (Eq. 10–11 or the physical ΔP·∂V/∂x)."""

    name = "air_pressure"

    def __init__(self, params: Params, model: Model, physics: Physics | None = None) -> None:
        self.params = params
        self.gamma = (physics or Physics()).gamma
        # the physical Boyle force acts every substep; the paper form only sets the air once per frame
        self.per_substep = params.form is PressureForm.PHYSICAL
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        n = model.n_particles
        self._area_vec = np.empty((n, 3))
        self._area = np.empty(n)
        self.volumes = np.zeros(model.n_films)     # |V_cur| per film, m³ (last apply)
        self.pressures = np.zeros(model.n_films)   # P_cur (paper) or inside gas pressure (physical), Pa

    def _bubbles_and_volumes(self, model: Model, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        bubble = state.film_state == np.uint8(FilmState.BUBBLE)
        signed = live_film_volumes(state.x, model.triangles, model.film_of_vertex, state.alive, model.n_films)
        volume = np.abs(signed)
        sign = np.where(signed < 0.0, -1.0, 1.0)            # flips inward-wound meshes to outward
        unset = bubble & (state.film_volume0 <= 0.0) & (volume > 0.0)
        state.film_volume0[unset] = volume[unset]
        bubble &= (volume > 0.0) & (state.film_volume0 > 0.0)
        return bubble, volume, sign

    def gas_pressure(self, volume0: np.ndarray, volume: np.ndarray) -> np.ndarray:
        """Physical form: inside pressure P = (P_atm + 4γ/R0)·V0/V (Pa)."""
        p = self.params
        r0 = np.cbrt(3.0 * volume0 / (4.0 * np.pi))
        p_in0 = p.atmospheric_pressure + 4.0 * self.gamma / np.maximum(r0, 1e-12)
        return p_in0 * volume0 / np.maximum(volume, 1e-300)


    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """Paper form: add gain · (P_cur/P0) · air to the air velocity of every live bubble particle."""
        p = self.params
        if p.form is not PressureForm.PAPER or not (state.film_state == np.uint8(FilmState.BUBBLE)).any():
            return
        bubble, volume, _ = self._bubbles_and_volumes(model, state)
        self.volumes[:] = volume
        if not bubble.any():
            return
        p_cur = np.where(bubble, p.p0 * state.film_volume0 / np.maximum(volume, 1e-300), 0.0)
        self.pressures[:] = p_cur
        scale = np.where(bubble, p.gain * p_cur / p.p0, 0.0)[model.film_of_vertex]
        mask = (scale > 0.0) & state.alive
        state.air_velocity[mask] += scale[mask, None] * state.air[mask]

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Physical form: add the Boyle pressure force on every live particle of a closed bubble."""
        p = self.params
        if p.form is PressureForm.PAPER or not (state.film_state == np.uint8(FilmState.BUBBLE)).any():
            return
        bubble, volume, sign = self._bubbles_and_volumes(model, state)
        self.volumes[:] = volume
        if not bubble.any():
            return
        v0 = state.film_volume0
        # the stiff Boyle term needs V and ∂V/∂x of this substep, not of the frame start
        vertex_area_vectors(state.x, model.triangles, model.vt_ptr, model.vt_tri, state.alive,
                            self._area_vec, self._area)
        p_in = np.where(bubble, self.gas_pressure(v0, volume), 0.0)
        self.pressures[:] = p_in
        delta_p = np.where(bubble, p_in - p.atmospheric_pressure, 0.0)
        pressure_forces(self._area_vec, model.film_of_vertex, state.alive, delta_p, sign, forces)

    def omega_sq_bound(self, model: Model, state: State) -> float:
        """Physical form: the Boyle volume stiffness; paper form adds none."""
        if self.params.form is PressureForm.PAPER or not (state.film_state == np.uint8(FilmState.BUBBLE)).any():
            return 0.0
        bubble, volume, _ = self._bubbles_and_volumes(model, state)
        if not bubble.any():
            return 0.0
        vertex_area_vectors(state.x, model.triangles, model.vt_ptr, model.vt_tri, state.alive,
                            self._area_vec, self._area)
        p_in = np.where(bubble, self.gas_pressure(state.film_volume0, volume), 0.0)
        p_over_v = np.where(bubble, p_in / np.maximum(volume, 1e-300), 0.0)
        abs_dp = np.abs(np.where(bubble, p_in - self.params.atmospheric_pressure, 0.0))
        return float(pressure_stiffness(self._area_vec, self._area, model.mass, model.ring_ptr, model.film_of_vertex,
                                        state.alive, bubble, p_over_v, abs_dp))

    def damping_rate(self, model: Model, state: State) -> float:
        return 0.0


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> AirPressureEffect:
    """Build the air pressure effect from scene parameters (see Params) and the shared physics (γ)."""
    prm, physics = effect_params(Params, "air_pressure", params, physics)
    return AirPressureEffect(prm, model, physics)
