"""The two autopilots' land detectors, as pure per-step state machines (time and measurements passed in).

**ArduCopter** (``ArduCopter/land_detector.cpp`` ``Copter::update_land_detector`` and ``Copter::update_throttle_mix``,
``libraries/AC_AttitudeControl/AC_AttitudeControl_Multi.cpp`` ``update_throttle_rpy_mix`` / ``is_throttle_mix_min``):

- disarmed: landed (``land_complete``); armed and landed: the flight mode's take-off clears it (GUIDED: a positive
  thrust or climb rate, ``ModeGuided::angle_control_run``), reported by the autopilot with :meth:`take_off`;
- armed, not landed: landed once, for ``LAND_DETECTOR_TRIGGER_SEC`` = 1 s without interruption, all of: the motors
  at their lower throttle limit (``limit.throttle_lower``: the throttle demand after the angle boost is <= 0,
  ``AP_MotorsMatrix::output_armed_stabilizing``), the throttle mix at its minimum (``is_throttle_mix_min``: the
  mix < 1.25 ATC_THR_MIX_MIN), an attitude target within 15 deg (``LAND_CHECK_LARGE_ANGLE_CD``), an attitude
  error within 30 deg, the 1 Hz low-passed earth-frame acceleration (gravity removed) <= 1 m/s^2
  (``LAND_DETECTOR_ACCEL_MAX``), |vz| < 1 m/s (``LAND_DETECTOR_VEL_Z_MAX``);
- the throttle mix: its target is ATC_THR_MIX_MIN when disarmed or landed, or (manual-throttle modes) with the
  throttle at zero; in autopilot-throttle modes ATC_THR_MIX_MAX (ratio 1) if any of: a large angle request (and
  not landing), a large angle error, the filtered acceleration > 3 m/s^2 (``LAND_CHECK_ACCEL_MOVING``), **or no
  descent demanded: pos_control's desired vertical velocity >= 0**; otherwise the minimum. The mix rises at 2/s and
  falls at 0.5/s, dropping at once to what the motors use (``mix_used``) when that is lower.

The desired vertical velocity is pos_control's. In GUIDED angle control with thrust (GUID_OPTIONS bit 3), pos_control
is not run (``angle_control_run`` calls ``set_throttle_out``, not ``update_U_controller``): its desired velocity keeps
the value the last ``init_U_controller`` gave it: the estimate's vertical velocity at that instant (GUIDED_NOGPS
entry from a mode without altitude control, the take-off from landed, a refused setpoint's ``mode_guided.init``).
On the ground that is ~0 (>= 0), so with thrust the mix never reaches its minimum and ArduCopter **never detects the
landing**: MAVLink disarm is refused (``AP_Arming_Copter::disarm``), only 21196 disarms. Seen on the real SITL: one
GUIDED_NOGPS flight never landed with thrust 0 for 8 s (non-forced disarm FAILED), another, whose take-off instant
caught a slightly negative EKF vz, landed in ~1.5 s. The emulated estimate's vz is exactly 0 on the ground: the
first case, unless ``[emulation] ardupilot_init_vz_m_s`` < 0 (added at every init) picks the second.

**PX4** (``src/modules/land_detector/MulticopterLandDetector.cpp``, ``LandDetector.cpp``): three hysteresis stages of
``land_detection_time / 3`` = 1/3 s each (no distance sensor), false -> true only (true -> false is immediate):

- ground contact: low thrust, thrust <= MPC_THR_MIN + (hover - MPC_THR_MIN) x 0.3 (0.6 while a valid hover-thrust
  estimate exists; hover = the estimate, else MPC_THR_HOVER); with climb-rate control (HOLD, LAND; not OFFBOARD
  attitude/rates) also a commanded descent (>= 1.1 LNDMC_Z_VEL_MAX down) until maybe landed; no vertical movement
  (|vz| < LNDMC_Z_VEL_MAX, x 2.5 once landed), no horizontal movement (|v_xy| <= LNDMC_XY_VEL_MAX);
- maybe landed: thrust <= MPC_MANTHR_MIN + 0.01 without climb-rate control (MPC_THR_MIN + (hover - MPC_THR_MIN)
  x 0.1 with it), no free fall (specific force < 2 m/s^2 for 0.3 s), no rotation (|pitch rate| <= LNDMC_ROT_MAX,
  x 2.5 once landed), ground contact (its hysteresis state);
- landed: maybe landed (its hysteresis state). Disarmed: all true.

So in OFFBOARD a thrust of ~0.88 of hover resting on the ground keeps "in air" forever (measured on the real SIH
SITL: 0.44, 0.3, 0.2 and 0.1 all stayed IN_AIR; 0.08 landed). The hover-thrust estimate
(``mc_hover_thrust_estimator``, armed and in air, any mode) is modelled as a 1 s low-pass of the thrust that would
give zero vertical acceleration, valid after 3 s in the air (its 2 s validity hysteresis after ~1 s of convergence).
"""

from __future__ import annotations

import math

__all__ = ["ArduCopterLandDetector", "Px4LandDetector", "Hysteresis"]

_G = 9.81
_LARGE_ANGLE = math.radians(15.0)  # LAND_CHECK_LARGE_ANGLE_CD 1500
_ANGLE_ERROR = math.radians(30.0)  # LAND_CHECK_ANGLE_ERROR_DEG
_ACCEL_MOVING = 3.0  # LAND_CHECK_ACCEL_MOVING
_ACCEL_MAX = 1.0  # LAND_DETECTOR_ACCEL_MAX
_VEL_Z_MAX = 1.0  # LAND_DETECTOR_VEL_Z_MAX
_TRIGGER_S = 1.0  # LAND_DETECTOR_TRIGGER_SEC
_ACCEL_TAU = 1.0 / (2.0 * math.pi * 1.0)  # LAND_DETECTOR_ACCEL_LPF_CUTOFF 1 Hz


class _Accel:
    """1 Hz low-pass of the earth-frame acceleration from the velocity (``land_accel_ef_filter``)."""

    __slots__ = ("ax", "az", "_vx", "_vz")

    def __init__(self) -> None:
        self.ax = self.az = 0.0
        self._vx: float | None = None
        self._vz = 0.0

    def update(self, vx: float, vz: float, dt: float) -> float:
        if self._vx is not None and dt > 0.0:
            a = dt / (_ACCEL_TAU + dt)
            self.ax += a * ((vx - self._vx) / dt - self.ax)
            self.az += a * ((vz - self._vz) / dt - self.az)
        self._vx, self._vz = vx, vz
        return math.hypot(self.ax, self.az)


class ArduCopterLandDetector:
    __slots__ = ("land_complete", "count_s", "mix", "mix_desired", "mix_min", "mix_max", "_accel", "accel_norm")

    def __init__(self, landed: bool = True, mix_min: float = 0.1, mix_max: float = 0.5) -> None:
        self.land_complete = landed
        self.count_s = 0.0
        self.mix_min = mix_min
        self.mix_max = mix_max
        self.mix = mix_min if landed else mix_max
        self.mix_desired = self.mix
        self._accel = _Accel()
        self.accel_norm = 0.0

    def take_off(self) -> None:
        """The flight mode cleared ``land_complete`` (``set_land_complete(false)``)."""
        self.land_complete = False
        self.count_s = 0.0

    def update(
        self,
        dt: float,
        *,
        armed: bool,
        throttle: float,
        hover: float,
        manual_throttle: bool,
        landing: bool,
        angle_target: float,
        angle_error: float,
        vx: float,
        vz: float,
        vel_desired_up: float,
    ) -> bool:
        """One main-loop step; returns ``land_complete``. ``throttle``: the last demand after the angle boost."""
        acc = self.accel_norm = self._accel.update(vx, vz, dt)
        # update_throttle_mix (the desired mix), then update_throttle_rpy_mix (the slew)
        if not armed or self.land_complete:
            desired = self.mix_min
        elif manual_throttle:
            desired = self.mix_min  # no RC: channel_throttle->get_control_in() <= 0
        else:
            large_request = abs(angle_target) > _LARGE_ANGLE
            if (large_request and not landing) or angle_error > _ANGLE_ERROR or acc > _ACCEL_MOVING \
                    or vel_desired_up >= 0.0:
                desired = self.mix_max  # set_throttle_mix_max(get_vel_U_control_ratio() = 1)
            else:
                desired = self.mix_min
        self.mix_desired = desired
        mix = self.mix
        if mix < desired:
            mix += min(2.0 * dt, desired - mix)
        elif mix > desired:
            mix -= min(0.5 * dt, mix - desired)
            thr = throttle if throttle > 0.0 else 0.0  # no mixer headroom raise is modelled: out = in
            mix_used = 0.0 if thr < hover else thr / hover
            mix = min(mix, max(mix_used, desired))
        self.mix = 0.1 if mix < 0.1 else (5.0 if mix > 5.0 else mix)
        # update_land_detector
        if not armed:
            self.land_complete = True
            self.count_s = 0.0
            return True
        if self.land_complete:
            return True
        if (
            throttle <= 0.0
            and self.mix < 1.25 * self.mix_min
            and abs(angle_target) <= _LARGE_ANGLE
            and angle_error <= _ANGLE_ERROR
            and acc <= _ACCEL_MAX
            and abs(vz) < _VEL_Z_MAX
        ):
            if self.count_s < _TRIGGER_S - 1e-9:
                self.count_s += dt
            else:
                self.land_complete = True
                self.count_s = 0.0
        else:
            self.count_s = 0.0
        return self.land_complete


class Hysteresis:
    """``systemlib::Hysteresis`` with a time from false to true (true -> false at once)."""

    __slots__ = ("state", "_requested", "_since", "time_from_false")

    def __init__(self, state: bool, time_from_false: float) -> None:
        self.state = state
        self._requested = state
        self._since = 0.0
        self.time_from_false = time_from_false

    def update(self, new: bool, t: float) -> bool:
        if new != self.state:
            if new != self._requested:
                self._requested = new
                self._since = t
            if not new or t - self._since >= self.time_from_false - 1e-9:
                self.state = new
        else:
            self._requested = new
        return self.state


class Px4LandDetector:
    __slots__ = ("ground_contact", "maybe_landed", "landed", "freefall", "_accel", "hover_estimate", "_hte",
                 "_hte_in_air_s", "_hte_valid_t")

    def __init__(self, landed: bool = True) -> None:
        third = 1.0 / 3.0  # land_detection_time (1 s, no distance sensor) / 3
        self.ground_contact = Hysteresis(landed, third)
        self.maybe_landed = Hysteresis(landed, third)
        self.landed = Hysteresis(landed, third)
        self.freefall = Hysteresis(False, 0.3)
        self._accel = _Accel()
        self.hover_estimate: float | None = None
        """The hover thrust the land detector uses: the estimator's last valid estimate (None: never valid yet;
        ``_update_topics`` takes ``hover_thrust_estimate`` only when ``valid``)."""
        self._hte: float | None = None
        self._hte_in_air_s = 0.0
        self._hte_valid_t: float | None = None

    def _hover_estimator(self, t: float, dt: float, armed: bool, thrust: float, theta: float) -> None:
        if not armed or self.landed.state:
            self._hte_in_air_s = 0.0
            return
        self._hte_in_air_s += dt
        c = math.cos(theta)
        a_up = self._accel.az
        if thrust > 0.0 and c > 0.3:
            target = thrust * c * _G / (_G + a_up) if _G + a_up > 1.0 else thrust
            est = self._hte if self._hte is not None else target
            self._hte = est + dt / (1.0 + dt) * (target - est)
        if self._hte_in_air_s >= 3.0 and self._hte is not None:
            self._hte_valid_t = t
            self.hover_estimate = min(0.9, max(0.1, self._hte))

    def update(
        self,
        t: float,
        dt: float,
        *,
        armed: bool,
        thrust: float,
        climb_rate_control: bool,
        in_descend: bool,
        vx: float,
        vz: float,
        rate: float,
        theta: float,
        p,
    ) -> bool:
        """One step; returns ``landed``. ``p``: MPC_THR_MIN, MPC_THR_HOVER, MPC_MANTHR_MIN, LNDMC_* (a mapping)."""
        self._accel.update(vx, vz, dt)
        self._hover_estimator(t, dt, armed, thrust, theta)
        # _get_freefall_state: the specific force (accelerometer norm) < 2 m/s^2
        sf = math.hypot(self._accel.ax, self._accel.az + _G)
        ff = self.freefall.update(sf < 2.0 and armed, t)
        landed_before = self.landed.state
        thr_min = p["MPC_THR_MIN"]
        hte_valid = self._hte_valid_t is not None and t - self._hte_valid_t < 1.0
        hover = self.hover_estimate if self.hover_estimate is not None else p["MPC_THR_HOVER"]
        # _get_ground_contact_state
        vz_max = p["LNDMC_Z_VEL_MAX"] * (2.5 if landed_before else 1.0)
        vertical_movement = abs(vz) >= vz_max
        horizontal_movement = abs(vx) > p["LNDMC_XY_VEL_MAX"]
        low_thrust = thrust <= thr_min + (hover - thr_min) * (0.6 if hte_valid else 0.3)
        contact = low_thrust
        if climb_rate_control and not self.maybe_landed.state and not landed_before:
            contact = contact and in_descend
        contact = not armed or (contact and not horizontal_movement and not vertical_movement)
        gc = self.ground_contact.update(contact, t)
        # _get_maybe_landed_state
        min_thrust = thr_min + (hover - thr_min) * 0.1 if climb_rate_control else p["MPC_MANTHR_MIN"] + 0.01
        rot_max = math.radians(p["LNDMC_ROT_MAX"]) * (2.5 if landed_before else 1.0)
        maybe = not armed or (thrust <= min_thrust and not ff and abs(rate) <= rot_max and gc)
        ml = self.maybe_landed.update(maybe, t)
        return self.landed.update(not armed or ml, t)
