"""Flight log: MCAP with JSON channels (docs/contracts.md "MCAP layouts"), written off the control thread.

Topics, message encoding ``json``, schemas ``jsonschema`` (so Foxglove opens the file and types the fields):

- ``/pvtol/config`` (``pvtol.Config``): the run's configuration, once;
- ``/pvtol/tick`` (``pvtol.Tick``): one per loop tick (inputs with their times, estimate, reference, command,
  setpoint sent, timings; the loop decides the keys);
- ``/pvtol/event`` (``pvtol.Event``): state transitions, failsafes, rejected inputs, STATUSTEXT;
- ``/mocap/<body>/pose`` (``pvtol.MocapPose``, the mocap log's schema): every pose as received.

Never blocking the loop: ``log_tick`` / ``log_event`` / ``log_pose`` / ``log_config`` only put the message on a
bounded queue (a ``deque``, never waited on); when it is full the message is dropped and counted (``dropped``). A
background thread encodes, writes and flushes. Pass each call a fresh dict: it is encoded later, on the writer thread.

Crash rule (SIGKILL loses at most ~0.2 s): the file is chunked MCAP and the writer thread closes the open chunk and
hands it to the OS (``Writer.flush`` = finish chunk + ``file.flush()``; no fsync: a killed *process* loses nothing
the OS has) at least every ``flush_interval_s`` (0.05 s by default). A killed writer leaves a file without summary
and footer, possibly ending in a torn chunk; ``read_flight_log`` reads it record by record (the non-seeking MCAP
stream reader) and stops cleanly at the tear, reporting ``truncated=True``. A cleanly closed file has the full
summary and indexes.

Failing early: ``FlightLogWriter.open(path)`` creates the file and writes the header, schemas and channels before it
returns, and checks the free space, so an unwritable path or a full disk raises ``OSError`` naming the path before
the vehicle is armed. An I/O error later (disk full in flight) stops the writer thread; it is kept in ``error``
and every later message counts as dropped; the loop keeps flying.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import errno
import json
import math
import os
import shutil
import threading
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Message

from interfaces.pose_json import POSE_SCHEMA, POSE_SCHEMA_NAME, pose_to_json
from interfaces.pose_wire import PoseSample, pose_key
from offboard.mcap_file import McapFileWriter, McapRecords, compression_type

CONFIG_TOPIC = "/pvtol/config"
TICK_TOPIC = "/pvtol/tick"
EVENT_TOPIC = "/pvtol/event"
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
METADATA_NAME = "pvtol.flight_log"
DEFAULT_FLUSH_INTERVAL_S = 0.05
DEFAULT_QUEUE_SIZE = 8192
DEFAULT_MIN_FREE_BYTES = 16 * 1024 * 1024

_OBJECT_SCHEMAS = {
    CONFIG_TOPIC: ("pvtol.Config", "Configuration of the offboard run (offboard.config.OffboardConfig)."),
    TICK_TOPIC: ("pvtol.Tick", "One control-loop tick: inputs and their times, estimate, reference, command, "
                               "setpoint sent, timings. SI units, angles in rad."),
    EVENT_TOPIC: ("pvtol.Event", "State transition, failsafe, rejected input or STATUSTEXT; 'type' says which."),
}


def pose_topic(body: str) -> str:
    return "/" + pose_key(body)


def default_log_path(directory: str | Path = ".") -> Path:
    """``flight-YYYYmmddTHHMMSSZ.mcap`` in ``directory`` (UTC wall time)."""
    return Path(directory) / time.strftime("flight-%Y%m%dT%H%M%SZ.mcap", time.gmtime())


def _tee_schema(topic: str) -> tuple[str, bytes]:
    """(schema name, jsonschema bytes) of a topic, as ``open`` registers them in the file."""
    if topic in _OBJECT_SCHEMAS:
        name, description = _OBJECT_SCHEMAS[topic]
        return name, encode_json({"title": name, "description": description, "type": "object",
                                  "additionalProperties": True})
    return POSE_SCHEMA_NAME, encode_json(POSE_SCHEMA)


def _json_default(obj):
    if isinstance(obj, enum.Enum):
        return obj.value
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, Path):
        return str(obj)
    for cast in (float, list):  # numpy scalars and arrays
        try:
            return cast(obj)
        except (TypeError, ValueError):
            continue
    return repr(obj)


def _finite_only(obj):
    """Non-finite floats -> None (strict JSON has no NaN; Foxglove's parser rejects it)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): _finite_only(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite_only(v) for v in obj]
    return obj


_STRICT_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False, default=_json_default)
"""What ``json.dumps(obj, separators=(",", ":"), allow_nan=False, default=_json_default)`` builds on every call (one
record a tick: built once instead; ``encode`` keeps no state between calls, so the writer thread may share it)."""


def encode_json(obj) -> bytes:
    """Compact strict JSON; NaN/inf become null."""
    try:
        return _STRICT_ENCODER.encode(obj).encode()
    except ValueError:
        plain = json.loads(json.dumps(obj, default=_json_default))
        return json.dumps(_finite_only(plain), separators=(",", ":"), allow_nan=False).encode()


_STOP = object()


class FlightLogWriter:
    """The flight log writer; use ``FlightLogWriter.open(path)`` (a context manager; ``close()`` finishes the file).

    ``log_*`` return ``True`` if the message was queued, ``False`` if it was dropped (queue full, writer failed or
    closed). Counters: ``queued``, ``written``, ``dropped``; ``error``: the exception that stopped the writer.
    """

    def __init__(self, path: Path, file, writer: McapFileWriter, queue_size: int, flush_interval_s: float,
                 tee=None) -> None:
        self.path = path
        self._tee = tee
        """``tee(topic, schema_name, schema_data, payload, log_time_ns)``: every written message mirrored (a live
        view, ``tools.foxglove_live``), called on the writer thread; it must not raise."""
        self._file = file
        self._mcap = writer
        # A deque, not a queue.Queue: the loop queues two or three messages a tick, and Queue.put (a lock, a
        # condition, a notify, all Python code) was ~2 % of a tick; deque.append/popleft are atomic C calls, and
        # the writer never blocks on the queue (it sleeps on _wake). The bound is checked before each append (with
        # several producing threads it may be passed by one message each).
        self._queue: deque = deque()
        self._queue_size = queue_size
        self._flush_interval_s = flush_interval_s
        self._wake = threading.Event()  # set early when the queue fills up, and on close
        self._batch_wake = max(1, queue_size // 4)
        self._since_wake = 0
        self.queued = 0
        self.written = 0
        self._dropped_full = 0  # incremented by the caller's thread only
        self._dropped_writer = 0  # incremented by the writer thread only
        self.error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=f"flight-log:{path.name}", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------------------------------------- open
    @classmethod
    def open(cls, path: str | Path, *, queue_size: int = DEFAULT_QUEUE_SIZE,
             flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S, min_free_bytes: int = DEFAULT_MIN_FREE_BYTES,
             compression: str = "zstd", tee=None) -> FlightLogWriter:
        """Create the log at ``path`` (overwriting) and start the writer thread.

        Raises ``OSError`` naming the path if it cannot be created or written, or if its file system has less
        than ``min_free_bytes`` free; ``ValueError`` for bad arguments.
        """
        path = Path(path)
        if not (isinstance(queue_size, int) and queue_size > 0):
            raise ValueError(f"queue_size must be a positive integer, got {queue_size!r}")
        if not (0 < flush_interval_s <= 0.2):
            raise ValueError(f"flush_interval_s must be in (0, 0.2] s, got {flush_interval_s!r}")
        compression_type(compression)  # a bad name fails before the file is created
        if path.is_dir():
            raise OSError(errno.EISDIR, f"flight log path {str(path)!r} is a directory", str(path))
        try:
            f = open(path, "wb")  # noqa: SIM115 - owned by the writer, closed in close()
        except OSError as exc:
            raise OSError(exc.errno, f"cannot create flight log {str(path)!r}: {exc.strerror or exc}", str(path)) \
                from None
        try:
            free = shutil.disk_usage(path.parent if str(path.parent) else ".").free
            if free < min_free_bytes:
                raise OSError(errno.ENOSPC, f"flight log {str(path)!r}: only {free} bytes free "
                                            f"(< {min_free_bytes})", str(path))
            writer = McapFileWriter(f, library="pvtol offboard.flight_log", compression=compression,
                                    chunk_size=1 << 20, flush_interval_s=flush_interval_s,
                                    message_encoding=MESSAGE_ENCODING)
            writer.schema(POSE_SCHEMA_NAME, SCHEMA_ENCODING, encode_json(POSE_SCHEMA))
            for topic, (name, description) in _OBJECT_SCHEMAS.items():
                schema = {"title": name, "description": description, "type": "object",
                          "additionalProperties": True}
                writer.schema(name, SCHEMA_ENCODING, encode_json(schema))
                writer.channel(topic, name)
            writer.flush()
            os.fsync(f.fileno())  # once: proves the file system takes writes before we arm
        except OSError as exc:
            with contextlib.suppress(OSError):  # closing flushes the buffer: on a full disk that fails again
                f.close()
            if exc.filename == str(path):
                raise
            raise OSError(exc.errno, f"cannot write flight log {str(path)!r}: {exc.strerror or exc}", str(path)) \
                from None
        return cls(path, f, writer, queue_size, flush_interval_s, tee)

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------------------------------------- logging
    def _put(self, topic: str, payload, log_time_ns: int | None, publish_time_ns: int | None = None,
             seq: int = 0) -> bool:
        if self._closed or self.error is not None:
            self._dropped_full += 1
            return False
        t = time.time_ns() if log_time_ns is None else int(log_time_ns)
        if len(self._queue) >= self._queue_size:
            self._dropped_full += 1
            return False
        self._queue.append((topic, payload, t, t if publish_time_ns is None else int(publish_time_ns), seq))
        self._since_wake += 1
        if self._since_wake >= self._batch_wake:  # queue filling up: wake the writer before its flush time
            self._since_wake = 0
            self._wake.set()
        self.queued += 1
        return True

    def log_config(self, config: Mapping, *, log_time_ns: int | None = None) -> bool:
        return self._put(CONFIG_TOPIC, config, log_time_ns)

    def log_tick(self, tick: Mapping, *, log_time_ns: int | None = None) -> bool:
        """Queue one tick; ``log_time_ns`` defaults to ``time.time_ns()`` (pass sim time in lockstep)."""
        return self._put(TICK_TOPIC, tick, log_time_ns)

    def log_event(self, event: Mapping, *, log_time_ns: int | None = None) -> bool:
        return self._put(EVENT_TOPIC, event, log_time_ns)

    def log_pose(self, body: str, sample: PoseSample, t_receive_ns: int) -> bool:
        """Queue a received pose (log time = receive time, publish time = capture time, as the mocap log)."""
        return self._put("/mocap/" + body + "/pose", (body, sample, int(t_receive_ns)), t_receive_ns,
                         sample.t_capture_ns, sample.seq & 0xFFFFFFFF)

    @property
    def dropped(self) -> int:
        """Messages not written: queue full, writer failed or closed, or not encodable."""
        return self._dropped_full + self._dropped_writer

    @property
    def healthy(self) -> bool:
        return self.error is None and not self._closed

    # ------------------------------------------------------------------------------------------ writer thread
    def _channel(self, topic: str) -> int:
        if topic.startswith("/mocap/"):
            pose_key(topic.split("/")[2])  # validates the body name
        return self._mcap.channel(topic, POSE_SCHEMA_NAME)

    def _write(self, item) -> None:
        topic, payload, log_time, publish_time, seq = item
        if topic.startswith("/mocap/"):
            payload = pose_to_json(*payload)
        data = encode_json(payload)
        self._mcap.add_message(channel_id=self._channel(topic), log_time=log_time, publish_time=publish_time,
                               data=data, sequence=seq)
        self.written += 1
        if self._tee is not None:
            name, schema = _tee_schema(topic)
            self._tee(topic, name, schema, data, log_time)

    def _run(self) -> None:
        interval = self._flush_interval_s
        last_flush = time.monotonic()
        pending = 0
        stop = False
        try:
            while not stop:
                # Batch: sleep to the next flush instead of waking on every message, so the writer takes the GIL
                # ~1/flush_interval times a second rather than at every loop tick (the loop's sends wait less);
                # a queue filling up, or close(), wakes it early.
                wait = last_flush + interval - time.monotonic()
                if wait > 0 and len(self._queue) < self._batch_wake:
                    self._wake.wait(wait)
                    self._wake.clear()
                while True:  # drain what is queued now, then flush
                    try:
                        item = self._queue.popleft()
                    except IndexError:
                        break
                    if item is _STOP:
                        stop = True
                        break
                    try:
                        self._write(item)
                        pending += 1
                    except (TypeError, ValueError):
                        self._dropped_writer += 1  # unencodable payload or bad body name: never kill the log for it
                if pending:
                    self._mcap.flush()
                    pending = 0
                last_flush = time.monotonic()
            self._mcap.metadata(METADATA_NAME, {"queued": str(self.queued), "written": str(self.written),
                                                "dropped": str(self.dropped)})
            self._mcap.finish()
        except BaseException as exc:  # noqa: BLE001 - disk full etc.: remember it, the loop keeps flying
            self.error = exc
            while True:  # count what can no longer be written
                try:
                    if self._queue.popleft() is not _STOP:
                        self._dropped_writer += 1
                except IndexError:
                    break
        finally:
            try:
                self._file.close()
            except OSError as exc:
                self.error = self.error or exc

    def close(self, timeout_s: float = 10.0) -> None:
        """Write what is queued, the summary and the footer, and close the file. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._thread.is_alive():
            self._queue.append(_STOP)  # past the bound if full: the writer drains what is before it, then stops
            self._wake.set()
        self._thread.join(timeout_s)


# ---------------------------------------------------------------------------------------------------- reading
@dataclass
class FlightLog:
    """A flight log read into memory, in file order. ``truncated``: the file ended before its footer (crash).

    ``config``: the ``/pvtol/config`` message (``None`` if absent); ``ticks``, ``events``, ``poses``: decoded JSON
    messages; ``log_times_ns``: MCAP log times under ``"ticks"``, ``"events"``, ``"poses"``, parallel to those
    lists; ``skipped``: messages of other
    topics or that did not decode; ``metadata``: MCAP metadata records by name.
    """

    config: dict | None = None
    ticks: list[dict] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    poses: list[dict] = field(default_factory=list)
    log_times_ns: dict[str, list[int]] = field(default_factory=lambda: {"ticks": [], "events": [], "poses": []})
    truncated: bool = False
    skipped: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)


def read_flight_log(path: str | Path, *, raw: tuple[str, ...] = ()) -> FlightLog:
    """Read a flight log, tolerating a truncated file. ``ValueError`` if ``path`` is missing or not MCAP.

    ``raw``: kinds (``"ticks"``, ``"events"``, ``"poses"``) whose messages are kept as their JSON bytes, not decoded
    (for a reader that needs few of them: decoding every tick is most of the cost of reading a log); ``skipped``
    then does not count those that would not decode."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"flight log {str(path)!r} does not exist")
    log = FlightLog()
    records = McapRecords(path, metadata=log.metadata)
    kinds: dict[int, str | None] = {}  # channel id -> kind (None: the config, "" another topic)
    for rec in records:
        if not isinstance(rec, Message):
            continue
        kind = kinds.get(rec.channel_id)
        if kind is None and rec.channel_id not in kinds:
            ch = records.channels.get(rec.channel_id)
            if ch is None:
                log.skipped += 1
                continue
            kind = kinds[rec.channel_id] = _kind(ch.topic)
        if kind in raw:
            msg = rec.data
        else:
            try:
                msg = json.loads(rec.data)
            except (ValueError, UnicodeDecodeError):
                log.skipped += 1
                continue
        if kind is None:
            log.config = msg
            continue
        if not kind:
            log.skipped += 1
            continue
        getattr(log, kind).append(msg)
        log.log_times_ns[kind].append(rec.log_time)
    log.truncated = records.truncated
    return log


def _kind(topic: str) -> str | None:
    """The ``FlightLog`` list a topic's messages go to; None for the config, "" for a topic of no list."""
    if topic == CONFIG_TOPIC:
        return None
    if topic == TICK_TOPIC:
        return "ticks"
    if topic == EVENT_TOPIC:
        return "events"
    if topic.startswith("/mocap/") and topic.endswith("/pose"):
        return "poses"
    return ""
