"""Scene YAML → typed, validated Scene: shared physics, tool, input, frame step, integrator and the ordered effects.

The shared physical constants (g, floor height, γ, H_wire, w_e: core/params.py Physics) are one `physics:`
section that the tool, every effect and the droplets receive. An old key that repeated one of them in
`tool:` or an effect (tool.floor_z, tool.wire_height, tool.w_e, bursting/collisions.ground_z, *.gamma,
air_*.h_wire, surface_tension.w_e, gravity.g; params.PHYSICS_ALIASES) is mapped onto `physics` and counted
in Scene.deprecated_keys; two different values for one constant are a FilmError naming both keys.

A name resolves to `config/scenes/<name>.yaml` next to the package. `Scene.effects` holds each listed
effect's typed Params (its module's `Params`, validated here); only the listed effects' modules are
imported, so loading a scene never pulls in an effect it does not list.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import yaml

from bubble_ros.core.effects.base import EFFECT_MODULES, effect_module
from bubble_ros.core.errors import FilmError
from bubble_ros.core.params import (
    PAPER_FRAME_DT,
    Physics,
    check_table2,
    from_mapping,
    physics_from_aliases,
    ranged,
    to_mapping,
)
from bubble_ros.core.plausibility import GuardParams
from bubble_ros.core.tools import ToolKind, ToolParams
from bubble_ros.paths import data_path

SCENES_DIR = data_path("config", "scenes")
SCENE_KEYS = ("name", "description", "figure", "physics", "tool", "input", "frame_dt", "integrator", "guard",
              "effects")
# effects that only set the air's velocity: without air_drag nothing would move the film with it
AIR_SOURCES = ("air_inflow", "air_transfer")


class InputSource(Enum):
    """Where the wand motion comes from: a synthetic gesture (input.synthetic.Gesture values) or a bag."""

    STRAIGHT = "straight"
    ONE_HAND_CIRCLE = "one_hand_circle"
    BOTH_CIRCLE = "both_circle"
    TWISTED_REDIRECTIONS = "twisted_redirections"
    UP_DOWN = "up_down"
    LIFT_FROM_BOTTOM = "lift_from_bottom"
    SINGLE_WAND_LIFT = "single_wand_lift"
    BLOW_AND_CLOSE = "blow_and_close"
    BAG = "bag"


class IntegratorKind(Enum):
    """Time integrator of the film step."""

    SEMI_IMPLICIT = "semi_implicit"   # paper Eq. 12-13 (integrate.symplectic_euler), substeps from the stability bound
    IMPLICIT = "implicit"             # integrate.implicit_euler: one Newton step + PCG per substep (springs' Jacobian)


@dataclass(frozen=True)
class InputSpec:
    """Input of a scene: gesture or bag, noise seed and duration."""

    source: InputSource = ranged(InputSource.STRAIGHT, description="A synthetic gesture (input.synthetic) or bag")
    seed: int = ranged(0, 0, 2**31 - 1, "Seed of the gesture's tracking noise")
    duration_s: float = ranged(12.0, 0.1, 3600.0, "How long the input runs, s")
    bag: str | None = ranged(None, description="The bag to play, exactly when source is bag")


@dataclass(frozen=True)
class IntegratorSpec:
    """Integrator and the stability-bound settings (substeps = substeps_for(frame_dt, ω², c, safety))."""

    method: IntegratorKind = ranged(IntegratorKind.SEMI_IMPLICIT, description="semi_implicit (stability-bounded "
                                                                             "substeps) or implicit")
    safety: float = ranged(0.5, 0.01, 1.0, "Fraction of the stability bound a substep uses")
    max_substeps: int = ranged(4096, 1, 1_000_000, "Most substeps in one frame")
    implicit_substeps: int = ranged(1, 1, 1000, "Substeps per frame with the implicit method")


@dataclass(frozen=True)
class Scene:
    """A validated scene; `effects` keeps the YAML order (name → the effect's typed Params, built with `physics`)."""

    name: str
    physics: Physics = field(default_factory=Physics)
    tool: ToolParams = field(default_factory=ToolParams)
    input: InputSpec = field(default_factory=InputSpec)
    frame_dt: float = PAPER_FRAME_DT
    integrator: IntegratorSpec = field(default_factory=IntegratorSpec)
    guard: GuardParams = field(default_factory=GuardParams)
    effects: Mapping[str, Any] = field(default_factory=dict)   # name -> the effect module's Params, in order
    description: str = ""
    figure: str | None = None
    path: Path | None = None
    deprecated_keys: tuple[str, ...] = ()    # old key paths mapped onto `physics` (see the module docstring)

    def to_yaml(self) -> str:
        """The scene as YAML text (its file's text when loaded from one), for the latched /bubble/scene topic."""
        if self.path is not None and self.path.is_file():
            return self.path.read_text()
        effects = {k: dict(v) if isinstance(v, Mapping) else to_mapping(v) for k, v in self.effects.items()}
        return yaml.safe_dump({"name": self.name, "description": self.description, "physics": to_mapping(self.physics),
                               "effects": effects}, sort_keys=False)


def available_scenes() -> list[str]:
    """Names of the shipped scenes."""
    return sorted(p.stem for p in SCENES_DIR.glob("*.yaml"))


def _resolve(path_or_name: str | Path) -> Path:
    s = str(path_or_name)
    if isinstance(path_or_name, Path) or s.endswith((".yaml", ".yml")) or "/" in s:
        path = Path(path_or_name)
    else:
        path = SCENES_DIR / f"{s}.yaml"
    if not path.is_file():
        raise FilmError(f"scene {s!r} not found (looked at {path}); shipped scenes: {', '.join(available_scenes())}")
    return path


def parse_effects(data: Any, physics: Physics | None = None, set_by: dict[str, str] | None = None,
                  deprecated: list[str] | None = None) -> tuple[dict[str, Any], Physics]:
    """The ordered `effects:` mapping as each effect's typed Params (known names, keys, types, ranges, Table 2;
    only the listed effects' modules are imported); old keys of a shared constant move onto the returned
    physics (appended to `deprecated`)."""
    physics = physics or Physics()
    if data is None:
        return {}, physics
    if not isinstance(data, Mapping):
        raise FilmError("effects must be a mapping of effect name -> params")
    out: dict[str, Any] = {}
    for name, params in data.items():
        if name not in EFFECT_MODULES:
            raise FilmError(f"effects: unknown effect {name!r}; allowed: {', '.join(sorted(EFFECT_MODULES))}")
        params = {} if params is None else params
        if not isinstance(params, Mapping):
            raise FilmError(f"effects.{name} must be a mapping of parameters, got {params!r}")
        check_table2(f"effects.{name}", params)
        rest, physics, used = physics_from_aliases(str(name), params, physics, f"effects.{name}", set_by)
        if deprecated is not None:
            deprecated += used
        out[str(name)] = from_mapping(_params_type(str(name)), rest, f"effects.{name}")
    sources = [n for n in AIR_SOURCES if n in out]
    if sources and "air_drag" not in out:
        raise FilmError(f"effects: {', '.join(sources)} set the air's velocity, which only air_drag turns into "
                        "film motion; add air_drag to the scene")
    return out, physics


def _params_type(name: str) -> type:
    """The Params dataclass of a listed effect (importing its module; a missing one is a FilmError)."""
    try:
        return effect_module(name).Params
    except ModuleNotFoundError as exc:
        raise FilmError(f"effects.{name}: its module is missing: {exc}") from None


def scene_physics(data: Mapping[str, Any]) -> tuple[Physics, dict[str, Any] | None, dict[str, Any],
                                                    tuple[str, ...]]:
    """The scene's physics (its section, then the old keys of tool and effects), the tool mapping and the
    effects without those keys, and the old key paths used."""
    section = data.get("physics")
    physics = from_mapping(Physics, section, "physics")
    set_by = {k: f"physics.{k}" for k in (section or {})}
    deprecated: list[str] = []
    tool = data.get("tool")
    if isinstance(tool, Mapping):
        tool, physics, used = physics_from_aliases("tool", tool, physics, "tool", set_by)
        deprecated += used
    effects, physics = parse_effects(data.get("effects"), physics, set_by, deprecated)
    return physics, tool, effects, tuple(deprecated)


def scene_from_mapping(data: Any, name: str = "scene", path: Path | None = None) -> Scene:
    """Scene from an already parsed YAML mapping."""
    if not isinstance(data, Mapping):
        raise FilmError(f"scene {name!r} must be a YAML mapping with keys: {', '.join(SCENE_KEYS)}")
    unknown = sorted(set(data) - set(SCENE_KEYS))
    if unknown:
        raise FilmError(f"scene {name!r}: unknown key {unknown[0]!r}; allowed keys: {', '.join(SCENE_KEYS)}")
    frame_dt = data.get("frame_dt", PAPER_FRAME_DT)
    if isinstance(frame_dt, bool) or not isinstance(frame_dt, (int, float)) or abs(frame_dt - PAPER_FRAME_DT) > 1e-12:
        raise FilmError(f"frame_dt = {frame_dt!r} must be the paper's h = {PAPER_FRAME_DT} s (Table 2), "
                        "range [0.02, 0.02]")
    physics, tool_data, effects, deprecated = scene_physics(data)
    tool = dataclasses.replace(from_mapping(ToolParams, tool_data, "tool"), physics=physics)
    if tool.kind is ToolKind.TWO_WAND and tool.reopen_distance <= tool.closing_distance:
        raise FilmError(f"tool.reopen_distance = {tool.reopen_distance} must exceed tool.closing_distance = "
                        f"{tool.closing_distance}")
    inp = from_mapping(InputSpec, data.get("input"), "input")
    if (inp.source is InputSource.BAG) != (inp.bag is not None):
        raise FilmError("input.bag must be given exactly when input.source is 'bag'")
    description = data.get("description", "")
    figure = data.get("figure")
    if not isinstance(description, str) or (figure is not None and not isinstance(figure, str)):
        raise FilmError("description and figure must be strings")
    return Scene(
        name=str(data.get("name", name)), physics=physics, tool=tool, input=inp, frame_dt=float(frame_dt),
        integrator=from_mapping(IntegratorSpec, data.get("integrator"), "integrator"),
        guard=from_mapping(GuardParams, data.get("guard"), "guard"),
        effects=effects, description=description, figure=figure, path=path, deprecated_keys=deprecated,
    )


def load_scene(path_or_name: str | Path) -> Scene:
    """Load and validate a scene by file path or shipped name (FilmError naming the bad key and its range)."""
    path = _resolve(path_or_name)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise FilmError(f"scene {path}: invalid YAML: {exc}") from None
    return scene_from_mapping(data, name=path.stem, path=path)
