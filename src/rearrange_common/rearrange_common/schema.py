"""A small typed schema for YAML configuration.

Each config section is a frozen dataclass whose fields carry their own bounds, so the
types the code reads and the rules a file must obey are written once. Loading walks the
dataclass, checks every key, and raises ``ConfigError`` naming the file, the dotted key
and the problem, because a robot cell must refuse to start on a typo rather than run
with a wrong limit.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

Vec3 = tuple[float, ...]  # the schemas' vectors, checked for length by ``bounded``
Joint7 = tuple[float, ...]


class ConfigError(ValueError):
    """A configuration file is missing a key, has a wrong type or an out-of-range value."""


def bounded(
    lo: float | None = None,
    hi: float | None = None,
    *,
    length: int | None = None,
    choices: tuple[str, ...] | None = None,
    lo_open: bool = False,
    default: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with bounds; ``length`` fixes the size of a list value."""
    meta = {"lo": lo, "hi": hi, "length": length, "choices": choices, "lo_open": lo_open}
    return dataclasses.field(default=default, metadata=meta)


def _check_number(value: Any, want_int: bool, meta: dict, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected {'an integer' if want_int else 'a number'}, "
                          f"got {type(value).__name__} {value!r}")
    if want_int and not isinstance(value, int):
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value <= lo if meta.get("lo_open") else value < lo):
        raise ConfigError(f"{where}: {value!r} is out of range, must be "
                          f"{'>' if meta.get('lo_open') else '>='} {lo}")
    if hi is not None and value > hi:
        raise ConfigError(f"{where}: {value!r} is out of range, must be <= {hi}")
    return int(value) if want_int else float(value)


def _convert(tp: Any, value: Any, meta: dict, where: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return build(tp, value, where)
    if origin is tuple:
        (item_tp, _ellipsis) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__} {value!r}")
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise ConfigError(f"{where}: expected {meta['length']} values, got {len(value)}")
        return tuple(_convert(item_tp, v, meta, f"{where}[{i}]") for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp in (int, float):
        return _check_number(value, tp is int, meta, where)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {type(value).__name__} {value!r}")
        if meta.get("choices") and value not in meta["choices"]:
            raise ConfigError(f"{where}: {value!r} is not one of {list(meta['choices'])}")
        return value
    raise TypeError(f"unsupported schema type {tp!r} at {where}")


def build(cls: type, data: Any, where: str = "") -> Any:
    """Build dataclass ``cls`` from a parsed YAML mapping, validating every field."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'top level'}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where or 'top level'}: unknown key {unknown[0]!r} "
                          f"(expected one of {sorted(fields)})")
    values = {}
    for name, f in fields.items():
        key = f"{where}.{name}" if where else name
        if name not in data:
            if f.default is not dataclasses.MISSING:
                values[name] = f.default
                continue
            raise ConfigError(f"{key}: missing key")
        values[name] = _convert(hints[name], data[name], dict(f.metadata), key)
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        check(where)
    return obj
