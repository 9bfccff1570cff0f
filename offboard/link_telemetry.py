"""The link's telemetry: the newest record of each type the vehicle sends, and the one lock every waiter shares.

The reader thread (``offboard.link_reader``) hands each accepted message to ``Telemetry.accept``, which, under the
lock, bumps the generation counter (waiters wake on it), counts the arrival (``offboard.message_rates``), keeps the
*newest* record of its type (never a queue: STYLE.md point 8) and notifies every waiter: HEARTBEAT (decoded with
``offboard.autopilot_flavour``), ATTITUDE (with the lockstep ``lk_pose_seq`` that preceded it,
``offboard.link_lockstep``), ATTITUDE_QUATERNION, LOCAL_POSITION_NED, EXTENDED_SYS_STATE and STATUSTEXT (a bounded
deque, MAVLink 2 chunks joined). Other ids are routed to the handlers the link's parts register (``route``): the
COMMAND_ACK mailbox (``offboard.link_commands``), the PARAM_VALUE mailbox (``offboard.link_params``).

``snapshot()`` copies it all into one frozen ``LinkSnapshot`` (a few attribute copies under the lock); ``wait_until``,
``wait_newer`` and the lockstep wait block on the same condition, bounded by wall-clock timeouts.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable

from interfaces.mavlink import mavlink
from offboard import autopilot_flavour as af
from offboard.link_lockstep import LK_WIRE_NAMES
from offboard.link_types import (
    Attitude,
    AttitudeQuaternion,
    ExtendedStateRecord,
    HeartbeatRecord,
    LinkSnapshot,
    LocalPosition,
    MutableCounters,
    StatusText,
    link_snapshot,
)
from offboard.message_rates import MessageRate, MessageRates

Handler = Callable[[object, float, int], "StatusText | None"]
"""``handler(msg, t_rx, generation)``, run under the telemetry lock; returns a ``StatusText`` to announce, or None."""

_STATUSTEXT_CHUNK = 50  # STATUSTEXT.text is char[50]: a full chunk means more follow
_STATUSTEXT_MAX_CHUNKS = 8
_STATUSTEXT_OPEN_MAX = 8  # partial multi-chunk texts kept (junk cannot grow it)


class Telemetry:
    """The newest records, the shared condition and the generation counter; see the module docstring.

    ``flavour_override``: ``"px4"``/``"ardupilot"`` or None (detected from the heartbeat). ``timesync`` (set by the
    link) is read into each snapshot. ``counters`` is the link's ``MutableCounters``.
    """

    def __init__(self, clock: Callable[[], float], counters: MutableCounters, *, flavour_override: str | None,
                 heartbeat_timeout_s: float, statustext_depth: int) -> None:
        self.clock = clock
        self.counters = counters
        self.flavour_override = flavour_override
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.lock = threading.Lock()
        self.cv = threading.Condition(self.lock)
        self.gen = 0  # bumps on every accepted message (wakes waiters)
        self.closed = False
        self.timesync = None
        self.detected_flavour = af.UNKNOWN
        self.heartbeat: HeartbeatRecord | None = None
        self.attitude: Attitude | None = None
        self.attitude_q: AttitudeQuaternion | None = None
        self.local_position: LocalPosition | None = None
        self.ext_state: ExtendedStateRecord | None = None
        self.statustexts: collections.deque[StatusText] = collections.deque(maxlen=statustext_depth)
        self._st_chunks: dict[int, list[str]] = {}
        self._lk_pending: tuple[int, int] | None = None  # (value, time_boot_ms)
        self._rates = MessageRates()
        self._handlers: dict[int, Handler] = {
            mavlink.MAVLINK_MSG_ID_ATTITUDE: self._on_attitude,
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT: self._on_named_value_int,
            mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._on_attitude_quaternion,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._on_local_position,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._on_extended_sys_state,
            mavlink.MAVLINK_MSG_ID_STATUSTEXT: self._on_statustext,
        }

    def route(self, msg_id: int, handler: Handler) -> None:
        """Send messages of ``msg_id`` to ``handler`` (under the lock, after the generation bump)."""
        self._handlers[msg_id] = handler

    @property
    def flavour(self) -> str:
        return self.flavour_override or self.detected_flavour

    # ------------------------------------------------------------------ reader side

    def accept(self, msg, msg_id: int, t_rx: float) -> StatusText | None:
        """One accepted message of the target: store it, wake every waiter; a ``StatusText`` to announce, or None."""
        with self.cv:
            self.gen += 1
            self._rates.arrived(msg_id, t_rx)
            handler = self._handlers.get(msg_id)
            text = None if handler is None else handler(msg, t_rx, self.gen)
            self.cv.notify_all()
        return text

    def _on_attitude(self, msg, t_rx: float, gen: int) -> None:
        lk = self._lk_pending
        self.attitude = Attitude(
            msg.time_boot_ms, msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed, t_rx,
            None if lk is None else lk[0],
            None if lk is None else lk[1],
        )

    def _on_named_value_int(self, msg, t_rx: float, gen: int) -> None:
        if msg.name in LK_WIRE_NAMES:
            self._lk_pending = (int(msg.value), int(msg.time_boot_ms))

    def _on_attitude_quaternion(self, msg, t_rx: float, gen: int) -> None:
        self.attitude_q = AttitudeQuaternion(
            msg.time_boot_ms, (msg.q1, msg.q2, msg.q3, msg.q4), msg.rollspeed, msg.pitchspeed, msg.yawspeed, t_rx,
        )

    def _on_local_position(self, msg, t_rx: float, gen: int) -> None:
        self.local_position = LocalPosition(msg.time_boot_ms, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), t_rx)

    def _on_extended_sys_state(self, msg, t_rx: float, gen: int) -> None:
        self.ext_state = ExtendedStateRecord(int(msg.landed_state), int(msg.vtol_state), t_rx)

    def _on_heartbeat(self, msg, t_rx: float, gen: int) -> None:
        detected = af.detect_flavour(msg.autopilot)
        self.detected_flavour = detected
        flavour = self.flavour_override or detected
        mode, in_offboard = af.decode_mode(flavour, msg.base_mode, msg.custom_mode, msg.type)
        self.heartbeat = HeartbeatRecord(
            int(msg.autopilot), int(msg.type), int(msg.base_mode), int(msg.custom_mode), int(msg.system_status),
            flavour, mode, in_offboard, bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), t_rx,
        )

    def _on_statustext(self, msg, t_rx: float, gen: int) -> StatusText | None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "replace")
        chunk_id = int(getattr(msg, "id", 0) or 0)
        if chunk_id:
            # MAVLink 2 multi-chunk text: a full 50-char chunk means more follow; a shorter one ends it.
            parts = self._st_chunks.setdefault(chunk_id, [])
            parts.append(text)
            if len(text) >= _STATUSTEXT_CHUNK and len(parts) < _STATUSTEXT_MAX_CHUNKS:
                while len(self._st_chunks) > _STATUSTEXT_OPEN_MAX:
                    self._st_chunks.pop(next(iter(self._st_chunks)))
                return None
            del self._st_chunks[chunk_id]
            text = "".join(parts)
        st = StatusText(int(msg.severity), text, t_rx)
        self.statustexts.append(st)
        return st

    @property
    def open_statustext_chunks(self) -> int:
        """Multi-chunk STATUSTEXTs still waiting for their last chunk (bounded)."""
        with self.lock:
            return len(self._st_chunks)

    # ------------------------------------------------------------------ any thread

    def generation(self) -> int:
        """The generation counter now: a mailbox entry newer than this arrived after the call."""
        with self.lock:
            return self.gen

    def close(self) -> None:
        with self.cv:
            self.closed = True
            self.cv.notify_all()

    def snapshot(self) -> LinkSnapshot:
        with self.lock:
            return self._snapshot_locked()

    def _snapshot_locked(self) -> LinkSnapshot:
        now = self.clock()
        hb = self.heartbeat
        att = self.attitude
        attq = self.attitude_q
        lpos = self.local_position
        ext = self.ext_state
        ts = self.timesync

        def age(rec) -> float | None:
            return None if rec is None else now - rec.t_rx

        hb_age = age(hb)
        return link_snapshot({  # one a tick: without the frozen dataclass's per-field __setattr__
            "t": now,
            "connected": hb_age is not None and hb_age < self.heartbeat_timeout_s,
            "heartbeat_age_s": hb_age,
            "flavour": self.flavour,
            "autopilot": None if hb is None else hb.autopilot,
            "vehicle_type": None if hb is None else hb.vehicle_type,
            "base_mode": None if hb is None else hb.base_mode,
            "custom_mode": None if hb is None else hb.custom_mode,
            "system_status": None if hb is None else hb.system_status,
            "armed": False if hb is None else hb.armed,
            "mode": "UNKNOWN" if hb is None else hb.mode,
            "in_offboard": False if hb is None else hb.in_offboard,
            "landed_state": None if ext is None else ext.landed_state,
            "landed_state_name": None if ext is None else af.LANDED_STATE_NAMES.get(ext.landed_state, "UNKNOWN"),
            "attitude": att,
            "attitude_age_s": age(att),
            "attitude_q": attq,
            "attitude_q_age_s": age(attq),
            "local_position": lpos,
            "local_position_age_s": age(lpos),
            "statustexts": tuple(self.statustexts),
            "lk_pose_seq": None if att is None else att.lk_pose_seq,
            "timesync_rtt_s": None if ts is None else ts.rtt_s,
            "timesync_offset_ns": None if ts is None else ts.offset_ns,
            "counters": self.counters.freeze(),
        })

    def message_rate(self, msg_id: int) -> MessageRate:
        """How often ``msg_id`` arrives from the target (count, rate over the last second, age; link clock)."""
        with self.lock:
            return self._rates.rate(int(msg_id), self.clock())

    def wait_until(self, predicate: Callable[[LinkSnapshot], bool], timeout_s: float) -> LinkSnapshot | None:
        """Block until ``predicate(snapshot)`` holds (re-checked on every accepted message); the snapshot, or None
        on timeout. The predicate runs on the caller's thread, outside the lock."""
        deadline = time.monotonic() + timeout_s
        gen = -1
        while True:
            with self.cv:
                if gen >= 0:
                    while self.gen == gen and not self.closed:
                        remaining = deadline - time.monotonic()
                        if remaining <= 0:
                            return None
                        self.cv.wait(remaining)
                gen = self.gen
                snap = self._snapshot_locked()
            if predicate(snap):
                return snap
            if self.closed or time.monotonic() >= deadline:
                return None

    def wait_for(self, get: Callable[[], object | None], deadline: float):
        """Block (wall clock, until ``deadline``) until ``get()``, called under the lock, returns something; that,
        or None on timeout or close."""
        with self.cv:
            while True:
                got = get()
                if got is not None:
                    return got
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.closed:
                    return None
                self.cv.wait(remaining)

    def wait_newer(self, mailbox: dict, key, seen: int, deadline: float) -> tuple[int, object] | None:
        """The ``(generation, value)`` entry of ``mailbox[key]`` once one newer than ``seen`` is there, or None."""

        def newer():
            entry = mailbox.get(key)
            return entry if entry is not None and entry[0] > seen else None

        return self.wait_for(newer, deadline)
