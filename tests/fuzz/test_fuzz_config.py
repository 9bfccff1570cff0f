"""Fuzzing the two TOML loaders (issue 6, item 3d): ``offboard.config.load_config`` and
``sim_bridge.config.load_config``.

Hypothesis starts from the full default configuration written out as TOML and applies one to three mutations: a
leaf replaced by any TOML value (integers, floats including nan/inf and extremes, booleans, strings, arrays, inline
tables, dates and times), an unknown key added to a table, a table replaced by a scalar. Loading must either give a
config or raise ``ValueError`` whose message names a key: the mutated one, one of its siblings (cross-checks such as
``dt_min_s < 1/rate_hz``) or its documented partner in another section. Any other exception is a finding.

Integers beyond 64 bits (TOML 1.0 forbids them, Python's ``tomllib`` accepts them) are kept out of the main
strategy and tested on their own below: both loaders raised ``OverflowError`` for one in a float field (a finding of
this fuzzing, now fixed: a ValueError naming the key).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import offboard.config as off
import sim_bridge.config as veh
from interfaces.config_schema import dumps, to_dict

# --------------------------------------------------------------------------------------------------- base configs

to_toml = dumps  # the toolkit's writer: any TOML value, nan/inf, dates and times, odd keys quoted


def as_table(obj) -> dict:
    """A config dataclass as the TOML table that reproduces it (None left out)."""
    return to_dict(obj, drop_none=True)


def schema(cls, prefix=()) -> dict[tuple[str, ...], list[str]]:
    """Every table path of a config class -> its key names (so a message can be checked against siblings)."""
    import typing

    out = {prefix: [f.name for f in dataclasses.fields(cls)]}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        inner = [a for a in typing.get_args(tp) if a is not type(None)] or [tp]
        if dataclasses.is_dataclass(inner[0]):
            out.update(schema(inner[0], (*prefix, f.name)))
    return out


OFF_BASE = as_table(off.OffboardConfig())
VEH_BASE = as_table(veh.VehicleConfig())
VEH_BASE["params"] = {"MPC_THR_HOVER": 0.5}
OFF_SCHEMA = schema(off.OffboardConfig)
VEH_SCHEMA = schema(veh.VehicleConfig)

PARTNERS = {
    "tilt_max_deg": ("tilt_limit_deg",), "tilt_limit_deg": ("tilt_max_deg",),
    "controller": ("params",), "hover_thrust": ("MPC_THR_HOVER", "params"), "autopilot": ("params",),
    "mass_kg": ("f_max_n",), "g_m_s2": ("f_max_n",),
}
"""Cross-section checks: mutating the key may make the loader name its partner instead."""


def leaves(table: dict, prefix=()) -> list[tuple[str, ...]]:
    out = []
    for k, v in table.items():
        out.append((*prefix, k))
        if isinstance(v, dict):
            out += leaves(v, (*prefix, k))
    return out


def tables(table: dict, prefix=()) -> list[tuple[str, ...]]:
    out = [prefix]
    for k, v in table.items():
        if isinstance(v, dict):
            out += tables(v, (*prefix, k))
    return out


def get_table(data: dict, path: tuple[str, ...]) -> dict:
    for k in path:
        data = data[k]
    return data


# --------------------------------------------------------------------------------------------------- strategies

INT64 = st.integers(min_value=-(2**63), max_value=2**63 - 1)
scalars = st.one_of(
    INT64,
    st.sampled_from([0, -1, 1, 255, 256, 65536, 2**31, 2**63 - 1, -(2**63)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324, math.nan, math.inf, -math.inf]),
    st.booleans(),
    st.text(max_size=30),
    st.sampled_from(["", "px4", "ardupilot", "auto", "native", "ros2", "hsc", "sim", "exp", "udpin:0.0.0.0:1",
                     "tcp/127.0.0.1:7447", "../../etc/passwd", "a" * 300]),
    st.datetimes(min_value=dt.datetime(1, 1, 1), max_value=dt.datetime(9999, 12, 31)),
    st.dates(),
    st.times(),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=3)), max_leaves=6)
key_names = st.one_of(st.text(min_size=1, max_size=12), st.sampled_from(["rate_hz", "x", "enabled", "__class__"]))


@st.composite
def mutated(draw, base: dict):
    data = json.loads(json.dumps(base))  # a deep copy (the bases hold only JSON types)
    named: set[str] = set()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(("leaf", "leaf", "leaf", "unknown", "table")))
        if kind == "unknown":
            path = draw(st.sampled_from(tables(data)))
            name = draw(key_names)
            get_table(data, path)[name] = draw(values)
            named.add(name)
            continue
        options = leaves(data) if kind == "leaf" else [p for p in leaves(data) if isinstance(
            get_table(data, p[:-1])[p[-1]], dict)]
        if not options:
            continue
        path = draw(st.sampled_from(options))
        get_table(data, path[:-1])[path[-1]] = draw(values if kind == "leaf" else scalars)
        named.add(path[-1])
        named.update(PARTNERS.get(path[-1], ()))
        named.add(".".join(path))
        siblings = VEH_SCHEMA.get(path[:-1]) if base is VEH_BASE else OFF_SCHEMA.get(path[:-1])
        named.update(siblings or ())
    return data, named


def names(msg: str, key: str) -> bool:
    """``msg`` names ``key`` as a whole word, as written or as its repr (messages quote odd keys with repr)."""
    return bool(key) and any(re.search(rf"(?<![A-Za-z0-9_]){re.escape(k)}(?![A-Za-z0-9_])", msg)
                             for k in {key, repr(key)[1:-1]})


def check_load(loader, tmp_path: Path, data: dict, named: set[str]) -> None:
    path = tmp_path / "fuzz.toml"
    text = to_toml(data)
    path.write_text(text, encoding="utf-8")
    try:
        cfg = loader(path)
    except ValueError as exc:
        msg = str(exc).replace(str(path), "<file>")
        assert "invalid TOML" not in msg, (msg, text)  # our writer's fault
        assert any(names(msg, n) for n in named), f"the message names none of {sorted(named)[:12]}: {msg}"
        return
    # any other exception propagates: that is the finding. A config that loads writes back to the same config.
    assert round_trip(loader, tmp_path, cfg) == cfg, text


def round_trip(loader, tmp_path: Path, cfg):
    """``cfg`` written by the module's ``config_to_toml`` and loaded again."""
    writer = off.config_to_toml if isinstance(cfg, off.OffboardConfig) else veh.config_to_toml
    path = tmp_path / "written.toml"
    path.write_text(writer(cfg), encoding="utf-8")
    return loader(path)


CFG = settings(max_examples=200, deadline=None, derandomize=True,
               suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def test_bases_load_back_to_the_configs_they_were_written_from(tmp_path):
    """The default configs written as TOML (the fuzzing's starting points) load to equal configs, and so does
    what each module's own writer makes of them."""
    cases = ((off.load_config, OFF_BASE, off.OffboardConfig()),
             (veh.load_config, VEH_BASE, veh.VehicleConfig(params=(("MPC_THR_HOVER", 0.5),))))
    for loader, base, expected in cases:
        p = tmp_path / "base.toml"
        p.write_text(to_toml(base), encoding="utf-8")
        cfg = loader(p)
        assert cfg == expected
        assert round_trip(loader, tmp_path, cfg) == expected
        assert cfg != dataclasses.replace(expected, psi_line_deg=1.0)  # equality sees a changed leaf


@CFG
@given(case=mutated(OFF_BASE))
def test_offboard_config_mutations_raise_a_value_error_naming_a_key(tmp_path, case):
    check_load(off.load_config, tmp_path, *case)


@CFG
@given(case=mutated(VEH_BASE))
def test_vehicle_config_mutations_raise_a_value_error_naming_a_key(tmp_path, case):
    check_load(veh.load_config, tmp_path, *case)


@pytest.mark.parametrize(
    ("loader", "text"),
    [(off.load_config, "rate_hz = 1" + "0" * 400 + "\n"),
     (veh.load_config, "[physics]\nrate_hz = 1" + "0" * 400 + "\n")],
    ids=["offboard", "vehicle"],
)
def test_a_huge_integer_in_a_float_field_is_a_value_error(tmp_path, loader, text):
    path = tmp_path / "huge.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match="rate_hz"):
        loader(path)
