"""The config toolkit: frozen dataclasses declared once, loaded from TOML, range-checked, written back, documented.

Both ends configure a run the same way (DESIGN.md "Parameters and configuration"): a frozen dataclass per TOML table
whose fields carry their own checks. A field's range, choices and unit are declared once, in its metadata::

    @dataclass(frozen=True, slots=True)
    class PhysicsConfig:
        rate_hz: float = setting(1000.0, ge=50, le=20_000)
        \"\"\"Physics steps per simulated second.\"\"\"

        def __post_init__(self) -> None:
            check(self)  # every setting(); cross-field rules follow by hand

and its description in the attribute docstring under it (what Sphinx autodoc and griffe read). From that one
declaration come the check on construction (``check``), the loader's type checks (``from_table``, ``load_file``),
the TOML writer (``to_dict`` / ``dumps``) and the configuration reference (``interfaces.config_reference``).

Every error is one line that names the full key (``physics.rate_hz must be a finite number >= 50 and <= 20000, got
-3``); unknown keys are rejected with the valid ones listed. The unit of a field comes from its name's suffix
(``_s``, ``_hz``, ``_deg``, ..., DESIGN.md: units live in names) unless ``unit=`` says otherwise.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import functools
import json
import math
import re
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path

__all__ = ["Spec", "setting", "check", "spec_of", "field_types", "optional_type", "from_table", "load_file",
           "to_dict", "dumps", "toml_value", "is_pairs"]

_META = "pvtol.config"


@dataclasses.dataclass(frozen=True, slots=True)
class Spec:
    """What a field accepts: numbers within ``ge``/``gt`` .. ``le``/``lt`` (finite always), one of ``choices``,
    true/false for a bool. ``unit`` overrides the unit read from the field's name."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple | None = None
    unit: str | None = None

    def range_text(self, integer: bool = False) -> str:
        """``[1, 255]``, ``> 0 and <= 0.2``, ``one of a, b``, or "" (no constraint)."""
        if self.choices is not None:
            return "one of " + ", ".join(str(c) for c in self.choices)
        if integer and self.ge is not None and self.le is not None:
            return f"[{_fmt(self.ge)}, {_fmt(self.le)}]"
        parts = [f"{op} {_fmt(b)}" for op, b in ((">=", self.ge), (">", self.gt), ("<=", self.le), ("<", self.lt))
                 if b is not None]
        return " and ".join(parts)

    def validate(self, name: str, tp, v) -> None:
        """Raise ``ValueError`` naming ``name`` when ``v`` (of declared type ``tp``) is out of this spec."""
        if tp is bool:
            if not isinstance(v, bool):
                raise ValueError(f"{name} must be true or false, got {v!r}")
        elif self.choices is not None:
            if v not in self.choices:
                raise ValueError(f"{name} must be {self.range_text()}, got {v!r}")
        elif tp is int:
            if isinstance(v, bool) or not isinstance(v, int) or not self._within(v):
                rng = self.range_text(integer=True)
                where = f" in {rng}" if rng.startswith("[") else (f" {rng}" if rng else "")
                raise ValueError(f"{name} must be an integer{where}, got {v!r}")
        elif tp is float:
            ok = not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v) and self._within(v)
            if not ok:
                rng = self.range_text()
                raise ValueError(f"{name} must be a finite number{' ' + rng if rng else ''}, got {v!r}")

    def _within(self, v) -> bool:
        return ((self.ge is None or v >= self.ge) and (self.gt is None or v > self.gt)
                and (self.le is None or v <= self.le) and (self.lt is None or v < self.lt))


def _fmt(b) -> str:
    return str(b) if isinstance(b, int) else f"{b:g}"


def setting(default=dataclasses.MISSING, *, default_factory=dataclasses.MISSING, ge=None, gt=None, le=None, lt=None,
            choices=None, unit=None):
    """A dataclass field with its checks declared (see the module docstring)."""
    spec = Spec(ge, gt, le, lt, None if choices is None else tuple(choices), unit)
    return dataclasses.field(default=default, default_factory=default_factory, metadata={_META: spec})


def spec_of(f: dataclasses.Field) -> Spec | None:
    return f.metadata.get(_META)


@functools.cache
def field_types(cls) -> dict[str, object]:
    """Resolved type hints of a config class (cached: classes are immutable declarations)."""
    return typing.get_type_hints(cls)


def optional_type(tp) -> tuple[object, bool]:
    """``(inner type, allows None)`` of ``T | None``; other unions stay as they are."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(inner) == 1:
            return inner[0], len(inner) < len(typing.get_args(tp))
    return tp, False


def check(obj) -> None:
    """Check every declared field of a config dataclass instance; ``None`` passes where the type allows it."""
    hints = field_types(type(obj))
    for f in dataclasses.fields(obj):
        spec = spec_of(f)
        if spec is None:
            continue
        tp, optional = optional_type(hints[f.name])
        v = getattr(obj, f.name)
        if v is None and optional:
            continue
        spec.validate(f.name, tp, v)


# ------------------------------------------------------------------------------------------------- loading TOML
def load_file(cls, path: str | Path):
    """Read a TOML file into ``cls`` (missing keys keep their defaults); ``ValueError`` names the file and key."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read config ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: not UTF-8 ({exc.reason})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    try:
        return from_table(cls, data)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def from_table(cls, data, prefix: str = ""):
    """Build ``cls`` from a parsed TOML table. Unknown keys and wrong types are rejected by full key; the class's
    own checks run on construction and their message gets the table's prefix."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{prefix.rstrip('.') or 'config'} must be a table, got {data!r}")
    names = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key not in names:
            where = f" in {prefix.rstrip('.')}" if prefix else ""
            raise ValueError(f"unknown key {prefix + str(key)!r} (valid keys{where}: {', '.join(names)})")
    hints = field_types(cls)
    kwargs = {name: _convert(hints[name], data[name], prefix + name) for name in names if name in data}
    try:
        return cls(**kwargs)
    except ValueError as exc:
        msg = str(exc)
        if not prefix or msg.startswith(prefix):
            raise ValueError(msg) from None
        first = msg.split(" ", 1)[0].rstrip(":").split(".", 1)[0].split("[", 1)[0]
        if first in names:  # the message starts with the (dotted) key: give it the full key
            raise ValueError(prefix + msg) from None
        raise ValueError(f"{prefix.rstrip('.')}: {msg}") from None


def _convert(tp, value, key: str):
    tp, _ = optional_type(tp)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        raise TypeError(f"unsupported config type {tp!r} for {key}")  # pragma: no cover - a declaration bug
    if dataclasses.is_dataclass(tp):
        return from_table(tp, value, key + ".")
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{key} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{key} must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{key} must be a number, got {value!r}")
        try:
            return float(value)
        except OverflowError:  # an integer beyond a double's range (tomllib accepts them, TOML 1.0 does not)
            raise ValueError(f"{key} must be a number in the double range, got an integer of "
                             f"{len(str(abs(value)))} digits") from None
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{key} must be a string, got {value!r}")
        return value
    if origin is tuple:
        return _convert_tuple(args, value, key)
    raise TypeError(f"unsupported config type {tp!r} for {key}")  # pragma: no cover - a declaration bug


def _convert_tuple(args: tuple, value, key: str) -> tuple:
    if is_pairs(args) and isinstance(value, Mapping):  # NAME = number table, kept in its order, values as written
        for k, v in value.items():
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"{key}.{k} must be a number, got {v!r}")
        return tuple(value.items())
    if not isinstance(value, list | tuple):
        raise ValueError(f"{key} must be an array, got {value!r}")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
    if len(value) != len(args):
        raise ValueError(f"{key} must have {len(args)} elements, got {len(value)}")
    return tuple(_convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))


def is_pairs(args: tuple) -> bool:
    """``tuple[tuple[str, T], ...]``: a table of named values (e.g. MAVLink parameters)."""
    return (len(args) == 2 and args[1] is Ellipsis and typing.get_origin(args[0]) is tuple
            and len(typing.get_args(args[0])) == 2 and typing.get_args(args[0])[0] is str)


# ------------------------------------------------------------------------------------------------- writing TOML
def to_dict(cfg, *, drop_none: bool = False, pairs_as_tables: bool = False) -> dict:
    """A config as a nested dict of JSON/TOML types (tuples become lists). ``drop_none``: leave absent values out
    (TOML has no null); ``pairs_as_tables``: ``tuple[tuple[str, T], ...]`` fields as tables, as they are written."""
    out = {}
    hints = field_types(type(cfg))
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if v is None and drop_none:
            continue
        if dataclasses.is_dataclass(v):
            out[f.name] = to_dict(v, drop_none=drop_none, pairs_as_tables=pairs_as_tables)
        elif isinstance(v, tuple) and pairs_as_tables and is_pairs(typing.get_args(optional_type(hints[f.name])[0])):
            out[f.name] = dict(v)
        elif isinstance(v, tuple):
            out[f.name] = [_listed(e) for e in v]
        else:
            out[f.name] = v
    return out


def _listed(v):
    return [_listed(e) for e in v] if isinstance(v, tuple) else v


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(k: str) -> str:
    return k if _BARE.match(k) else toml_string(k)


def toml_string(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")  # JSON escapes are TOML basic-string escapes


def toml_value(v) -> str:
    """One TOML value (inline tables and arrays for nested ones)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, dt.datetime | dt.date | dt.time):
        return v.isoformat()
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise ValueError(f"cannot write {v!r} as TOML")


def dumps(table: Mapping, prefix: tuple[str, ...] = ()) -> str:
    """A nested mapping as TOML text: each table's values, then its sub-tables under ``[a.b]`` headers."""
    lines = ["[" + ".".join(toml_key(k) for k in prefix) + "]"] if prefix else []
    lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items() if not isinstance(v, Mapping)]
    text = "\n".join(lines) + "\n" if lines else ""
    for k, v in table.items():
        if isinstance(v, Mapping):
            text += dumps(v, (*prefix, k))
    return text
