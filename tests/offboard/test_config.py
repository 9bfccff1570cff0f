"""Run configuration: defaults, TOML merge, and rejection of unknown keys and bad values by full key name."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import pytest

import offboard.config as config_module
from offboard.config import OffboardConfig, config_from_dict, config_to_dict, load_config


def test_defaults_follow_design():
    c = OffboardConfig()
    assert c.rate_hz == 250.0 and c.period_s == 0.004
    assert (c.mavlink.system_id, c.mavlink.component_id) == (1, 191)
    assert (c.mavlink.target_system, c.mavlink.target_component) == (1, 1)
    assert c.mavlink.connstr == "udpin:0.0.0.0:14540"
    assert c.failsafe.mocap_timeout_s == 0.2
    assert c.thrust.hover_thrust is None  # read from the vehicle
    assert (c.thrust.thrust_min, c.thrust.thrust_max) == (0.0, 1.0)
    assert c.estimator.attitude_source == "mavlink"
    assert c.mission.kind == "paper" and c.controller == "hsc" and c.params == "sim"
    assert c.lateral.roll_max_deg == 10.0
    assert c.psi_line == 0.0 and c.attitude.tilt_max == pytest.approx(math.radians(35))
    assert c.law_params().m > 0


def test_toml_merges_over_defaults(tmp_path):
    p = tmp_path / "run.toml"
    p.write_text(
        """
rate_hz = 200
controller = "nlb"
params = "exp"
psi_line_deg = 90
lockstep = true

[mavlink]
connstr = "udpout:127.0.0.1:14550"
component_id = 190

[zenoh]
connect = ["tcp/127.0.0.1:7447"]

[estimator]
attitude_source = "mocap"
latency_compensation = true

[thrust]
hover_thrust = 0.42

[failsafe]
mocap_timeout_s = 0.1
[failsafe.geofence]
x_min_m = -5

[mission]
kind = "setpoints"
setpoints = [[0, 1, 1], [10, 2, 1.5]]
duration_s = 20

[sequence]
takeoff_timeout_s = 45

[log]
path = "out.mcap"
"""
    )
    c = load_config(p)
    assert (c.rate_hz, c.controller, c.params, c.lockstep) == (200.0, "nlb", "exp", True)
    assert c.psi_line == pytest.approx(math.pi / 2)
    assert c.mavlink.connstr == "udpout:127.0.0.1:14550" and c.mavlink.component_id == 190
    assert c.mavlink.system_id == 1  # untouched keys keep defaults
    assert c.zenoh.connect == ("tcp/127.0.0.1:7447",)
    assert c.estimator.attitude_source == "mocap" and c.estimator.latency_compensation
    assert c.estimator.position_noise_m == 1e-3
    assert c.thrust.hover_thrust == 0.42
    assert c.failsafe.mocap_timeout_s == 0.1 and c.failsafe.attitude_timeout_s == 0.2
    assert c.failsafe.geofence.x_min_m == -5.0 and c.failsafe.geofence.x_max_m == 6.5
    assert c.mission.setpoints == ((0.0, 1.0, 1.0), (10.0, 2.0, 1.5))
    assert c.sequence.takeoff_timeout_s == 45.0
    assert c.log.path == "out.mcap"


def test_module_docstring_example_loads():
    doc = config_module.__doc__
    example = re.search(r"Example::\n\n(.*?)\n\n[A-Z]", doc, re.S).group(1)
    import textwrap
    import tomllib

    c = config_from_dict(tomllib.loads(textwrap.dedent(example)))
    assert c.failsafe.geofence.x_min_m == -3.0 and c.mission.kind == "setpoints"


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"rate_hz": 0}, "rate_hz must be a finite number >= 1"),
        ({"rate_hz": "fast"}, "rate_hz must be a number, got 'fast'"),
        ({"rat_hz": 100}, "unknown key 'rat_hz'"),
        ({"failsafe": {"mocap_timeout_s": -1}}, "failsafe.mocap_timeout_s must be a finite number > 0"),
        ({"failsafe": {"mocap_timout_s": 1}}, "unknown key 'failsafe.mocap_timout_s'"),
        ({"failsafe": {"geofence": {"z_max_m": -1}}}, "failsafe.geofence.z_min_m must be < z_max_m"),
        ({"failsafe": {"geofence": {"zmax": 1}}}, "unknown key 'failsafe.geofence.zmax'"),
        ({"failsafe": 3}, "failsafe must be a table"),
        ({"mavlink": {"component_id": 300}}, "mavlink.component_id must be an integer in [1, 255]"),
        ({"mavlink": {"component_id": 1.5}}, "mavlink.component_id must be an integer"),
        ({"mavlink": {"flavour": "inav"}}, "mavlink.flavour must be one of"),
        ({"mavlink": {"require_signing": True}}, "mavlink.require_signing needs signing_key_file"),
        ({"zenoh": {"connect": "tcp/1.2.3.4:7447"}}, "zenoh.connect must be an array"),
        ({"zenoh": {"listen": ["localhost"]}}, "zenoh.listen must list endpoints"),
        ({"estimator": {"attitude_source": "imu"}}, "estimator.attitude_source must be one of"),
        ({"estimator": {"latency_compensation": 1}}, "estimator.latency_compensation must be true or false"),
        ({"thrust": {"hover_thrust": 1.5}}, "thrust.hover_thrust must be a finite number"),
        ({"thrust": {"thrust_min": 0.5, "thrust_max": 0.4}}, "thrust.thrust_min must be < thrust_max"),
        ({"lateral": {"roll_max_deg": 50}}, "lateral.roll_max_deg must be a finite number > 0 and <= 45"),
        ({"attitude": {"tilt_max_deg": 65}}, "attitude.tilt_max_deg must be below failsafe.tilt_limit_deg"),
        ({"mission": {"kind": "circle"}}, "mission.kind must be one of"),
        ({"mission": {"setpoints": [[0, 1]]}}, "mission.setpoints[0] must have 3 elements"),
        ({"mission": {"setpoints": [[0, 1, "a"]]}}, "mission.setpoints[0][2] must be a number"),
        ({"sequence": {"min_idle_stream_s": 0.2}}, "sequence.min_idle_stream_s must be >= 1.0"),
        ({"log": {"flush_interval_s": 0.5}}, "log.flush_interval_s must be a finite number > 0 and <= 0.2"),
        ({"controller": "pid"}, "controller: unknown control law 'pid'"),
        ({"controller": "hsc", "params": "nested"}, "params must be a preset of 'hsc'"),
        ({"body": "my body"}, "body: body name"),
        ({"dt_max_s": 0.001}, "dt_min_s < 1/rate_hz < dt_max_s"),
    ],
)
def test_rejections_name_the_full_key(data, message):
    with pytest.raises(ValueError) as err:
        config_from_dict(data)
    assert message in str(err.value)


def test_load_config_file_errors(tmp_path):
    with pytest.raises(ValueError, match="cannot read config"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("rate_hz = = 3\n")
    with pytest.raises(ValueError, match="invalid TOML"):
        load_config(bad)
    bad.write_text("[failsafe]\nmocap_timeout_s = -1\n")
    with pytest.raises(ValueError, match=r"bad\.toml: failsafe\.mocap_timeout_s"):
        load_config(bad)


def test_round_trip_through_dict_and_json():
    c = OffboardConfig()
    d = config_to_dict(c)
    json.dumps(d)  # loggable as /pvtol/config

    def drop_none(obj):
        return {k: drop_none(v) for k, v in obj.items() if v is not None} if isinstance(obj, dict) else obj

    assert config_from_dict(drop_none(d)) == c
    c2 = dataclasses.replace(c, rate_hz=100.0)
    assert config_to_dict(c2)["rate_hz"] == 100.0
