"""Fault options of the simulated vehicle (issue 6): config validation, the weak motor and inertia error in the
plant / attitude loop, and the autopilot reboot mid-flight (pure ``VehicleModel``, then over real UDP in lockstep)."""

from __future__ import annotations

import math
import random
import time

import pytest

from sim_bridge.airframe import Airframe
from sim_bridge.config import AirframeConfig, MocapConfig, SimConfig, VehicleConfig, config_from_dict
from sim_bridge.plant import Plant, PlantParams
from sim_bridge.vehicle_model import VehicleModel
from tests.sim_bridge.helpers import Client, LockstepDriver, M, start_vehicle, vehicle_config


# -- config ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("data", "key"),
    [
        ({"mocap": {"dropouts": [[1.0, 0.5, "stuck"]]}}, "mocap.dropouts"),
        ({"mocap": {"occlusion_rate_hz": -1.0}}, "mocap.occlusion_rate_hz"),
        ({"mocap": {"occlusion_mean_s": 0.0}}, "mocap.occlusion_mean_s"),
        ({"mocap": {"occlusion_mean_s": 0.2, "occlusion_max_s": 0.1}}, "mocap.occlusion_max_s"),
        ({"mocap": {"occlusion_mode": "gone"}}, "mocap.occlusion_mode"),
        ({"mocap": {"jumps": [[1.0, 0.0, 0.2]]}}, "mocap.jumps"),
        ({"mocap": {"jumps": [[-1.0, 0.0, 0.2, 0.0]]}}, "mocap.jumps"),
        ({"mocap": {"jumps": [[1.0, 0.0, "x", 0.0]]}}, "mocap.jumps[0][2]"),
        ({"airframe": {"motor_efficiency": [1.0, 1.2]}}, "airframe.motor_efficiency"),
        ({"airframe": {"motor_efficiency": [1.0]}}, "airframe.motor_efficiency"),
        ({"airframe": {"tuned_inertia_kgm2": 0.0}}, "airframe.tuned_inertia_kgm2"),
        ({"sim": {"reboot_at_s": -1.0}}, "sim.reboot_at_s"),
        ({"sim": {"reboot_duration_s": 0.0}}, "sim.reboot_duration_s"),
    ],
)
def test_bad_fault_options_name_the_key(data, key):
    with pytest.raises(ValueError) as err:
        config_from_dict(data)
    assert key in str(err.value)


def test_fault_options_from_toml_mapping():
    cfg = config_from_dict({
        "mocap": {"dropouts": [[12.0, 0.5, "frozen"]], "occlusion_rate_hz": 2.0, "occlusion_mode": "silent",
                  "jumps": [[12.0, 0.0, 0.2, -0.1], [14.0, 1.0, 0.0, 0.0, 2.0, -90.0]]},
        "airframe": {"motor_efficiency": [0.8, 1.0], "inertia_kgm2": 1.5, "tuned_inertia_kgm2": 1.0},
        "sim": {"reboot_at_s": 12.0, "reboot_duration_s": 2.5},
    })
    assert cfg.mocap.pose_jumps() == (
        (12.0, None, 0.2, 0.0, -0.1, 0.0, 0.0),  # duration 0 = for good
        (14.0, 1.0, 0.0, 0.0, 0.0, math.radians(2.0), math.radians(-90.0)),
    )
    p = cfg.airframe.plant_params()
    assert p.motor_efficiency == (0.8, 1.0) and p.weak_motor and p.J == 1.5
    assert cfg.true_airframe.autopilot_inertia_kgm2 == 1.0
    assert AirframeConfig(inertia_kgm2=1.5).autopilot_inertia_kgm2 == 1.5  # tuned for the airframe it flies
    assert cfg.sim == SimConfig(reboot_at_s=12.0, reboot_duration_s=2.5)
    assert MocapConfig().occlusion_rate_hz == 0.0 and not AirframeConfig().plant_params().weak_motor


# -- weak motor -----------------------------------------------------------------------------------------------------
WEAK = [
    PlantParams(motor_efficiency=(0.8, 1.0)),  # ideal actuators otherwise
    PlantParams(f_max=9.81, motor_efficiency=(1.0, 0.7)),
    PlantParams.flight(motor_efficiency=(0.85, 0.95)),
]


@pytest.mark.parametrize("params", WEAK, ids=["ideal", "limits", "flight"])
def test_weak_motor_airframe_equals_plant(params):
    state = (0.0, 0.1, 20.0, -0.2, 0.02, 0.1)
    forces = (0.5 * params.m * params.g,) * 2
    plant = Plant(params, state, motor_forces=forces)
    af = Airframe(params, 0.5, state, forces)
    rng = random.Random(3)
    for _ in range(1000):
        u1, u2 = rng.uniform(0.0, 2.5 * params.m * params.g), rng.uniform(-1.0, 1.0)
        plant.step(u1, u2, 0.001)
        af.step(u1, u2, 0.001)
        assert af.state6 == plant.state.as_tuple() and (af.f1, af.f2) == plant.motor_forces


def test_weak_front_motor_delivers_its_fraction_and_pitches_the_nose_down():
    p = PlantParams(f_max=10.0, motor_efficiency=(0.8, 1.0))
    plant = Plant(p, (0.0, 0.0, 10.0, 0.0, 0.0, 0.0))
    plant.step(12.0, 0.0, 0.01)  # 6 N asked of each motor
    assert plant.motor_commands == (6.0, 6.0)
    assert plant.motor_forces == pytest.approx((4.8, 6.0))
    u1, u2 = plant.thrust_torque()
    assert u1 == pytest.approx(10.8) and u2 < 0  # lift lost, nose-down torque (motor 1 is the FRONT)
    assert plant.state.thetadot < 0
    plant.step(40.0, 0.0, 0.01)  # the limit shrinks with it: 0.8 * 10 N
    assert plant.motor_forces == pytest.approx((8.0, 10.0)) and plant.clipped
    with pytest.raises(ValueError, match="motor_efficiency"):
        PlantParams(motor_efficiency=(0.0, 1.0))


def _hover_sim(t_s: float, **airframe) -> VehicleModel:
    cfg = VehicleConfig().with_overrides(
        airframe=airframe, sim={"initial_state": (0.0, 0.0, 1.0, 0.0, 0.0, 0.0), "start_in_offboard": True})
    sim = VehicleModel(cfg)
    for _ in range(round(t_s / sim.dt)):
        sim.step()
    return sim


def test_the_attitude_loop_absorbs_a_weak_motor_but_the_lift_is_lost():
    # OFFBOARD with no setpoint yet: the emulated autopilot holds level at the REPORTED hover thrust (open loop in z)
    sim = _hover_sim(1.0, motor_efficiency=(0.8, 1.0))
    af = sim.airframe
    # ... within 3 deg after 1 s: on the real airframe (J 0.025 kg m^2) the weak motor costs 8.7 rad/s^2, which the
    # rate integrator (10/s^2) takes seconds to carry (it held 0.3 deg at the paper's J = 1)
    assert not af.on_ground and abs(af.th) < 0.05 and abs(af.thd) < 0.05 and sim.controller.integral > 3.0
    assert af.f1 == pytest.approx(af.f2, rel=0.02) and sim.u2_cmd > 0  # ... asking more of the weak front motor
    assert af.f1 + af.f2 < 0.92 * af.params.m * af.params.g  # ~11 % of the lift is lost: it sinks
    assert af.zd < -0.5


# -- inertia error --------------------------------------------------------------------------------------------------
def _pitch_step(airframe: dict, t_s: float = 0.4) -> list[float]:
    """Pitch trajectory of the emulated attitude loop after a 0.01 rad step (small: no torque saturation)."""
    # SIH's angular damping (drag_kdw, absolute N m s) would act differently on each inertia: off here
    cfg = VehicleConfig().with_overrides(airframe={"drag_kdw": 0.0, **airframe},
                                         attitude_control={"rate_i_per_s2": 0.0})
    sim = VehicleModel(cfg)
    ctrl, af = sim.controller, sim.airframe
    af.z, af.on_ground = 10.0, False
    out = []
    for _ in range(round(t_s / sim.dt)):
        rate_sp = ctrl.rate_setpoint(0.01, af.th)
        u2 = sim.frame.autopilot_inertia_kgm2 * ctrl.angular_accel(rate_sp, af.thd, sim.dt)  # the tuned inertia
        af.step(af.params.m * af.params.g, u2, sim.dt)
        out.append(af.th)
    return out


def test_inertia_error_is_hidden_by_a_tuned_autopilot_and_slows_an_untuned_one():
    nominal = _pitch_step({})
    tuned = _pitch_step({"inertia_kgm2": 1.5})
    untuned = _pitch_step({"inertia_kgm2": 1.5, "tuned_inertia_kgm2": 1.0})
    light = _pitch_step({"inertia_kgm2": 0.5, "tuned_inertia_kgm2": 1.0})
    assert _pitch_step({"inertia_scale": 1.5}) == pytest.approx(_pitch_step({"inertia_kgm2": 0.0375,
                                                                             "tuned_inertia_kgm2": 0.025}), abs=1e-12)
    assert tuned == pytest.approx(nominal, abs=1e-9)
    k = round(0.1 / 0.001)  # 0.1 s after the step
    assert untuned[k] < 0.9 * nominal[k] < 0.9 * light[k]


# -- reboot (pure) --------------------------------------------------------------------------------------------------
def test_vehicle_sim_power_off_drops_and_boot_starts_afresh():
    cfg = VehicleConfig().with_overrides(sim={"initial_state": (0.0, 0.0, 1.0, 0.0, 0.0, 0.0),
                                              "start_in_offboard": True})
    sim = VehicleModel(cfg)
    for _ in range(500):
        sim.step()
    assert sim.autopilot.armed and sim.airframe.z > 0.9
    sim.params.set("MPC_THR_HOVER", 0.6)
    sim.power_off()
    for _ in range(1000):
        sim.step()
    af = sim.airframe
    assert af.on_ground and af.f1 + af.f2 < 0.01 and af.impacts == 1  # fell 1 m with the motors off
    sim.boot()
    assert sim.t_ns == 0 and sim.boots == 2 and sim.powered
    assert not sim.autopilot.armed and sim.autopilot.mode.behaviour != "offboard"
    assert sim.params.get("MPC_THR_HOVER") == 0.5  # from the config again, not the value set in flight
    sim.step()
    assert sim.t_ns == sim.dt_ns


# -- reboot over MAVLink, lockstep ----------------------------------------------------------------------------------
def test_lockstep_reboot_goes_silent_falls_and_boots_disarmed_with_a_new_clock():
    cfg, port = vehicle_config(
        "px4", sim={"initial_state": (0.0, 0.0, 1.0, 0.0, 0.0, 0.0), "start_in_offboard": True,
                    "reboot_at_s": 0.5, "reboot_duration_s": 0.8})
    c = Client(port)
    v = start_vehicle(cfg)
    try:
        drv = LockstepDriver(c, rate_hz=250.0)
        drv.run_until(0.49, lambda t: (0.0, 0.5))
        assert c.seen.modes == ["OFFBOARD"] and v.truth()[1][2] > 0.9
        # the next sync comes from the new boot: time_boot_ms restarted, after 0.8 s of sim time without syncs
        att = c.wait_for("ATTITUDE", 3.0, lambda m: m.time_boot_ms < 400)
        assert att.time_boot_ms == 0
        stats = v.stats()
        assert stats["world_time_s"] == pytest.approx(1.3, abs=0.02) and stats["sim_time_s"] == 0.0
        assert stats["vehicle_counters"]["reboots"] == 1
        assert v.truth()[1][2] == 0.0  # on the ground (the world went on while the autopilot was down)
        drv.T_ms = -1  # follow the new clock
        for _ in range(120):
            drv.step(lambda t: (0.0, 0.5))
        hb = c.wait_for("HEARTBEAT", 2.0)
        assert hb.get_srcSystem() == 1 and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert c.mode_name(hb) != "OFFBOARD"
        assert 1100 <= drv.T_ms <= 1300  # the stream rates are the config's again: ATTITUDE 100 Hz, not 250
    finally:
        v.stop()
        v.close()
        c.close()


# -- reboot over MAVLink, real time ---------------------------------------------------------------------------------
@pytest.mark.realtime  # the silence is measured on the wall clock
def test_real_time_reboot_is_silent_on_the_wall_clock_then_time_boot_ms_restarts():
    cfg, port = vehicle_config("px4", lockstep=False, sim={"reboot_at_s": 0.4, "reboot_duration_s": 0.5})
    c = Client(port)
    v = start_vehicle(cfg)
    try:
        arrivals = []  # (wall, time_boot_ms) of every ATTITUDE
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.5:
            m = c.recv(0.05)
            if m is not None and m.get_type() == "ATTITUDE":
                arrivals.append((time.monotonic() - t0, m.time_boot_ms))
        gaps = [(b[0] - a[0], a[1], b[1]) for a, b in zip(arrivals, arrivals[1:], strict=False)]
        gap, before_ms, after_ms = max(gaps)
        assert 0.4 < gap < 0.7  # silent for the 0.5 s (wall clock in real time)
        assert 350 <= before_ms <= 400 and after_ms <= 20  # the new boot's clock starts over
        assert v.stats()["vehicle_counters"]["reboots"] == 1
    finally:
        v.stop()
        v.close()
        c.close()
