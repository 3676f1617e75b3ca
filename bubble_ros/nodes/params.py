"""Declare a node's parameters once, with descriptions and ranges, and validate them on start.

A wrong value stops the node with a message naming the parameter and the allowed range; the node's
typed config is then built from the validated values only.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node


class ParameterError(Exception):
    """A node parameter has a wrong type or value (the message names it and the allowed range)."""


@dataclass(frozen=True)
class Param:
    """One parameter: name, default (its type fixes the parameter type), description and bounds."""

    name: str
    default: Any
    description: str
    low: float | int | None = None
    high: float | int | None = None
    choices: Sequence[str] | None = None

    def allowed(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(self.choices)
        if self.low is not None or self.high is not None:
            return f"[{self.low if self.low is not None else '-inf'}, {self.high if self.high is not None else 'inf'}]"
        return f"a {type(self.default).__name__}"

    def check(self, value: Any) -> Any:
        kind = type(self.default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ParameterError(f"parameter '{self.name}' = {value!r} has type {type(value).__name__}; "
                                 f"expected {kind.__name__} ({self.allowed()})")
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"parameter '{self.name}' = {value!r} is not allowed; use {self.allowed()}")
        if self.low is not None and value < self.low or self.high is not None and value > self.high:
            raise ParameterError(f"parameter '{self.name}' = {value!r} is out of range; allowed {self.allowed()}")
        return value

    def descriptor(self) -> ParameterDescriptor:
        text = f"{self.description} Allowed: {self.allowed()}."
        desc = ParameterDescriptor(description=text)
        if isinstance(self.default, float) and self.low is not None and self.high is not None:
            desc.floating_point_range = [FloatingPointRange(from_value=float(self.low), to_value=float(self.high))]
        elif isinstance(self.default, int) and not isinstance(self.default, bool) \
                and self.low is not None and self.high is not None:
            desc.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
        return desc


def declare(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare every parameter on `node` and return the validated values by name."""
    values: dict[str, Any] = {}
    for p in params:
        try:
            raw = node.declare_parameter(p.name, p.default, p.descriptor()).value
        except Exception as exc:  # rclpy rejects out-of-range/ill-typed overrides itself
            raise ParameterError(f"parameter '{p.name}': {exc}; allowed {p.allowed()}") from exc
        values[p.name] = p.check(raw)
    return values


def declare_config(node: Node, config_type: type, error_types: tuple[type[Exception], ...] = (ValueError,),
                   prefix: str = "") -> Any:
    """Declare one parameter per field of a typed config dataclass and build it from their values.

    The dataclass stays the single definition (defaults, types, validation in __post_init__): enum
    fields become strings of the enum's values, tuples become number arrays, nested dataclasses become
    `name.field` parameters. A validation error of the config is re-raised as ParameterError.
    """
    from bubble_ros.config import ConfigError, build_config, flatten, nest

    values: dict[str, Any] = {}
    for name, default in flatten(config_type()).items():
        values[name] = node.declare_parameter(prefix + name, default).value
    try:
        return build_config(config_type, nest(values))
    except (ConfigError, *error_types) as exc:
        raise ParameterError(f"{prefix}{exc}") from exc
