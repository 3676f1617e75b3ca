"""Scene YAML loading and validation (unknown keys, Table 2 ranges, effect names)."""
from __future__ import annotations

import copy

import pytest
import yaml

from bubble_ros.core.errors import FilmError
from bubble_ros.core.scene import (
    SCENES_DIR,
    InputSource,
    IntegratorKind,
    available_scenes,
    load_scene,
    scene_from_mapping,
)
from bubble_ros.core.tools import ToolKind

TABLE1 = {"fig10a": 9452, "fig10b": 9088, "fig10c": 9868, "fig10d": 9252, "fig10e": 16020, "fig10f": 13882,
          "fig11a": 13056, "fig11b": 25650, "fig12a": 10026, "fig12b": 11328}


def _default() -> dict:
    return yaml.safe_load((SCENES_DIR / "default.yaml").read_text())


def test_every_paper_figure_has_a_scene_with_table1_counts():
    names = set(available_scenes())
    assert {"default", "fig8", "fig9", *TABLE1} <= names
    for name, count in TABLE1.items():
        scene = load_scene(name)
        assert scene.tool.particles == count and scene.frame_dt == 0.02   # exact: parsed from the YAML
    assert load_scene("fig11b").tool.kind is ToolKind.SINGLE_RING
    assert load_scene("fig10b").input.source is InputSource.ONE_HAND_CIRCLE


def test_default_scene_is_typed_and_keeps_effect_order(tmp_path):
    scene = load_scene("default")
    assert scene.tool.kind is ToolKind.TWO_WAND and 2000 <= scene.tool.particles <= 4000
    assert scene.integrator.method is IntegratorKind.SEMI_IMPLICIT
    assert list(scene.effects) == list(_default()["effects"])
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(_default()))
    assert load_scene(path).effects == scene.effects and load_scene(str(path)).path == path


def test_pressure_only_and_transfer_scenes_differ_in_the_air_model():
    a, b = load_scene("fig12a").effects, load_scene("fig12b").effects
    assert "air_transfer" not in a and "air_pressure" in a
    assert "air_transfer" in b


@pytest.mark.parametrize("path, value, needle", [
    (("effects", "surface_tension", "w_E"), 14.0, r"w_E = 14\.0 is outside the allowed range \[12, 13\]"),
    (("effects", "surface_tension", "w_e"), 0.01, r"w_e .*\[0\.02, 0\.05\]"),
    (("effects", "air_transfer", "lambda_air"), 0.9, r"lambda_air .*\[0\.5, 0\.7\]"),
    (("effects", "bursting", "lambda_thi"), 10.0, r"lambda_thi .*\[20, 50\]"),
    (("effects", "drainage", "sticky"), 31.0, r"sticky .*\[20, 30\]"),
    (("effects", "collisions", "lambda_col"), 2.5, r"lambda_col .*\[1\.5, 2\]"),
    (("frame_dt",), 0.01, r"frame_dt .*0\.02"),
    (("tool", "particles"), 10, r"tool\.particles = 10 is outside the allowed range \[50, 400000\]"),
    (("tool", "kind"), "three_wand", r"tool\.kind .*two_wand, single_ring"),
    (("tool", "colour"), "red", r"tool: unknown key 'colour'"),
    (("tool", "left0"), [0.0, 1.0], r"tool\.left0 must be a list of 3 numbers"),
    (("integrator", "method"), "rk4", r"integrator\.method .*semi_implicit, implicit"),
    (("integrator", "safety"), 2.0, r"integrator\.safety .*\[0\.01, 1\]"),
    (("input", "source"), "dance", r"input\.source .*straight"),
    (("wobble",), 1, r"unknown key 'wobble'"),
    (("effects", "levitation"), {}, r"unknown effect 'levitation'"),
    (("effects", "gravity"), 3, r"effects\.gravity must be a mapping"),
])
def test_bad_values_name_the_key_and_its_range(path, value, needle):
    data = copy.deepcopy(_default())
    data.setdefault("effects", {}).setdefault("collisions", {})
    node = data
    for key in path[:-1]:
        node = node.setdefault(key, {})
    node[path[-1]] = value
    with pytest.raises(FilmError, match=needle):
        scene_from_mapping(data)


def test_bag_source_needs_a_bag_and_missing_scene_lists_shipped_ones():
    data = _default()
    data["input"] = {"source": "bag"}
    with pytest.raises(FilmError, match="input.bag"):
        scene_from_mapping(data)
    data["input"] = {"source": "bag", "bag": "bags/straight"}
    assert scene_from_mapping(data).input.bag == "bags/straight"
    with pytest.raises(FilmError, match="shipped scenes: .*default"):
        load_scene("no_such_scene")


def test_loading_imports_only_the_listed_effects_modules():
    """Loading builds each listed effect's typed Params, so it imports exactly those modules (and base)."""
    import subprocess
    import sys
    code = ("import sys; from bubble_ros.core.scene import scene_from_mapping; "
            "s = scene_from_mapping({'effects': {'gravity': {}, 'bursting': {}}}); "
            "print(sorted(m.rsplit('.', 1)[1] for m in sys.modules if m.startswith('bubble_ros.core.effects.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['base', 'bursting', 'gravity']"
