"""Convert the logs labs actually have into the mocap-log layout (``pvtol import``).

Formats: OptiTrack Motive CSV exports (``motive``), ROS 2 bags (``rosbag2``, sqlite3 or mcap storage) and ROS 1
bags (``rosbag1``) with pose topics (``tools.importers.rosbag``), and a hand-made CSV ``t,x,y,z,qw,qx,qy,qz`` in
NED (``csv``). Each reader returns ``MocapRecord`` samples already in NED/FRD: frames are converted through
``interfaces.frames`` only. Every import then goes through ``tools.importers.timeline`` (duplicates dropped, time
going backwards refused, times shifted into the range a log holds). Bad input raises ``ValueError`` with a one-line
message naming the file, line and column; what was accepted with a caveat is in ``ImportResult.warnings``.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tools.mocap_log import MocapLogWriter, MocapRecord

FORMATS = ("motive", "rosbag2", "rosbag1", "csv")
UP_AXES = ("y", "z")
BAG_FRAMES = ("enu", "yup", "zup", "ned")
"""World/body conventions a bag's poses may be in: ROS ENU/FLU (REP 103, the default), or a mocap's own frame
recorded as is (``yup``: Motive's default Y-up world, e.g. a driver that does not convert; ``zup``; ``ned``)."""
_BODY_OK = re.compile(r"^[A-Za-z0-9_-]+$")
_BODY_BAD_CHARS = re.compile(r"[^A-Za-z0-9_-]+")


@dataclass(frozen=True)
class ImportConfig:
    source: Path
    out: Path
    format: str | None = None
    """One of ``FORMATS``; ``None`` = detect from the file."""
    up: str | None = None
    """The up axis: Motive exports (default y, Motive's default; the CSV does not record it) and, for bags, a
    shorthand for ``frame`` (y = ``yup``, Motive's Y-up world; z = ``enu``, the ROS convention)."""
    frame: str | None = None
    """Bags only: one of ``BAG_FRAMES`` (default ``enu``); wins over ``up``."""
    start_time_ns: int | None = None
    """Motive and csv: the capture time [Unix ns] of the first frame, instead of the file's (``--start-time``)."""
    allow_truncated: bool = False
    """Motive: import the complete frames of a truncated export (with a warning) instead of refusing it."""
    drop_backwards: bool = False
    """Drop samples whose time goes backwards (with a warning) instead of refusing the file."""
    encoding: str = "utf-8"
    """Text encoding of CSV inputs."""
    rename: tuple[tuple[str, str], ...] = ()
    """``(old, new)`` body renames; ``old`` is the name in the source (Motive asset, ROS topic or derived name)."""
    overwrite: bool = True
    """Replace an existing output (the CLI passes ``--force``; it refuses by default)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "source", Path(self.source))
        object.__setattr__(self, "out", Path(self.out))
        if self.format is not None and self.format not in FORMATS:
            raise ValueError(f"format {self.format!r} must be one of {', '.join(FORMATS)}")
        if self.up is not None and self.up not in UP_AXES:
            raise ValueError(f"up axis {self.up!r} must be y or z")
        if self.frame is not None and self.frame not in BAG_FRAMES:
            raise ValueError(f"frame {self.frame!r} must be one of {', '.join(BAG_FRAMES)}")
        if not self.source.exists():
            raise ValueError(f"input {str(self.source)!r} does not exist")
        if self.out.resolve() == self.source.resolve():
            raise ValueError("output must not overwrite the input")
        if self.out.exists() and not self.overwrite:
            raise ValueError(f"output {str(self.out)!r} exists (use --force to replace it)")
        if not self.out.parent.is_dir():
            raise ValueError(f"output directory {str(self.out.parent)!r} does not exist")
        for old, new in self.rename:
            if not old:
                raise ValueError(f"--body {old}={new}: empty old name")
            if not _BODY_OK.match(new):
                raise ValueError(f"--body {old}={new}: new name must match [A-Za-z0-9_-]+")


@dataclass
class ImportedLog:
    """What a reader returns: samples (NED/FRD, in time order per body) and metadata for the log."""

    records: list[MocapRecord]
    metadata: dict[str, str] = field(default_factory=dict)
    bodies: dict[str, str] = field(default_factory=dict)
    """Source name -> body name in the log."""
    warnings: list[str] = field(default_factory=list)
    """What the reader accepted but the user should know (a truncated input, a time source fallen back on)."""
    where: Callable[[int], str] | None = None
    """Where ``records[i]`` came from (``"take.csv: line 12"``), for the time-order checks' messages."""


@dataclass
class ImportResult:
    out: Path
    format: str
    samples: int
    untracked: int
    bodies: dict[str, str]
    per_body: dict[str, int]
    duration_s: float
    wall_s: float
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> str:
        names = ", ".join(f"{new} ({self.per_body.get(new, 0)})" if old == new else
                          f"{old!r} -> {new} ({self.per_body.get(new, 0)})" for old, new in self.bodies.items())
        return (
            f"imported {self.samples} samples ({self.untracked} untracked) of {len(self.bodies)} bodies "
            f"[{names}], {self.duration_s:.3f} s, from {self.format} into {self.out} in {self.wall_s:.2f} s"
        )


class BodyNamer:
    """Maps source names to log body names: explicit renames first, then a sanitised name (invalid characters
    become ``_``). Two sources that would share a name, or a rename that matched nothing, are errors."""

    def __init__(self, rename: Sequence[tuple[str, str]] = ()) -> None:
        self.rename = dict(rename)
        self.used: set[str] = set()
        self.mapping: dict[str, str] = {}

    def __call__(self, source_name: str, *aliases: str) -> str:
        if source_name in self.mapping:
            return self.mapping[source_name]
        new = None
        for key in (source_name, *aliases):
            if key in self.rename:
                self.used.add(key)
                new = self.rename[key]
                break
        if new is None:
            base = aliases[0] if aliases else source_name
            new = _BODY_BAD_CHARS.sub("_", base.strip()).strip("_") or "body"
        if new in self.mapping.values():
            other = next(k for k, v in self.mapping.items() if v == new)
            raise ValueError(
                f"sources {other!r} and {source_name!r} both become body {new!r}; rename one with --body OLD=NEW"
            )
        self.mapping[source_name] = new
        return new

    def check_unused(self) -> None:
        unused = set(self.rename) - self.used
        if unused:
            raise ValueError(f"--body renames unknown sources {sorted(unused)}; the input has {sorted(self.mapping)}")


def parse_renames(items: Sequence[str] | None) -> tuple[tuple[str, str], ...]:
    """``["old=new", ...]`` (CLI ``--body``) -> pairs; the old name may contain ``=`` only before the last one."""
    out = []
    for item in items or ():
        old, sep, new = item.rpartition("=")
        if not sep or not old or not new:
            raise ValueError(f"--body {item!r} must look like OLD=NEW")
        out.append((old, new))
    return tuple(out)


def bag_frame(cfg: ImportConfig) -> str:
    if cfg.frame is not None:
        return cfg.frame
    return {"y": "yup", "z": "enu", None: "enu"}[cfg.up]


def read_source(cfg: ImportConfig) -> tuple[str, ImportedLog]:
    from tools.importers import detect, motive, rosbag, simple_csv

    fmt = cfg.format or detect.detect_format(cfg.source)
    if fmt != "motive" and cfg.allow_truncated:
        raise ValueError("--allow-truncated applies to Motive CSV exports (a cut-short bag imports what it holds)")
    if fmt in ("rosbag2", "rosbag1"):
        if cfg.start_time_ns is not None:
            raise ValueError("--start-time does not apply to bags (their messages carry their own time stamps)")
        return fmt, rosbag.read_bag(cfg.source, frame=bag_frame(cfg), rename=cfg.rename)
    if cfg.frame is not None:
        raise ValueError(f"--frame applies to bags; for a {fmt} file use --up" if fmt == "motive" else
                         "--frame applies to bags; a csv file is NED/FRD")
    if fmt == "motive":
        return fmt, motive.read_motive_csv(cfg.source, up=cfg.up or "y", rename=cfg.rename,
                                           start_time_ns=cfg.start_time_ns, allow_truncated=cfg.allow_truncated,
                                           encoding=cfg.encoding)
    if cfg.up is not None:
        raise ValueError("--up does not apply to a csv file (it is NED/FRD)")
    return fmt, simple_csv.read_simple_csv(cfg.source, rename=cfg.rename, start_time_ns=cfg.start_time_ns,
                                           encoding=cfg.encoding)


def import_file(cfg: ImportConfig) -> ImportResult:
    """Read ``cfg.source`` and write the mocap log ``cfg.out`` (MCAP log time = capture time)."""
    from tools.importers.timeline import check_order, shift_to_valid_range

    t0 = time.perf_counter()
    fmt, imported = read_source(cfg)
    if not imported.records:
        raise ValueError(f"{cfg.source}: no pose samples found")
    where = imported.where or (lambda i: f"{cfg.source.name}: sample {i}")
    records, warnings = check_order(imported.records, where, drop_backwards=cfg.drop_backwards)
    records, shifted = shift_to_valid_range(records, lambda i: where(imported.records.index(records[i])))
    warnings = imported.warnings + warnings + ([shifted] if shifted else [])
    metadata: Mapping[str, str] = {
        "source": "pvtol import",
        "source_file": str(cfg.source),
        "source_format": fmt,
        **imported.metadata,
        "bodies": ",".join(f"{k}={v}" for k, v in imported.bodies.items()),
        **({"import_warnings": " | ".join(warnings)} if warnings else {}),
    }
    per_body: dict[str, int] = {}
    untracked = 0
    tmp = cfg.out.with_name(cfg.out.name + ".partial")
    try:
        with MocapLogWriter(tmp, metadata=metadata, flush_interval_s=1.0, chunk_size=1024 * 1024) as writer:
            for r in records:
                writer.write(r, log_time_ns=r.t_capture_ns)
                per_body[r.body] = per_body.get(r.body, 0) + 1
                untracked += not r.tracked
        tmp.replace(cfg.out)
    finally:
        tmp.unlink(missing_ok=True)
    t_cap = [r.t_capture_ns for r in records]
    return ImportResult(
        out=cfg.out,
        format=fmt,
        samples=len(records),
        untracked=untracked,
        bodies=imported.bodies,
        per_body=per_body,
        duration_s=(max(t_cap) - min(t_cap)) / 1e9,
        wall_s=time.perf_counter() - t0,
        warnings=warnings,
    )
