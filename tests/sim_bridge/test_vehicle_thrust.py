"""Thrust demand -> motor command -> force: each autopilot's linearisation and the simulators' motors
(``sim_bridge/thrust_curve.py``), and the default vehicles' true hover thrust vs their hover parameter."""

from __future__ import annotations

import math

import pytest

from interfaces.frames import quat_from_euler
from sim_bridge.config import SimConfig, VehicleConfig
from sim_bridge.setpoints import decode_attitude_target
from sim_bridge.thrust_curve import MotorCurve, ardupilot_actuator, ardupilot_thrust, px4_actuator
from sim_bridge.vehicle_model import VehicleModel


def _sp(thrust: float, theta: float = 0.0):
    return decode_attitude_target(0, 7, quat_from_euler(0.0, theta, 0.0), 0.0, 0.0, 0.0, thrust)


def _hover_sim(autopilot: str, thrust: float, seconds: float = 2.0, **cfg) -> VehicleModel:
    params = (("GUID_OPTIONS", 8),) if autopilot == "ardupilot" else ()
    v = VehicleModel(VehicleConfig(autopilot=autopilot, params=params + tuple(cfg.pop("params", ())),
                                 sim=SimConfig(initial_state=(0, 0, 20.0, 0, 0, 0), start_in_offboard=True), **cfg))
    sp = _sp(thrust)
    for k in range(round(seconds / v.dt)):
        if k % 4 == 0:
            v.autopilot.on_setpoint(v.t, sp)
        v.step()
    return v


def test_ardupilot_linearisation_matches_the_source_formula():
    """AP_Motors_Thrust_Linearization.cpp ``thrust_to_actuator`` / ``apply_thrust_curve_and_volt_scaling`` and the
    inverse ``actuator_to_thrust`` / ``remove_thrust_curve_and_volt_scaling`` (lift_max 1, no battery scaling)."""
    e, lo, hi = 0.65, 0.15, 0.95
    t = 0.367
    ratio = ((e - 1.0) + math.sqrt((1.0 - e) ** 2 + 4.0 * e * t)) / (2.0 * e)
    assert ardupilot_actuator(t, e, lo, hi) == pytest.approx(lo + (hi - lo) * ratio, rel=1e-12)
    assert ardupilot_actuator(0.0, e, lo, hi) == pytest.approx(lo)  # zero thrust: the motors at MOT_SPIN_MIN
    assert ardupilot_actuator(1.0, e, lo, hi) == pytest.approx(hi)
    assert ardupilot_actuator(0.3, 0.0, lo, hi) == pytest.approx(lo + (hi - lo) * 0.3)  # expo 0: linear
    for thrust in (0.0, 0.05, 0.3, 0.367, 0.8, 1.0):
        assert ardupilot_thrust(ardupilot_actuator(thrust, e, lo, hi), e, lo, hi) == pytest.approx(thrust, abs=1e-12)


def test_sitl_motor_inverts_the_matching_linearisation():
    """SIM_Motor.cpp ``pwm_to_command`` + ``calc_thrust``: force = F ((1 - expo) c + expo c^2); with the autopilot's
    MOT_THST_EXPO / SPIN_MIN / SPIN_MAX equal to the frame's (SIM_Frame.h default_model: 0.65, 0.15, 0.95) the
    chain is linear in the thrust demand."""
    motor = MotorCurve(0.65, 0.15, 0.95, 10.0)
    for thrust in (0.0, 0.1, 0.367, 0.39, 0.7, 1.0):
        assert motor.force(ardupilot_actuator(thrust, 0.65, 0.15, 0.95)) == pytest.approx(10.0 * thrust, abs=1e-9)
    assert motor.force(0.1) == 0.0  # below spin_min no thrust
    sih = MotorCurve(0.0, 0.0, 1.0, 20.0)  # PX4 SIH: T = SIH_T_MAX u per motor (sih.cpp)
    assert sih.linear and sih.force(0.4905) == 0.4905 * 20.0


def test_px4_thrust_model_factor():
    """FunctionMotors.hpp ``updateValues``: rel_thrust = f u^2 + (1 - f) u solved for u; THR_MDL_FAC 0 = linear."""
    assert px4_actuator(0.4, 0.0) == 0.4
    u = px4_actuator(0.4, 0.5)
    assert 0.5 * u * u + 0.5 * u == pytest.approx(0.4)
    # on SIH's linear motors a factor > 0 makes the vehicle weaker than asked below full thrust
    v = _hover_sim("px4", 9.81 / 20, 1.0, params=(("THR_MDL_FAC", 0.5),))
    assert v.airframe.zd > 0.5, "u > thrust: more than the hover force"


def test_default_vehicles_hover_below_their_hover_parameter():
    """PX4 SIH (sih.cpp generate_force_and_torques, SIH_T_MAX 5 N x 4, 1 kg) hovers at 0.4905 while MPC_THR_HOVER
    is 0.5; the ArduPilot SITL quad at 0.367 while copter.parm's MOT_THST_HOVER is 0.39 (measured CTUN.ThO)."""
    px4 = VehicleConfig()
    assert px4.param_table().get("MPC_THR_HOVER") == pytest.approx(0.5)
    assert px4.true_airframe.hover_thrust == pytest.approx(0.4905)
    v = _hover_sim("px4", 0.4905)
    assert abs(v.airframe.zd) < 0.01
    v = _hover_sim("px4", 0.5, 2.0)  # SIH's drag (1 N/(m/s), 1 kg): v = a (1 - exp(-t)) towards a terminal a
    assert v.airframe.zd == pytest.approx(9.81 * (0.5 / 0.4905 - 1.0) * (1.0 - math.exp(-2.0)), rel=0.05), "0.5 climbs"

    ap = VehicleConfig(autopilot="ardupilot")
    assert ap.param_table().get("MOT_THST_HOVER") == pytest.approx(0.39)
    assert ap.true_airframe.hover_thrust == 0.367
    v = _hover_sim("ardupilot", 0.367)
    assert abs(v.airframe.zd) < 0.01
    v = _hover_sim("ardupilot", 0.39)
    assert v.airframe.zd == pytest.approx(2.0 * 9.81 * (0.39 / 0.367 - 1.0), rel=0.05), "MOT_THST_HOVER climbs"
    # the true hover scales with the mass on SIH (fixed SIH_T_MAX), and config keys set anything
    assert VehicleConfig().with_overrides(airframe={"mass_kg": 1.5}).true_airframe.hover_thrust == pytest.approx(
        1.5 * 9.81 / 20)
    with pytest.raises(ValueError, match="airframe.hover_thrust"):
        VehicleConfig().with_overrides(airframe={"mass_kg": 2.5})


def test_mismatched_expo_makes_the_thrust_nonlinear():
    """MOT_THST_EXPO 0 (linear) on the SITL quad's expo-0.65 motors: the force is no longer proportional to the
    demand (the SITL motor inverts a curve the autopilot did not apply)."""
    v = _hover_sim("ardupilot", 0.367, 0.5, params=(("MOT_THST_EXPO", 0.0),))
    c = 0.367  # linear: actuator = 0.15 + 0.8 x 0.367, so the motor's c = 0.367
    expected_fraction = 0.35 * c + 0.65 * c * c
    assert v.u1_cmd == pytest.approx(expected_fraction / 0.367 * 9.81, rel=1e-6)  # float32 parameters
    assert v.airframe.zd < -1.0, "it falls: 0.59 of its weight"
