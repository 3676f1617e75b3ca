"""Gravity (external force of paper Eq. 2): f_i += m_i g on every free particle, g from the scene's physics."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.model import Control, Model, State
from bubble_ros.core.params import Physics, effect_params


@dataclass(frozen=True)
class Params:
    """No parameters of its own: the acceleration is physics.g."""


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

    def __init__(self, params: Params, physics: Physics | None = None) -> None:
        self.params = params
        self.g = np.array((physics or Physics()).g, dtype=np.float64)

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """m g into the frame's constant forces (every substep carries them)."""
        gravity_forces(model.mass, model.inv_mass, self.g, forces)


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> Gravity:
    """Gravity of the shared physics (physics.g)."""
    prm, physics = effect_params(Params, "gravity", params, physics)
    return Gravity(prm, physics)
