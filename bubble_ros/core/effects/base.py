"""The one interface every physical effect implements, and the lazy registry of effect modules.

A scene lists effects by name; only those modules are imported and built, so an effect that is off
allocates nothing and costs no time.
"""
from __future__ import annotations

import importlib
from typing import Any, Mapping, Protocol

import numpy as np

from bubble_ros.core.model import Control, Model, State

# Effect name (as written in scene YAML) -> module under bubble_ros.core.effects.
EFFECT_MODULES: dict[str, str] = {
    "surface_tension": "surface_tension",    # paper Eq. 3-4 springs with Marangoni/Gibbs E_i + spring damping
    "area_tension": "area_tension",          # physically based -2*gamma*grad(Area), cotangent form
    "gravity": "gravity",
    "air_drag": "air_drag",
    "air_inflow": "air_inflow",              # paper Eq. 5-6, 9
    "air_transfer": "air_transfer",          # paper Algorithm 2, Eq. 7-8
    "air_pressure": "air_pressure",          # paper Eq. 10-11, Boyle
    "drainage": "drainage",                  # paper Eq. 14-15
    "bursting": "bursting",                  # paper Algorithm 3
    "collisions": "collisions",
}


class Effect(Protocol):
    """A physical effect: accumulates forces, and reports what it adds to the stability bound."""

    name: str

    def rebuild(self, model: Model) -> None:
        """Re-derive any per-topology workspace after the topology generation changed."""

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Add this effect's force (N,3, newtons) into `forces` for a substep of length h."""

    def omega_sq_bound(self, model: Model, state: State) -> float:
        """Upper bound of the squared angular frequency this effect's stiffness adds (rad^2/s^2)."""

    def damping_rate(self, model: Model, state: State) -> float:
        """Largest linear damping rate c (1/s) this effect adds, for h^2 w^2 + 2 h c < 4."""


def build_effect(name: str, params: Mapping[str, Any], model: Model) -> Effect:
    """Import the named effect module and build it with its parameters (module.build(params, model))."""
    from bubble_ros.core.errors import FilmError

    if name not in EFFECT_MODULES:
        raise FilmError(f"unknown effect {name!r}; known: {', '.join(sorted(EFFECT_MODULES))}")
    module = importlib.import_module(f"bubble_ros.core.effects.{EFFECT_MODULES[name]}")
    return module.build(dict(params), model)
