"""The offboard runtime's vehicle link: one MAVLink 2 connection to one PX4 or ArduPilot autopilot.

``MavlinkLink`` owns the connection (a context manager, always closed) and is the only place that encodes our
setpoint type (STYLE.md point 3). Every byte goes through pymavlink (``interfaces.mavlink``). It is a small facade
(as crazyflie-lib-python's ``Crazyflie`` builds ``cf.commander``, ``cf.param``, ``cf.log``) over one object per part,
each in a module of its own:

=================  ==================================  =====================================================
part               module                              what it holds
=================  ==================================  =====================================================
transport          ``offboard.link_transport``         UDP / stream byte transports (or a given one)
``link.reader``    ``offboard.link_reader``            the reader thread, parser, filter, heartbeat pacing
value checks       ``offboard.link_checks``            what telemetry reaches the snapshot
``link.telemetry`` ``offboard.link_telemetry``         newest records, the shared lock, ``snapshot()``
``link.commands``  ``offboard.link_commands``          COMMAND_LONG + the ACK mailbox, arm / mode / land
``link.params``    ``offboard.link_params``            the PARAM protocol, hover thrust, GUID_OPTIONS
``link.timesync``  ``offboard.link_timesync``          TIMESYNC answers and our own offset / RTT estimate
``link.lockstep``  ``offboard.link_lockstep``          the lockstep sync: ``wait_attitude_after``, pose seq
send side          ``offboard.link_sender``            one encoder behind one lock, signing keys
records, errors    ``offboard.link_types``             what the link hands out and counts
=================  ==================================  =====================================================

The facade keeps every method the loop and the tools call (``snapshot``, ``send_setpoint``, ``command_long``,
``read_param`` ...); each delegates to its part.

Threading: one background reader thread per link, started on construction and joined by ``close()``; it never
raises (what it drops is counted in ``LinkCounters``). Every public method may be called from any thread: sends are
serialised by the sender's lock and the reader uses a separate pymavlink parser. ``snapshot()`` is cheap.
``command_long`` and ``read_param`` block the caller until the ACK / PARAM_VALUE (bounded by their timeouts); the
reader keeps running meanwhile. In lockstep the loop blocks in ``wait_attitude_after(T_prev)`` until the vehicle's
next ATTITUDE, reads ``lockstep_pose_seq()``, ticks, and answers with ``send_setpoint(sp, time_boot_ms=T_ms)``.

Addresses: with ``udpin:`` the link learns the vehicle's address from the first datagram that carries a frame from
``target_system``/``target_component`` and sends only there (a GCS that happens to hit the same port neither
receives our setpoints nor redirects them). Until then sends raise ``NotConnectedError`` (the heartbeat waits).

Clocks: ``clock`` (seconds, monotonic by default; a simulated clock in lockstep) stamps receive times, gives ages
and the default ``time_boot_ms`` of setpoints (ms since the link opened). ``wire_clock_ns`` (``time.time_ns`` by
default: the CLOCK_REALTIME that mocap ``t_capture_ns`` uses, contracts.md "Time") is the clock we show the world: the
value ``send_setpoint`` returns right after ``sendto`` (so capture-to-socket latency is ``ret - t_capture_ns``) and
``tc1`` in our TIMESYNC answers. Timeouts are always wall clock (``time.monotonic``).

Signing (MAVLink 2): pass a 32-byte ``signing_key`` to sign every outgoing frame; with ``require_signing=True``
unsigned incoming frames are dropped and counted; badly signed frames (wrong key, replayed timestamp) are always
dropped (``offboard.link_reader``, ``offboard.link_sender``). ``send_setup_signing`` provisions a key on the
vehicle (SETUP_SIGNING) and, by default, switches this link to it.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence

from interfaces.mavlink import mavlink, mavutil
from offboard import autopilot_flavour as af
from offboard.link_checks import (
    ANGLE_LIMIT_RAD,
    POSITION_LIMIT_M,
    RATE_LIMIT_RAD_S,
    UNIT_QUATERNION_TOLERANCE,
    VELOCITY_LIMIT_M_S,
)
from offboard.link_commands import Commands
from offboard.link_lockstep import LK_POSE_SEQ_NAME, LockstepSync
from offboard.link_params import Params
from offboard.link_reader import Reader
from offboard.link_sender import Sender
from offboard.link_telemetry import Telemetry
from offboard.link_timesync import Timesync
from offboard.link_transport import StreamTransport, UdpTransport
from offboard.link_types import (
    AckResult,
    Attitude,
    AttitudeQuaternion,
    CommandError,
    CommandResult,
    GuidedOptionsCheck,
    LinkCounters,
    LinkError,
    LinkSnapshot,
    LocalPosition,
    MutableCounters,
    NotConnectedError,
    ParamError,
    ParamValue,
    SetpointError,
    StatusText,
    VehicleConfigError,
)
from offboard.message_rates import MessageRate

__all__ = [
    "ANGLE_LIMIT_RAD",
    "LK_POSE_SEQ_NAME",
    "POSITION_LIMIT_M",
    "RATE_LIMIT_RAD_S",
    "UNIT_QUATERNION_TOLERANCE",
    "VELOCITY_LIMIT_M_S",
    "AckResult",
    "Attitude",
    "AttitudeQuaternion",
    "CommandError",
    "CommandResult",
    "GuidedOptionsCheck",
    "LinkCounters",
    "LinkError",
    "LinkSnapshot",
    "LocalPosition",
    "MavlinkLink",
    "NotConnectedError",
    "ParamError",
    "ParamValue",
    "SetpointError",
    "StatusText",
    "VehicleConfigError",
]

_ZERO3 = (0.0, 0.0, 0.0)
_THROTTLE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE  # 64: never sent (DESIGN.md "MAVLink")


def _check_arguments(ids: dict[str, tuple[int, int]], flavour: str, signing_key, require_signing: bool,
                     heartbeat_rate_hz: float, heartbeat_timeout_s: float, statustext_depth: int,
                     timesync_period_s: float | None) -> None:
    """``ValueError`` naming the first bad constructor argument (never echoing a key)."""
    for name, (value, lo) in ids.items():
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= 255:
            raise ValueError(f"{name} must be an int in [{lo}, 255], got {value!r}")
    if flavour not in ("auto", *af.FLAVOURS):
        raise ValueError(f"flavour must be 'auto', 'px4' or 'ardupilot', got {flavour!r}")
    if signing_key is not None and (not isinstance(signing_key, bytes | bytearray) or len(signing_key) != 32):
        raise ValueError("signing_key must be 32 bytes")  # never echo the value
    if require_signing and signing_key is None:
        raise ValueError("require_signing needs a signing_key")
    if not heartbeat_rate_hz > 0:
        raise ValueError(f"heartbeat_rate_hz must be > 0, got {heartbeat_rate_hz!r}")
    if not heartbeat_timeout_s > 0:
        raise ValueError(f"heartbeat_timeout_s must be > 0, got {heartbeat_timeout_s!r}")
    if not isinstance(statustext_depth, int) or statustext_depth < 1:
        raise ValueError(f"statustext_depth must be an int >= 1, got {statustext_depth!r}")
    if timesync_period_s is not None and not timesync_period_s > 0:
        raise ValueError(f"timesync_period_s must be > 0 or None, got {timesync_period_s!r}")


def _open_transport(connstr: str, source_system: int, source_component: int):
    """The transport for a pymavlink connection string (``LinkError`` naming it if it cannot be opened)."""
    try:
        conn = mavutil.mavlink_connection(connstr, source_system=source_system, source_component=source_component)
    except Exception as exc:  # pymavlink raises OSError, ValueError, serial errors...
        raise LinkError(f"cannot open MAVLink connection {connstr!r}: {exc}") from exc
    if isinstance(conn, mavutil.mavudp):
        server = bool(conn.udp_server)
        dest = None if server else conn.destination_addr
        return UdpTransport(conn.port, dest, learn_peer=server or bool(conn.broadcast))
    return StreamTransport(conn)


class MavlinkLink:
    """MAVLink 2 link to one autopilot; see the module docstring for its parts, threading, clocks and signing.

    Parameters: ``connstr`` is a pymavlink connection string (``udpin:HOST:PORT`` listens, as PX4's offboard port
    14540 expects; ``udpout:``, ``tcp:``, serial devices also work). ``source_system``/``source_component`` are ours
    (default 1/191, MAV_COMP_ID_ONBOARD_COMPUTER); ``target_system``/``target_component`` name the autopilot whose
    messages we accept. ``flavour`` is ``"auto"`` (from the heartbeat), ``"px4"`` or ``"ardupilot"``.
    ``heartbeat_type`` defaults to MAV_TYPE_ONBOARD_CONTROLLER (autopilot MAV_AUTOPILOT_INVALID), as PX4 expects of
    a companion computer. ``timesync_period_s`` (off by default) sends our own TIMESYNC requests to estimate the
    offset/RTT shown in the snapshot. ``on_statustext`` is called from the reader thread with each ``StatusText``.
    ``transport``: a ready ``offboard.link_transport``-shaped transport to use instead of opening ``connstr`` (then
    only a label), e.g. ``offboard.memory_transport.MemoryTransport``.
    """

    def __init__(
        self,
        connstr: str = "udpin:0.0.0.0:14540",
        *,
        source_system: int = 1,
        source_component: int = 191,
        target_system: int = 1,
        target_component: int = 1,
        flavour: str = "auto",
        clock: Callable[[], float] = time.monotonic,
        wire_clock_ns: Callable[[], int] = time.time_ns,
        signing_key: bytes | None = None,
        require_signing: bool = False,
        signing_link_id: int = 0,
        heartbeat_rate_hz: float = 1.0,
        heartbeat_type: int = mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        heartbeat_timeout_s: float = 3.0,
        statustext_depth: int = 32,
        on_statustext: Callable[[StatusText], None] | None = None,
        timesync_period_s: float | None = None,
        transport=None,
    ) -> None:
        ids = {"source_system": (source_system, 1), "source_component": (source_component, 0),
               "target_system": (target_system, 1), "target_component": (target_component, 0),
               "signing_link_id": (signing_link_id, 0)}
        _check_arguments(ids, flavour, signing_key, require_signing, heartbeat_rate_hz, heartbeat_timeout_s,
                         statustext_depth, timesync_period_s)
        self._connstr = connstr
        self._source = (source_system, source_component)
        self._target = (target_system, target_component)
        self._clock = clock
        self._require_signing = bool(require_signing)
        self._hb_type = int(heartbeat_type)
        self._on_statustext = on_statustext
        if transport is None:
            transport = _open_transport(connstr, source_system, source_component)

        self._c = MutableCounters()
        self.telemetry = Telemetry(clock, self._c, flavour_override=None if flavour == "auto" else flavour,
                                   heartbeat_timeout_s=float(heartbeat_timeout_s), statustext_depth=statustext_depth)
        self._sender = Sender(transport, self._c, wire_clock_ns, source_system=source_system,
                              source_component=source_component)
        self._sp_msg = mavlink.MAVLink_set_attitude_target_message(0, target_system, target_component, 0,
                                                                   (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0)
        self.reader = Reader(transport, self._c, self._deliver, target=self._target, source=self._source,
                             require_signing=require_signing, heartbeat_period_s=1.0 / heartbeat_rate_hz,
                             send_heartbeat=self.send_heartbeat, timesync_period_s=timesync_period_s,
                             timesync_request=self.timesync_request)
        if signing_key is not None:
            self._sender.enable_signing(bytes(signing_key), signing_link_id, self.reader.mav.signing)
        send = self._sender.send
        self.timesync = Timesync(send, wire_clock_ns, self._c, self.telemetry.lock, source_system=source_system,
                                 source_component=source_component)
        self.telemetry.timesync = self.timesync
        self.commands = Commands(send, self.telemetry, self._c, self._require_flavour, target=self._target,
                                 source=self._source)
        self.params = Params(send, self.telemetry, self._c, self._require_flavour, target=self._target)
        self.lockstep = LockstepSync(self.telemetry)
        self._t0 = clock()
        self._closed = False
        self.reader.start()

    def _deliver(self, msg, msg_id: int) -> None:
        """Reader thread: one accepted message of the target, to its part."""
        text = self.telemetry.accept(msg, msg_id, self._clock())
        if msg_id == mavlink.MAVLINK_MSG_ID_TIMESYNC:
            self.timesync.on_message(msg)
        if text is not None and self._on_statustext is not None:
            try:
                self._on_statustext(text)
            except Exception:
                self._c.statustext_callback_errors += 1

    def _require_flavour(self) -> str:
        flavour = self.flavour
        if flavour not in af.FLAVOURS:
            raise LinkError(
                "autopilot flavour unknown: no heartbeat from the target yet (or an unsupported autopilot); "
                "wait_heartbeat() first or pass flavour='px4'/'ardupilot'"
            )
        return flavour

    # ------------------------------------------------------------------ lifecycle

    def __enter__(self) -> MavlinkLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the reader thread and close the socket. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._sender.closed = True
        self.telemetry.closed = True  # waiters give up at their next wake-up
        self.reader.stop()
        with contextlib.suppress(OSError):
            self.reader.transport.close()
        self.telemetry.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def __repr__(self) -> str:
        signing = "required" if self._require_signing else ("on" if self._sender.signing else "off")
        return (
            f"MavlinkLink({self._connstr!r}, source={self._source[0]}/{self._source[1]}, "
            f"target={self._target[0]}/{self._target[1]}, flavour={self.flavour!r}, signing={signing})"
        )

    # ------------------------------------------------------------------ state (link.telemetry)

    @property
    def flavour(self) -> str:
        """``"px4"``, ``"ardupilot"`` (override or detected from the heartbeat) or ``"unknown"``."""
        return self.telemetry.flavour

    @property
    def signing_enabled(self) -> bool:
        return self._sender.signing

    @property
    def last_reader_error(self) -> str | None:
        """Text of the last exception the reader swallowed (for diagnostics), or None."""
        return self.reader.last_error

    def counters(self) -> LinkCounters:
        return self._c.freeze()

    def snapshot(self) -> LinkSnapshot:
        return self.telemetry.snapshot()

    def message_rate(self, msg_id: int) -> MessageRate:
        """How often ``msg_id`` arrives from the target (count, rate over the last second, age; link clock)."""
        return self.telemetry.message_rate(msg_id)

    def wait_until(self, predicate: Callable[[LinkSnapshot], bool], timeout_s: float) -> LinkSnapshot | None:
        """Block until ``predicate(snapshot)`` holds; the snapshot, or None on timeout (``Telemetry.wait_until``)."""
        return self.telemetry.wait_until(predicate, timeout_s)

    def wait_heartbeat(self, timeout_s: float = 5.0) -> bool:
        """True once a heartbeat of the target system/component has arrived (within ``timeout_s``)."""
        return self.wait_until(lambda s: s.heartbeat_age_s is not None, timeout_s) is not None

    # ------------------------------------------------------------------ lockstep (link.lockstep)

    def wait_attitude_after(self, time_boot_ms: int, timeout_s: float) -> Attitude | None:
        """The first ATTITUDE with ``time_boot_ms`` > the given one (-1: any), or None on timeout."""
        return self.lockstep.wait_attitude_after(time_boot_ms, timeout_s)

    def lockstep_pose_seq(self) -> int | None:
        """The ``lk_pose_seq`` that arrived before the newest ATTITUDE (-1: no pose published yet; None: none came)."""
        return self.lockstep.pose_seq()

    # ------------------------------------------------------------------ sending

    def send_message(self, msg) -> int:
        """Encode and send one pymavlink message object; ``wire_clock_ns()`` right after the send."""
        return self._sender.send(msg)

    def time_boot_ms(self) -> int:
        """Milliseconds since the link opened (link clock), wrapped to uint32: the default setpoint stamp."""
        return int((self._clock() - self._t0) * 1000.0) & 0xFFFFFFFF

    def send_setpoint(self, sp, time_boot_ms: int | None = None) -> int:
        """Send one SET_ATTITUDE_TARGET from a setpoint (``q_frd_ned`` (w, x, y, z), ``thrust`` in [0, 1],
        ``body_rates_frd`` (p, q, r) or None, ``type_mask``); returns ``wire_clock_ns()`` right after ``sendto``.

        ``time_boot_ms`` defaults to ms since the link opened; in lockstep pass the vehicle's ``T_ms``. Raises
        ``SetpointError`` (nothing sent) for non-finite values, thrust outside [0, 1] or THROTTLE_IGNORE.
        """
        w, x, y, z = sp.q_frd_ned
        thrust = sp.thrust
        rates = sp.body_rates_frd
        p, q, r = _ZERO3 if rates is None else rates
        mask = sp.type_mask
        isfinite = math.isfinite
        if not (
            isfinite(w) and isfinite(x) and isfinite(y) and isfinite(z)
            and isfinite(p) and isfinite(q) and isfinite(r)
            and isfinite(thrust) and 0.0 <= thrust <= 1.0
        ) or mask & _THROTTLE_IGNORE or not 0 <= mask <= 255:
            self._c.setpoints_rejected += 1
            raise SetpointError(
                f"setpoint rejected: q={sp.q_frd_ned!r} thrust={thrust!r} rates={rates!r} type_mask={mask!r}"
            )
        if time_boot_ms is None:
            time_boot_ms = int((self._clock() - self._t0) * 1000.0)
        # One message object, refilled under the sender's (re-entrant) lock: pymavlink packs from its fields, and
        # building a new one (its header object and a dozen attributes) was a visible share of a tick.
        msg = self._sp_msg
        with self._sender.lock:
            msg.time_boot_ms = time_boot_ms & 0xFFFFFFFF
            msg.type_mask, msg.q, msg.thrust = mask, (w, x, y, z), thrust
            msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate = p, q, r
            t = self._sender.send(msg)
        self._c.setpoints_sent += 1
        return t

    def send_heartbeat(self) -> None:
        """Our HEARTBEAT (the reader thread sends it periodically; this sends one more now)."""
        self._sender.send(
            mavlink.MAVLink_heartbeat_message(
                self._hb_type, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
            )
        )
        self._c.heartbeats_sent += 1

    def send_setup_signing(self, key: bytes, *, initial_timestamp: int | None = None, adopt: bool = True) -> None:
        """Send SETUP_SIGNING (MAVLink 256) to the vehicle: it installs ``key`` (32 bytes; all zeros = signing off) with
        ``initial_timestamp`` (default: now in 10 us since 2015-01-01, 0 for the all-zero key). The frame is signed
        with this link's current key, if any (a vehicle that requires signing accepts only that). With ``adopt``
        this link then signs with ``key`` and checks incoming frames against it (a blank key switches the link's
        signing off; refused with ``ValueError`` if the link requires signing). The key travels in clear: use a
        link you trust (PX4 and ArduPilot take it from USB, or from a frame signed with the current key)."""
        self._sender.setup_signing(key, self._target, self.reader.mav.signing, initial_timestamp=initial_timestamp,
                                   adopt=adopt, require_signing=self._require_signing)

    def timesync_request(self) -> None:
        """Send a TIMESYNC request (tc1 = 0); the answer updates ``timesync_rtt_s`` / ``timesync_offset_ns``."""
        self.timesync.request()

    # ------------------------------------------------------------------ commands (link.commands)

    def command_long(self, command: int, params: Sequence[float] = (), **kw) -> CommandResult:
        """COMMAND_LONG with COMMAND_ACK matching and re-sends (``Commands.command_long``)."""
        return self.commands.command_long(command, params, **kw)

    def arm(self, force: bool = False, **kw) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM(1) (``Commands.arm``)."""
        return self.commands.arm(force, **kw)

    def disarm(self, force: bool = False, **kw) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM(0) (``Commands.disarm``)."""
        return self.commands.disarm(force, **kw)

    def set_offboard_mode(self, **kw) -> CommandResult:
        """Into PX4 OFFBOARD / ArduPilot GUIDED_NOGPS (``Commands.set_offboard_mode``)."""
        return self.commands.set_offboard_mode(**kw)

    def land(self, *, fallback_nav_land: bool = True, **kw) -> CommandResult:
        """The autopilot's own landing mode, else NAV_LAND (``Commands.land``)."""
        return self.commands.land(fallback_nav_land=fallback_nav_land, **kw)

    def set_mode_message(self, base_mode: int, custom_mode: int) -> None:
        """Legacy SET_MODE message (``Commands.set_mode_message``)."""
        self.commands.set_mode_message(base_mode, custom_mode)

    def set_message_interval(self, msg_id: int, rate_hz: float | None, **kw) -> CommandResult:
        """MAV_CMD_SET_MESSAGE_INTERVAL (``Commands.set_message_interval``)."""
        return self.commands.set_message_interval(msg_id, rate_hz, **kw)

    def request_message(self, msg_id: int, **kw) -> CommandResult:
        """MAV_CMD_REQUEST_MESSAGE (``Commands.request_message``)."""
        return self.commands.request_message(msg_id, **kw)

    # ------------------------------------------------------------------ parameters (link.params)

    def read_param_value(self, name: str, **kw) -> ParamValue:
        """PARAM_REQUEST_READ by name; the decoded PARAM_VALUE (``Params.read_param_value``)."""
        return self.params.read_param_value(name, **kw)

    def read_param(self, name: str, **kw) -> float:
        """The value of parameter ``name`` as a float (``Params.read_param``)."""
        return self.params.read_param(name, **kw)

    def set_param(self, name: str, value: float | int, param_type: int | None = None, **kw) -> ParamValue:
        """PARAM_SET and wait for the echo (``Params.set_param``)."""
        return self.params.set_param(name, value, param_type, **kw)

    def read_hover_thrust(self, **kw) -> float:
        """PX4 ``MPC_THR_HOVER`` / ArduPilot ``MOT_THST_HOVER`` in (0, 1) (``Params.read_hover_thrust``)."""
        return self.params.read_hover_thrust(**kw)

    def check_guided_options(self, **kw) -> GuidedOptionsCheck:
        """ArduPilot GUID_OPTIONS bit 3 (``Params.check_guided_options``)."""
        return self.params.check_guided_options(**kw)

    def require_thrust_as_thrust(self, **kw) -> None:
        """``check_guided_options`` that raises ``VehicleConfigError`` when not ok."""
        self.params.require_thrust_as_thrust(**kw)
