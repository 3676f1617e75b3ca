"""Typed, validated parameter dataclasses built from YAML mappings, and the paper's Table 2 ranges.

A field declares its allowed range with `ranged(default, lo, hi)`; `from_mapping(cls, data, where)` rejects
unknown keys, wrong types, non-finite numbers and out-of-range values with a FilmError naming the key.
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from enum import Enum
from typing import TYPE_CHECKING, Any, TypeVar

from bubble_ros.core.errors import FilmError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")   # parameters are dataclasses

# Kim & Park 2017 Table 2, by the key scenes and effects use for them (checked wherever they appear).
TABLE2_RANGES: dict[str, tuple[float, float]] = {
    "w_E": (12.0, 13.0),          # varying elasticity coefficient (sec. 5.1)
    "w_e": (0.02, 0.05),          # area weight (sec. 5.1)
    "lambda_air": (0.5, 0.7),     # air direction threshold (sec. 5.2.2)
    "lambda_thi": (20.0, 50.0),   # thickness threshold (sec. 6.1)
    "sticky": (20.0, 30.0),       # viscosity of the soap solution (sec. 6.2)
    "lambda_col": (1.5, 2.0),     # colliding threshold (sec. 8)
}
PAPER_FRAME_DT = 0.02             # h (sec. 5.3)


def ranged(default: Any, lo: float | None = None, hi: float | None = None) -> Any:
    """A dataclass field with a default and an inclusive allowed range [lo, hi] (None = unbounded)."""
    return dataclasses.field(default=default, metadata={"range": (lo, hi)})


def check_range(where: str, value: float | int, lo: float | None, hi: float | None) -> None:
    """FilmError unless value is finite and lo <= value <= hi."""
    if not math.isfinite(value) or (lo is not None and value < lo) or (hi is not None and value > hi):
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise FilmError(f"{where} = {value!r} is outside the allowed range [{lo_s}, {hi_s}]")


def check_table2(where: str, data: Mapping[str, Any]) -> None:
    """Validate any Table 2 key present in a mapping against its paper range."""
    for key, (lo, hi) in TABLE2_RANGES.items():
        if key in data:
            value = data[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise FilmError(f"{where}.{key} must be a number in [{lo:g}, {hi:g}], got {value!r}")
            check_range(f"{where}.{key}", float(value), lo, hi)


def _coerce(where: str, hint: Any, value: Any) -> Any:
    """Convert a YAML value to the annotated type or raise FilmError naming `where`."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(where, inner, value)
    if isinstance(hint, type) and issubclass(hint, Enum):
        try:
            return hint(value)
        except ValueError:
            allowed = ", ".join(str(m.value) for m in hint)
            raise FilmError(f"{where} = {value!r} is not one of: {allowed}") from None
    if hint is bool:
        if not isinstance(value, bool):
            raise FilmError(f"{where} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise FilmError(f"{where} must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FilmError(f"{where} must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise FilmError(f"{where} must be a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise FilmError(f"{where} must be a list of {len(args)} numbers, got {value!r}")
        return tuple(_coerce(f"{where}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value, strict=True)))
    return value


def from_mapping(cls: type[T], data: Mapping[str, Any] | None, where: str) -> T:
    """Build dataclass `cls` from a mapping, validating keys, types and ranges (FilmError names the key)."""
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise FilmError(f"{where} must be a mapping of key: value, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise FilmError(f"{where}: unknown key {unknown[0]!r}; allowed keys: {', '.join(sorted(fields))}")
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in data:
            continue
        value = _coerce(f"{where}.{name}", hints[name], data[name])
        lo, hi = f.metadata.get("range", (None, None))
        for item in (value if isinstance(value, tuple) else (value,)):
            if isinstance(item, (int, float)) and not isinstance(item, bool):
                check_range(f"{where}.{name}", item, lo, hi)
        values[name] = value
    check_table2(where, data)
    return cls(**values)
