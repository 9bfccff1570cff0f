"""Messages of ROS bags, decoded with ``rosbags``: ROS 1 bags, ROS 2 sqlite3 bags, and ROS 2 mcap bags read record
by record so that one cut short by a killed recorder still gives what it holds.

``iter_bag(path)`` yields ``(topic, msgtype, t_bag_ns, index, msg)``, msgtype in ROS 2 spelling
(``geometry_msgs/msg/PoseStamped``; ``rosbags`` maps ROS 1 names to it), ``index`` counting the topic's messages
from 0, for the topics a ``wanted(msgtype)`` predicate selects. A ROS 2 mcap file carries its message definitions
(schema encoding ``ros2msg``): they are registered in a typestore, so a package's own types (mocap4r2_msgs)
decode without being installed. The rosbag2 recorder writes ``metadata.yaml`` only when it closes; a killed one
leaves just the ``.mcap``, whose last chunk is torn: everything before the tear is read and ``state["truncated"]``
says so.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from pathlib import Path

from mcap.records import Channel
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from offboard.mcap_file import McapRecords

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROSBAG1_MAGIC = b"#ROSBAG V2.0"
_SCHEMA_SPLIT = re.compile(r"^={10,}\s*$", re.MULTILINE)


def bag_kind(path: Path) -> str:
    """``rosbag1``, ``mcap`` (a ROS 2 mcap bag: a directory holding .mcap files, or one) or ``sqlite3``."""
    if path.is_dir():
        mcaps = sorted(path.glob("*.mcap"))
        if mcaps and not any(path.glob("*.db3")):
            return "mcap"
        return "sqlite3"
    with open(path, "rb") as f:
        head = f.read(16)
    if head.startswith(ROSBAG1_MAGIC):
        return "rosbag1"
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    return "sqlite3"


def iter_bag(path: Path, wanted: Callable[[str], bool], state: dict) -> Iterator[tuple[str, str, int, int, object]]:
    state.setdefault("truncated", False)
    state.setdefault("topics", {})
    kind = bag_kind(path)
    if kind == "mcap":
        files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
        yield from _iter_mcap(files, wanted, state)
    elif kind == "sqlite3" and not (path if path.is_dir() else path.parent).joinpath("metadata.yaml").is_file():
        state["unclosed"] = True
        yield from _iter_sqlite(sorted(path.glob("*.db3")) if path.is_dir() else [path], wanted, state)
    else:
        yield from _iter_rosbags(path, wanted, state)


def _iter_rosbags(path: Path, wanted, state) -> Iterator[tuple[str, str, int, int, object]]:
    from rosbags.highlevel import AnyReader, AnyReaderError

    bag_path = path.parent if path.suffix == ".db3" else path
    try:
        reader = AnyReader([bag_path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except (AnyReaderError, OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{path.name}: not a readable ROS bag ({exc})") from None
    try:
        state["topics"] = {c.topic: c.msgtype for c in reader.connections}
        conns = [c for c in reader.connections if wanted(c.msgtype)]
        counts: dict[str, int] = {}
        try:
            for conn, t_bag, raw in reader.messages(connections=conns):
                n = counts.get(conn.topic, 0)
                counts[conn.topic] = n + 1
                yield conn.topic, conn.msgtype, int(t_bag), n, reader.deserialize(raw, conn.msgtype)
        except Exception as exc:  # noqa: BLE001 - rosbags raises library-specific errors on a damaged bag
            raise ValueError(f"{path.name}: reading the bag failed ({exc.__class__.__name__}: {exc})") from None
    finally:
        reader.close()


def _iter_sqlite(files: list[Path], wanted, state) -> Iterator[tuple[str, str, int, int, object]]:
    """A sqlite3 bag whose recorder never wrote ``metadata.yaml`` (killed): the tables read directly."""
    import sqlite3

    typestore = get_typestore(Stores.LATEST)
    counts: dict[str, int] = {}
    for file in files:
        try:
            db = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
            topics = {i: (n, t, f) for i, n, t, f in db.execute(
                "SELECT id, name, type, serialization_format FROM topics")}
            has_defs = db.execute("SELECT name FROM sqlite_master WHERE name = 'message_definitions'").fetchone()
            if has_defs:
                for t, enc, text in db.execute(
                        "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"):
                    if wanted(t) and enc == "ros2msg" and text:
                        register_schema(typestore, t, text)
            state["topics"].update({n: t for n, t, _ in topics.values()})
            ids = [i for i, (_, t, _) in topics.items() if wanted(t)]
            rows = db.execute(f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN "
                              f"({','.join('?' * len(ids))}) ORDER BY timestamp", ids) if ids else []
            for topic_id, t_bag, data in rows:
                name, msgtype, fmt = topics[topic_id]
                if fmt != "cdr":
                    raise ValueError(f"{file.name}: topic {name}: serialization format {fmt!r} is not cdr")
                n = counts.get(name, 0)
                counts[name] = n + 1
                yield name, msgtype, int(t_bag), n, typestore.deserialize_cdr(bytes(data), msgtype)
        except sqlite3.DatabaseError as exc:
            raise ValueError(f"{file.name}: not a readable ROS 2 sqlite3 bag ({exc})") from None


def register_schema(typestore, name: str, text: str) -> None:
    """Register a ``ros2msg`` schema (the message, then ``====`` / ``MSG: pkg/Type`` blocks of its dependencies)."""
    parts = _SCHEMA_SPLIT.split(text)
    types = {}
    for i, part in enumerate(parts):
        body = part.strip("\n")
        if i == 0:
            msg_name = name
        else:
            first, _, body = body.partition("\n")
            if not first.startswith("MSG:"):
                continue
            msg_name = first[4:].strip()
            if msg_name.count("/") == 1:
                msg_name = msg_name.replace("/", "/msg/")
        if msg_name not in typestore.types:
            types.update(get_types_from_msg(body, msg_name))
    if types:
        typestore.register({k: v for k, v in types.items() if k not in typestore.types})


def _iter_mcap(files: list[Path], wanted, state) -> Iterator[tuple[str, str, int, int, object]]:
    typestore = get_typestore(Stores.LATEST)
    counts: dict[str, int] = {}
    for file in files:
        records = McapRecords(file, label=file.name, strict_start=False)
        for rec in records:
            if isinstance(rec, Channel):
                sc = records.schema_of(rec)
                if sc is not None:
                    state["topics"][rec.topic] = sc.name
                    if wanted(sc.name) and sc.encoding == "ros2msg" and sc.data:
                        register_schema(typestore, sc.name, sc.data.decode())
                continue
            ch = records.channels.get(rec.channel_id)
            sc = records.schema_of(ch)
            if sc is None or not wanted(sc.name):
                continue
            if ch.message_encoding != "cdr":
                raise ValueError(f"{file.name}: topic {ch.topic}: message encoding "
                                 f"{ch.message_encoding!r} is not cdr")
            n = counts.get(ch.topic, 0)
            counts[ch.topic] = n + 1
            try:
                msg = typestore.deserialize_cdr(rec.data, sc.name)
            except Exception as exc:  # noqa: BLE001 - rosbags raises several error types
                raise ValueError(f"{file.name}: topic {ch.topic}, message {n}: does not decode as "
                                 f"{sc.name} ({exc.__class__.__name__})") from None
            yield ch.topic, sc.name, int(rec.log_time), n, msg
        if records.truncated:
            state["truncated"] = True
            state.setdefault("torn_file", file.name)
