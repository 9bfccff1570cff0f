"""Mocap logs in MCAP (docs/contracts.md "MCAP layouts"): the one writer and reader of the layout.

One channel per body, topic ``/mocap/<body>/pose``, message encoding ``json``, schema ``pvtol.MocapPose``
(jsonschema). MCAP ``log_time`` is the receive time (the capture time for imported logs) and ``publish_time`` the
capture time.

Crash tolerance: the writer closes a chunk and hands it to the OS at least every ``flush_interval_s`` (0.1 s by
default), so a process that is killed loses at most that much; the reader walks the file record by record and stops
cleanly at a torn record, reporting ``truncated=True`` instead of failing. A cleanly closed file has the full MCAP
summary (chunk and message indexes, statistics) and opens in Foxglove at once.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Message

from interfaces.pose_json import POSE_SCHEMA, POSE_SCHEMA_NAME
from interfaces.pose_wire import IDENTITY_Q, PoseSample, pose_key
from offboard.mcap_file import McapFileWriter, McapRecords, compression_type

SCHEMA_NAME = POSE_SCHEMA_NAME
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
METADATA_NAME = "pvtol.mocap_log"
"""Name of the MCAP metadata record that describes the log's origin (source, importer, frame mapping)."""

DEFAULT_FLUSH_INTERVAL_S = 0.1
"""Longest time a written sample stays in memory before it reaches the OS (a crash loses at most this)."""

SCHEMA: dict = POSE_SCHEMA
"""The ``pvtol.MocapPose`` JSON schema (``interfaces.pose_json``), the same one flight logs use."""


def topic_for(body: str) -> str:
    """MCAP topic of a body: ``/mocap/<body>/pose`` (the Zenoh key with a leading slash)."""
    return "/" + pose_key(body)


def body_from_topic(topic: str) -> str | None:
    parts = topic.split("/")
    if len(parts) == 4 and parts[0] == "" and parts[1] == "mocap" and parts[3] == "pose" and parts[2]:
        return parts[2]
    return None


@dataclass(frozen=True, slots=True)
class MocapRecord:
    """One logged sample. ``position_ned``/``q_frd_ned`` are ``None`` for an untracked frame."""

    body: str
    seq: int
    t_capture_ns: int
    t_publish_ns: int
    t_receive_ns: int
    tracked: bool
    position_ned: tuple[float, float, float] | None
    q_frd_ned: tuple[float, float, float, float] | None

    def __post_init__(self) -> None:
        if self.tracked and (self.position_ned is None or self.q_frd_ned is None):
            raise ValueError(f"tracked sample of {self.body!r} seq {self.seq} has no pose")

    @classmethod
    def from_sample(cls, body: str, sample: PoseSample, t_receive_ns: int) -> MocapRecord:
        if sample.tracked:
            return cls(body, sample.seq, sample.t_capture_ns, sample.t_publish_ns, t_receive_ns, True,
                       tuple(sample.position_ned), tuple(sample.q_frd_ned))  # type: ignore[arg-type]
        return cls(body, sample.seq, sample.t_capture_ns, sample.t_publish_ns, t_receive_ns, False, None, None)

    def to_sample(self, *, seq: int | None = None, t_capture_ns: int | None = None,
                  t_publish_ns: int | None = None) -> PoseSample:
        """The wire sample, optionally re-stamped (replay). Untracked -> zeros and identity, as the wire wants."""
        s = self.seq if seq is None else seq
        tc = self.t_capture_ns if t_capture_ns is None else t_capture_ns
        tp = self.t_publish_ns if t_publish_ns is None else t_publish_ns
        if not self.tracked:
            return PoseSample(s, tc, tp, False, (0.0, 0.0, 0.0), IDENTITY_Q)
        return PoseSample(s, tc, tp, True, self.position_ned, self.q_frd_ned)  # type: ignore[arg-type]

    def to_json(self) -> dict:
        return {
            "body": self.body,
            "seq": self.seq,
            "t_capture_ns": self.t_capture_ns,
            "t_publish_ns": self.t_publish_ns,
            "t_receive_ns": self.t_receive_ns,
            "tracked": self.tracked,
            "position_ned": list(self.position_ned) if self.position_ned is not None else None,
            "q_frd_ned": list(self.q_frd_ned) if self.q_frd_ned is not None else None,
        }

    @classmethod
    def from_json(cls, d: Mapping) -> MocapRecord:
        pos = d.get("position_ned")
        q = d.get("q_frd_ned")
        tracked = bool(d["tracked"])
        if tracked:
            if pos is None or q is None or len(pos) != 3 or len(q) != 4:
                raise ValueError("tracked sample without a 3-vector position and a 4-vector quaternion")
            pos_t = (float(pos[0]), float(pos[1]), float(pos[2]))
            q_t = (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
            if not all(math.isfinite(v) for v in (*pos_t, *q_t)):
                raise ValueError("non-finite pose")
        else:
            pos_t = q_t = None
        return cls(str(d["body"]), int(d["seq"]), int(d["t_capture_ns"]), int(d["t_publish_ns"]),
                   int(d["t_receive_ns"]), tracked, pos_t, q_t)


_float_repr = float.__repr__  # what json.dumps writes for a float (also for numpy float64, a float subclass)


def _encode_json(r: MocapRecord) -> bytes:
    """``json.dumps(r.to_json())`` without spaces, 3x faster (body names need no escaping: [A-Za-z0-9_-])."""
    head = (f'{{"body":"{r.body}","seq":{int(r.seq)},"t_capture_ns":{int(r.t_capture_ns)},'
            f'"t_publish_ns":{int(r.t_publish_ns)},"t_receive_ns":{int(r.t_receive_ns)},')
    if not r.tracked:
        return (head + '"tracked":false,"position_ned":null,"q_frd_ned":null}').encode()
    p, q = r.position_ned, r.q_frd_ned
    try:
        vals = [_float_repr(v) for v in (*p, *q)]  # type: ignore[misc]
    except TypeError:  # ints in a hand-made record
        vals = [_float_repr(float(v)) for v in (*p, *q)]  # type: ignore[misc]
    if any(v in ("nan", "inf", "-inf") for v in vals):
        raise ValueError(f"non-finite pose for {r.body!r} seq {r.seq}")
    return (head + f'"tracked":true,"position_ned":[{vals[0]},{vals[1]},{vals[2]}],'
            f'"q_frd_ned":[{vals[3]},{vals[4]},{vals[5]},{vals[6]}]}}').encode()


class MocapLogWriter:
    """Writes a mocap log; a context manager. ``write`` is not thread-safe: one thread owns a writer.

    ``flush_interval_s`` bounds what a crash loses: ``write`` and ``flush_if_due`` close the open chunk and hand
    it to the OS once that much time has passed since the last flush (call ``flush_if_due`` when idle).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        metadata: Mapping[str, str] | None = None,
        flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
        compression: str = "zstd",
        chunk_size: int = 256 * 1024,
    ) -> None:
        if flush_interval_s <= 0:
            raise ValueError(f"flush_interval_s must be > 0, got {flush_interval_s}")
        compression_type(compression)  # a bad name fails before the file is created
        self.path = Path(path)
        self._file = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        self._writer = McapFileWriter(self._file, library="pvtol mocap_log", compression=compression,
                                      chunk_size=chunk_size, flush_interval_s=flush_interval_s,
                                      message_encoding=MESSAGE_ENCODING)
        self._writer.schema(SCHEMA_NAME, SCHEMA_ENCODING, json.dumps(SCHEMA, separators=(",", ":")).encode())
        self._channels: dict[str, int] = {}  # by body: the topic is checked once
        self.count = 0
        self.closed = False
        if metadata:
            self._writer.metadata(METADATA_NAME, metadata)
        self.flush()

    def __enter__(self) -> MocapLogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def write(self, record: MocapRecord, *, log_time_ns: int | None = None) -> None:
        """Append one sample. ``log_time_ns`` defaults to the receive time (pass the capture time for imports)."""
        cid = self._channels.get(record.body)
        if cid is None:
            cid = self._channels[record.body] = self._writer.channel(topic_for(record.body), SCHEMA_NAME)
        data = _encode_json(record)
        self._writer.add_message(
            channel_id=cid,
            log_time=int(record.t_receive_ns if log_time_ns is None else log_time_ns),
            publish_time=int(record.t_capture_ns),
            data=data,
            sequence=record.seq & 0xFFFFFFFF,
        )
        self.count += 1
        self.flush_if_due()

    def write_all(self, records: Iterable[MocapRecord], *, log_time: str = "receive") -> int:
        """Write many records; ``log_time`` is ``"receive"`` or ``"capture"`` (imports). Returns the count."""
        if log_time not in ("receive", "capture"):
            raise ValueError(f"log_time must be 'receive' or 'capture', got {log_time!r}")
        n = 0
        for r in records:
            self.write(r, log_time_ns=r.t_capture_ns if log_time == "capture" else None)
            n += 1
        return n

    def flush_if_due(self, now: float | None = None) -> bool:
        return False if self.closed else self._writer.flush_if_due(now)

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS (no fsync: a killed process loses nothing flushed)."""
        if self.closed:
            return
        self._writer.flush()

    def close(self) -> None:
        """Write the summary (indexes, statistics) and close the file."""
        if self.closed:
            return
        try:
            self._writer.finish()
        finally:
            self.closed = True
            self._file.close()


@dataclass
class MocapLog:
    """A log read into memory, in file order. ``truncated``: the file ended before its footer (crash)."""

    records: list[MocapRecord]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    truncated: bool = False
    skipped: int = 0
    """Messages that were not mocap poses (other schema or topic) or did not decode."""

    @property
    def bodies(self) -> list[str]:
        seen: dict[str, None] = {}
        for r in self.records:
            seen.setdefault(r.body, None)
        return list(seen)

    def duration_s(self) -> float:
        if not self.records:
            return 0.0
        t = [r.t_capture_ns for r in self.records]
        return (max(t) - min(t)) * 1e-9


def iter_mocap_records(path: str | Path, *, state: dict | None = None) -> Iterator[MocapRecord]:
    """Yield the mocap samples of an MCAP file in file order, tolerating a torn end.

    Works on mocap logs and on flight logs (it takes the ``/mocap/<body>/pose`` channels with the ``pvtol.MocapPose``
    schema and skips everything else). ``state`` (optional dict) receives ``truncated``, ``skipped`` and
    ``metadata``.
    """
    path = Path(path)
    st = state if state is not None else {}
    st.setdefault("truncated", False)
    st.setdefault("skipped", 0)
    st.setdefault("metadata", {})
    records = McapRecords(path, metadata=st["metadata"])
    for rec in records:
        if not isinstance(rec, Message):
            continue
        ch = records.channels.get(rec.channel_id)
        sc = records.schema_of(ch)
        if ch is None or sc is None or sc.name != SCHEMA_NAME or body_from_topic(ch.topic) is None:
            st["skipped"] += 1
            continue
        try:
            yield MocapRecord.from_json(json.loads(rec.data))
        except (ValueError, KeyError, TypeError):
            st["skipped"] += 1
    st["truncated"] = records.truncated


def read_mocap_log(path: str | Path) -> MocapLog:
    """Read a whole mocap log (see ``iter_mocap_records``). Raises ``ValueError`` for a file that is not MCAP."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"log file {str(path)!r} does not exist")
    st: dict = {}
    records = list(iter_mocap_records(path, state=st))
    return MocapLog(records, st["metadata"], st["truncated"], st["skipped"])
