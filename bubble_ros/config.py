"""Typed configs from plain mappings (a ROS params file, a node's declared parameters, a test).

A config is a dataclass whose __post_init__ validates; this module only converts types: enum fields
take their value strings, tuple fields take lists, nested dataclasses take nested mappings.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import yaml

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")   # a config is a dataclass


class ConfigError(ValueError):
    """A config mapping names an unknown field or gives a value of the wrong kind."""


def build_config(config_type: type[T], values: Mapping[str, Any]) -> T:
    """Construct `config_type` from a (possibly nested) mapping of field names to plain values."""
    defaults = config_type()
    known = {f.name for f in dataclasses.fields(config_type) if f.init}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"{config_type.__name__} has no field(s) {', '.join(unknown)}; "
                          f"known: {', '.join(sorted(known))}")
    kwargs: dict[str, Any] = {}
    for name, raw in values.items():
        default = getattr(defaults, name)
        if isinstance(default, Enum):
            enum_type = type(default)
            try:
                kwargs[name] = raw if isinstance(raw, enum_type) else enum_type(raw)
            except ValueError as exc:
                raise ConfigError(f"{name} = {raw!r}; use one of {', '.join(str(m.value) for m in enum_type)}") from exc
        elif dataclasses.is_dataclass(default) and not isinstance(default, type) and isinstance(raw, Mapping):
            kwargs[name] = build_config(type(default), raw)
        elif isinstance(default, tuple) or (default is None and isinstance(raw, (list, tuple))):
            kwargs[name] = tuple(float(x) for x in raw)
        elif isinstance(default, float) and isinstance(raw, int) and not isinstance(raw, bool):
            kwargs[name] = float(raw)
        else:
            kwargs[name] = raw
    return config_type(**kwargs)


def flatten(config: Any, prefix: str = "") -> dict[str, Any]:
    """A config as flat `a.b` names -> plain values (enums as value strings, tuples as lists)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        name = prefix + f.name
        if dataclasses.is_dataclass(value):
            out.update(flatten(value, name + "."))
        elif isinstance(value, Enum):
            out[name] = value.value
        elif isinstance(value, tuple):
            out[name] = [float(x) for x in value]
        else:
            out[name] = value
    return out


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
