"""The autopilots' land detectors (``sim_bridge/land_detector.py``) in the emulated autopilot: what "landed" takes,
what it allows (disarm) and what it reports (EXTENDED_SYS_STATE), pinned to ArduCopter's land_detector.cpp and
PX4's MulticopterLandDetector.cpp."""

from __future__ import annotations

import time

import pytest

from interfaces.frames import quat_from_euler
from sim_bridge.config import VehicleConfig
from sim_bridge.land_detector import ArduCopterLandDetector, Hysteresis, Px4LandDetector
from sim_bridge.setpoints import decode_attitude_target
from sim_bridge.vehicle_model import VehicleModel
from tests.sim_bridge.helpers import Client, LockstepDriver, M, start_vehicle, vehicle_config

PX4_P = {"MPC_THR_MIN": 0.12, "MPC_THR_HOVER": 0.5, "MPC_MANTHR_MIN": 0.08, "LNDMC_Z_VEL_MAX": 0.25,
         "LNDMC_XY_VEL_MAX": 1.5, "LNDMC_ROT_MAX": 20.0}


def _sp(thrust: float, flavour: str):
    return decode_attitude_target(0, 7, quat_from_euler(0.0, 0.0, 0.0), 0, 0, 0, thrust, flavour)


def _run(v: VehicleModel, seconds: float, thrust: float | None) -> list[bool]:
    ap = v.autopilot
    sp = None if thrust is None else _sp(thrust, v.flavour.name)
    seen = []
    for k in range(round(seconds / v.dt)):
        if sp is not None and k % 4 == 0:
            ap.on_setpoint(v.t, sp)
        v.step()
        seen.append(ap.landed)
    return seen


def _armed_in_offboard(autopilot: str, **kw) -> VehicleModel:
    params = (("GUID_OPTIONS", 8), ("DISARM_DELAY", 0)) if autopilot == "ardupilot" else ()
    params = params + tuple(kw.pop("params", ()))
    v = VehicleModel(VehicleConfig().with_overrides(autopilot=autopilot, params=params, **kw))
    ap = v.autopilot
    _run(v, 1.2, 0.0)
    assert ap.command_mode(v.t, v.flavour.offboard_mode, 1) == M.MAV_RESULT_ACCEPTED
    assert ap.command_arm(v.t, True, 0.0, True) == M.MAV_RESULT_ACCEPTED
    return v


def _descend_to_ground(v: VehicleModel, vz_sp: float = -0.5, hover: float = 0.367, limit_s: float = 30.0) -> None:
    """A gentle climb-rate hold on the truth (thrust-as-thrust) until the vehicle rests on the ground."""
    ap = v.autopilot
    for k in range(round(limit_s / v.dt)):
        if v.airframe.on_ground and k > 100:
            return
        if k % 4 == 0:
            thrust = hover * (1.0 + 2.0 * (vz_sp - v.airframe.zd) / 9.81)
            ap.on_setpoint(v.t, _sp(max(0.0, min(1.0, thrust)), v.flavour.name))
        v.step()
    raise AssertionError("did not reach the ground")


# -- units ----------------------------------------------------------------------------------------------------------
def test_hysteresis_is_px4s():
    """lib/hysteresis: false -> true after time_from_false of a steady request, true -> false at once."""
    h = Hysteresis(False, 0.3)
    assert not h.update(True, 0.0) and not h.update(True, 0.29) and h.update(True, 0.3)
    assert not h.update(False, 0.31)
    assert not h.update(True, 0.4) and not h.update(False, 0.5) and not h.update(True, 0.6)
    assert not h.update(True, 0.89) and h.update(True, 0.9)


def test_px4_thresholds_of_multicopter_land_detector():
    """_get_ground_contact_state: thrust <= MPC_THR_MIN + 0.3 (hover - MPC_THR_MIN) = 0.234 without climb-rate
    control; _get_maybe_landed_state: thrust <= MPC_MANTHR_MIN + 0.01 = 0.09; three 1/3 s hysteresis stages."""

    def settle(thrust, seconds=3.0, dt=0.004, **kw):
        d = Px4LandDetector(landed=False)
        t = 0.0
        while t < seconds:
            t += dt
            d.update(t, dt, armed=True, thrust=thrust, climb_rate_control=False, in_descend=False, vx=0.0, vz=0.0,
                     rate=0.0, theta=0.0, p=PX4_P)
        return d

    assert not settle(0.44).ground_contact.state  # 0.88 x hover: in air forever
    d = settle(0.2, seconds=2.0)
    assert d.ground_contact.state and not d.maybe_landed.state and not d.landed.state
    # ... until the hover-thrust estimator, seeing no acceleration at 0.2, turns valid with 0.2 as the hover thrust:
    # then 0.2 is no longer low (0.12 + 0.6 x 0.08)
    assert not settle(0.2, seconds=4.0).ground_contact.state
    d = settle(0.085, seconds=0.95)
    assert d.maybe_landed.state and not d.landed.state  # 1/3 + 1/3 s so far
    assert settle(0.085, seconds=1.05).landed.state
    d = Px4LandDetector(landed=True)
    d.update(0.0, 0.004, armed=True, thrust=0.1, climb_rate_control=False, in_descend=False, vx=0.0, vz=0.0,
             rate=0.0, theta=0.0, p=PX4_P)
    assert not d.landed.state, "take-off detection is immediate: thrust above 0.09"
    # climb-rate control (AUTO.LAND): a commanded descent is needed, and 10 % of the range counts as no thrust
    d = Px4LandDetector(landed=False)
    for k in range(1, 400):
        d.update(k * 0.004, 0.004, armed=True, thrust=0.15, climb_rate_control=True, in_descend=True, vx=0.0,
                 vz=0.0, rate=0.0, theta=0.0, p=PX4_P)
    assert d.landed.state  # 0.15 <= 0.12 + 0.038


def test_ardupilot_throttle_mix_slew_and_conditions():
    """Copter::update_throttle_mix + AC_AttitudeControl_Multi::update_throttle_rpy_mix: the mix rises at 2/s to
    ATC_THR_MIX_MAX when no descent is demanded; with zero throttle it drops to what is used at once; landed after
    LAND_DETECTOR_TRIGGER_SEC of all conditions."""
    d = ArduCopterLandDetector(landed=False)
    kw = dict(armed=True, hover=0.39, manual_throttle=False, landing=False, angle_target=0.0, angle_error=0.0,
              vx=0.0, vz=0.0)
    for _ in range(400):
        d.update(0.0025, throttle=0.0, vel_desired_up=0.0, **kw)
    assert d.mix == pytest.approx(0.5) and not d.land_complete, "vel_desired >= 0: no descent demanded"
    d.update(0.0025, throttle=0.0, vel_desired_up=-0.1, **kw)
    assert d.mix == pytest.approx(0.1), "mix_used is 0 at zero throttle: the mix drops at once"
    for _ in range(round(0.99 / 0.0025)):
        d.update(0.0025, throttle=0.0, vel_desired_up=-0.1, **kw)
    assert not d.land_complete
    for _ in range(10):
        d.update(0.0025, throttle=0.0, vel_desired_up=-0.1, **kw)
    assert d.land_complete
    e = ArduCopterLandDetector(landed=False)
    for _ in range(800):
        e.update(0.0025, throttle=0.05, vel_desired_up=-0.1, **kw)
    assert not e.land_complete, "not at the lower throttle limit"
    f = ArduCopterLandDetector(landed=False)
    for _ in range(800):
        f.update(0.0025, throttle=0.0, vel_desired_up=-0.1, **{**kw, "angle_target": 0.3})
    assert not f.land_complete, "target angle over 15 deg"


# -- PX4 ------------------------------------------------------------------------------------------------------------
def test_px4_near_hover_thrust_on_the_ground_stays_in_air():
    """MulticopterLandDetector in OFFBOARD attitude mode: 0.44 (0.88 x MPC_THR_HOVER) resting on the ground never
    gives ground contact; a MAVLink disarm is refused (Commander::disarm: not landed or maybe landed). Idle thrust
    lands it, and COM_DISARM_LAND disarms after the take-off the 0.44 counted as."""
    v = _armed_in_offboard("px4")
    ap = v.autopilot
    seen = _run(v, 6.0, 0.44)
    assert v.airframe.on_ground and seen[0] and not any(seen[20:])  # take-off detected at the first 0.44
    assert ap.took_off and any("Takeoff detected" in t for _, t in ap.events)
    assert ap.landed_state() == M.MAV_LANDED_STATE_IN_AIR
    assert ap.command_arm(v.t, False, 0.0, True) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert not any(_run(v, 3.0, 0.1)), "0.1 is ground contact but not 'no thrust' (0.09)"
    seen = _run(v, 1.5, 0.0)
    assert seen.index(True) * v.dt == pytest.approx(2.0 / 3.0, abs=0.03)  # 2 x 1/3 s, run at 100 Hz (EKF2 rate)
    assert ap.landed_state() == M.MAV_LANDED_STATE_ON_GROUND and ap.disarm_allowed()
    _run(v, 2.0, 0.0)
    assert not ap.armed and any("Disarmed by auto disarm on land" in t for _, t in ap.events)


def test_px4_hover_thrust_estimate_widens_the_ground_contact_threshold():
    """With a valid hover-thrust estimate (mc_hover_thrust_estimator, in air) ground contact takes 60 % of the range
    to the estimated hover instead of 30 % of the way to MPC_THR_HOVER."""
    d = Px4LandDetector(landed=False)
    t = 0.0
    for _ in range(round(4.0 / 0.004)):
        t += 0.004
        d.update(t, 0.004, armed=True, thrust=0.4905, climb_rate_control=False, in_descend=False, vx=0.0, vz=0.0,
                 rate=0.0, theta=0.0, p=PX4_P)
    assert d.hover_estimate == pytest.approx(0.4905, abs=1e-3)
    for _ in range(100):
        t += 0.004
        d.update(t, 0.004, armed=True, thrust=0.3, climb_rate_control=False, in_descend=False, vx=0.0, vz=0.0,
                 rate=0.0, theta=0.0, p=PX4_P)
    assert d.ground_contact.state  # 0.3 <= 0.12 + 0.6 (0.49 - 0.12) = 0.342 (0.234 without the estimate)


# -- ArduPilot ------------------------------------------------------------------------------------------------------
def test_ardupilot_guided_thrust_never_detects_the_landing():
    """land_detector.cpp needs the throttle mix at its minimum, which update_throttle_mix only allows while
    pos_control's desired vertical velocity is < 0; GUIDED with thrust (GUID_OPTIONS 8) never runs pos_control, so it
    keeps the ~0 of the take-off's init_U_controller: thrust 0 on the ground is not a landing, MAVLink disarm FAILS
    (AP_Arming_Copter::disarm), 21196 disarms. Seen on the real ArduCopter SITL (one of two flights)."""
    v = _armed_in_offboard("ardupilot")
    ap = v.autopilot
    assert ap.landed
    _run(v, 1.5, 0.45)
    assert not ap.landed and v.airframe.z > 0.3
    _descend_to_ground(v)
    seen = _run(v, 8.0, 0.0)
    assert not any(seen) and ap.landed_state() == M.MAV_LANDED_STATE_IN_AIR
    assert ap.detector.mix == pytest.approx(0.5)
    assert ap.command_arm(v.t, False, 0.0, True) == M.MAV_RESULT_FAILED
    assert ap.command_arm(v.t, False, 21196.0, True) == M.MAV_RESULT_ACCEPTED


def test_ardupilot_guided_thrust_lands_when_the_frozen_velocity_is_a_descent():
    """The other real-SITL case: the take-off's init_U_controller caught a negative EKF vz, so a descent counts as
    demanded: thrust 0 on the ground lands after LAND_DETECTOR_TRIGGER_SEC (1 s) and a MAVLink disarm works; a
    thrust above 0 (not at the lower limit) never lands."""
    v = _armed_in_offboard("ardupilot", emulation={"ardupilot_init_vz_m_s": -0.01})
    ap = v.autopilot
    _run(v, 1.5, 0.45)
    _descend_to_ground(v)
    assert not ap.landed
    assert not any(_run(v, 4.0, 0.3)), "0.3 on the ground: not at the lower throttle limit"
    seen = _run(v, 3.0, 0.0)
    assert 1.0 <= seen.index(True) * v.dt <= 2.5  # the trigger second after the touchdown acceleration decays
    assert ap.landed_state() == M.MAV_LANDED_STATE_ON_GROUND
    assert ap.command_arm(v.t, False, 0.0, True) == M.MAV_RESULT_ACCEPTED


def test_ardupilot_guided_climb_rate_and_land_modes_land():
    """In the climb-rate reading of the thrust (GUID_OPTIONS 0) and in LAND, pos_control demands the descent, so the
    land detector works as in any altitude-controlled mode."""
    v = _armed_in_offboard("ardupilot", params=(("GUID_OPTIONS", 0),))
    ap = v.autopilot
    _run(v, 2.0, 0.7)
    assert not ap.landed and v.airframe.z > 0.5
    seen = _run(v, 8.0, 0.2)
    assert any(seen) and ap.landed
    assert ap.command_arm(v.t, False, 0.0, True) == M.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_landed_state_and_disarm_refusal_over_mavlink(autopilot):
    """EXTENDED_SYS_STATE.landed_state follows the land detector, not the ground contact (PX4
    MavlinkStreamExtendedSysState, ArduCopter GCS_MAVLINK_Copter::landed_state)."""
    params = (("GUID_OPTIONS", 8),) if autopilot == "ardupilot" else ()
    cfg, port = vehicle_config(autopilot, params=params)
    c = Client(port, autopilot)
    v = start_vehicle(cfg)
    try:
        drv = LockstepDriver(c)
        drv.step(lambda t: None)
        assert c.set_interval(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 50) == M.MAV_RESULT_ACCEPTED
        drv.run_until(1.2, lambda t: (0.0, 0.0))
        assert c.set_mode(6 if autopilot == "px4" else 20) == M.MAV_RESULT_ACCEPTED
        assert c.arm() == M.MAV_RESULT_ACCEPTED
        t0 = drv.T_ms / 1000
        drv.run_until(t0 + 2.0, lambda t: (0.0, 0.32))  # resting on the ground below hover thrust
        assert v.sim.airframe.on_ground
        assert c.seen.ext.landed_state == M.MAV_LANDED_STATE_IN_AIR
        refused = M.MAV_RESULT_TEMPORARILY_REJECTED if autopilot == "px4" else M.MAV_RESULT_FAILED
        assert c.arm(False) == refused
        assert c.arm(False, force=21196) == M.MAV_RESULT_ACCEPTED
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and c.seen.ext.landed_state != M.MAV_LANDED_STATE_ON_GROUND:
            drv.step(lambda t: (0.0, 0.0))
        assert c.seen.ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND  # disarmed: landed
    finally:
        v.stop()
        v.close()
        c.close()
