"""Small pure pieces: SET_ATTITUDE_TARGET decoding, parameter tables, flavour encodings, configuration loading,
the telemetry scheduler and the lockstep state machine."""

from __future__ import annotations

import math
import struct

import pytest

from interfaces.frames import quat_from_euler
from interfaces.mavlink import mavlink as M
from interfaces.mavlink import mavutil
from sim_bridge.config import VehicleConfig, config_from_dict, load_config
from sim_bridge.flavours import ARDUPILOT, PX4, flavour_by_name
from sim_bridge.lockstep import LockstepSync
from sim_bridge.params import ParamTable
from sim_bridge.setpoints import decode_attitude_target
from sim_bridge.telemetry import RateScheduler

# -- setpoints ------------------------------------------------------------------------------------------------------


def test_attitude_setpoint_decoding():
    q = quat_from_euler(0.0, 0.2, 0.0)
    sp = decode_attitude_target(40, 7, q, 0.0, 0.0, 0.0, 0.6)
    assert sp.kind == "attitude" and sp.theta_sp == pytest.approx(0.2) and sp.thrust == 0.6
    # roll/yaw are recorded, pitch extracted from the ZYX Euler angles
    sp = decode_attitude_target(40, 7, quat_from_euler(0.1, -0.15, 1.0), 0.0, 0.0, 0.0, 0.5)
    assert sp.theta_sp == pytest.approx(-0.15) and sp.roll_sp == pytest.approx(0.1) and sp.yaw_sp == pytest.approx(1.0)
    # attitude given: rate bits do not matter; mask 0 is attitude + thrust too
    assert decode_attitude_target(0, 0, q, 1.0, 1.0, 1.0, 0.5).kind == "attitude"
    sp = decode_attitude_target(0, 128, (1, 0, 0, 0), 0.1, -0.3, 0.2, 0.5)
    assert sp.kind == "rates" and sp.pitch_rate_sp == -0.3 and sp.rates == (0.1, -0.3, 0.2)
    # thrust clipped and flagged
    sp = decode_attitude_target(0, 7, q, 0, 0, 0, 1.4)
    assert sp.thrust == 1.0 and sp.thrust_clipped


@pytest.mark.parametrize(
    ("mask", "q", "thrust", "reason"),
    [
        (7 | 64, (1, 0, 0, 0), 0.5, "throttle_ignore"),
        (7 | 32, (1, 0, 0, 0), 0.5, "thrust_body"),
        (128 | 2, (1, 0, 0, 0), 0.5, "type_mask"),
        (7, (1, 1, 0, 0), 0.5, "quaternion"),
        (7, (0, 0, 0, 0), 0.5, "quaternion"),
        (7, (1.002, 0, 0, 0), 0.5, "quaternion"),
        (7, (math.nan, 0, 0, 0), 0.5, "nonfinite"),
        (7, (1, 0, 0, 0), math.inf, "nonfinite"),
    ],
)
def test_setpoint_rejects(mask, q, thrust, reason):
    assert decode_attitude_target(0, mask, q, 0.0, 0.0, 0.0, thrust) == reason


def test_float32_quaternion_passes():
    q = [struct.unpack("<f", struct.pack("<f", c))[0] for c in quat_from_euler(0.0, 0.3, 0.7)]
    assert decode_attitude_target(0, 7, q, 0, 0, 0, 0.5).theta_sp == pytest.approx(0.3, abs=1e-6)


# -- flavours and parameters ----------------------------------------------------------------------------------------


def test_px4_custom_modes_decode_with_mavutil():
    for key, name in (("HOLD", "LOITER"), ("LAND", "LAND"), ("OFFBOARD", "OFFBOARD")):
        m = PX4.mode(key)
        assert mavutil.interpret_px4_mode(PX4.base_mode(m, False), m.custom_mode) == name
    assert PX4.decode_set_mode(1, 6, 0) == ("OFFBOARD", M.MAV_RESULT_ACCEPTED)
    assert PX4.decode_set_mode(1, 4, 6) == ("LAND", M.MAV_RESULT_ACCEPTED)
    assert PX4.decode_set_mode(1, 2, 0) == (None, M.MAV_RESULT_TEMPORARILY_REJECTED)
    assert PX4.decode_set_mode(0, 6, 0)[0] is None
    assert PX4.decode_custom_mode(6 << 16) == ("OFFBOARD", M.MAV_RESULT_ACCEPTED)
    assert PX4.base_mode(PX4.mode("OFFBOARD"), True) & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_ardupilot_mode_numbers():
    names = {m.custom_mode: mavutil.mode_mapping_acm[m.custom_mode] for m in ARDUPILOT.modes}
    assert names == {0: "STABILIZE", 2: "ALT_HOLD", 9: "LAND", 20: "GUIDED_NOGPS"}
    assert ARDUPILOT.decode_set_mode(1, 20, 0) == ("GUIDED_NOGPS", M.MAV_RESULT_ACCEPTED)
    assert ARDUPILOT.decode_set_mode(1, 5, 0) == (None, M.MAV_RESULT_FAILED)  # LOITER: not emulated
    assert ARDUPILOT.force_arm_magic == 2989.0 and ARDUPILOT.force_disarm_magic == 21196.0
    with pytest.raises(ValueError, match="autopilot"):
        flavour_by_name("inav")


def test_param_tables_and_wire_encodings():
    px4 = ParamTable("px4", True)
    ap = ParamTable("ardupilot", False, {"GUID_OPTIONS": 8})
    assert "COM_OF_LOSS_T" in px4 and "GUID_TIMEOUT" not in px4
    assert "GUID_TIMEOUT" in ap and "COM_OF_LOSS_T" not in ap
    # PX4 bytewise: the int's bytes in the float; ArduPilot: float(value)
    wire = px4.wire_value("COM_OBL_RC_ACT")
    assert struct.unpack("<i", struct.pack("<f", wire))[0] == 4
    assert px4.decode_wire("COM_OBL_RC_ACT", wire) == 4
    assert ap.wire_value("GUID_OPTIONS") == 8.0 and ap.decode_wire("GUID_OPTIONS", 8.0) == 8
    assert ap.decode_wire("GUID_OPTIONS", 8.5) == 8.5 and ap.decode_wire("GUID_OPTIONS", float("nan")) is None
    assert ap.store("GUID_OPTIONS", 8.5) and ap.stored("GUID_OPTIONS") == 8  # AP_Param::set_float: +0.01, truncated
    assert ap.store("LAND_SPEED", 99999) is False and ap.stored("LAND_SPEED") == 32767  # INT16 held in range
    assert ap.get("LAND_SPEED") == 500  # flown clamped
    # ranges and types
    assert px4.set("MPC_THR_HOVER", 0.0) is not None
    assert px4.set("COM_OBL_RC_ACT", 2.5) is not None
    v0 = px4.version
    assert px4.set("COM_OF_LOSS_T", 0.7) is None and px4.version == v0 + 1
    assert px4.get("COM_OF_LOSS_T") == pytest.approx(0.7)
    assert px4.get("COM_OF_LOSS_T") == struct.unpack("<f", struct.pack("<f", 0.7))[0], "stored as float32"
    with pytest.raises(ValueError, match="params.GUID_OPTIONS"):
        ParamTable("px4", True, {"GUID_OPTIONS": 8})
    with pytest.raises(ValueError, match="params.COM_OF_LOSS_T"):
        ParamTable("px4", True, {"COM_OF_LOSS_T": -1.0})


# -- configuration --------------------------------------------------------------------------------------------------


def test_config_from_toml(tmp_path):
    f = tmp_path / "v.toml"
    f.write_text(
        """
autopilot = "ardupilot"
psi_line_deg = 90.0
[mavlink]
connstr = "udpin:0.0.0.0:14550"
tcp_port = 5760
[airframe]
mass_kg = 1.2
hover_thrust = 0.4
motor_tau_s = 0.02
[params]
GUID_OPTIONS = 8
MOT_THST_HOVER = 0.45
[mocap]
dropouts = [[2.0, 0.5, "untracked"], [5, 1, "silent"]]
[sim]
initial_state = [-2.0, 0.0, 1.0, 0.0, 0.0, 0.0]
start_in_offboard = true
[telemetry]
highres_imu_hz = 50.0
"""
    )
    cfg = load_config(f)
    assert cfg.autopilot == "ardupilot" and cfg.psi_line_rad == pytest.approx(math.pi / 2)
    assert cfg.mavlink.tcp_port == 5760 and cfg.airframe.mass_kg == 1.2
    pp = cfg.airframe.plant_params()
    assert pp.f_max == pytest.approx(1.2 * 9.81 / (2 * 0.4)) and pp.motor_tau_s == 0.02
    table = cfg.param_table()
    assert table.get("GUID_OPTIONS") == 8 and table.get("MOT_THST_HOVER") == pytest.approx(0.45)
    assert cfg.mocap.dropouts == ((2.0, 0.5, "untracked"), (5.0, 1.0, "silent"))
    assert cfg.sim.initial_state == (-2.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    # the hover parameter defaults to the autopilot's real default, not the airframe's true hover thrust (as on the
    # real SITLs: PX4 SIH hovers at 0.4905 with MPC_THR_HOVER 0.5, ArduPilot's quad at 0.367 with 0.39)
    assert VehicleConfig(airframe=cfg.airframe).param_table().get("MPC_THR_HOVER") == pytest.approx(0.5)
    assert VehicleConfig(autopilot="ardupilot").param_table().get("MOT_THST_HOVER") == pytest.approx(0.39)
    assert VehicleConfig().true_airframe.hover_thrust == pytest.approx(9.81 / 20)
    assert VehicleConfig(autopilot="ardupilot").true_airframe.hover_thrust == 0.367


@pytest.mark.parametrize(
    ("data", "key"),
    [
        ({"autopilt": "px4"}, "autopilt"),
        ({"physics": {"rate_hz": -5.0}}, "physics.rate_hz"),
        ({"physics": {"rate_hz": "fast"}}, "physics.rate_hz"),
        ({"mavlink": {"system_id": 0}}, "mavlink.system_id"),
        ({"mavlink": {"tcp_port": True}}, "mavlink.tcp_port"),
        ({"lockstep": {"timeout_s": 0}}, "lockstep.timeout_s"),
        ({"sensors": {"attitude_noise_rad": -1.0}}, "sensors.attitude_noise_rad"),
        ({"sim": {"initial_state": [0, 0, -1, 0, 0, 0]}}, "sim.initial_state"),
        ({"sim": {"start_in_offboard": True}}, "sim.start_in_offboard"),
        ({"params": {"MPC_THR_HOVER": 2.0}}, "params.MPC_THR_HOVER"),
        ({"autopilot": "betaflight"}, "autopilot"),
        ({"mocap": {"dropouts": [[1.0, -1.0, "silent"]]}}, "mocap.dropouts"),
        ({"zenoh": {"listen": ["127.0.0.1:7447"]}}, "zenoh.listen"),
        ({"telemetry": {"attitude_hz": 0}}, "telemetry.attitude_hz"),
        ({"attitude_control": {"tilt_max_deg": 100}}, "attitude_control.tilt_max_deg"),
    ],
)
def test_bad_config_names_the_key(data, key):
    with pytest.raises(ValueError) as err:
        config_from_dict(data)
    assert key in str(err.value)


def test_bad_toml_file(tmp_path):
    f = tmp_path / "x.toml"
    f.write_text("autopilot = ")
    with pytest.raises(ValueError, match="invalid TOML"):
        load_config(f)
    with pytest.raises(ValueError, match="missing.toml"):
        load_config(tmp_path / "missing.toml")


# -- telemetry scheduler --------------------------------------------------------------------------------------------


def test_scheduler_rates_and_intervals():
    s = RateScheduler({30: ("ATTITUDE", 100.0), 32: ("LPN", 30.0), 105: ("IMU", 0.0)}, min_interval_ns=1_000_000)
    counts = {30: 0, 32: 0, 105: 0}
    for k in range(1000):  # 1 s of 1 ms steps
        for mid in s.pop_due(k * 1_000_000):
            counts[mid] += 1
    assert counts == {30: 100, 32: 30, 105: 0}
    assert s.interval_us(105) == -1 and s.interval_us(999) == 0
    assert s.set_interval(105, 20_000, 1_000_000_000) and s.interval_us(105) == 20_000
    assert s.set_interval(30, 100, 1_000_000_000) and s.interval_us(30) == 1000, "raised to one physics step"
    assert s.set_interval(32, -1, 1_000_000_000) and s.interval_us(32) == -1
    assert s.set_interval(32, 0, 1_000_000_000) and s.interval_us(32) == 33333
    assert not s.set_interval(999, 1000, 0)


# -- lockstep state machine -----------------------------------------------------------------------------------------


def test_lockstep_sync_state_machine():
    s = LockstepSync(timeout_s=1.0, resend_s=0.1)
    s.begin(0, wall=0.0)
    assert s.waiting and not s.check_timeout(5.0), "before any answer: wait indefinitely"
    assert s.resend_due(0.15) and not s.resend_due(0.2)
    assert not s.on_setpoint(-1, 5.0) and s.on_setpoint(0, 5.0)
    assert not s.waiting
    s.begin(4, wall=5.01)
    assert not s.on_setpoint(3, 5.02), "an older answer does not release it"
    assert not s.check_timeout(5.9)
    assert s.check_timeout(6.1) and s.realtime and not s.waiting
    s.begin(8, wall=6.2)
    assert not s.waiting
    assert s.on_setpoint(4, 6.3), "an answer to one of the two newest sync points resumes lockstep"
    assert not s.realtime
    s.begin(12, wall=6.4)
    assert s.waiting
    assert s.on_setpoint(12, 6.41) and s.answers == 3 and s.dropouts == 1


def test_readme_toml_example_loads(tmp_path):
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "simulated-vehicle" / "index.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    f = tmp_path / "readme.toml"
    f.write_text(block)
    cfg = load_config(f)
    assert cfg.sim.start_in_offboard and dict(cfg.params) == {"COM_OF_LOSS_T": 0.5}
    defaults = VehicleConfig()
    assert cfg.mavlink == defaults.mavlink and cfg.airframe == defaults.airframe
    assert cfg.telemetry == defaults.telemetry and cfg.lockstep == defaults.lockstep
