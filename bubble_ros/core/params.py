"""The one parameter schema: typed dataclasses with ranged, described fields, built from YAML/ROS mappings.

A field declares its default, inclusive allowed range and meaning with `ranged(default, lo, hi, "text")`.
`from_mapping(cls, data, where)` builds a dataclass from a mapping (unknown keys, wrong types, non-finite
numbers, out-of-range values and unknown enum values rejected, naming the key path); `check_fields(self,
where)` in a `__post_init__` applies the same range and enum rules to a dataclass built in code. The error
type is the caller's subsystem's (FilmError by default). One enum rule (`parse_enum`): a member, or its
value written case-insensitively (every value here is the lower-case member name, or a name the YAML of
the subsystem uses, such as `on-failure`), or its member name case-insensitively.
The shared physical constants (g, floor height, γ, H_wire, w_e) are `Physics`, one `physics:` scene section.
"""
from __future__ import annotations

import collections
import dataclasses
import functools
import math
import types
import typing
from collections.abc import Callable, Mapping
from enum import Enum
from typing import TYPE_CHECKING, Any, TypeVar

from bubble_ros.core.errors import FilmError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")   # parameters are dataclasses
E = TypeVar("E", bound=Enum)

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


def ranged(default: Any = dataclasses.MISSING, lo: float | None = None, hi: float | None = None,
           description: str = "", *, lo_open: bool = False,
           default_factory: Callable[[], Any] | None = None) -> Any:
    """A dataclass field with a default, an allowed range [lo, hi] ((lo, hi] with lo_open; None = unbounded)
    and a one-line description (the ROS parameter descriptor's text)."""
    metadata = {"range": (lo, hi), "lo_open": lo_open, "description": description}
    if default_factory is not None:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def describe(cls: type, name: str) -> tuple[str, float | None, float | None, bool]:
    """(description, lo, hi, lo_open) of field `name` of dataclass `cls` as `ranged` declared it."""
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    lo, hi = f.metadata.get("range", (None, None))
    return f.metadata.get("description", ""), lo, hi, bool(f.metadata.get("lo_open", False))


def _bounds(lo: float | None, hi: float | None, lo_open: bool = False) -> str:
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{'(' if lo_open else '['}{lo_s}, {hi_s}]"


def check_range(where: str, value: float | int, lo: float | None, hi: float | None, *, lo_open: bool = False,
                error: type[Exception] = FilmError) -> None:
    """`error` (FilmError by default) unless value is a finite number with lo <= value <= hi (lo < value if
    lo_open); the message names the key path, the value and the range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise error(f"{where} = {value!r} must be a finite number in {_bounds(lo, hi, lo_open)}")
    below = lo is not None and (value <= lo if lo_open else value < lo)
    if below or (hi is not None and value > hi):
        raise error(f"{where} = {value!r} is outside the allowed range {_bounds(lo, hi, lo_open)}")


def parse_enum(where: str, value: Any, enum_type: type[E], error: type[Exception] = FilmError) -> E:
    """The member of `enum_type` that `value` names: a member, its value (case-insensitive), or its member
    name (case-insensitive); otherwise `error` listing the allowed values."""
    if isinstance(value, enum_type):
        return value
    text = str(value).lower()
    for member in enum_type:
        if str(member.value).lower() == text or member.name.lower() == text:
            return member
    allowed = ", ".join(str(m.value) for m in enum_type)
    raise error(f"{where} = {value!r} is not one of: {allowed}")


def check_table2(where: str, data: Mapping[str, Any]) -> None:
    """Validate any Table 2 key present in a mapping against its paper range."""
    for key, (lo, hi) in TABLE2_RANGES.items():
        if key in data:
            check_range(f"{where}.{key}", data[key], lo, hi)


def _enum_type(hint: Any) -> type[Enum] | None:
    """The Enum class of a field annotation (`E` or `E | None`), else None."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(hint) if a is not type(None)]
        hint = inner[0] if len(inner) == 1 else None
    return hint if isinstance(hint, type) and issubclass(hint, Enum) else None


def _coerce(where: str, hint: Any, value: Any, error: type[Exception]) -> Any:
    """Convert a YAML value to the annotated type or raise `error` naming `where`."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(where, inner, value, error)
    if isinstance(hint, type) and issubclass(hint, Enum):
        return parse_enum(where, value, hint, error)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return value if isinstance(value, hint) else from_mapping(hint, value, where, error)
    if hint is bool:
        if not isinstance(value, bool):
            raise error(f"{where} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"{where} must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise error(f"{where} must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise error(f"{where} must be a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            args = (args[0],) * (len(value) if isinstance(value, (list, tuple)) else 0)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise error(f"{where} must be a list of {len(args)} numbers, got {value!r}")
        return tuple(_coerce(f"{where}[{i}]", a, v, error) for i, (a, v) in enumerate(zip(args, value, strict=True)))
    return value


def section(factory: Callable[[], Any], description: str) -> Any:
    """A field holding a whole scene section (e.g. the tool's Physics): set by the scene, never a key of its own."""
    return dataclasses.field(default_factory=factory, metadata={"section": True, "description": description})


@functools.cache
def _schema(cls: type) -> tuple[tuple[dataclasses.Field, Any], ...]:
    """(field, resolved annotation) of each init field of dataclass `cls` that a mapping may set."""
    hints = typing.get_type_hints(cls)
    return tuple((f, hints[f.name]) for f in dataclasses.fields(cls) if f.init and not f.metadata.get("section"))


def _check_value(where: str, f: dataclasses.Field, value: Any, error: type[Exception]) -> None:
    """Range-check a ranged field's number (or each number of its tuple); None passes (an off value)."""
    if "range" not in f.metadata or value is None:
        return
    lo, hi = f.metadata["range"]
    if lo is None and hi is None and (isinstance(value, bool) or not isinstance(value, (int, float, tuple))):
        return                                   # a described, unbounded field (a bool, an enum, a string)
    lo_open = bool(f.metadata.get("lo_open", False))
    for item in (value if isinstance(value, tuple) else (value,)):
        check_range(where, item, lo, hi, lo_open=lo_open, error=error)


def check_fields(obj: DataclassInstance, where: str, error: type[Exception] = FilmError) -> None:
    """Apply the schema to a dataclass instance (call it in __post_init__): every ranged field in its range,
    every enum field a member, every bool a bool; `error` names `where.field`."""
    for f, hint in _schema(type(obj)):
        value = getattr(obj, f.name)
        name = f"{where}.{f.name}" if where else f.name
        if hint is bool and not isinstance(value, bool):
            raise error(f"{name} must be true or false, got {value!r}")
        if isinstance(hint, type) and dataclasses.is_dataclass(hint) and not isinstance(value, hint):
            raise error(f"{name} must be a {hint.__name__}, got {type(value).__name__}")
        enum_type = _enum_type(hint)
        if enum_type is not None and value is not None and not isinstance(value, enum_type):
            allowed = ", ".join(str(m.value) for m in enum_type)
            raise error(f"{name} = {value!r} must be a {enum_type.__name__} ({allowed})")
        _check_value(name, f, value, error)


def from_mapping(cls: type[T], data: Mapping[str, Any] | None, where: str,
                 error: type[Exception] = FilmError) -> T:
    """Build dataclass `cls` from a mapping, validating keys, types, enums and ranges (`error` names the key;
    nested dataclass fields take nested mappings)."""
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise error(f"{where or cls.__name__} must be a mapping of key: value, got {type(data).__name__}")
    schema = _schema(cls)
    names = sorted(f.name for f, _ in schema)
    unknown = sorted(set(map(str, data)) - set(names))
    if unknown:
        raise error(f"{where or cls.__name__}: unknown key {unknown[0]!r}; allowed keys: {', '.join(names)}")
    values: dict[str, Any] = {}
    for f, hint in schema:
        if f.name in data:
            key = f"{where}.{f.name}" if where else f.name
            values[f.name] = _coerce(key, hint, data[f.name], error)
            _check_value(key, f, values[f.name], error)
    check_table2(where, data)
    return cls(**values)


def to_mapping(obj: DataclassInstance) -> dict[str, Any]:
    """A schema dataclass as plain YAML values (enums as their values, tuples as lists of floats, nested
    dataclasses as mappings; scene-section fields left out): the inverse of from_mapping."""
    out: dict[str, Any] = {}
    for f, _ in _schema(type(obj)):
        out[f.name] = _plain(getattr(obj, f.name))
    return out


def _plain(value: Any) -> Any:
    if isinstance(value, Enum):
        return value.value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_mapping(value)
    if isinstance(value, tuple):
        return [float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else _plain(x) for x in value]
    return value


# ------------------------------------------------------------------------------ shared physical constants

@dataclasses.dataclass(frozen=True)
class Physics:
    """The physical constants every effect, the tool and the droplets share (the scene's `physics:` section)."""

    g: tuple[float, float, float] = ranged((0.0, 0.0, -9.81), -100.0, 100.0,
                                           "Gravitational acceleration, m/s^2 (world z up)")
    floor_z: float = ranged(0.0, -100.0, 100.0, "Height of the floor, m: bubbles touching it are removed, "
                                               "collisions push off it, droplets end on it")
    gamma: float = ranged(0.03, 0.01, 0.08, "Surface tension γ of one film surface, N/m (film tension 2γ)")
    h_wire: float = ranged(0.6, 0.02, 5.0, "H_wire, m: hanging depth of the two-wand wire's bottom strand "
                                           "and the height of the air volume the wands move (paper Eq. 6)")
    w_e: float | None = ranged(None, 0.02, 0.05, "Paper area weight w_e (Table 2): liquid per particle in mm^3, "
                                                 "sets the initial film thickness; null: tool.thickness0")

    def __post_init__(self) -> None:
        check_fields(self, "physics")


# Keys that used to repeat a Physics constant in a scene section, by section (`tool` or an effect name).
PHYSICS_ALIASES: dict[str, dict[str, str]] = {
    "tool": {"floor_z": "floor_z", "wire_height": "h_wire", "w_e": "w_e"},
    "gravity": {"g": "g"},
    "surface_tension": {"w_e": "w_e"},
    "area_tension": {"gamma": "gamma"},
    "air_pressure": {"gamma": "gamma"},
    "bursting": {"gamma": "gamma", "ground_z": "floor_z"},
    "collisions": {"ground_z": "floor_z"},
    "air_inflow": {"h_wire": "h_wire"},
    "air_transfer": {"h_wire": "h_wire"},
}


def physics_from_aliases(section: str, params: Mapping[str, Any], physics: Physics, where: str,
                         set_by: dict[str, str] | None = None) -> tuple[dict[str, Any], Physics, list[str]]:
    """Move the old keys of `section` that repeated a Physics constant into `physics` (a counted deprecation).

    Returns the remaining parameters, the physics and the old key paths used. `set_by` (physics field ->
    key path that set it) makes a second, different value of one constant a FilmError naming both keys.
    """
    aliases = PHYSICS_ALIASES.get(section, {})
    rest = {k: v for k, v in params.items() if k not in aliases}
    used: list[str] = []
    changes: dict[str, Any] = {}
    for key, name in aliases.items():
        if key not in params:
            continue
        path = f"{where}.{key}"
        value = _coerce(path, typing.get_type_hints(Physics)[name], params[key], FilmError)
        first = None if set_by is None else set_by.get(name)
        current = changes.get(name, getattr(physics, name))
        if first is not None and value != current:
            raise FilmError(f"{path} = {params[key]!r} contradicts {first} = {current!r}; "
                            f"set it once as physics.{name}")
        changes[name] = value
        used.append(path)
        if set_by is not None:
            set_by.setdefault(name, path)
    ALIAS_USES.update(used)
    return rest, (dataclasses.replace(physics, **changes) if changes else physics), used


ALIAS_USES: collections.Counter[str] = collections.Counter()   # old key path -> times mapped to physics


def effect_params(cls: type[T], effect: str, params: Mapping[str, Any] | T,
                  physics: Physics | None = None) -> tuple[T, Physics]:
    """An effect's typed `cls` and the physics it runs with (None: the defaults): a `cls` passes through; a
    mapping is validated as `effects.<effect>`, its old keys of a shared constant moved onto the physics."""
    physics = physics or Physics()
    if isinstance(params, cls):
        return params, physics
    rest, physics, _ = physics_from_aliases(effect, params, physics, f"effects.{effect}")   # type: ignore[arg-type]
    return from_mapping(cls, rest, f"effects.{effect}"), physics
