"""The simulated vehicle's outgoing telemetry messages, built from its state (one builder per MAVLink message).

``TelemetryMessages(vehicle)`` (the telemetry encoding of ``sim_bridge.vehicle_main.VehicleServer``) reads the vehicle's
simulation (``vehicle.sim``), its current autopilot (``vehicle.autopilot``, replaced by a reboot), its mocap and
its MAVLink encoder, and returns pymavlink message objects the vehicle sends. ``builders`` maps the id of every
message that can be streamed to its builder (``STREAM_IDS`` gives their names and configuration keys).

The per-sync-point ATTITUDE and NAMED_VALUE_INT objects are built once and refilled (pymavlink packs from the
attributes): the lockstep hot path sends them at every sync point.
"""

from __future__ import annotations

import math

from interfaces.frames import ned_from_planar, quat_conjugate, quat_from_euler, rotate
from interfaces.lockstep_wire import LK_POSE_SEQ_NAME, LK_POSE_SEQ_WIRE, NO_POSE_SEQ
from interfaces.mavlink import mavlink
from sim_bridge.extra_telemetry import EXTRA_STREAM_IDS, ExtraTelemetry
from sim_bridge.health import sys_status_bits

__all__ = ["TelemetryMessages", "STREAM_IDS", "LK_POSE_SEQ_NAME", "LK_POSE_SEQ_WIRE"]

M = mavlink
ID_HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
ID_ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
ID_ATTITUDE_QUATERNION = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
ID_LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ID_ATTITUDE_TARGET = M.MAVLINK_MSG_ID_ATTITUDE_TARGET
ID_HIGHRES_IMU = M.MAVLINK_MSG_ID_HIGHRES_IMU
ID_SYS_STATUS = M.MAVLINK_MSG_ID_SYS_STATUS
ID_EXTENDED_SYS_STATE = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE

STREAM_IDS = {
    "heartbeat_hz": (ID_HEARTBEAT, "HEARTBEAT"),
    "sys_status_hz": (ID_SYS_STATUS, "SYS_STATUS"),
    "extended_sys_state_hz": (ID_EXTENDED_SYS_STATE, "EXTENDED_SYS_STATE"),
    "local_position_ned_hz": (ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED"),
    "attitude_target_hz": (ID_ATTITUDE_TARGET, "ATTITUDE_TARGET"),
    "highres_imu_hz": (ID_HIGHRES_IMU, "HIGHRES_IMU"),
    "attitude_quaternion_hz": (ID_ATTITUDE_QUATERNION, "ATTITUDE_QUATERNION"),
    **EXTRA_STREAM_IDS,
    "attitude_hz": (ID_ATTITUDE, "ATTITUDE"),
}
"""Telemetry streams in emission order at a sync point (ATTITUDE, the sync message, last)."""


class TelemetryMessages:
    """Builders of the vehicle's telemetry (see the module docstring)."""

    def __init__(self, vehicle) -> None:
        self._v = vehicle
        self._enc = enc = vehicle.endpoint.encoder
        self._att_msg = enc.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._nvi_msg = enc.named_value_int_encode(0, LK_POSE_SEQ_WIRE, NO_POSE_SEQ)
        self.builders = {
            ID_HEARTBEAT: self.heartbeat,
            ID_ATTITUDE: self.attitude,
            ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            ID_LOCAL_POSITION_NED: self.local_position_ned,
            ID_ATTITUDE_TARGET: self.attitude_target,
            ID_HIGHRES_IMU: self.highres_imu,
            ID_SYS_STATUS: self.sys_status,
            ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            **ExtraTelemetry(vehicle).builders,
        }

    def lk_seq(self, t_ms: int):
        m = self._nvi_msg
        m.time_boot_ms = t_ms & 0xFFFFFFFF
        mocap = self._v.mocap
        m.value = mocap.last_seq if mocap is not None else NO_POSE_SEQ
        return m

    def heartbeat(self):
        ap = self._v.autopilot
        return self._enc.heartbeat_encode(
            M.MAV_TYPE_QUADROTOR, self._v.flavour.autopilot, ap.base_mode(), ap.custom_mode(), ap.system_status(), 3
        )

    def attitude(self):
        sim = self._v.sim
        m = self._att_msg
        m.time_boot_ms = (sim.t_ns // 1_000_000) & 0xFFFFFFFF
        if sim._delayed is None:
            roll, pitch, yaw_off, rate = sim.est
        else:
            v = sim._delayed
            roll, pitch, yaw_off, rate = v.roll, v.pitch, v.yaw_off, v.rate
        m.roll = roll
        m.pitch = pitch
        m.yaw = math.remainder(sim.psi_line + yaw_off, math.tau) if yaw_off else sim.yaw_line
        m.pitchspeed = rate
        return m

    def _quat(self, v) -> tuple[float, float, float, float]:
        return quat_from_euler(v.roll, v.pitch, self._v.sim.psi_line + v.yaw_off)

    def attitude_quaternion(self):
        sim = self._v.sim
        v = sim.telemetry_view()
        return self._enc.attitude_quaternion_encode(
            (sim.t_ns // 1_000_000) & 0xFFFFFFFF, *self._quat(v), 0.0, v.rate, 0.0, [0.0, 0.0, 0.0, 0.0]
        )

    def local_position_ned(self):
        sim = self._v.sim
        v = sim.telemetry_view()
        nx, ny, nz = sim.estimator.position_noise()
        n, e, d = ned_from_planar(v.x, 0.0, v.z, sim.psi_line)
        vn, ve, vd = ned_from_planar(v.xd, 0.0, v.zd, sim.psi_line)
        return self._enc.local_position_ned_encode(
            (sim.t_ns // 1_000_000) & 0xFFFFFFFF, n + nx, e + ny, d + nz, vn, ve, vd
        )

    def attitude_target(self):
        sim = self._v.sim
        ap = self._v.autopilot
        t_ms = (sim.t_ns // 1_000_000) & 0xFFFFFFFF
        sp = ap.setpoint
        d = ap.demand
        if ap.armed and ap.mode.behaviour == "offboard" and sp is not None and d.motors_on:
            return self._enc.attitude_target_encode(
                t_ms, sp.type_mask, list(sp.q), sp.rates[0], sp.rates[1], sp.rates[2], sim.thrust_cmd
            )
        q = list(quat_from_euler(0.0, d.theta_sp if d.motors_on else 0.0, sim.psi_line))
        return self._enc.attitude_target_encode(t_ms, 7, q, 0.0, 0.0, 0.0, sim.thrust_cmd)

    def highres_imu(self):
        sim = self._v.sim
        v = sim.telemetry_view()
        g = sim.airframe.params.g
        # specific force (what an accelerometer reads) in NED, rotated into the body frame of the estimate
        f_ned = ned_from_planar(v.xdd, 0.0, v.zdd + g, sim.psi_line)
        q = self._quat(v)
        ax, ay, az = rotate(quat_conjugate(q), f_ned)
        return self._enc.highres_imu_encode(
            (sim.t_ns // 1000) & 0xFFFFFFFFFFFFFFFF,
            ax,
            ay,
            az,
            0.0,
            v.rate,
            0.0,
            0.0,
            0.0,
            0.0,
            1013.25,
            0.0,
            v.z,
            20.0,
            0b111111,
        )

    def sys_status(self):
        v = self._v
        b = v.sim.battery
        present, enabled, health = sys_status_bits(v.flavour.name, v.autopilot, v.params, v.sim.t,
                                                  gps=v.cfg.sim.gps_location is not None)
        return self._enc.sys_status_encode(
            present,
            enabled,
            health,
            100,
            int(b.voltage_v * 1000),
            int(b.current_a * 100),
            int(round(b.remaining * 100)),
            0,
            0,
            0,
            0,
            0,
            0,
        )

    def extended_sys_state(self):
        return self._enc.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, self._v.autopilot.landed_state())

    def autopilot_version(self):
        v = self._v
        return self._enc.autopilot_version_encode(
            v.flavour.capabilities,
            # flight_sw_version: major.minor.patch.type as each encodes its release tag, type 255 = release /
            # official (PX4 ``src/lib/version/version.c`` ``version_tag_to_number``; ArduPilot ``GCS_Common.cpp``
            # ``send_autopilot_version``): v1.16.0 and ArduCopter 4.6.0, the versions this emulation follows
            0x011000FF if v.flavour.name == "px4" else 0x040600FF,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            0x5049564F5400 + v.sysid,
        )
