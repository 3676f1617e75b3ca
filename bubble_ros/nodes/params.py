"""Declare a node's parameters once, with descriptions and ranges, validate them on start, apply run-time changes.

Every parameter gets a ParameterDescriptor: its description, a FloatingPointRange/IntegerRange for a number,
the allowed values of a choice. A parameter the node only reads while starting is read-only, so
`ros2 param set` is refused with a reason (instead of succeeding and changing nothing). One marked
`runtime=True` is checked on set with the same rules (a wrong value is refused with the reason) and then
written into the dict `declare` returned, which the node reads on every use.
"""
from __future__ import annotations

import array
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

USE_SIM_TIME = "use_sim_time"   # declared by rclpy itself, applied by its TimeSource
_USE_SIM_TIME_TEXT = ("Stamp with /clock (simulated time, e.g. a bag played with --clock) instead of the system "
                      "clock. Can be changed at run time (applied by rclpy).")


class ParameterError(Exception):
    """A node parameter has a wrong type or value (the message names it and the allowed range)."""


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass(frozen=True)
class Param:
    """One parameter: name, default (its type fixes the parameter type), description, bounds or choices.

    `runtime=True`: the node reads it on every use, so a set is applied; otherwise the parameter is read-only.
    """

    name: str
    default: Any
    description: str
    low: float | int | None = None
    high: float | int | None = None
    choices: Sequence[str] | None = None
    runtime: bool = False

    def __post_init__(self) -> None:
        if not self.description:
            raise ValueError(f"parameter '{self.name}' needs a description (ros2 param describe shows it)")
        if _is_number(self.default) and (self.low is None or self.high is None):
            raise ValueError(f"parameter '{self.name}' is a number: give both low and high (its descriptor range)")

    def allowed(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(self.choices)
        if self.low is not None or self.high is not None:
            return f"[{self.low if self.low is not None else '-inf'}, {self.high if self.high is not None else 'inf'}]"
        if isinstance(self.default, list):
            item = type(self.default[0]).__name__ if self.default else "value"
            return f"a list of {item}"
        return f"a {type(self.default).__name__}"

    def check(self, value: Any) -> Any:
        """The value in the parameter's own type (int -> float, arrays -> list), or ParameterError."""
        if isinstance(self.default, list):
            return self._check_list(value)
        kind = type(self.default)
        if kind is float and _is_number(value):
            value = float(value)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ParameterError(f"parameter '{self.name}' = {value!r} has type {type(value).__name__}; "
                                 f"expected {kind.__name__} ({self.allowed()})")
        if kind is float and not math.isfinite(value):
            raise ParameterError(f"parameter '{self.name}' = {value!r} is not a finite number; "
                                 f"allowed {self.allowed()}")
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"parameter '{self.name}' = {value!r} is not allowed; use {self.allowed()}")
        if self.low is not None and value < self.low or self.high is not None and value > self.high:
            raise ParameterError(f"parameter '{self.name}' = {value!r} is out of range; allowed {self.allowed()}")
        return value

    def _check_list(self, value: Any) -> list:
        """A list parameter (ROS hands double arrays over as array.array): same item type as the default."""
        if not isinstance(value, (list, tuple, array.array)):
            raise ParameterError(f"parameter '{self.name}' = {value!r} is not a list ({self.allowed()})")
        items = list(value)
        kind = type(self.default[0]) if self.default else None
        if kind is float:
            items = [float(x) if _is_number(x) else x for x in items]
        for item in items:
            if kind is not None and (not isinstance(item, kind) or isinstance(item, bool) and kind is not bool):
                raise ParameterError(f"parameter '{self.name}' = {value!r}: item {item!r} is not a {kind.__name__}")
            if kind is float and not math.isfinite(item):
                raise ParameterError(f"parameter '{self.name}' = {value!r}: item {item!r} is not a finite number")
        return items

    def descriptor(self) -> ParameterDescriptor:
        bounded = self.choices is not None or self.low is not None or self.high is not None
        text = f"{self.description} Allowed: {self.allowed()}." if bounded else self.description
        if self.runtime:
            text += " Can be changed at run time."
        desc = ParameterDescriptor(description=text, read_only=not self.runtime)
        if self.choices is not None:
            desc.additional_constraints = "one of: " + ", ".join(self.choices)
        if isinstance(self.default, float) and self.low is not None and self.high is not None:
            desc.floating_point_range = [FloatingPointRange(from_value=float(self.low), to_value=float(self.high))]
        elif isinstance(self.default, int) and not isinstance(self.default, bool) \
                and self.low is not None and self.high is not None:
            desc.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
        return desc


def declare(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare every parameter on `node` and return the validated values by name.

    The returned dict stays live: a successful set of a `runtime` parameter is written into it.
    """
    _describe_use_sim_time(node)
    values: dict[str, Any] = {}
    for p in params:
        try:
            raw = node.declare_parameter(p.name, p.default, p.descriptor()).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:  # rclpy checks overrides
            raise ParameterError(f"parameter '{p.name}': {exc}; allowed {p.allowed()}") from exc
        values[p.name] = p.check(raw)
    runtime = {p.name: p for p in params if p.runtime}
    if runtime:
        _apply_at_run_time(node, runtime, values)
    return values


def _apply_at_run_time(node: Node, runtime: Mapping[str, Param], values: dict[str, Any]) -> None:
    """Refuse a wrong value of a runtime parameter with the reason; write an accepted one into `values`.

    Validation is the on-set callback; the write waits for the post-set callback, since another on-set
    callback (rclpy's own, or a later declare's) may still refuse the whole set.
    """
    def validate(changes: list[Parameter]) -> SetParametersResult:
        for change in changes:
            p = runtime.get(change.name)
            if p is None:
                continue   # someone else's parameter: not ours to refuse
            try:
                p.check(change.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def apply(changes: list[Parameter]) -> None:
        for change in changes:
            p = runtime.get(change.name)
            if p is not None:
                values[p.name] = p.check(change.value)
                node.get_logger().info(f"parameter {p.name} = {values[p.name]!r} (applied)")

    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(apply)


def _describe_use_sim_time(node: Node) -> None:
    """rclpy declares use_sim_time without a description: give it one (once)."""
    if not node.has_parameter(USE_SIM_TIME) or node.describe_parameter(USE_SIM_TIME).description:
        return
    if node.get_parameter(USE_SIM_TIME).type_ is Parameter.Type.BOOL:
        node.set_descriptor(USE_SIM_TIME, ParameterDescriptor(type=ParameterType.PARAMETER_BOOL,
                                                              description=_USE_SIM_TIME_TEXT))


def config_params(config: Any, docs: Mapping[type, Mapping[str, Any]], prefix: str = "") -> list[Param]:
    """One read-only Param per field of a config dataclass instance (nested dataclasses as `name.field`).

    `docs[type][field]` gives the description and bounds (bubble_ros/input/param_docs.py FieldDoc); enum
    fields become choices of their values, tuples lists of floats.
    """
    out: list[Param] = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out += config_params(value, docs, f"{prefix}{f.name}.")
            continue
        doc = docs.get(type(config), {}).get(f.name)
        if doc is None:
            raise ParameterError(f"{type(config).__name__}.{f.name} ({prefix}{f.name}) has no description; "
                                 "add it to bubble_ros/input/param_docs.py")
        choices = None
        if isinstance(value, Enum):
            choices, value = [str(m.value) for m in type(value)], value.value
        elif isinstance(value, tuple):
            value = [float(x) for x in value]
        out.append(Param(prefix + f.name, value, doc.description, doc.low, doc.high, choices))
    return out


def declare_config(node: Node, config_type: type, error_types: tuple[type[Exception], ...] = (ValueError,),
                   prefix: str = "", docs: Mapping[type, Mapping[str, Any]] | None = None) -> Any:
    """Declare one read-only parameter per field of a typed config dataclass and build it from their values.

    The dataclass stays the single definition (defaults, types, validation in __post_init__); `docs`
    (default: bubble_ros/input/param_docs.py) describes each field. Enum fields become strings of the enum's
    values, tuples become number arrays, nested dataclasses become `name.field` parameters. A validation
    error of the config is re-raised as ParameterError.
    """
    from bubble_ros.config import ConfigError, build_config, nest

    if docs is None:
        from bubble_ros.input.param_docs import FIELD_DOCS

        docs = FIELD_DOCS
    values = declare(node, config_params(config_type(), docs, prefix))
    caught: tuple[type[Exception], ...] = (ConfigError, *error_types)
    try:
        return build_config(config_type, nest({name[len(prefix):]: v for name, v in values.items()}))
    except caught as exc:
        raise ParameterError(f"{prefix}{exc}") from exc
