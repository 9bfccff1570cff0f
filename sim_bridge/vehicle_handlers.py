"""What the simulated vehicle does with each incoming MAVLink message (``MessageHandlers``).

``handle(m)`` dispatches on the message id through ``table`` (this module's handlers, plus those of
``sim_bridge.param_protocol`` and ``sim_bridge.ground_station`` the vehicle adds); a handler that raises is counted
(``handler_errors``) and the vehicle goes on. The handlers read the vehicle's current state through the
``VehicleServer`` (its autopilot, streams and lockstep sync are replaced by a reboot) and answer through its
endpoint: SET_ATTITUDE_TARGET (the setpoint, and the lockstep answer), COMMAND_LONG / COMMAND_INT (arm, modes,
message intervals, REQUEST_MESSAGE, capabilities), SET_MODE, TIMESYNC, HEARTBEAT (a client's first one is logged),
REQUEST_DATA_STREAM and SETUP_SIGNING.
"""

from __future__ import annotations

import logging
import math
import time

from interfaces.mavlink import mavlink
from sim_bridge.flavours import mode_refusal_text
from sim_bridge.setpoints import decode_attitude_target

__all__ = ["MessageHandlers"]

log = logging.getLogger("sim_bridge.vehicle")

M = mavlink
ID_AUTOPILOT_VERSION = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
ID_MESSAGE_INTERVAL = M.MAVLINK_MSG_ID_MESSAGE_INTERVAL
_STATUSTEXT_MIN_INTERVAL_S = 1.0


class MessageHandlers:
    """The vehicle's incoming-message handlers (see the module docstring)."""

    def __init__(self, vehicle) -> None:
        self._v = vehicle
        self._enc = vehicle.endpoint.encoder
        self._clients: set[tuple[int, int]] = set()
        self._reject_text_t: dict[str, float] = {}
        self.table = {
            M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: self._on_set_attitude_target,
            M.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            M.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            M.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            M.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            M.MAVLINK_MSG_ID_SETUP_SIGNING: self._on_setup_signing,
            M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
        }
        """Message id -> handler."""

    def reset(self) -> None:
        """A fresh boot: no client known, no rejection text sent."""
        self._clients.clear()
        self._reject_text_t.clear()

    def handle(self, m) -> None:
        h = self.table.get(m.get_msgId())
        counters = self._v.counters
        if h is None:
            counters["unhandled_messages"] += 1
            return
        try:
            h(m)
        except Exception:  # noqa: BLE001 - one hostile message must never end the vehicle: count it, log once
            counters["handler_errors"] += 1
            if counters["handler_errors"] <= 3:
                log.exception("error handling %s (counted; the vehicle goes on)", m.get_type())

    def for_us(self, m) -> bool:
        """The message targets this vehicle (or everyone); counts ``wrong_target`` otherwise."""
        v = self._v
        ts = m.target_system
        tc = m.target_component
        if (ts == 0 or ts == v.sysid) and (tc == 0 or tc == v.compid):
            return True
        v.counters["wrong_target"] += 1
        return False

    def _flush_if_realtime(self) -> None:
        v = self._v
        if v.autopilot.events and not v.lockstep:
            v.downlink.flush_events()

    def _on_heartbeat(self, m) -> None:
        key = (m.get_srcSystem(), m.get_srcComponent())
        if key not in self._clients:
            self._clients.add(key)
            log.info("MAVLink client sys %d comp %d (type %d) is talking to the vehicle", key[0], key[1], m.type)

    def _on_set_attitude_target(self, m) -> None:
        if not self.for_us(m):
            return
        v = self._v
        sim = v.sim
        if v.lockstep:
            v.sync.on_setpoint(m.time_boot_ms, time.monotonic())
        sp = decode_attitude_target(
            m.time_boot_ms, m.type_mask, m.q, m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate, m.thrust,
            v.flavour.name,
        )
        ap = v.autopilot
        if isinstance(sp, str):
            ap.on_setpoint_rejected(sim.t, sp)
            last = self._reject_text_t.get(sp)
            if last is None or sim.t - last >= _STATUSTEXT_MIN_INTERVAL_S:
                self._reject_text_t[sp] = sim.t
                n = ap.reject_counts.get(sp, 0)
                ap.events.append((M.MAV_SEVERITY_WARNING, f"Setpoint rejected: {sp} (n={n})"))
                if not v.lockstep:
                    v.downlink.flush_events()
            return
        ap.on_setpoint(sim.t, sp)

    def _ack(self, m, command: int, result: int) -> None:
        self._v.endpoint.send(
            self._enc.command_ack_encode(command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())
        )

    def _on_command_long(self, m) -> None:
        if not self.for_us(m):
            return
        self._command(m, m.command, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7))

    def _on_command_int(self, m) -> None:
        if not self.for_us(m):
            return
        self._command(m, m.command, (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z))

    def _command(self, m, command: int, p: tuple) -> None:
        v = self._v
        v.counters["commands"] += 1
        sim = v.sim
        ap = v.autopilot
        f = v.flavour
        result = M.MAV_RESULT_UNSUPPORTED
        after = None
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            action = round(p[0]) if math.isfinite(p[0]) else -1
            if action in (0, 1):
                was_armed = ap.armed
                result = ap.command_arm(sim.t, action == 1, p[1], sim.airframe.on_ground)
                if ap.armed and not was_armed:
                    v.services.home_update(arming=True)
        elif command == M.MAV_CMD_DO_SET_MODE:
            key, refused = f.decode_set_mode(p[0], p[1], p[2])
            result = ap.command_mode(sim.t, key, refused)
            self._mode_refusal(key, p[1])
        elif command == M.MAV_CMD_NAV_LAND:
            result = ap.command_mode(sim.t, f.land_mode, f.mode_rejected)
        elif command == M.MAV_CMD_NAV_TAKEOFF:
            # no takeoff mode here; indoors the real ones refuse it too: ArduCopter's do_user_takeoff fails outside
            # a position mode (FAILED), PX4 rejects AUTO.TAKEOFF without a position estimate (Commander)
            result = f.mode_rejected
        elif command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = v.streams.set_message_interval(p[0], p[1], sim.t_ns)
        elif command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            result = M.MAV_RESULT_ACCEPTED
            after = self._enc.message_interval_encode(mid & 0xFFFF, v.scheduler.interval_us(mid))
        elif command == M.MAV_CMD_REQUEST_MESSAGE:
            result, after = self._request_message(p[0], p[1])
        elif command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, after = M.MAV_RESULT_ACCEPTED, v.messages.autopilot_version()
        else:
            v.counters["commands_unsupported"] += 1
        self._ack(m, command, result)
        if after is not None:
            v.endpoint.send(after)
        self._flush_if_realtime()

    def _mode_refusal(self, key: str | None, custom_mode: float) -> None:
        v = self._v
        text = mode_refusal_text(v.flavour, custom_mode) if key is None else None
        if text is not None:
            v.autopilot.events.append((M.MAV_SEVERITY_WARNING, text))

    def _request_message(self, msg_id: float, p2: float):
        if not math.isfinite(msg_id):
            return M.MAV_RESULT_DENIED, None
        v = self._v
        mid = int(msg_id)
        builders = v.messages.builders
        if mid in builders and v.streams.has_stream(mid):
            msg = builders[mid]()
            if msg is None and v.flavour.name == "px4":
                return M.MAV_RESULT_DENIED, None  # mavlink_receiver.cpp: the stream sent nothing
            return M.MAV_RESULT_ACCEPTED, msg
        if mid == ID_AUTOPILOT_VERSION:
            return M.MAV_RESULT_ACCEPTED, v.messages.autopilot_version()
        if mid == ID_MESSAGE_INTERVAL and math.isfinite(p2):
            target = int(p2)
            return M.MAV_RESULT_ACCEPTED, self._enc.message_interval_encode(
                target & 0xFFFF, v.scheduler.interval_us(target)
            )
        return M.MAV_RESULT_DENIED, None

    def _on_request_data_stream(self, m) -> None:
        if self.for_us(m):
            v = self._v
            v.streams.request_data_stream(m.req_stream_id, m.req_message_rate, m.start_stop, v.sim.t_ns)

    def _on_set_mode(self, m) -> None:
        v = self._v
        if m.target_system not in (0, v.sysid):
            v.counters["wrong_target"] += 1
            return
        key, refused = v.flavour.decode_custom_mode(m.custom_mode)
        if not m.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            key, refused = None, v.flavour.mode_rejected
        result = v.autopilot.command_mode(v.sim.t, key, refused)
        self._mode_refusal(key, m.custom_mode)
        self._ack(m, M.MAVLINK_MSG_ID_SET_MODE, result)
        self._flush_if_realtime()

    def _on_timesync(self, m) -> None:
        if m.tc1 != 0:
            return  # a reply to someone else's request, or our own
        v = self._v
        v.counters["timesync"] += 1
        v.endpoint.send(self._enc.timesync_encode(v.sim.t_ns, m.ts1))

    def _on_setup_signing(self, m) -> None:
        """SETUP_SIGNING (256): install the key and its initial timestamp, sign from now on, save the key to
        ``mavlink.signing_key_file`` if one is configured; an all-zero key switches signing off.

        It gets here only past the signing check (while a key is installed and signing is required: only a frame
        signed with the current key). As the autopilots do: ArduPilot refuses it while armed ("ERROR: Won't setup
        signing when armed") and starts its signing clock one minute after the given timestamp (GCS_Signing.cpp
        ``load_signing_key``); PX4 takes the timestamp as given and refuses to clear the key with a SETUP_SIGNING
        that is not correctly signed (mavlink_sign_control.cpp ``check_for_signing``). Neither answers it.
        """
        if not self.for_us(m):
            return
        v = self._v
        ep = v.endpoint
        src = (m.get_srcSystem(), m.get_srcComponent())
        key = bytes(m.secret_key)
        stamp = int(m.initial_timestamp)
        blank = not any(key)  # interfaces.mavlink_signing.is_blank: signing off, whatever the timestamp
        refused = None
        if v.flavour.name == "ardupilot" and v.autopilot.armed:
            refused = "ERROR: Won't setup signing when armed"
        elif v.flavour.name == "px4" and blank and ep.signing_enabled and not m.get_signed():
            refused = "SETUP_SIGNING blank key rejected: message must be signed"
        if refused is not None:
            v.counters["setup_signing_refused"] += 1
            log.warning("SETUP_SIGNING from sys %d comp %d refused: %s", src[0], src[1], refused)
            v.autopilot.events.append((M.MAV_SEVERITY_WARNING, refused))
        else:
            if v.flavour.name == "ardupilot":
                stamp += 60 * 100_000
            problem = ep.install_signing_key(key, stamp)
            v.counters["setup_signing"] += 1
            saved = f", saved to {ep.signing_key_file}" if ep.signing_key_file and problem is None else ""
            if blank:
                log.info("MAVLink signing off: SETUP_SIGNING with the all-zero key from sys %d comp %d%s", *src, saved)
            else:
                log.info("MAVLink signing key installed by SETUP_SIGNING from sys %d comp %d%s; %s", *src, saved,
                         ep.policy_text())
            if problem is not None:
                log.warning("%s", problem)
                v.autopilot.events.append((M.MAV_SEVERITY_ERROR, "Failed to save signing key"))
        del key
        self._flush_if_realtime()
