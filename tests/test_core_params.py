"""The one parameter schema (core/params.py) and the scene's shared physics section."""
from __future__ import annotations

import dataclasses
import tokenize
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np
import pytest
import yaml

from bubble_ros.apps.installation_config import InstallationError, RestartPolicy
from bubble_ros.core.effects import air_inflow, air_pressure, bursting, collisions, drainage, gravity
from bubble_ros.core.effects.base import build_effect
from bubble_ros.core.errors import FilmError
from bubble_ros.core.params import Physics, check_fields, check_range, from_mapping, parse_enum, ranged
from bubble_ros.core.scene import available_scenes, load_scene, scene_from_mapping
from bubble_ros.input.errors import InputError
from film_mesh_builders import grid_film, make_model

REPO = Path(__file__).resolve().parents[1]


class _Colour(Enum):
    DARK_RED = "dark-red"
    BLUE = "blue"


@dataclass(frozen=True)
class _Demo:
    colour: _Colour = ranged(_Colour.BLUE, description="a colour")
    count: int = ranged(3, 1, 10, "a count")
    width: float = ranged(0.5, 0.0, 1.0, "a width", lo_open=True)
    on: bool = ranged(True, description="a switch")

    def __post_init__(self) -> None:
        check_fields(self, "demo", InputError)


@pytest.mark.parametrize("text", ["dark-red", "DARK-RED", "dark_red", "Dark_Red", _Colour.DARK_RED])
def test_one_enum_rule_value_or_name_case_insensitive(text):
    assert parse_enum("demo.colour", text, _Colour) is _Colour.DARK_RED
    assert parse_enum("x.restart", "ON_FAILURE", RestartPolicy, InstallationError) is RestartPolicy.ON_FAILURE


def test_an_unknown_enum_value_names_the_key_and_lists_the_values_in_the_callers_error_type():
    with pytest.raises(InputError, match=r"demo\.colour = 'green' is not one of: dark-red, blue"):
        from_mapping(_Demo, {"colour": "green"}, "demo", InputError)
    with pytest.raises(InstallationError, match="nodes.x.restart"):
        parse_enum("nodes.x.restart", "sometimes", RestartPolicy, InstallationError)


def test_one_validator_names_the_path_the_value_and_the_range():
    with pytest.raises(FilmError, match=r"^a\.b = 2\.0 is outside the allowed range \[0, 1\]$"):
        check_range("a.b", 2.0, 0.0, 1.0)
    with pytest.raises(FilmError, match=r"a\.b = 0\.0 is outside the allowed range \(0, 1\]"):
        check_range("a.b", 0.0, 0.0, 1.0, lo_open=True)
    with pytest.raises(FilmError, match=r"a\.b = nan must be a finite number in \[-inf, 1\]"):
        check_range("a.b", float("nan"), None, 1.0)
    with pytest.raises(FilmError, match="must be a finite number"):
        check_range("a.b", True, 0.0, 1.0)
    check_range("a.b", 1.0, 0.0, 1.0)          # inclusive
    with pytest.raises(InputError, match=r"demo\.count = 11"):
        _Demo(count=11)
    with pytest.raises(InputError, match=r"demo\.width = 0\.0 .*\(0, 1\]"):
        _Demo(width=0.0)
    with pytest.raises(InputError, match="demo.colour .* must be a _Colour"):
        _Demo(colour="blue")                    # type: ignore[arg-type]
    with pytest.raises(InputError, match="demo.on must be true or false"):
        _Demo(on=1)                             # type: ignore[arg-type]
    assert from_mapping(_Demo, {"colour": "dark-red", "count": 4}, "demo", InputError) == _Demo(_Colour.DARK_RED, 4)


def test_the_shipped_scenes_state_each_shared_constant_once():
    for name in available_scenes():
        scene = load_scene(name)
        assert scene.deprecated_keys == ()
        assert scene.physics.w_e is not None and scene.tool.physics is scene.physics
        assert scene.physics == Physics(w_e=scene.physics.w_e)   # the other constants: their one default


def _scene(**sections):
    return scene_from_mapping({"name": "t", "effects": {"gravity": {}, "air_drag": {}}, **sections})


def test_old_keys_of_a_shared_constant_move_onto_physics_and_are_counted():
    scene = _scene(tool={"floor_z": 0.2, "wire_height": 0.5, "w_e": 0.04},
                   effects={"bursting": {"gamma": 0.05, "ground_z": 0.2}, "gravity": {"g": [0.0, 0.0, -9.0]},
                            "air_drag": {}, "air_inflow": {"h_wire": 0.5, "area_wm": 0.3}})
    assert scene.physics == Physics(g=(0.0, 0.0, -9.0), floor_z=0.2, gamma=0.05, h_wire=0.5, w_e=0.04)
    assert set(scene.deprecated_keys) == {"tool.floor_z", "tool.wire_height", "tool.w_e", "effects.bursting.gamma",
                                          "effects.bursting.ground_z", "effects.gravity.g", "effects.air_inflow.h_wire"}
    assert scene.effects["bursting"] == bursting.Params() and scene.effects["air_inflow"] == air_inflow.Params(0.3)
    assert scene.tool.physics is scene.physics


def test_two_values_of_one_constant_are_an_error_naming_both_keys():
    with pytest.raises(FilmError, match=r"effects\.collisions\.ground_z = 0\.5 contradicts tool\.floor_z = 0\.2"):
        _scene(tool={"floor_z": 0.2}, effects={"collisions": {"ground_z": 0.5}})
    with pytest.raises(FilmError, match=r"tool\.wire_height = 0\.4 contradicts physics\.h_wire = 0\.6"):
        _scene(physics={"h_wire": 0.6}, tool={"wire_height": 0.4})
    with pytest.raises(FilmError, match=r"physics\.gamma = 0\.2 .*\[0\.01, 0\.08\]"):
        _scene(physics={"gamma": 0.2})
    with pytest.raises(FilmError, match="tool: unknown key 'physics'"):
        _scene(tool={"physics": {"floor_z": 1.0}})


def test_every_effect_takes_the_shared_constants_from_physics():
    model = make_model(*grid_film(4))
    physics = Physics(g=(0.0, 0.0, -3.0), floor_z=0.7, gamma=0.05, h_wire=0.9)
    assert np.array_equal(build_effect("gravity", {}, model, physics).g, [0.0, 0.0, -3.0])
    assert np.array_equal(drainage.build({}, model, physics).g, [0.0, 0.0, -3.0])
    assert collisions.build({}, model, physics).ground_z == 0.7
    burst = bursting.build({}, model, physics)
    assert burst.gamma == 0.05 and burst.droplet_params.ground_z == 0.7 and burst.droplet_params.g == physics.g
    assert air_inflow.build({}, model, physics).h_wire == 0.9
    assert gravity.build({}, model).g[2] == Physics().g[2] == -9.81      # exact: the one default literal


def test_grep_finds_each_shared_default_defined_once():
    """The defaults of g and γ live in core/params.py Physics only; no module hard-codes them again."""
    def numbers(path: Path) -> set[str]:
        with path.open("rb") as f:
            return {t.string for t in tokenize.tokenize(f.readline) if t.type == tokenize.NUMBER}

    code = [p for p in (REPO / "bubble_ros").rglob("*.py") if p.name != "params.py"]
    assert [str(p) for p in code if "9.81" in numbers(p)] == []     # code only: prose may quote the value
    assert "9.81" in numbers(REPO / "bubble_ros" / "core" / "params.py")
    for section in ("tool", "bursting", "collisions", "air_inflow", "air_transfer", "air_pressure", "area_tension",
                    "surface_tension", "gravity"):
        module = {"tool": "bubble_ros.core.tools"}.get(section, f"bubble_ros.core.effects.{section}")
        params = __import__(module, fromlist=["x"])
        cls = params.ToolParams if section == "tool" else params.Params
        own = set(cls.__dataclass_fields__) - {"physics"}
        assert not own & {"g", "floor_z", "ground_z", "gamma", "h_wire", "wire_height", "w_e"}, section


def test_load_scene_builds_each_effects_typed_params_and_writes_them_back():
    scene = load_scene("fig12a")
    pressure = scene.effects["air_pressure"]
    assert isinstance(pressure, air_pressure.Params) and pressure.form is air_pressure.PressureForm.PHYSICAL
    again = scene_from_mapping(yaml.safe_load(dataclasses.replace(scene, path=None).to_yaml()))
    assert again.effects == scene.effects and again.physics == scene.physics
    with pytest.raises(FilmError, match=r"effects\.collisions: unknown key 'radius'"):
        _scene(effects={"collisions": {"radius": 1.0}})
    with pytest.raises(FilmError, match=r"effects\.drainage\.law = 'fast' is not one of: paper, lubrication"):
        _scene(effects={"drainage": {"law": "fast"}})
