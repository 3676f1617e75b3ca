"""The shipped params files are exactly the typed configs' fields (no stale or missing keys)."""
from __future__ import annotations

from bubble_ros.config import build_config, flatten, flatten_mapping, nest, read_ros_params
from bubble_ros.input.bodies import BodySelectorConfig
from bubble_ros.input.stabilizer import StabilizerConfig
from bubble_ros.paths import data_path

NODE_ONLY = {"frame_id", "hold_after_s", "hold_rate_hz", "diagnostics_period_s", "max_rate_hz", "input_timeout_s",
             "no_visitor_s", "camera_frame_id"}


def test_stabilizer_yaml_lists_every_config_field_with_its_default():
    values = flatten_mapping(read_ros_params(data_path("config", "stabilizer.yaml"), "stabilizer"))
    expected = flatten(StabilizerConfig())
    expected.update({f"bodies.{k}": v for k, v in flatten(BodySelectorConfig()).items()})
    got = {k: v for k, v in values.items() if k not in NODE_ONLY}
    assert set(got) == set(expected), f"missing {set(expected) - set(got)}, stale {set(got) - set(expected)}"
    for key, value in expected.items():
        assert got[key] == value, f"{key}: yaml {got[key]!r} != default {value!r}"


def test_stabilizer_yaml_builds_the_configs():
    values = read_ros_params(data_path("config", "stabilizer.yaml"), "stabilizer")
    bodies = values.pop("bodies")
    for key in NODE_ONLY:
        values.pop(key)
    assert build_config(StabilizerConfig, values) == StabilizerConfig()
    assert build_config(BodySelectorConfig, bodies) == BodySelectorConfig()
    assert nest(flatten(StabilizerConfig()))["one_euro"] == values["one_euro"]
