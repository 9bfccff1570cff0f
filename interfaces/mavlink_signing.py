"""MAVLink 2 message signing: the one implementation both sides use (``offboard.mavlink_link`` and the simulated
vehicle's ``sim_bridge.mavlink_endpoint``).

pymavlink 2.4 signs outgoing frames and verifies incoming ones itself (``MAVLink.signing``, ``check_signature``,
``allow_unsigned_callback``); this module keeps that machinery and replaces two parts of it:

- **Incoming** (:class:`SignatureCheck`, installed on a parser with :meth:`SignatureCheck.attach`): the signature is
  checked first, then the timestamp rule, as the MAVLink spec and its C library do: a frame is accepted when its
  timestamp is newer than the last one accepted on its stream ``(link_id, system, component)``, or, for a stream not
  seen yet, at most one minute behind our own signing timestamp. A stream's timestamp is recorded only for a
  correctly signed frame. pymavlink records it *before* verifying the signature, so one forged frame with a future
  timestamp would lock the genuine stream out, and forged stream keys would grow its table without bound.
- **Outgoing** (:func:`refresh_outgoing_timestamp`, before each pack): the signing timestamp follows the wall clock,
  ``max(previous + 1, now)`` per frame, as the spec asks. pymavlink only adds 1 (10 us) per frame, so after a long
  run the timestamps fall minutes behind real time and a freshly started peer refuses them as an old new stream.

What happens to a frame that fails (unsigned, bad signature, old timestamp) is the owner's policy, a function
``accept(msg_id, reason) -> bool`` (pymavlink's ``allow_unsigned_callback``, and the MAVLink C library's
``accept_unsigned_callback``, see the same frames: a frame whose check failed is offered to it too). The check counts
the refusals and the frames let through by reason.

Nothing here logs or formats a key. Timestamps count 10 us since 2015-01-01 00:00:00 UTC.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from collections.abc import Callable

__all__ = [
    "BAD_SIGNATURE",
    "EPOCH_S",
    "KEY_BYTES",
    "NEW_STREAM_WINDOW",
    "OK",
    "OLD_TIMESTAMP",
    "REASONS",
    "UNSIGNED",
    "SignatureCheck",
    "is_blank",
    "refresh_outgoing_timestamp",
    "timestamp_now",
    "verify_frame",
]

EPOCH_S = 1420070400
"""The signing epoch, 2015-01-01 00:00:00 UTC, in Unix seconds."""
NEW_STREAM_WINDOW = 6_000_000
"""How far behind our timestamp a stream not seen yet may start: one minute in 10 us units (spec, pymavlink)."""
KEY_BYTES = 32

OK = "ok"
UNSIGNED = "unsigned"
BAD_SIGNATURE = "bad_signature"
OLD_TIMESTAMP = "old_timestamp"
REASONS = (UNSIGNED, BAD_SIGNATURE, OLD_TIMESTAMP)
"""Why a frame failed the check (the keys of :attr:`SignatureCheck.rejected`)."""

_TS = struct.Struct("<IH")


def timestamp_now(wall_s: float | None = None) -> int:
    """The signing timestamp of ``wall_s`` (default: now, ``time.time()``), 10 us units since :data:`EPOCH_S`."""
    t = time.time() if wall_s is None else wall_s
    return int(max(t - EPOCH_S, 0.0) * 100_000)


def is_blank(key: bytes) -> bool:
    """An all-zero key: "signing off". The SETUP_SIGNING convention also asks for a zero initial timestamp (and
    PX4 and ArduPilot would sign with the all-zero key if it is not zero); both sides here send 0 and treat an
    all-zero key as off whatever the timestamp, since that key protects nothing."""
    return not any(key)


def refresh_outgoing_timestamp(signing, now: int | None = None) -> None:
    """Before packing a frame with ``signing`` (a pymavlink ``MAVLinkSigning``): raise its timestamp to the wall
    clock (pymavlink then adds 1 per frame, so consecutive frames stay strictly increasing)."""
    t = timestamp_now() if now is None else now
    if t > signing.timestamp:
        signing.timestamp = t


def verify_frame(signing, msgbuf, src_system: int, src_component: int) -> str:
    """Check one signed MAVLink 2 frame (header to signature) against ``signing`` (``secret_key``, ``timestamp``,
    ``stream_timestamps``): :data:`OK`, :data:`BAD_SIGNATURE` or :data:`OLD_TIMESTAMP`. Only an OK frame updates the
    stream's timestamp (and raises ``signing.timestamp`` when newer)."""
    key = signing.secret_key
    if key is None or len(msgbuf) < 13:
        return BAD_SIGNATURE
    digest = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
        return BAD_SIGNATURE
    tlow, thigh = _TS.unpack(bytes(msgbuf[-12:-6]))
    timestamp = tlow | (thigh << 32)
    stream = (msgbuf[-13], src_system, src_component)
    last = signing.stream_timestamps.get(stream)
    if (timestamp <= last) if last is not None else (timestamp + NEW_STREAM_WINDOW < signing.timestamp):
        return OLD_TIMESTAMP
    signing.stream_timestamps[stream] = timestamp
    if timestamp > signing.timestamp:
        signing.timestamp = timestamp
    return OK


class SignatureCheck:
    """The incoming check of one or more pymavlink parsers (used from one thread: the one that parses).

    ``accept(msg_id, reason)`` decides about a frame that failed (``reason`` in :data:`REASONS`); refusals are
    counted in ``rejected[reason]``, frames it lets through in ``let_through[reason]``; ``last_reason`` is the
    reason of the newest refusal (for the owner's log line). A parser whose ``signing.secret_key`` is None checks
    nothing (pymavlink accepts every frame then), so installing or removing a key is just setting it.
    """

    __slots__ = ("accept", "rejected", "let_through", "last_reason", "_pending")

    def __init__(self, accept: Callable[[int, str], bool]) -> None:
        self.accept = accept
        self.rejected = dict.fromkeys(REASONS, 0)
        self.let_through = dict.fromkeys(REASONS, 0)
        self.last_reason: str | None = None
        self._pending: str | None = None

    def attach(self, mav) -> None:
        """Install on a pymavlink ``MAVLink`` parser (replaces its ``check_signature`` and sets its signing state's
        ``allow_unsigned_callback``)."""

        def check_signature(msgbuf, src_system: int, src_component: int) -> bool:
            verdict = verify_frame(mav.signing, msgbuf, src_system, src_component)
            if verdict == OK:
                return True
            self._pending = verdict  # pymavlink offers the frame to allow_unsigned_callback next
            return False

        mav.check_signature = check_signature
        mav.signing.allow_unsigned_callback = self._allow

    def _allow(self, _mav, msg_id: int) -> bool:
        reason = self._pending or UNSIGNED
        self._pending = None
        if self.accept(msg_id, reason):
            self.let_through[reason] += 1
            return True
        self.rejected[reason] += 1
        self.last_reason = reason
        return False

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())
