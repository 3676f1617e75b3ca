"""Linear air drag towards a wind velocity: f_i += -rate m_i (v_i - wind) on every free particle.

A film is so light that air dominates its motion: rate = g / terminal speed (about 25 1/s for a
giant bubble falling at 0.4 m/s). The rate enters the step bound as a linear damping c.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numba import njit

from bubble_ros.core.model import Control, Model, State
from bubble_ros.core.params import from_mapping, ranged


@dataclass(frozen=True)
class Params:
    """Drag rate (1/s) and the still-air/wind velocity (m/s)."""

    rate: float = ranged(5.0, 0.0, 1000.0)
    wind: tuple[float, float, float] = ranged((0.0, 0.0, 0.0), -50.0, 50.0)


@njit(cache=True)
def drag_forces(v: np.ndarray, mass: np.ndarray, inv_mass: np.ndarray, rate: float, wind: np.ndarray,
                f: np.ndarray) -> None:
    """f_i += -rate m_i (v_i - wind) for particles with inv_mass > 0."""
    for i in range(v.shape[0]):
        if inv_mass[i] > 0.0:
            c = rate * mass[i]
            f[i, 0] -= c * (v[i, 0] - wind[0])
            f[i, 1] -= c * (v[i, 1] - wind[1])
            f[i, 2] -= c * (v[i, 2] - wind[2])


class AirDrag:
    """Linear drag; its damping rate is `rate`."""

    name = "air_drag"

    def __init__(self, params: Params) -> None:
        self.params = params
        self.wind = np.array(params.wind, dtype=np.float64)

    def rebuild(self, model: Model) -> None:
        """Nothing depends on topology."""

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        drag_forces(state.v, model.mass, model.inv_mass, self.params.rate, self.wind, forces)

    def omega_sq_bound(self, model: Model, state: State) -> float:
        return 0.0

    def damping_rate(self, model: Model, state: State) -> float:
        return float(self.params.rate)


def build(params: Mapping[str, Any], model: Model) -> AirDrag:
    """Air drag from its scene parameters (`rate`, `wind`)."""
    return AirDrag(from_mapping(Params, params, "effects.air_drag"))
