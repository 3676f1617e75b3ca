"""Gravity (external force of paper Eq. 2): f_i += m_i g on every free particle."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.model import Control, Model, State
from bubble_ros.core.params import from_mapping, ranged


@dataclass(frozen=True)
class Params:
    """Gravitational acceleration vector, m/s^2 (world z up)."""

    g: tuple[float, float, float] = ranged((0.0, 0.0, -9.81), -100.0, 100.0)


@njit(cache=True)
def gravity_forces(mass: np.ndarray, inv_mass: np.ndarray, g: np.ndarray, f: np.ndarray) -> None:
    """f_i += m_i g for particles with inv_mass > 0 (kinematic ones are skipped)."""
    for i in range(mass.shape[0]):
        if inv_mass[i] > 0.0:
            f[i, 0] += mass[i] * g[0]
            f[i, 1] += mass[i] * g[1]
            f[i, 2] += mass[i] * g[2]


class Gravity(EffectBase):
    """Uniform gravity, a frame-constant force; adds no stiffness and no damping to the step bound."""

    name = "gravity"
    per_substep = False

    def __init__(self, params: Params) -> None:
        self.params = params
        self.g = np.array(params.g, dtype=np.float64)

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """m g into the frame's constant forces (every substep carries them)."""
        gravity_forces(model.mass, model.inv_mass, self.g, forces)


def build(params: Mapping[str, Any], model: Model) -> Gravity:
    """Gravity from its scene parameters (`g`)."""
    return Gravity(from_mapping(Params, params, "effects.gravity"))
