"""Which telemetry streams the emulated autopilot sends, and how a client changes them, per flavour.

Boot rates (``boot_rates_hz``), from the real sources:

- **PX4**, the offboard/API link (``mavlink start -u 14580 ... -m onboard -o 14540`` in
  ``ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink``) runs in MAVLINK_MODE_ONBOARD, whose defaults are
  ``Mavlink::configure_streams_to_default`` (``src/modules/mavlink/mavlink_main.cpp``, ``case MAVLINK_MODE_ONBOARD``):
  HIGHRES_IMU 50, LOCAL_POSITION_NED 30, ATTITUDE 100, ATTITUDE_QUATERNION 50, ATTITUDE_TARGET 10,
  EXTENDED_SYS_STATE 5, SYS_STATUS 5, ALTITUDE 10, VFR_HUD 10, BATTERY_STATUS 0.5, HOME_POSITION 0.5 and
  GLOBAL_POSITION_INT 50 Hz (the last two send only with a global position, ``sim_bridge.home``; and many this
  vehicle has no data for: ODOMETRY, TIMESYNC, ...); the
  HEARTBEAT at 1 Hz. HIL_STATE_QUATERNION is not in the list (the vehicle does not send it at all). Measured on the
  real PX4 SIH SITL (instance 5, onboard link): the same set at those rates.
- **ArduPilot Copter**: every ``MAVn_*`` (formerly ``SRn_*``) stream rate defaults to 0 for Copter
  (``AP_MAV_DEFAULT_STREAM_RATE_*`` = 0 in ``libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp``), so only the
  HEARTBEAT goes out unasked (``GCS_MAVLINK::initialise_message_intervals_from_streamrates``, GCS_Common.cpp, sets
  it to 1000 ms on every link); STATUSTEXT and command replies are not streams. The groups this vehicle emulates
  (``STREAM_*_msgs[]`` in GCS_MAVLink_Parameters.cpp): EXTRA1 holds ATTITUDE (``MAV1_EXTRA1``), POSITION holds
  LOCAL_POSITION_NED and GLOBAL_POSITION_INT (``MAV1_POSITION``), EXTENDED_STATUS holds SYS_STATUS
  (``MAV1_EXT_STAT``), EXTRA2 VFR_HUD (``MAV1_EXTRA2``), EXTRA3 BATTERY_STATUS and EKF_STATUS_REPORT
  (``MAV1_EXTRA3``); the parameters (INT16, Hz) are read once at boot (``GCS_MAVLINK::update_send``).
  EXTENDED_SYS_STATE, ATTITUDE_QUATERNION, ATTITUDE_TARGET, HIGHRES_IMU and HOME_POSITION are in no group: only
  SET_MESSAGE_INTERVAL starts them. Streams one flavour lacks (``sim_bridge.extra_telemetry.FLAVOUR_ONLY``) are
  DENIED by the other.
- ``[telemetry] defaults = "always_on"`` restores this vehicle's old, kinder defaults for both flavours (ATTITUDE
  100, ATTITUDE_QUATERNION 100, LOCAL_POSITION_NED 30, ATTITUDE_TARGET 10, SYS_STATUS 1, EXTENDED_SYS_STATE 5);
  a rate set in ``[telemetry]`` overrides either.
- **Lockstep** (our own invention, docs/contracts.md): the sync point is the ATTITUDE emission, so in lockstep
  ATTITUDE is on from boot at ``telemetry.attitude_hz`` (default 100 Hz) in both flavours, as if the client had
  requested it before the first sync; it cannot be switched off there (SET_MESSAGE_INTERVAL -1 is DENIED, a
  REQUEST_DATA_STREAM stop leaves it on). The ground-station streams of ``sim_bridge.extra_telemetry`` (BATTERY_STATUS,
  VFR_HUD, ALTITUDE, ...) are off at boot in lockstep (on request as usual): extra traffic at every sync point made
  the loop's start-up timing, and so lockstep flights, vary. Everything else follows the flavour.

Changes (``StreamControl``):

- SET_MESSAGE_INTERVAL (``-1`` off, ``0`` default, ``> 0`` the interval [us]). ArduPilot
  (``GCS_MAVLINK::set_message_interval``, GCS_Common.cpp): an interval below -1 is DENIED; intervals are whole
  milliseconds (``interval_us / 1000``, sub-millisecond ones become 1 ms, over 60 s become 60 s); one the 400 Hz
  main loop cannot serve (``cap_message_interval``: ``interval_ms * 800 < loop period [us]``, i.e. under ~3.1 ms)
  is DENIED with the STATUSTEXT "Requested rate for message ID %u too fast. Increase SCHED_LOOP_RATE"; ``0``
  restores the message's group rate (``get_default_interval_for_ap_message``), 1 Hz for HEARTBEAT, off for a message
  in no group. PX4: ``0`` restores the onboard default.
- REQUEST_DATA_STREAM (ArduPilot only, ``GCS_MAVLINK::handle_request_data_stream``, GCS_Param.cpp): start_stop 1
  sets the group's ``MAV1_*`` rate to ``req_message_rate`` and re-initialises its messages' intervals
  (``1000 / rate`` ms), start_stop 0 sets it to 0 (off), MAV_DATA_STREAM_ALL sets every group; other start_stop
  values are ignored. No reply. PX4 ignores the message (it is not handled in ``mavlink_receiver.cpp``).
"""

from __future__ import annotations

import logging
import math

from interfaces.mavlink import mavlink
from sim_bridge.extra_telemetry import EXTRA_STREAM_IDS, FLAVOUR_ONLY
from sim_bridge.telemetry import RateScheduler
from sim_bridge.telemetry_messages import STREAM_IDS

__all__ = [
    "PX4_ONBOARD_HZ",
    "ARDUPILOT_HZ",
    "ALWAYS_ON_HZ",
    "ARDUPILOT_GROUPS",
    "LOCKSTEP_ATTITUDE_HZ",
    "boot_rates_hz",
    "StreamControl",
]

log = logging.getLogger("sim_bridge.vehicle")
M = mavlink

PX4_ONBOARD_HZ = {
    "heartbeat_hz": 1.0,
    "sys_status_hz": 5.0,
    "extended_sys_state_hz": 5.0,
    "local_position_ned_hz": 30.0,
    "attitude_target_hz": 10.0,
    "highres_imu_hz": 50.0,
    "attitude_quaternion_hz": 50.0,
    "battery_status_hz": 0.5,
    "vfr_hud_hz": 10.0,
    "altitude_hz": 10.0,
    "global_position_int_hz": 50.0,
    "ekf_status_report_hz": 0.0,
    "home_position_hz": 0.5,
    "attitude_hz": 100.0,
}
"""PX4 ``configure_streams_to_default``, MAVLINK_MODE_ONBOARD (mavlink_main.cpp), for the streams emulated here."""

ARDUPILOT_HZ = dict.fromkeys(PX4_ONBOARD_HZ, 0.0) | {"heartbeat_hz": 1.0}
"""ArduPilot Copter with every ``MAVn_*`` rate at its default 0: the heartbeat only."""

ALWAYS_ON_HZ = {
    "heartbeat_hz": 1.0,
    "sys_status_hz": 1.0,
    "extended_sys_state_hz": 5.0,
    "local_position_ned_hz": 30.0,
    "attitude_target_hz": 10.0,
    "highres_imu_hz": 0.0,
    "attitude_quaternion_hz": 100.0,
    "battery_status_hz": 0.0,
    "vfr_hud_hz": 0.0,
    "altitude_hz": 0.0,
    "global_position_int_hz": 0.0,
    "ekf_status_report_hz": 0.0,
    "home_position_hz": 0.0,
    "attitude_hz": 100.0,
}
"""This vehicle's defaults before it followed the autopilots (``[telemetry] defaults = "always_on"``)."""

ARDUPILOT_GROUPS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: ("MAV1_EXT_STAT", ("sys_status_hz",)),
    M.MAV_DATA_STREAM_POSITION: ("MAV1_POSITION", ("local_position_ned_hz", "global_position_int_hz")),
    M.MAV_DATA_STREAM_EXTRA1: ("MAV1_EXTRA1", ("attitude_hz",)),
    M.MAV_DATA_STREAM_EXTRA2: ("MAV1_EXTRA2", ("vfr_hud_hz",)),
    M.MAV_DATA_STREAM_EXTRA3: ("MAV1_EXTRA3", ("battery_status_hz", "ekf_status_report_hz")),
}
"""MAV_DATA_STREAM id -> (rate parameter, the streams of this vehicle in that group)."""

LOCKSTEP_ATTITUDE_HZ = 100.0
"""ATTITUDE (the lockstep sync) rate at boot in lockstep when ``telemetry.attitude_hz`` is not set."""

_AP_LOOP_PERIOD_US = 2500
"""ArduCopter's main loop (SCHED_LOOP_RATE 400 Hz): ``cap_message_interval`` compares against it."""
_ID_ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
_ID_HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
MAX_INTERVAL_US = 2**31 - 1
"""Largest message interval the vehicle accepts (MESSAGE_INTERVAL.interval_us is an int32)."""


def boot_rates_hz(cfg, params, *, lockstep: bool) -> dict[str, float]:
    """Stream rates [Hz] at boot by ``[telemetry]`` key, for the flavour of ``cfg`` (see the module docstring).

    ``params``: the autopilot's parameter table (ArduPilot's ``MAV1_*`` group rates are read from it).
    """
    tel = cfg.telemetry
    if tel.defaults == "always_on":
        rates = dict(ALWAYS_ON_HZ)
    elif cfg.autopilot == "px4":
        rates = dict(PX4_ONBOARD_HZ)
    else:
        rates = dict(ARDUPILOT_HZ)
        for param, keys in ARDUPILOT_GROUPS.values():
            for key in keys:
                rates[key] = _ap_group_hz(int(params.get(param)))
    if lockstep:
        # The sync datagrams stay what they were before these streams existed: more traffic at each sync point
        # shifts when the loop's start-up parameter reads complete against its ticks, and lockstep flights must
        # repeat exactly (tests/e2e test_lockstep_flights_are_deterministic). A client asks for them if it wants.
        for key in EXTRA_STREAM_IDS:
            rates[key] = 0.0
    for key in rates:
        value = getattr(tel, key)
        if value is not None:
            rates[key] = float(value)
    if lockstep and rates["attitude_hz"] <= 0:
        rates["attitude_hz"] = LOCKSTEP_ATTITUDE_HZ
    return rates


def _ap_group_hz(rate: int) -> float:
    """A ``MAV1_*`` group rate [Hz] as the rate its messages get: ``GCS_MAVLINK::get_interval_for_stream`` takes
    ``1000 / rate`` whole milliseconds (0 for rate 0, and also for rates over 1000 Hz: 0 ms removes the message),
    which ``set_ap_message_interval`` raises to what the 400 Hz loop serves (``cap_message_interval``: 3 ms)."""
    if rate <= 0:
        return 0.0
    interval_ms = min(1000 // rate, 60_000)
    if interval_ms == 0:
        return 0.0
    if interval_ms * 800 < _AP_LOOP_PERIOD_US:
        interval_ms = int(_AP_LOOP_PERIOD_US / 800.0)
    return 1000.0 / interval_ms


class StreamControl:
    """The vehicle's stream scheduler plus each flavour's rules for changing it (see the module docstring)."""

    def __init__(self, cfg, params, *, min_interval_ns: int, lockstep: bool, on_text) -> None:
        self.flavour = cfg.autopilot
        self.params = params
        self.lockstep = lockstep
        self.on_text = on_text
        """``on_text(severity, text)``: a STATUSTEXT the flavour sends about a request."""
        rates = boot_rates_hz(cfg, params, lockstep=lockstep)
        defaults = {mid: (name, rates[key]) for key, (mid, name) in STREAM_IDS.items()}
        self.scheduler = RateScheduler(defaults, min_interval_ns=min_interval_ns, sync_id=_ID_ATTITUDE)
        self._key_of = {mid: key for key, (mid, _name) in STREAM_IDS.items()}

    def __contains__(self, msg_id: int) -> bool:
        return self.has_stream(msg_id)

    def has_stream(self, msg_id: int) -> bool:
        """The flavour has this stream (``sim_bridge.extra_telemetry.FLAVOUR_ONLY``)."""
        return msg_id in self.scheduler and FLAVOUR_ONLY.get(msg_id, self.flavour) == self.flavour

    # -- SET_MESSAGE_INTERVAL ---------------------------------------------------------------------------------------
    def set_message_interval(self, msg_id: float, interval_us: float, t_ns: int) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL; returns the MAV_RESULT."""
        if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
            return M.MAV_RESULT_DENIED
        mid = int(msg_id)
        if not self.has_stream(mid):
            if self.flavour == "ardupilot" and FLAVOUR_ONLY.get(mid) == "px4":
                self.on_text(M.MAV_SEVERITY_INFO, f"No ap_message for mavlink id ({mid})")
            return M.MAV_RESULT_DENIED
        if interval_us > MAX_INTERVAL_US:
            # MESSAGE_INTERVAL reports it as int32: a larger one could not be answered (found by fuzzing).
            return M.MAV_RESULT_DENIED
        if self.flavour == "ardupilot":
            interval_us = self._ardupilot_interval_us(mid, interval_us)
            if interval_us is None:
                return M.MAV_RESULT_DENIED
        if self.lockstep and mid == _ID_ATTITUDE and interval_us < 0:
            log.warning("refusing to disable ATTITUDE: it is the lockstep sync message")
            return M.MAV_RESULT_DENIED
        self.scheduler.set_interval(mid, interval_us, t_ns)
        log.info("stream %d interval set to %d us", mid, self.scheduler.interval_us(mid))
        return M.MAV_RESULT_ACCEPTED

    def _ardupilot_interval_us(self, mid: int, interval_us: float) -> float | None:
        """``GCS_MAVLINK::set_message_interval``: whole milliseconds, capped; ``None`` = DENIED."""
        iv = int(interval_us)
        if iv == 0:
            return 0.0  # the scheduler's default: the group rate (kept up to date by request_data_stream)
        if iv == -1:
            return -1.0
        if iv < 0:
            return None
        interval_ms = 1 if iv < 1000 else (60_000 if iv > 60_000_000 else iv // 1000)
        if interval_ms * 800 < _AP_LOOP_PERIOD_US:
            self.on_text(M.MAV_SEVERITY_INFO, f"Requested rate for message ID {mid} too fast. Increase SCHED_LOOP_RATE")
            return None
        return interval_ms * 1000.0

    # -- REQUEST_DATA_STREAM ----------------------------------------------------------------------------------------
    def request_data_stream(self, stream_id: int, rate_hz: int, start_stop: int, t_ns: int) -> None:
        """ArduPilot's ``handle_request_data_stream``; PX4 ignores the message."""
        if self.flavour != "ardupilot":
            return
        if start_stop == 0:
            freq = 0
        elif start_stop == 1:
            freq = int(rate_hz)
        else:
            return
        if stream_id == M.MAV_DATA_STREAM_ALL:
            groups = list(ARDUPILOT_GROUPS.values())
        elif stream_id in ARDUPILOT_GROUPS:
            groups = [ARDUPILOT_GROUPS[stream_id]]
        else:
            return  # a group this vehicle has no message of (RAW_SENSORS, RC_CHANNELS, EXTRA2, ...)
        for param, keys in groups:
            self.params.set(param, max(-32768, min(32767, freq)))
            hz = _ap_group_hz(int(self.params.get(param)))
            for key in keys:
                self._group_stream(key, hz, t_ns)
            log.info("REQUEST_DATA_STREAM: %s = %d Hz", param, freq)

    def _group_stream(self, key: str, hz: float, t_ns: int) -> None:
        mid = STREAM_IDS[key][0]
        s = self.scheduler.stream(mid)
        s.default_interval_ns = self.scheduler._interval_from_hz(hz)
        if self.lockstep and mid == _ID_ATTITUDE and hz <= 0:
            log.warning("REQUEST_DATA_STREAM: ATTITUDE stays on, it is the lockstep sync message")
            return
        self.scheduler.set_interval(mid, 0, t_ns)
