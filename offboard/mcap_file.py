"""MCAP files: the one tolerant reader and the one crash-tolerant writer (the flight log, the mocap log, the replays,
the ROS 2 bag importer all go through these).

Reading (:class:`McapRecords`): the file is walked record by record with the non-seeking stream reader, so a file
with no summary or footer (its writer was killed) reads as far as it goes: the torn last record a killed writer
leaves ends the walk cleanly and ``truncated`` stays ``True``; a footer, or the end of a summary-less stream, sets it
``False``. Bad magic bytes are a ``ValueError``; so is a file whose very first record does not parse (unless the caller
treats that as a torn file too, as the bag importer does).

Writing (:class:`McapFileWriter`): chunked MCAP (zstd by default) whose ``flush`` closes the open chunk and hands it
to the OS (``mcap.writer.Writer.flush``: finish chunk + ``file.flush()``, no fsync: a killed *process* loses nothing
the OS has), ``flush_if_due`` at most every ``flush_interval_s``; ``finish`` writes the summary and indexes.

Here, not in ``interfaces/``: that package is pure (no files, no clocks) and this opens files and flushes on a clock;
``offboard`` is the lowest layer with I/O adapters, which the flight log (``offboard.flight_log``) needs and which
``tools`` may import (``offboard`` may not import ``tools``).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterator, Mapping
from io import BytesIO
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.exceptions import InvalidMagic
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.writer import CompressionType, Writer

__all__ = ["McapRecords", "McapFileWriter", "compression_type", "RECORD_SIZE_LIMIT"]

RECORD_SIZE_LIMIT = 1 << 30
"""Largest record the reader accepts [bytes] (a chunk of a long log is far below this)."""

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def compression_type(name: str) -> CompressionType:
    """``"zstd"``, ``"lz4"`` or ``"none"`` as the MCAP writer's enum; ``ValueError`` otherwise."""
    comp = _COMPRESSION.get(name)
    if comp is None:
        raise ValueError(f"compression must be 'zstd', 'lz4' or 'none', got {name!r}")
    return comp


_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


def _chunk_records(chunk: Chunk) -> list[Channel | Message | Schema]:
    """The records inside ``chunk``, as ``mcap.stream_reader.breakup_chunk`` returns them, parsed with ``struct``
    from the decompressed bytes instead of its stream object: its per-field reads were a third of reading a flight
    log (a Message record is a fixed 22-byte head and its data). A record running past the chunk's end is an error,
    as the library's read of it would be (the caller treats it as a torn file)."""
    stream, size = get_chunk_data_stream(chunk)  # decompressed
    data = stream.read(size)
    out: list[Channel | Message | Schema] = []
    pos, end = 0, len(data)
    while pos < end:
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        pos += 9
        stop = pos + length
        if stop > end:
            raise ValueError("chunk record runs past the chunk")
        if opcode == Opcode.MESSAGE:
            channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, pos)
            out.append(Message(channel_id=channel_id, log_time=log_time, data=data[pos + 22:stop],
                               publish_time=publish_time, sequence=sequence))
        elif opcode == Opcode.CHANNEL:
            out.append(Channel.read(ReadDataStream(BytesIO(data[pos:stop]))))
        elif opcode == Opcode.SCHEMA:
            out.append(Schema.read(ReadDataStream(BytesIO(data[pos:stop]))))
        pos = stop  # other record types inside a chunk are skipped, as the library does
    return out


class McapRecords:
    """The Channel and Message records of one MCAP file, in file order, tolerating a torn end.

    Iterate it once. Schemas, channels and metadata records are kept as they come (``schemas``, ``channels`` by id,
    ``metadata`` by name; pass ``metadata`` to have them put in a dict of yours while the walk goes on), so a Message
    can be resolved with :meth:`schema_of`. ``label`` names the file in errors (default: the path).
    ``strict_start=False``: a first record that does not parse is a torn file (``truncated``), not an error.
    """

    def __init__(self, path: str | Path, *, label: str | None = None, strict_start: bool = True,
                 metadata: dict | None = None) -> None:
        self.path = Path(path)
        self.label = str(path) if label is None else label
        self.strict_start = strict_start
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, dict[str, str]] = {} if metadata is None else metadata
        self.truncated = True
        """True until the walk reaches the footer or the end of the stream."""

    def schema_of(self, channel: Channel | None) -> Schema | None:
        return None if channel is None else self.schemas.get(channel.schema_id)

    def __iter__(self) -> Iterator[Channel | Message]:
        started = False
        with open(self.path, "rb") as f:
            # Chunks come whole (emit_chunks) and are broken up here (_chunk_records); a chunk that does not break
            # up is a tear, as when the library broke it up inside next()
            records = StreamReader(f, emit_chunks=True, record_size_limit=RECORD_SIZE_LIMIT).records
            in_chunk: Iterator = iter(())
            while True:
                try:
                    rec = next(in_chunk, None)
                    if rec is None:
                        rec = next(records)
                        if isinstance(rec, Chunk):
                            in_chunk = iter(_chunk_records(rec))
                            continue
                except StopIteration:
                    self.truncated = False
                    return
                except InvalidMagic:
                    raise ValueError(f"{self.label}: not an MCAP file (bad magic bytes)") from None
                except Exception as exc:  # noqa: BLE001 - a torn record fails in library-specific ways
                    if not started and self.strict_start:
                        raise ValueError(f"{self.label}: not a readable MCAP file ({exc.__class__.__name__})") \
                            from None
                    return  # the tear a killed writer leaves: keep everything before it
                started = True
                if isinstance(rec, Message):
                    yield rec
                elif isinstance(rec, Channel):
                    self.channels[rec.id] = rec
                    yield rec
                elif isinstance(rec, Schema):
                    self.schemas[rec.id] = rec
                elif isinstance(rec, Metadata):
                    self.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    self.truncated = False
                    return
                elif not isinstance(rec, Header):
                    continue


class McapFileWriter:
    """Chunked MCAP on an open binary ``file`` (the caller owns and closes it), flushed to the OS on demand.

    ``schema(name, encoding, data)`` registers a schema once by name; ``channel(topic, schema_name)`` registers a
    channel the first time its topic is seen; ``add_message`` appends a message; ``flush`` / ``flush_if_due`` hand
    what is buffered to the OS; ``finish`` writes the summary (indexes, statistics) and the footer.
    """

    def __init__(self, file, *, library: str, compression: str = "zstd", chunk_size: int = 1 << 20,
                 flush_interval_s: float = 0.1, message_encoding: str = "json") -> None:
        self._file = file
        self._writer = Writer(file, chunk_size=chunk_size, compression=compression_type(compression))
        self._writer.start(profile="", library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._message_encoding = message_encoding
        self._flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self.pending = 0
        """Messages added since the last flush."""

    def schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._schemas[name] = self._writer.register_schema(name, encoding, data)
        return sid

    def channel(self, topic: str, schema_name: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            cid = self._writer.register_channel(topic, self._message_encoding, self._schemas[schema_name])
            self._channels[topic] = cid
        return cid

    def add_message(self, *, channel_id: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        """Append one message (times in ns; ``mcap.writer.Writer.add_message``'s keywords)."""
        self._writer.add_message(channel_id=channel_id, log_time=log_time, publish_time=publish_time, data=data,
                                 sequence=sequence)
        self.pending += 1

    def metadata(self, name: str, values: Mapping[str, str]) -> None:
        self._writer.add_metadata(name, {str(k): str(v) for k, v in values.items()})

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS."""
        self._writer.flush()
        self.pending = 0
        self._last_flush = time.monotonic()

    def flush_if_due(self, now: float | None = None) -> bool:
        """``flush`` if messages are pending and ``flush_interval_s`` has passed since the last one."""
        now = time.monotonic() if now is None else now
        if self.pending and now - self._last_flush >= self._flush_interval_s:
            self.flush()
            return True
        return False

    def finish(self) -> None:
        """The summary and the footer, then ``file.flush()``."""
        self._writer.finish()
        self._file.flush()
