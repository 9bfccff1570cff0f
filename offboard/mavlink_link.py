"""The offboard runtime's vehicle link: one MAVLink 2 connection to one PX4 or ArduPilot autopilot.

``MavlinkLink`` owns the connection (a context manager, always closed) and is the only place that encodes our
setpoint type (STYLE.md point 3). Every byte goes through pymavlink (``interfaces.mavlink``).

Threading model
---------------
One background *reader thread* per link, started on construction and joined by ``close()``. It

- waits on the socket (``select``, 50 ms tick), parses every datagram with pymavlink and keeps only the *newest*
  record of each telemetry type in a locked snapshot (never a queue): HEARTBEAT (from ``target_system`` /
  ``target_component`` only), ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, EXTENDED_SYS_STATE, STATUSTEXT (a
  bounded deque plus an optional callback), the lockstep ``NAMED_VALUE_INT lk_pose_seq``; COMMAND_ACK and
  PARAM_VALUE go to one-slot mailboxes that ``command_long`` / ``read_param`` wait on;
- answers TIMESYNC requests at once and sends our own HEARTBEAT (1 Hz by default, wall clock);
- never raises: garbage, truncated datagrams, bad CRCs, unknown ids, rejected signatures and messages of other
  systems are counted in ``LinkCounters`` and dropped;
- validates the values the loop reads: an ATTITUDE, ATTITUDE_QUATERNION or LOCAL_POSITION_NED with a NaN/inf or
  physically meaningless field (angles beyond ``ANGLE_LIMIT_RAD``, rates beyond ``RATE_LIMIT_RAD_S``, positions
  beyond ``POSITION_LIMIT_M``, velocities beyond ``VELOCITY_LIMIT_M_S``, a quaternion whose norm is off 1 by more
  than ``UNIT_QUATERNION_TOLERANCE``) is dropped and counted (``invalid_values``); the snapshot keeps the previous
  valid record, which then ages, so the loop's staleness checks decide. (In lockstep an invalid sync ATTITUDE
  therefore does not advance the loop: the vehicle re-sends it and the ticker's timeouts count.) COMMAND_ACKs and
  TIMESYNC requests addressed to another system are counted in ``wrong_target``.

Every public method may be called from the loop thread (or any other thread): sends are serialised by a send lock
(one pymavlink encoder, so sequence numbers and signing timestamps stay consistent), and the reader uses a separate
pymavlink parser. ``snapshot()`` is cheap (a few attribute copies under the lock). ``command_long`` and
``read_param`` block the caller until the ACK / PARAM_VALUE (bounded by their timeouts); the reader keeps running
meanwhile. In lockstep the loop blocks in ``wait_attitude_after(T_prev)`` until the vehicle's next ATTITUDE, reads
``lockstep_pose_seq()`` (recorded *with* that ATTITUDE, from the NAMED_VALUE_INT that preceded it), ticks, and answers
with ``send_setpoint(sp, time_boot_ms=T_ms)``.

Addresses: with ``udpin:`` the link learns the vehicle's address from the first datagram that carries a frame from
``target_system``/``target_component`` and sends only there (a GCS that happens to hit the same port neither
receives our setpoints nor redirects them). Until then sends raise ``NotConnectedError`` (the heartbeat waits).

Clocks: ``clock`` (seconds, monotonic by default; a simulated clock in lockstep) stamps receive times, gives ages
and the default ``time_boot_ms`` of setpoints (ms since the link opened). ``wire_clock_ns`` (``time.time_ns`` by
default: the CLOCK_REALTIME that mocap ``t_capture_ns`` uses, contracts.md "Time") is the clock we show the world: the
value ``send_setpoint`` returns right after ``sendto`` (so capture-to-socket latency is ``ret - t_capture_ns``) and
``tc1`` in our TIMESYNC answers (so PX4 can map the vision ``time_usec`` we forward onto its own clock). Timeouts are
always wall clock (``time.monotonic``).

Signing (MAVLink 2): pass a 32-byte ``signing_key`` to sign every outgoing frame; with ``require_signing=True``
unsigned incoming frames are dropped and counted; badly signed frames (wrong key, replayed timestamp) are always
dropped. With ``udpin:`` and ``require_signing`` only a correctly signed frame can teach the link the vehicle's
address. The key lives only in pymavlink's signing state: it is never logged, put in a repr, an error or a snapshot.

The signature check and the outgoing timestamp are ``interfaces.mavlink_signing``'s (shared with the simulated
vehicle), with its two departures from pymavlink 2.4's own signing code, both checked by
``tests/offboard/test_signing_link.py``: the signature first, then the timestamp rule, and a stream's timestamp
recorded only for a correctly signed frame (pymavlink records it before verifying, so one forged frame with a future
timestamp would lock the vehicle's genuine stream out); the outgoing signing timestamp follows the wall clock
(``max(previous + 1, now)``; pymavlink only adds 1 per frame, so a freshly started peer would refuse us after a long
run). Timestamp-rule rejects are also counted in ``signature_old_timestamp``. ``send_setup_signing`` provisions a key
on the vehicle (SETUP_SIGNING) and, by default, switches this link to it.
"""

from __future__ import annotations

import collections
import contextlib
import math
import struct
import threading
import time
from collections.abc import Callable, Sequence

from interfaces import mavlink_signing
from interfaces.mavlink import mavlink, mavutil
from offboard import autopilot_flavour as af
from offboard.link_transport import StreamTransport, UdpTransport
from offboard.link_types import (
    ANGLE_LIMIT_RAD,
    POSITION_LIMIT_M,
    RATE_LIMIT_RAD_S,
    UNIT_QUATERNION_TOLERANCE,
    VALUE_CHECKS,
    VELOCITY_LIMIT_M_S,
    AckResult,
    Attitude,
    AttitudeQuaternion,
    CommandError,
    CommandResult,
    ExtendedStateRecord,
    GuidedOptionsCheck,
    HeartbeatRecord,
    LinkCounters,
    LinkError,
    LinkSnapshot,
    LocalPosition,
    MutableCounters,
    NotConnectedError,
    ParamError,
    ParamValue,
    RawParam,
    SetpointError,
    StatusText,
    VehicleConfigError,
    payload_head,
)
from offboard.message_rates import MessageRate, MessageRates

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

LK_POSE_SEQ_NAME = "lk_pose_seq"
"""Lockstep NAMED_VALUE_INT name (contracts.md). ``NAMED_VALUE_INT.name`` is char[10], so on the wire it is
truncated to ``"lk_pose_se"``; both spellings are accepted."""
_LK_WIRE_NAMES = (LK_POSE_SEQ_NAME, LK_POSE_SEQ_NAME[:10])

_TICK_S = 0.05
_UDP_MAX = 65535
_ZERO3 = (0.0, 0.0, 0.0)
_THROTTLE_IGNORE = 64
_PARAM_MAILBOX_MAX = 4096  # distinct parameter names kept (a full PX4/ArduPilot list fits; junk cannot grow it)

# --------------------------------------------------------------------------------------------------- the link


class MavlinkLink:
    """MAVLink 2 link to one autopilot; see the module docstring for threading, clocks and signing.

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
        for name, value, lo in (
            ("source_system", source_system, 1),
            ("source_component", source_component, 0),
            ("target_system", target_system, 1),
            ("target_component", target_component, 0),
            ("signing_link_id", signing_link_id, 0),
        ):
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

        self._connstr = connstr
        self._sysid = source_system
        self._compid = source_component
        self._target_system = target_system
        self._target_component = target_component
        self._flavour_override = None if flavour == "auto" else flavour
        self._clock = clock
        self._wire_clock_ns = wire_clock_ns
        self._signing = signing_key is not None
        self._require_signing = bool(require_signing)
        self._hb_period = 1.0 / heartbeat_rate_hz
        self._hb_type = int(heartbeat_type)
        self._hb_timeout = float(heartbeat_timeout_s)
        self._on_statustext = on_statustext
        self._ts_period = timesync_period_s

        if transport is not None:  # e.g. offboard.memory_transport (campaign flights in one process)
            conn = None
        else:
            try:
                conn = mavutil.mavlink_connection(
                    connstr, source_system=source_system, source_component=source_component
                )
            except Exception as exc:  # pymavlink raises OSError, ValueError, serial errors...
                raise LinkError(f"cannot open MAVLink connection {connstr!r}: {exc}") from exc
        self._conn = conn
        if transport is not None:
            self._transport = transport
        elif isinstance(conn, mavutil.mavudp):
            server = bool(conn.udp_server)
            dest = None if server else conn.destination_addr
            self._transport = UdpTransport(conn.port, dest, learn_peer=server or bool(conn.broadcast))
        else:
            self._transport = StreamTransport(conn)

        # One encoder (sends, under _tx_lock) and one parser (reader thread only).
        self._tx_mav = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._rx_mav = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._rx_mav.robust_parsing = True
        if signing_key is not None:
            key = bytes(signing_key)
            tx = self._tx_mav.signing
            tx.secret_key = key
            tx.sign_outgoing = True
            tx.link_id = signing_link_id
            tx.timestamp = mavlink_signing.timestamp_now()
            rx = self._rx_mav.signing
            rx.secret_key = key
            rx.timestamp = tx.timestamp
            del key
        # the signature check of interfaces.mavlink_signing (module docstring, "Signing"); idle without a key
        self._signature_check = mavlink_signing.SignatureCheck(self._accept_failed_frame)
        self._signature_check.attach(self._rx_mav)

        self._tx_lock = threading.RLock()  # re-entered by send_setup_signing (send, then switch keys)
        self._cmd_lock = threading.Lock()
        self._param_lock = threading.Lock()
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._c = MutableCounters()
        self._gen = 0  # bumps on every accepted message (wakes waiters)
        self._heartbeat: HeartbeatRecord | None = None
        self._detected_flavour = af.UNKNOWN
        self._attitude: Attitude | None = None
        self._attitude_q: AttitudeQuaternion | None = None
        self._local_position: LocalPosition | None = None
        self._ext_state: ExtendedStateRecord | None = None
        self._statustexts: collections.deque[StatusText] = collections.deque(maxlen=statustext_depth)
        self._st_chunks: dict[int, list[str]] = {}
        self._lk_pending: tuple[int, int] | None = None  # (value, time_boot_ms)
        self._acks: dict[int, tuple[int, object]] = {}
        self._params: dict[str, tuple[int, RawParam]] = {}
        self._ts_pending: int | None = None
        self._ts_rtt_s: float | None = None
        self._ts_offset_ns: int | None = None
        self._last_reader_error: str | None = None
        self._rates = MessageRates()

        self._t0 = clock()
        self._closed = False
        self._stop = threading.Event()
        attach = getattr(self._transport, "attach", None)
        if attach is not None:  # a transport that delivers by itself (in memory) feeds the parser on its own thread
            attach(self._ingest)
        self._thread = threading.Thread(target=self._reader, name="mavlink-link-reader", daemon=True)
        self._thread.start()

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
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        with contextlib.suppress(OSError):
            self._transport.close()
        with self._cv:
            self._cv.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed

    def __repr__(self) -> str:
        signing = "required" if self._require_signing else ("on" if self._signing else "off")
        return (
            f"MavlinkLink({self._connstr!r}, source={self._sysid}/{self._compid}, "
            f"target={self._target_system}/{self._target_component}, flavour={self.flavour!r}, signing={signing})"
        )

    # ------------------------------------------------------------------ state

    @property
    def flavour(self) -> str:
        """``"px4"``, ``"ardupilot"`` (override or detected from the heartbeat) or ``"unknown"``."""
        return self._flavour_override or self._detected_flavour

    @property
    def signing_enabled(self) -> bool:
        return self._signing

    @property
    def last_reader_error(self) -> str | None:
        """Text of the last exception the reader swallowed (for diagnostics), or None."""
        return self._last_reader_error

    def counters(self) -> LinkCounters:
        return self._c.freeze()

    def snapshot(self) -> LinkSnapshot:
        with self._lock:
            return self._snapshot_locked()

    def _snapshot_locked(self) -> LinkSnapshot:
        now = self._clock()
        hb = self._heartbeat
        att = self._attitude
        attq = self._attitude_q
        lpos = self._local_position
        ext = self._ext_state

        def age(rec) -> float | None:
            return None if rec is None else now - rec.t_rx

        hb_age = age(hb)
        return LinkSnapshot(
            t=now,
            connected=hb_age is not None and hb_age < self._hb_timeout,
            heartbeat_age_s=hb_age,
            flavour=self.flavour,
            autopilot=None if hb is None else hb.autopilot,
            vehicle_type=None if hb is None else hb.vehicle_type,
            base_mode=None if hb is None else hb.base_mode,
            custom_mode=None if hb is None else hb.custom_mode,
            system_status=None if hb is None else hb.system_status,
            armed=False if hb is None else hb.armed,
            mode="UNKNOWN" if hb is None else hb.mode,
            in_offboard=False if hb is None else hb.in_offboard,
            landed_state=None if ext is None else ext.landed_state,
            landed_state_name=None if ext is None else af.LANDED_STATE_NAMES.get(ext.landed_state, "UNKNOWN"),
            attitude=att,
            attitude_age_s=age(att),
            attitude_q=attq,
            attitude_q_age_s=age(attq),
            local_position=lpos,
            local_position_age_s=age(lpos),
            statustexts=tuple(self._statustexts),
            lk_pose_seq=None if att is None else att.lk_pose_seq,
            timesync_rtt_s=self._ts_rtt_s,
            timesync_offset_ns=self._ts_offset_ns,
            counters=self._c.freeze(),
        )

    def message_rate(self, msg_id: int) -> MessageRate:
        """How often ``msg_id`` arrives from the target (count, rate over the last second, age; link clock)."""
        with self._lock:
            return self._rates.rate(int(msg_id), self._clock())

    def wait_until(self, predicate: Callable[[LinkSnapshot], bool], timeout_s: float) -> LinkSnapshot | None:
        """Block until ``predicate(snapshot)`` holds (re-checked on every accepted message); the snapshot, or None
        on timeout. The predicate runs on the caller's thread, outside the lock."""
        deadline = time.monotonic() + timeout_s
        gen = -1
        while True:
            with self._cv:
                if gen >= 0:
                    while self._gen == gen and not self._closed:
                        remaining = deadline - time.monotonic()
                        if remaining <= 0:
                            return None
                        self._cv.wait(remaining)
                gen = self._gen
                snap = self._snapshot_locked()
            if predicate(snap):
                return snap
            if self._closed or time.monotonic() >= deadline:
                return None

    def wait_heartbeat(self, timeout_s: float = 5.0) -> bool:
        """True once a heartbeat of the target system/component has arrived (within ``timeout_s``)."""
        return self.wait_until(lambda s: s.heartbeat_age_s is not None, timeout_s) is not None

    # ------------------------------------------------------------------ lockstep

    def wait_attitude_after(self, time_boot_ms: int, timeout_s: float) -> Attitude | None:
        """Block until the newest ATTITUDE has ``time_boot_ms`` > the given one; that ATTITUDE, or None on timeout.

        Pass -1 for "any ATTITUDE". The vehicle's ``time_boot_ms`` restarting (reboot) is not followed: pass -1 again.
        """
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while True:
                att = self._attitude
                if att is not None and att.time_boot_ms > time_boot_ms:
                    return att
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._closed:
                    return None
                self._cv.wait(remaining)

    def lockstep_pose_seq(self) -> int | None:
        """The ``lk_pose_seq`` that arrived before the newest ATTITUDE (-1: no pose published yet; None: none came)."""
        att = self._attitude
        return None if att is None else att.lk_pose_seq

    # ------------------------------------------------------------------ sending

    def send_message(self, msg) -> int:
        """Encode and send one pymavlink message object; ``wire_clock_ns()`` right after the send."""
        if self._closed:
            raise NotConnectedError("link is closed")
        c = self._c
        with self._tx_lock:
            if self._signing:  # follow the wall clock; pymavlink only adds 1 per frame
                mavlink_signing.refresh_outgoing_timestamp(self._tx_mav.signing)
            buf = msg.pack(self._tx_mav)
            self._tx_mav.seq = (self._tx_mav.seq + 1) % 256
            try:
                self._transport.write(buf)
            except NotConnectedError:
                c.tx_no_peer += 1
                raise
            except OSError as exc:
                c.tx_errors += 1
                raise LinkError(f"send of {msg.get_type()} failed: {exc}") from exc
            t = self._wire_clock_ns()
            c.tx_messages += 1
        return t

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
        msg = mavlink.MAVLink_set_attitude_target_message(
            time_boot_ms & 0xFFFFFFFF, self._target_system, self._target_component, mask,
            (w, x, y, z), p, q, r, thrust,
        )
        t = self.send_message(msg)
        self._c.setpoints_sent += 1
        return t

    def send_heartbeat(self) -> None:
        """Our HEARTBEAT (the reader thread sends it periodically; this sends one more now)."""
        self.send_message(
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
        if not isinstance(key, bytes | bytearray) or len(key) != mavlink_signing.KEY_BYTES:
            raise ValueError("SETUP_SIGNING needs a 32-byte key")  # never echo the value
        key = bytes(key)
        blank = mavlink_signing.is_blank(key)
        if initial_timestamp is not None:
            stamp = int(initial_timestamp)
        else:
            stamp = 0 if blank else mavlink_signing.timestamp_now()
        if adopt and blank and self._require_signing:
            raise ValueError("cannot switch signing off on a link that requires signing")
        msg = mavlink.MAVLink_setup_signing_message(self._target_system, self._target_component, key, stamp)
        with self._tx_lock:  # no frame of ours leaves between the SETUP_SIGNING and the switch
            self.send_message(msg)
            if not adopt:
                return
            tx, rx = self._tx_mav.signing, self._rx_mav.signing
            if blank:
                tx.sign_outgoing = False
                tx.secret_key = rx.secret_key = None
            else:
                tx.secret_key = rx.secret_key = key
                tx.sign_outgoing = True
                tx.timestamp = max(tx.timestamp, stamp, mavlink_signing.timestamp_now())
                rx.timestamp = max(rx.timestamp, tx.timestamp)
            self._signing = not blank
        del key

    def timesync_request(self) -> None:
        """Send a TIMESYNC request (tc1 = 0); the answer updates ``timesync_rtt_s`` / ``timesync_offset_ns``."""
        ts1 = self._wire_clock_ns()
        with self._lock:
            self._ts_pending = ts1
        self.send_message(mavlink.MAVLink_timesync_message(0, ts1))

    # ------------------------------------------------------------------ commands

    def command_long(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        timeout_s: float = 0.5,
        retries: int = 3,
        in_progress_timeout_s: float = 5.0,
    ) -> CommandResult:
        """COMMAND_LONG with COMMAND_ACK matching (by command id, from the target, addressed to us or broadcast).

        Up to ``1 + retries`` transmissions, ``timeout_s`` apart, ``confirmation`` incremented on each re-send. An
        IN_PROGRESS ACK stops re-sending and waits up to ``in_progress_timeout_s`` (refreshed by each further
        IN_PROGRESS) for the final ACK. Never raises for a negative result: see ``CommandResult.result`` (or call
        ``raise_for_result()``). Raises ``NotConnectedError`` when there is no vehicle address yet.
        """
        values = [float(v) for v in params]
        if len(values) > 7:
            raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(values)}")
        values += [0.0] * (7 - len(values))
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries!r}")
        command = int(command)
        with self._cmd_lock:
            t_start = time.monotonic()
            with self._lock:
                seen = self._gen  # only ACKs that arrive from now on count
            attempts = 0
            in_progress = None
            for confirmation in range(retries + 1):
                if attempts:
                    self._c.command_retries += 1
                self.send_message(
                    mavlink.MAVLink_command_long_message(
                        self._target_system, self._target_component, command, confirmation & 0xFF, *values
                    )
                )
                self._c.commands_sent += 1
                attempts += 1
                deadline = time.monotonic() + timeout_s
                while True:
                    got = self._wait_ack(command, seen, deadline)
                    if got is None:
                        break
                    seen, ack = got
                    result = AckResult.from_mav(ack.result)
                    if result is AckResult.IN_PROGRESS:
                        in_progress = ack
                        deadline = time.monotonic() + in_progress_timeout_s
                        continue
                    return CommandResult(
                        command, result, attempts, time.monotonic() - t_start,
                        int(ack.result), int(ack.progress), int(ack.result_param2),
                    )
                if in_progress is not None:
                    return CommandResult(
                        command, AckResult.IN_PROGRESS, attempts, time.monotonic() - t_start,
                        int(in_progress.result), int(in_progress.progress), int(in_progress.result_param2),
                    )
            return CommandResult(command, AckResult.TIMEOUT, attempts, time.monotonic() - t_start)

    def _wait_ack(self, command: int, seen: int, deadline: float):
        with self._cv:
            while True:
                entry = self._acks.get(command)
                if entry is not None and entry[0] > seen:
                    return entry
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._closed:
                    return None
                self._cv.wait(remaining)

    def _require_flavour(self) -> str:
        flavour = self.flavour
        if flavour not in af.FLAVOURS:
            raise LinkError(
                "autopilot flavour unknown: no heartbeat from the target yet (or an unsupported autopilot); "
                "wait_heartbeat() first or pass flavour='px4'/'ardupilot'"
            )
        return flavour

    def arm(self, force: bool = False, **kw) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM(1); ``force`` skips the autopilot's checks (PX4 21196, ArduPilot 2989)."""
        magic = af.force_magic(self._require_flavour(), arm=True) if force else 0.0
        return self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, magic), **kw)

    def disarm(self, force: bool = False, **kw) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM(0); ``force`` (21196) disarms even in the air."""
        magic = af.force_magic(self._require_flavour(), arm=False) if force else 0.0
        return self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, magic), **kw)

    def set_offboard_mode(self, **kw) -> CommandResult:
        """MAV_CMD_DO_SET_MODE into PX4 OFFBOARD (1, 6, 0) or ArduPilot GUIDED_NOGPS (1, 20).

        PX4 only accepts it after >= 1 s of setpoints (DESIGN.md); stream first. ``wait_until(lambda s:
        s.in_offboard, ...)`` confirms it from the heartbeat.
        """
        return self.command_long(mavlink.MAV_CMD_DO_SET_MODE, af.offboard_mode_params(self._require_flavour()), **kw)

    def land(self, *, fallback_nav_land: bool = True, **kw) -> CommandResult:
        """Switch to the autopilot's own landing mode: DO_SET_MODE PX4 AUTO.LAND (1, 4, 6) / ArduPilot LAND (1, 9);
        if that is not accepted and ``fallback_nav_land``, MAV_CMD_NAV_LAND at the current position."""
        result = self.command_long(mavlink.MAV_CMD_DO_SET_MODE, af.land_mode_params(self._require_flavour()), **kw)
        if result.ok or not fallback_nav_land:
            return result
        nan = math.nan
        return self.command_long(mavlink.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, nan, nan, nan, nan), **kw)

    def set_mode_message(self, base_mode: int, custom_mode: int) -> None:
        """Legacy SET_MODE message (no reliable ACK; prefer DO_SET_MODE). For PX4 build ``custom_mode`` with
        ``autopilot_flavour.px4_custom_mode(main, sub)``."""
        self.send_message(mavlink.MAVLink_set_mode_message(self._target_system, int(base_mode), int(custom_mode)))

    def set_message_interval(self, msg_id: int, rate_hz: float | None, **kw) -> CommandResult:
        """MAV_CMD_SET_MESSAGE_INTERVAL: ``rate_hz`` > 0 sets 1e6/rate_hz us; 0 disables the stream (-1); None
        restores the autopilot's default (0)."""
        if rate_hz is None:
            interval = 0.0
        elif rate_hz == 0:
            interval = -1.0
        elif rate_hz > 0 and math.isfinite(rate_hz):
            interval = 1e6 / rate_hz
        else:
            raise ValueError(f"rate_hz must be > 0, 0 (disable) or None (default), got {rate_hz!r}")
        return self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), interval), **kw)

    def request_message(self, msg_id: int, **kw) -> CommandResult:
        """MAV_CMD_REQUEST_MESSAGE: ask for one instance of ``msg_id`` (it arrives through the reader)."""
        return self.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (float(msg_id),), **kw)

    # ------------------------------------------------------------------ parameters

    def read_param_value(self, name: str, *, timeout_s: float = 1.0, retries: int = 3) -> ParamValue:
        """PARAM_REQUEST_READ by name; the decoded PARAM_VALUE (integer types bytewise for PX4, C-cast for
        ArduPilot). Raises ``ParamError`` after ``1 + retries`` unanswered requests."""
        flavour = self._require_flavour()
        if not name or len(name) > 16:
            raise ValueError(f"parameter name must be 1..16 characters, got {name!r}")
        with self._param_lock:
            with self._lock:
                seen = self._gen
            for _ in range(retries + 1):
                self.send_message(
                    mavlink.MAVLink_param_request_read_message(
                        self._target_system, self._target_component, name.encode("ascii"), -1
                    )
                )
                self._c.param_requests += 1
                raw = self._wait_param(name, seen, time.monotonic() + timeout_s)
                if raw is not None:
                    return self._decode_param(raw, flavour)
        raise ParamError(f"parameter {name!r}: no PARAM_VALUE after {retries + 1} request(s) of {timeout_s} s")

    def read_param(self, name: str, *, timeout_s: float = 1.0, retries: int = 3) -> float:
        """The value of parameter ``name`` as a float (see ``read_param_value`` for type and decoding)."""
        return float(self.read_param_value(name, timeout_s=timeout_s, retries=retries).value)

    def set_param(
        self,
        name: str,
        value: float | int,
        param_type: int | None = None,
        *,
        timeout_s: float = 1.0,
        retries: int = 3,
    ) -> ParamValue:
        """PARAM_SET and wait for the PARAM_VALUE echo; the value the vehicle now holds.

        ``param_type`` (MAV_PARAM_TYPE) defaults to the parameter's current type (read first). Raises
        ``ParamError`` if no echo arrives or the vehicle holds a different value.
        """
        flavour = self._require_flavour()
        if param_type is None:
            param_type = self.read_param_value(name, timeout_s=timeout_s, retries=retries).param_type
        bytewise = af.uses_bytewise_params(flavour)
        try:
            wire = af.encode_param_value(value, param_type, bytewise)
        except ValueError as exc:
            raise ParamError(f"parameter {name!r}: {exc}") from None
        if af.is_integer_param_type(param_type):
            expected: float | int = int(value)
        else:
            expected = struct.unpack("<f", struct.pack("<f", float(value)))[0]
        with self._param_lock:
            with self._lock:
                seen = self._gen
            for _ in range(retries + 1):
                self.send_message(
                    mavlink.MAVLink_param_set_message(
                        self._target_system, self._target_component, name.encode("ascii"), wire, param_type
                    )
                )
                raw = self._wait_param(name, seen, time.monotonic() + timeout_s)
                if raw is None:
                    continue
                got = self._decode_param(raw, flavour)
                if got.value != expected:
                    raise ParamError(f"parameter {name!r}: set to {value!r} but the vehicle holds {got.value!r}")
                return got
        raise ParamError(f"parameter {name!r}: no PARAM_VALUE echo after {retries + 1} PARAM_SET(s)")

    def _wait_param(self, name: str, seen: int, deadline: float) -> RawParam | None:
        with self._cv:
            while True:
                entry = self._params.get(name)
                if entry is not None and entry[0] > seen:
                    return entry[1]
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._closed:
                    return None
                self._cv.wait(remaining)

    @staticmethod
    def _decode_param(raw: RawParam, flavour: str) -> ParamValue:
        try:
            value = af.decode_param_value(raw.raw, raw.param_type, af.uses_bytewise_params(flavour))
        except ValueError as exc:
            raise ParamError(f"parameter {raw.name!r}: {exc}") from None
        return ParamValue(raw.name, value, raw.param_type, raw.index, raw.count)

    def read_hover_thrust(self, *, timeout_s: float = 1.0, retries: int = 3) -> float:
        """Hover thrust in (0, 1): PX4 ``MPC_THR_HOVER`` / ArduPilot ``MOT_THST_HOVER``; ``VehicleConfigError`` if
        the vehicle reports a value outside (0, 1)."""
        name = af.HOVER_THRUST_PARAM[self._require_flavour()]
        value = self.read_param(name, timeout_s=timeout_s, retries=retries)
        if not (math.isfinite(value) and 0.0 < value < 1.0):
            raise VehicleConfigError(f"{name} = {value!r} is not a usable hover thrust (expected in (0, 1))")
        return value

    def check_guided_options(self, *, timeout_s: float = 1.0, retries: int = 3) -> GuidedOptionsCheck:
        """ArduPilot: is ``GUID_OPTIONS`` bit 3 (SetAttitudeTarget_ThrustAsThrust, 8) set? Without it ArduPilot reads
        our thrust as a climb rate. PX4: always ok (not applicable). Never raises for the answer itself."""
        flavour = self._require_flavour()
        if flavour != af.ARDUPILOT:
            return GuidedOptionsCheck(True, None, "GUID_OPTIONS not applicable to PX4")
        try:
            value = int(self.read_param(af.AP_GUID_OPTIONS, timeout_s=timeout_s, retries=retries))
        except ParamError as exc:
            return GuidedOptionsCheck(False, None, f"could not read GUID_OPTIONS: {exc}")
        if value & af.AP_GUID_OPTIONS_THRUST_AS_THRUST:
            return GuidedOptionsCheck(True, value, f"GUID_OPTIONS = {value}: bit 3 (thrust as thrust) set")
        return GuidedOptionsCheck(
            False,
            value,
            f"GUID_OPTIONS = {value}: bit 3 (SetAttitudeTarget_ThrustAsThrust) is clear, so ArduPilot would read "
            f"SET_ATTITUDE_TARGET thrust as a climb rate; set GUID_OPTIONS = {value | 8}",
        )

    def require_thrust_as_thrust(self, **kw) -> None:
        """``check_guided_options`` that raises ``VehicleConfigError`` with its message when not ok."""
        check = self.check_guided_options(**kw)
        if not check.ok:
            raise VehicleConfigError(check.message)

    # ------------------------------------------------------------------ reader thread

    def _accept_failed_frame(self, msg_id: int, reason: str) -> bool:
        # interfaces.mavlink_signing calls this for unsigned frames and for frames that failed the check: a bad
        # signature or an old timestamp is never accepted, an unsigned frame only when signing is not required.
        if reason == mavlink_signing.OLD_TIMESTAMP:
            self._c.signature_old_timestamp += 1
        return reason == mavlink_signing.UNSIGNED and not self._require_signing

    def _reset_parser(self) -> None:
        p = self._rx_mav
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mavlink.HEADER_LEN_V1 + 2
        p.have_prefix_error = False

    def _reader(self) -> None:
        next_hb = time.monotonic()
        next_ts = time.monotonic() if self._ts_period else math.inf
        transport = self._transport
        while not self._stop.is_set():
            try:
                now = time.monotonic()
                connected = transport.peer is not None
                if connected and now >= next_hb:  # the first one as soon as the vehicle is known
                    next_hb = now + self._hb_period
                    with contextlib.suppress(LinkError):
                        self.send_heartbeat()
                if connected and now >= next_ts:
                    next_ts = now + self._ts_period
                    with contextlib.suppress(LinkError):
                        self.timesync_request()
                timeout = _TICK_S
                if connected:
                    timeout = max(0.0, min(timeout, next_hb - now, next_ts - now))
                if not transport.wait_readable(timeout):
                    continue
                for data, addr in transport.read():
                    self._ingest(data, addr)
            except (OSError, ValueError) as exc:  # socket closed under us, select on a closed fd
                if self._stop.is_set():
                    return
                self._last_reader_error = repr(exc)
                time.sleep(_TICK_S)
            except Exception as exc:  # never let the reader die
                self._c.handler_errors += 1
                self._last_reader_error = repr(exc)

    def _ingest(self, data: bytes, addr) -> None:
        c = self._c
        c.rx_bytes += len(data)
        try:
            msgs = self._rx_mav.parse_buffer(data) or ()
        except Exception:
            c.parse_errors += 1
            self._reset_parser()
            return
        transport = self._transport
        if transport.datagram and self._rx_mav.buf_len() > 0:
            c.parse_errors += 1  # a frame cut off at the end of the datagram never completes
            self._reset_parser()
        for msg in msgs:
            try:
                if transport.learn_peer and addr is not None and self._is_target(msg):
                    transport.peer = addr
                self._handle(msg)
            except Exception as exc:
                c.handler_errors += 1
                self._last_reader_error = repr(exc)

    def _is_target(self, msg) -> bool:
        return (
            msg.get_srcSystem() == self._target_system
            and msg.get_srcComponent() == self._target_component
            and msg.get_msgId() >= 0
        )

    def _handle(self, msg) -> None:
        c = self._c
        if isinstance(msg, mavlink.MAVLink_unknown):
            c.unknown_messages += 1
            return
        msg_id = msg.get_msgId()
        if msg_id < 0:  # MAVLink_bad_data
            reason = getattr(msg, "reason", "")
            if "CRC" in reason:
                c.bad_crc += 1
            elif "signature" in reason:
                c.signature_rejected += 1
            else:
                c.parse_errors += 1
            return
        sysid = msg.get_srcSystem()
        compid = msg.get_srcComponent()
        if sysid != self._target_system or compid != self._target_component:
            if sysid != self._target_system:
                c.other_system += 1
            else:
                c.other_component += 1
            if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                c.ignored_heartbeats += 1
            return
        check = VALUE_CHECKS.get(msg_id)
        if check is not None and not check(msg):
            c.invalid_values += 1
            return
        c.rx_messages += 1
        if getattr(msg, "_signed", False):
            c.signed_accepted += 1
        t_rx = self._clock()
        callback_text = None
        with self._cv:
            self._gen += 1
            gen = self._gen
            self._rates.arrived(msg_id, t_rx)
            if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
                lk = self._lk_pending
                self._attitude = Attitude(
                    msg.time_boot_ms, msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed,
                    t_rx,
                    None if lk is None else lk[0],
                    None if lk is None else lk[1],
                )
            elif msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                self._on_heartbeat(msg, t_rx)
            elif msg_id == mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT:
                if msg.name in _LK_WIRE_NAMES:
                    self._lk_pending = (int(msg.value), int(msg.time_boot_ms))
            elif msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
                self._attitude_q = AttitudeQuaternion(
                    msg.time_boot_ms, (msg.q1, msg.q2, msg.q3, msg.q4),
                    msg.rollspeed, msg.pitchspeed, msg.yawspeed, t_rx,
                )
            elif msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                self._local_position = LocalPosition(
                    msg.time_boot_ms, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), t_rx
                )
            elif msg_id == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
                self._ext_state = ExtendedStateRecord(int(msg.landed_state), int(msg.vtol_state), t_rx)
            elif msg_id == mavlink.MAVLINK_MSG_ID_COMMAND_ACK:
                tsys = getattr(msg, "target_system", 0)
                tcomp = getattr(msg, "target_component", 0)
                if (tsys in (0, self._sysid)) and (tcomp in (0, self._compid)):
                    self._acks[int(msg.command)] = (gen, msg)
                else:
                    c.wrong_target += 1
            elif msg_id == mavlink.MAVLINK_MSG_ID_PARAM_VALUE:
                name = msg.param_id
                params = self._params
                params.pop(name, None)  # re-insert: the dict's order is "least recently heard" first
                params[name] = (
                    gen,
                    RawParam(name, payload_head(msg), int(msg.param_type), int(msg.param_index),
                              int(msg.param_count)),
                )
                if len(params) > _PARAM_MAILBOX_MAX:
                    del params[next(iter(params))]
            elif msg_id == mavlink.MAVLINK_MSG_ID_STATUSTEXT:
                callback_text = self._on_statustext_msg(msg, t_rx)
            self._cv.notify_all()
        if msg_id == mavlink.MAVLINK_MSG_ID_TIMESYNC:
            self._on_timesync(msg)
        if callback_text is not None and self._on_statustext is not None:
            try:
                self._on_statustext(callback_text)
            except Exception:
                c.statustext_callback_errors += 1

    def _on_heartbeat(self, msg, t_rx: float) -> None:
        detected = af.detect_flavour(msg.autopilot)
        self._detected_flavour = detected
        flavour = self._flavour_override or detected
        mode, in_offboard = af.decode_mode(flavour, msg.base_mode, msg.custom_mode, msg.type)
        self._heartbeat = HeartbeatRecord(
            int(msg.autopilot), int(msg.type), int(msg.base_mode), int(msg.custom_mode), int(msg.system_status),
            flavour, mode, in_offboard, bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), t_rx,
        )

    def _on_statustext_msg(self, msg, t_rx: float) -> StatusText | None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "replace")
        chunk_id = int(getattr(msg, "id", 0) or 0)
        if chunk_id:
            # MAVLink 2 multi-chunk text: a full 50-char chunk means more follow; a shorter one ends it.
            parts = self._st_chunks.setdefault(chunk_id, [])
            parts.append(text)
            if len(text) >= 50 and len(parts) < 8:
                while len(self._st_chunks) > 8:
                    self._st_chunks.pop(next(iter(self._st_chunks)))
                return None
            del self._st_chunks[chunk_id]
            text = "".join(parts)
        st = StatusText(int(msg.severity), text, t_rx)
        self._statustexts.append(st)
        return st

    def _on_timesync(self, msg) -> None:
        tsys = getattr(msg, "target_system", 0)
        tcomp = getattr(msg, "target_component", 0)
        if msg.tc1 == 0:
            if tsys not in (0, self._sysid) or tcomp not in (0, self._compid):
                self._c.wrong_target += 1
                return
            reply = mavlink.MAVLink_timesync_message(self._wire_clock_ns(), msg.ts1)
            if "target_system" in reply.fieldnames:  # dialects with the v2 timesync fields
                reply.target_system = msg.get_srcSystem()
                reply.target_component = msg.get_srcComponent()
            try:
                self.send_message(reply)
                self._c.timesync_answered += 1
            except LinkError:
                pass
            return
        now = self._wire_clock_ns()
        with self._lock:
            if self._ts_pending is None or msg.ts1 != self._ts_pending:
                return
            self._ts_pending = None
            rtt = now - msg.ts1
            self._ts_rtt_s = rtt * 1e-9
            self._ts_offset_ns = int(msg.tc1 - (msg.ts1 + now) // 2)
            self._c.timesync_responses += 1
