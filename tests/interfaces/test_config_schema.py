"""The config toolkit (interfaces.config_schema): declared checks, the TOML loader, the TOML writer."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import pytest

from interfaces.config_schema import check, dumps, from_table, load_file, setting, spec_of, to_dict
from offboard.config import OffboardConfig, config_from_dict, config_to_toml, load_config
from sim_bridge import config as veh


@dataclass(frozen=True, slots=True)
class Inner:
    port: int = setting(1510, ge=0, le=65535)
    rate_hz: float = setting(120.0, gt=0, le=1000)
    gain: float | None = setting(None, ge=0)
    mode: str = setting("a", choices=("a", "b"))
    on: bool = setting(True)
    free: float = setting(0.0)
    """A doc."""

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True, slots=True)
class Outer:
    name: str = "x"
    inner: Inner = field(default_factory=Inner)
    params: tuple[tuple[str, float], ...] = ()
    rows: tuple[tuple[float, float], ...] = ()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"port": 70000}, "port must be an integer in [0, 65535], got 70000"),
        ({"port": 1.0}, "port must be an integer in [0, 65535], got 1.0"),
        ({"port": True}, "port must be an integer in [0, 65535], got True"),
        ({"rate_hz": 0}, "rate_hz must be a finite number > 0 and <= 1000, got 0"),
        ({"rate_hz": float("nan")}, "rate_hz must be a finite number > 0 and <= 1000, got nan"),
        ({"gain": -1.0}, "gain must be a finite number >= 0, got -1.0"),
        ({"mode": "c"}, "mode must be one of a, b, got 'c'"),
        ({"on": 1}, "on must be true or false, got 1"),
        ({"free": float("inf")}, "free must be a finite number, got inf"),
    ],
)
def test_declared_checks_say_what_is_allowed_in_one_line(kwargs, message):
    with pytest.raises(ValueError) as err:
        Inner(**kwargs)
    assert str(err.value) == message


def test_optional_fields_accept_none_and_the_declaration_is_readable():
    assert Inner(gain=None).gain is None and Inner(gain=2).gain == 2
    spec = spec_of(next(f for f in dataclasses.fields(Inner) if f.name == "rate_hz"))
    assert spec.range_text() == "> 0 and <= 1000"
    assert spec_of(next(f for f in dataclasses.fields(Inner) if f.name == "port")).range_text(integer=True) == \
        "[0, 65535]"


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"inner": {"prot": 1}}, "unknown key 'inner.prot' (valid keys in inner: port, rate_hz, gain, mode, on, free)"),
        ({"inner": {"port": 70000}}, "inner.port must be an integer in [0, 65535], got 70000"),
        ({"inner": {"rate_hz": "fast"}}, "inner.rate_hz must be a number, got 'fast'"),
        ({"inner": 3}, "inner must be a table, got 3"),
        ({"params": {"A": "x"}}, "params.A must be a number, got 'x'"),
        ({"rows": [[1.0]]}, "rows[0] must have 2 elements, got 1"),
        ({"rows": "x"}, "rows must be an array, got 'x'"),
        ({"inner": {"rate_hz": 10**400}}, "inner.rate_hz must be a number in the double range"),
    ],
)
def test_the_loader_names_the_full_key(data, message):
    with pytest.raises(ValueError) as err:
        from_table(Outer, data)
    assert message in str(err.value)


def test_the_loader_converts_and_keeps_named_values_as_written():
    cfg = from_table(Outer, {"inner": {"rate_hz": 200, "gain": 1}, "params": {"B": 2, "A": 0.5},
                             "rows": [[0, 1], [2, 3.5]]})
    assert cfg.inner.rate_hz == 200.0 and isinstance(cfg.inner.rate_hz, float) and cfg.inner.gain == 1.0
    assert cfg.params == (("B", 2), ("A", 0.5))  # table order, integers stay integers (MAVLink INT params)
    assert cfg.rows == ((0.0, 1.0), (2.0, 3.5))


def test_load_file_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match=r"missing\.toml: cannot read config"):
        load_file(Outer, tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = = 1\n")
    with pytest.raises(ValueError, match=r"bad\.toml: invalid TOML"):
        load_file(Outer, bad)
    bad.write_bytes(b'name = "\xff"\n')
    with pytest.raises(ValueError, match=r"bad\.toml: invalid TOML: not UTF-8"):
        load_file(Outer, bad)


def test_dumps_writes_any_toml_value_back():
    import tomllib

    table = {"a": 1, "b": -0.5, "c": "q\"uote\\\n", "d": [1, [2.5, "x"]], "odd key": True, "t": {"u": {"v": 1}},
             "inf": float("inf")}
    assert tomllib.loads(dumps(table)) == table


def test_both_configs_write_toml_that_loads_back_equal(tmp_path):
    off = config_from_dict({"rate_hz": 200, "mavlink": {"signing_key_file": "k.key", "require_signing": True},
                            "mission": {"kind": "setpoints", "setpoints": [[0, 1, 1], [10, 2, 1.5]]},
                            "thrust": {"hover_thrust": 0.4}})
    p = tmp_path / "off.toml"
    p.write_text(config_to_toml(off))
    assert load_config(p) == off
    vcfg = veh.config_from_dict({"autopilot": "ardupilot", "params": {"GUID_OPTIONS": 8, "MOT_THST_HOVER": 0.4},
                                 "mavlink": {"tcp_port": 5760},
                                 "mocap": {"dropouts": [[1.0, 0.5, "silent"]], "jumps": [[2.0, 0.0, 0.1, 0.0, 3.0]]},
                                 "sim": {"initial_state": [-2, 0, 1, 0, 0, 0], "start_in_offboard": True}})
    p = tmp_path / "veh.toml"
    p.write_text(veh.config_to_toml(vcfg))
    assert veh.load_config(p) == vcfg
    assert "[params]\nGUID_OPTIONS = 8\n" in veh.config_to_toml(vcfg)  # a table, as a user writes it


def test_no_key_file_is_none_on_both_ends():
    assert OffboardConfig().mavlink.signing_key_file is None
    assert veh.VehicleConfig().mavlink.signing_key_file is None
    assert config_from_dict({"mavlink": {"signing_key_file": ""}}).mavlink.signing_key_file is None  # old spelling
    with pytest.raises(ValueError, match="mavlink.require_signing needs signing_key_file"):
        config_from_dict({"mavlink": {"signing_key_file": "", "require_signing": True}})
    assert "signing_key_file" not in to_dict(OffboardConfig(), drop_none=True)["mavlink"]


def test_one_loader_name_on_both_ends():
    assert veh.config_from_mapping is veh.config_from_dict  # the old name still works
    assert veh.config_from_dict({"physics": {"rate_hz": 500}}).physics.rate_hz == 500.0
