"""The one interface every physical effect implements, and the lazy registry of effect modules.

A scene lists effects by name; only those modules are imported and built, so an effect that is off
allocates nothing and costs no time. Each effect runs at one of two rates (multi-rate stepping):
- `frame(model, state, control, forces, dt)` once per frame before the substeps: slowly changing work (air,
  drainage, the bursting front, the collision broad phase) and frame-constant forces (gravity) added to
  `forces`, which every substep of that frame then carries;
- `apply(model, state, control, forces, h)` in every substep, only for effects with `per_substep` True: the
  stiff forces that set the step bound (springs, area tension, contacts, Boyle pressure).
"""
from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from bubble_ros.core.integrate import SpringJacobian, SubstepRun
from bubble_ros.core.model import Control, Model, Relaxation, State
from bubble_ros.core.params import Physics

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
    """A physical effect: per-frame and per-substep work, and what it adds to the stability bound."""

    name: str
    per_substep: bool          # False: `apply` is never called (all its work is in `frame`)

    def rebuild(self, model: Model) -> None:
        """Re-derive any per-topology workspace after the topology generation changed."""

    def remap(self, old_to_new: np.ndarray) -> None:
        """Carry per-particle caches (a solver's warm start) through the coming compaction (old index -> new,
        -1 dropped). Evolving data is State's, re-indexed by State.remapped, never by an effect."""

    def link(self, effects: Mapping[str, Effect]) -> None:
        """Connect to the other effects once all are built (none of the shipped ones does: data goes via State)."""

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """Once per frame before the substeps; add frame-constant forces (N,3, newtons) into `forces`."""

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Add this effect's force (N,3, newtons) into `forces` for a substep of length h."""

    def jacobian(self, model: Model, state: State) -> SpringJacobian | None:
        """The spring Jacobian the implicit integrator needs of a spring-like effect, or None."""

    def relaxation(self) -> Relaxation | None:
        """The exact velocity relaxation this frame asks the integrator for (air drag), or None."""

    def run_substeps(self, model: Model, state: State, run: SubstepRun) -> bool:
        """Run all of the frame's semi-implicit substeps itself (its force + run.frame_forces, the relaxation, the
        glide) when it is the only per-substep effect, with the same bits as advance_frame's loop; False: not
        offered, advance_frame loops over `apply`."""

    def idle(self, state: State, dt: float) -> None:
        """Advance what lives on without film particles (droplets) over dt; called instead of `frame`."""

    def finish_films(self, model: Model, state: State, films: np.ndarray) -> None:
        """These films are past their burst deadline and end now (bursting turns what is left into droplets)."""

    def omega_sq_bound(self, model: Model, state: State) -> float:
        """Upper bound of the squared angular frequency this effect's stiffness adds (rad^2/s^2)."""

    def damping_rate(self, model: Model, state: State) -> float:
        """Largest linear damping rate c (1/s) this effect adds, for h^2 w^2 + 2 h c < 4."""

    def film_bounds(self, model: Model, state: State) -> tuple[np.ndarray, np.ndarray] | None:
        """(ω², damping rate) per film of this effect alone, when it couples no two films, so each film can take
        its own substeps (`run_substeps` parts); None: one bound for all films."""

    def omega_sq_rows(self, model: Model, state: State) -> np.ndarray | None:
        """Per-particle rows of this effect's step bound (rad^2/s^2) for this model and state, to find the
        particles that set it (pinch-off merges the outliers); None: no per-particle rows."""


class EffectBase:
    """Defaults for the optional parts of the protocol: a per-substep force with no per-frame work."""

    name = "effect"
    per_substep = True

    def rebuild(self, model: Model) -> None:
        """Nothing depends on topology."""

    def remap(self, old_to_new: np.ndarray) -> None:
        """No per-particle cache of its own."""

    def link(self, effects: Mapping[str, Effect]) -> None:
        """Needs no other effect."""

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """No per-frame work."""

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """No per-substep force."""

    def jacobian(self, model: Model, state: State) -> SpringJacobian | None:
        return None

    def relaxation(self) -> Relaxation | None:
        return None

    def run_substeps(self, model: Model, state: State, run: SubstepRun) -> bool:
        return False

    def idle(self, state: State, dt: float) -> None:
        """Nothing outlives the film."""

    def finish_films(self, model: Model, state: State, films: np.ndarray) -> None:
        """Nothing of its own to finish."""

    def omega_sq_bound(self, model: Model, state: State) -> float:
        return 0.0

    def damping_rate(self, model: Model, state: State) -> float:
        return 0.0

    def film_bounds(self, model: Model, state: State) -> tuple[np.ndarray, np.ndarray] | None:
        return None

    def omega_sq_rows(self, model: Model, state: State) -> np.ndarray | None:
        return None


def effect_module(name: str) -> Any:
    """The module of the named effect (imported on first use; FilmError for an unknown name)."""
    from bubble_ros.core.errors import FilmError

    if name not in EFFECT_MODULES:
        raise FilmError(f"unknown effect {name!r}; known: {', '.join(sorted(EFFECT_MODULES))}")
    return importlib.import_module(f"bubble_ros.core.effects.{EFFECT_MODULES[name]}")


def build_effect(name: str, params: Any, model: Model, physics: Physics | None = None) -> Effect:
    """Build the named effect from its typed Params (as Scene.effects holds them) or a mapping of them, with the
    scene's shared physics (module.build(params, model, physics); None: the Physics defaults)."""
    return effect_module(name).build(dict(params) if isinstance(params, Mapping) else params, model, physics)
