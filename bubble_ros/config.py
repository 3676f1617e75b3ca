"""Typed configs from plain mappings (a ROS params file, a node's declared parameters, a test).

A config is a dataclass of the one parameter schema (core/params.py: `ranged` fields, `check_fields` in
__post_init__); `build_config` is `from_mapping` with ConfigError: enum fields take their values
(params.parse_enum), tuple fields take lists, nested dataclasses take nested mappings.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import yaml

from bubble_ros.core.params import from_mapping, to_mapping
from bubble_ros.input.errors import InputError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")   # a config is a dataclass


class ConfigError(InputError):
    """A config mapping names an unknown field or gives a value of the wrong kind or range (the configs built
    here are the input subsystem's, so it is an InputError)."""


def build_config(config_type: type[T], values: Mapping[str, Any]) -> T:
    """Construct `config_type` from a (possibly nested) mapping of field names to plain values."""
    return from_mapping(config_type, values, "", ConfigError)


def flatten(config: Any, prefix: str = "") -> dict[str, Any]:
    """A config as flat `a.b` names -> plain values (enums as value strings, tuples as lists)."""
    return flatten_mapping(to_mapping(config), prefix)


def flatten_mapping(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings as flat `a.b` names -> values, as ROS names them (`bodies: {timeout_s: 1}` ->
    `bodies.timeout_s`); the inverse of nest."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            out.update(flatten_mapping(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """`a.b: v` names -> nested mappings {a: {b: v}}."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def read_ros_params(path: str | Path, node_name: str) -> dict[str, Any]:
    """The `ros__parameters` of `node_name` in a ROS 2 params YAML file (nested as written)."""
    data = yaml.safe_load(Path(path).read_text()) or {}
    for key in (node_name, f"/{node_name}", "/**"):
        if key in data:
            return dict(data[key].get("ros__parameters", {}))
    return {}
