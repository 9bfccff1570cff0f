"""Offboard mocap input: one Zenoh subscriber keeping only the newest valid pose (DESIGN.md "Pose over Zenoh").

Samples arrive on a Zenoh thread (a callback: no queue in between). Each is decoded and validated, then either
rejected with a counted reason or stored in a one-element slot under a lock; the loop reads the slot with
``latest()`` and never drains a queue, so a burst costs nothing but the decoding.

Reject reasons (``rejects`` counts them):

- the codec's: ``size``, ``version``, ``nonfinite``, ``quaternion`` (native) or ``size``, ``encapsulation``,
  ``string``, ``stamp``, ``nonfinite``, ``quaternion`` (ROS 2 CDR);
- ``stale_seq``: seq not newer than the last valid sample's (on the u32 circle, so 2**32 - 1 -> 0 is newer);
- ``time_backwards``: newer seq but ``t_capture_ns`` older than the last valid sample's;
- ``untracked``: a valid sample with the tracked flag clear ("no measurement": it advances seq and time, and
  ``wait_for_seq`` sees it, but the slot keeps the last tracked pose, which then ages).

A publisher that restarts (seq and time back to zero) would otherwise be rejected for ever: after
``resync_after`` consecutive ``stale_seq``/``time_backwards`` rejects the next such sample is accepted as a new
stream and counted in ``resyncs``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import zenoh

from interfaces import ros2_cdr
from interfaces.pose_wire import DECODE_REASONS, PoseDecodeError, PoseSample, decode_pose, pose_key, seq_delta

FORMATS = ("native", "ros2")
ORDER_REASONS = ("stale_seq", "time_backwards")


class MocapInput:
    """Subscriber of one body's pose. Context manager; ``close()`` undeclares (the session stays the caller's).

    ``fmt="native"`` subscribes to ``mocap/<body>/pose``; ``fmt="ros2"`` to ``ros2_key`` (required, see
    ``interfaces.ros2_cdr.ros2_topic_key``), numbering the messages itself (seq = count of decoded messages).
    ``clock_ns`` stamps each arrival (``time.time_ns`` in real time, so receive - ``t_capture_ns`` is the latency).
    ``on_reject(reason, detail)`` is called on the Zenoh thread, outside the lock, for each reject: keep it short.
    """

    def __init__(
        self,
        session: zenoh.Session,
        body: str,
        *,
        fmt: str = "native",
        ros2_key: str | None = None,
        clock_ns: Callable[[], int] = time.time_ns,
        on_reject: Callable[[str, str], None] | None = None,
        ros2_yaw_offset_rad: float = 0.0,
        resync_after: int = 20,
    ) -> None:
        if fmt not in FORMATS:
            raise ValueError(f"mocap input fmt {fmt!r} must be one of {', '.join(FORMATS)}")
        if fmt == "ros2" and not ros2_key:
            raise ValueError("mocap input ros2_key is required with fmt='ros2' (see ros2_cdr.ros2_topic_key)")
        if resync_after < 1:
            raise ValueError(f"mocap input resync_after {resync_after!r} must be >= 1")
        key = pose_key(body) if fmt == "native" else str(ros2_key)
        self.body = body
        self.fmt = fmt
        self.key = key
        self._clock_ns = clock_ns
        self._on_reject = on_reject
        self._ros2_yaw = float(ros2_yaw_offset_rad)
        self._resync_after = resync_after
        self._cond = threading.Condition(threading.Lock())
        self._slot: tuple[PoseSample, int] | None = None
        self._last_valid: PoseSample | None = None
        self._last_valid_rx = 0
        self._order_rejects_in_a_row = 0
        self._ros_seq = 0
        reasons = DECODE_REASONS if fmt == "native" else ros2_cdr.DECODE_REASONS
        self._rejects: dict[str, int] = dict.fromkeys((*reasons, *ORDER_REASONS, "untracked"), 0)
        self.received = 0
        """Samples that arrived (valid or not)."""
        self.accepted = 0
        """Tracked samples stored in the slot."""
        self.resyncs = 0
        self._closed = False
        self._subscriber = session.declare_subscriber(key, self._on_sample)

    # --- Zenoh thread --------------------------------------------------------------------------------------------

    def _on_sample(self, sample: zenoh.Sample) -> None:
        t_receive = self._clock_ns()
        self.ingest(sample.payload.to_bytes(), t_receive)

    def ingest(self, payload: bytes, t_receive_ns: int | None = None) -> None:
        """One payload as the subscriber receives it, stamped ``t_receive_ns`` (default: ``clock_ns()`` now).

        The Zenoh callback calls this on the Zenoh thread; a fuzzer or a test feeds payloads here directly, without
        a publisher, and sees exactly what a sample off the wire would do (``received``, ``rejects``, the slot)."""
        t_receive = self._clock_ns() if t_receive_ns is None else t_receive_ns
        reject: tuple[str, str] | None = None
        with self._cond:
            if self._closed:
                return
            self.received += 1
            try:
                if self.fmt == "native":
                    pose = decode_pose(payload)
                else:
                    pose = ros2_cdr.decode_pose_sample(payload, self._ros_seq, yaw_offset_rad=self._ros2_yaw)
                    self._ros_seq += 1
            except PoseDecodeError as exc:
                reject = (exc.reason, str(exc))
            else:
                reject = self._check_order(pose)
                if reject is None:
                    self._last_valid = pose
                    self._last_valid_rx = t_receive
                    if pose.tracked:
                        self._slot = (pose, t_receive)
                        self.accepted += 1
                    else:
                        reject = ("untracked", f"seq {pose.seq}: body not tracked")
                    self._cond.notify_all()
            if reject is not None:
                self._rejects[reject[0]] = self._rejects.get(reject[0], 0) + 1
        if reject is not None and self._on_reject is not None:
            self._on_reject(*reject)

    def _check_order(self, pose: PoseSample) -> tuple[str, str] | None:
        last = self._last_valid
        if last is None:
            return None
        if seq_delta(pose.seq, last.seq) <= 0:
            reject = ("stale_seq", f"seq {pose.seq} not newer than {last.seq}")
        elif pose.t_capture_ns < last.t_capture_ns:
            reject = ("time_backwards", f"t_capture_ns {pose.t_capture_ns} < {last.t_capture_ns} (seq {pose.seq})")
        else:
            self._order_rejects_in_a_row = 0
            return None
        self._order_rejects_in_a_row += 1
        if self._order_rejects_in_a_row > self._resync_after:
            # The publisher restarted: take this sample as the start of a new stream.
            self._order_rejects_in_a_row = 0
            self.resyncs += 1
            return None
        return reject

    # --- loop side -----------------------------------------------------------------------------------------------

    def latest(self) -> tuple[PoseSample, int] | None:
        """The newest valid tracked sample and its receive time (``clock_ns()`` at arrival), or ``None``."""
        with self._cond:
            return self._slot

    def newest(self) -> tuple[PoseSample, int] | None:
        """The newest valid sample, tracked or not, and its receive time, or ``None`` before the first.

        ``latest()`` is what the loop flies on (the last tracked pose); this is for consumers that must see
        untracked samples as well (the lockstep replay consumer, ``tools.replay_lockstep``, feeds both to its
        estimator, as the offline replay does).
        """
        with self._cond:
            return None if self._last_valid is None else (self._last_valid, self._last_valid_rx)

    def wait_for_seq(self, seq: int, timeout_s: float) -> bool:
        """Block (wall clock, at most ``timeout_s``) until a valid sample with seq >= ``seq`` (u32 circle) arrived.

        Untracked samples count (the lockstep vehicle reports the seq of its newest publication, tracked or not).
        A negative ``seq`` (the vehicle published nothing yet) returns ``True`` at once.
        """
        if seq < 0:
            return True
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._last_valid is None or seq_delta(self._last_valid.seq, seq) < 0:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._closed:
                    return False
                self._cond.wait(remaining)
            return True

    @property
    def last_seq(self) -> int:
        """Seq of the newest valid sample (tracked or not), -1 before the first."""
        with self._cond:
            return -1 if self._last_valid is None else self._last_valid.seq

    @property
    def tracking(self) -> bool:
        """Whether the newest valid sample was tracked (False before the first)."""
        with self._cond:
            return self._last_valid is not None and self._last_valid.tracked

    @property
    def rejects(self) -> dict[str, int]:
        """A copy of the reject counters by reason."""
        with self._cond:
            return dict(self._rejects)

    def close(self) -> None:
        with self._cond:
            if self._closed:
                return
            self._closed = True
            self._cond.notify_all()
        self._subscriber.undeclare()

    def __enter__(self) -> MocapInput:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
