"""OptiTrack Motive CSV exports (with "Header information" on) -> mocap-log samples in NED/FRD.

Layout of an export, as Motive writes it (format versions 1.2x):

1. a metadata row of name/value pairs: ``Format Version, 1.23, Take Name, ..., Capture Frame Rate, 240, Export
   Frame Rate, 240, Capture Start Time, ..., Rotation Type, Quaternion, Length Units, Millimeters, Coordinate Space,
   Global``;
2. header rows found by their label, or by their content when Motive 1.21 left them unlabelled
   (``tools.importers.motive_header``): ``Type`` (``Rigid Body``, ``Rigid Body Marker``, ``Marker``, ...),
   ``Name``, ``ID``, a row naming the quantity (``Rotation``, ``Position``, ``Mean Marker Error``,
   ``Marker Quality``), and the axis row ``Frame, Time (Seconds), X, Y, Z, W, ...``;
3. one row per frame. An occluded rigid body has blank cells: it becomes an untracked sample (a gap).

Timing: the capture time of a frame is ``Frame / Export Frame Rate`` (exact; ``Frame / Capture Frame Rate`` if
the frame numbers are the capture's), not the ``Time`` column, which some exports round to milliseconds (8, 8, 9 ms
steps at 120 Hz); the Time column is used, with a warning, only when it follows neither to within its rounding.
The absolute time base is ``Capture Start Time`` in any locale (``tools.importers.start_time``), or
``start_time_ns`` (``--start-time``).

Truncation: the header's ``Total Exported Frames`` is checked against the frames read, and a last line without its
line end is a torn line. A truncated export is refused by default: a CSV export can be made again from the take,
and a half flight replayed as if whole misleads more than an error does; ``allow_truncated``
(``--allow-truncated``) imports the complete frames with a warning giving the count.

Only ``Rigid Body`` Rotation/Position columns are used; every other column (markers, marker error, quality, bones)
is ignored. Rotation types: ``Quaternion`` (columns X, Y, Z, W) or Euler angles in degrees named by their order
(``XYZ``, ``XZY``, ``YXZ``, ``YZX``, ``ZXY``, ``ZYX``), which Motive defines as *relative* (intrinsic) rotations:
``XYZ`` rotates about X, then the new Y, then the new Z, i.e. ``q = q_x * q_y * q_z``. Length units Meters,
Centimeters or Millimeters. The up axis is not in the file: ``up="y"`` (Motive's default) or ``"z"``; the frame
mapping itself is ``interfaces.frames.MocapFrame`` ("yup" / "zup").
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from interfaces.frames import MocapFrame, Quat, quat_from_axis_angle, quat_multiply, quat_normalize
from tools.importers import BodyNamer, ImportedLog
from tools.importers.motive_header import (
    EULER_ORDERS,
    LENGTH_UNITS_M,
    MotiveMeta,
    parse_meta,
    read_header_rows,
    rigid_body_columns,
)
from tools.importers.start_time import parse_capture_start
from tools.importers.textfile import DEFAULT_ENCODING, LineTracker
from tools.importers.timeline import T_MAX_NS, beyond_range
from tools.mocap_log import MocapRecord

__all__ = ["EULER_ORDERS", "LENGTH_UNITS_M", "quat_from_motive_euler", "read_motive_csv"]

UNIT_TOLERANCE = 1e-2
"""Largest | |q| - 1 | accepted from a file (Motive writes 6 decimals); the quaternion is then normalised."""
TIME_COLUMN_TOLERANCE_S = 0.5e-3 + 1e-9
"""Largest | Time - Frame / Export Frame Rate | of a Time column rounded to milliseconds (or finer)."""
_AXIS_UNIT = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def quat_from_motive_euler(order: str, angles_rad: dict[str, float]) -> Quat:
    """Motive's relative Euler angles (rotation about each named axis, applied in ``order`` about the moving axes)
    -> quaternion (w, x, y, z) in the mocap frame. Composition of ``interfaces.frames`` primitives only."""
    q: Quat = (1.0, 0.0, 0.0, 0.0)
    for axis in order:
        q = quat_multiply(q, quat_from_axis_angle(_AXIS_UNIT[axis], angles_rad[axis]))
    return q


class _Err:
    def __init__(self, path: Path) -> None:
        self.path = path

    def __call__(self, line: int, col: int | None, msg: str) -> ValueError:
        where = f"line {line}" + (f", column {col}" if col is not None else "")
        return ValueError(f"{self.path.name}: {where}: {msg}")


def read_motive_csv(path: str | Path, *, up: str = "y", rename=(), start_time_ns: int | None = None,
                    allow_truncated: bool = False, encoding: str = DEFAULT_ENCODING) -> ImportedLog:
    path = Path(path)
    err = _Err(path)
    if up not in ("y", "z"):
        raise ValueError(f"up axis {up!r} must be y or z")
    frame = MocapFrame("yup" if up == "y" else "zup")
    lines = LineTracker(path, encoding)
    reader = csv.reader(lines)
    try:
        meta, rows, plan = _read_header(reader, err, rename)
        frames = _read_frames(reader, lines, err, meta, plan, rows["Frame"][1])
    except csv.Error as exc:
        raise err(reader.line_num, None, f"malformed CSV ({exc})") from None
    if not frames.rows:
        raise err(rows["Frame"][0], None, "no data rows after the header")
    warnings = _check_truncation(path, meta, frames, allow_truncated)
    t_rel_ns, time_source, w = _frame_times(meta, frames)
    warnings += w
    if start_time_ns is None:
        start_time_ns, w_start = parse_capture_start(meta.values.get("Capture Start Time", ""))
        start_time_ns = start_time_ns or 0
        if w_start:
            warnings.append(w_start)
    records, line_of = _records(frames, t_rel_ns, start_time_ns, frame, meta, plan, err)
    metadata = {
        "motive_format_version": meta.values.get("Format Version", ""),
        "motive_take_name": meta.values.get("Take Name", ""),
        "motive_capture_frame_rate": meta.values.get("Capture Frame Rate", ""),
        "motive_export_frame_rate": meta.values.get("Export Frame Rate", ""),
        "motive_capture_start_time": meta.values.get("Capture Start Time", ""),
        "motive_total_exported_frames": meta.values.get("Total Exported Frames", ""),
        "motive_rotation_type": meta.rotation_type,
        "motive_length_units": meta.units,
        "motive_coordinate_space": meta.space,
        "up_axis": up,
        "time_source": time_source,
        "frame_mapping": f"MocapFrame({frame.source!r}) -> NED/FRD",
    }
    return ImportedLog(records, metadata, dict(plan.namer.mapping), warnings=warnings,
                       where=lambda i: f"{path.name}: line {line_of[i]}")


class _Plan:
    def __init__(self, namer: BodyNamer, bodies: list[tuple[str, str, list[int]]]) -> None:
        self.namer = namer
        self.bodies = bodies
        self.max_col = max(c for _, _, cols in bodies for c in cols)
        self.needed = sorted({c for _, _, cols in bodies for c in cols})
        """Columns kept per frame (a long export's marker columns would otherwise be held in memory)."""
        self.pos = {c: i for i, c in enumerate(self.needed)}


def _read_header(reader, err: _Err, rename) -> tuple[MotiveMeta, dict, _Plan]:
    meta_row = next((row for row in reader if any(c.strip() for c in row)), None)
    if meta_row is None:
        raise err(1, None, "empty file")
    meta = parse_meta(meta_row, reader.line_num, err)
    rows = read_header_rows(reader, err)
    rot_axes = "XYZ" if meta.euler else "XYZW"
    namer = BodyNamer(rename)
    bodies = []
    for b in rigid_body_columns(rows, meta, err):
        cols = [b.pos["X"], b.pos["Y"], b.pos["Z"]] + [b.rot[a] for a in rot_axes]
        bodies.append((namer(b.name), b.name, cols))
    namer.check_unused()
    return meta, rows, _Plan(namer, bodies)


class _Frames:
    """The data rows as read: (line, frame number, Time cell as a float, the cells of ``_Plan.needed``)."""

    def __init__(self) -> None:
        self.rows: list[tuple[int, int, float, list[str]]] = []
        self.torn_line: int | None = None
        self.torn_col: int | None = None


def _read_frames(reader, lines: LineTracker, err: _Err, meta: MotiveMeta, plan: _Plan, axes: list[str]) -> _Frames:
    out = _Frames()
    n_cols = len(axes)
    for row in reader:
        line = reader.line_num
        if not row or not any(c.strip() for c in row):
            continue
        if not lines.last_line_complete:
            # The file ends inside this line. Keep it only if it is whole and the header does not say more
            # frames were exported than this one completes (then the decision is _check_truncation's).
            expected = meta.int_value("Total Exported Frames")
            if len(row) < n_cols or (expected is not None and len(out.rows) + 1 < expected):
                out.torn_line, out.torn_col = line, len(row)
                break
        try:
            seq = int(row[0])
        except ValueError:
            raise err(line, 1, f"frame number {row[0]!r} is not an integer") from None
        try:
            t_s = float(row[1]) if len(row) > 1 else math.nan
        except ValueError:
            raise err(line, 2, f"time {row[1]!r} is not a number") from None
        if not math.isfinite(t_s):
            raise err(line, 2, f"time {row[1] if len(row) > 1 else ''!r} is not a finite number")
        if abs(t_s) > T_MAX_NS / 1e9 or abs(seq) > 2**62:
            raise err(line, 2, beyond_range(t_s))
        if len(row) <= plan.max_col:
            row = row + [""] * (plan.max_col + 1 - len(row))
        out.rows.append((line, seq, t_s, [row[c] for c in plan.needed]))
    return out


def _check_truncation(path: Path, meta: MotiveMeta, frames: _Frames, allow: bool) -> list[str]:
    expected = meta.int_value("Total Exported Frames")
    got = len(frames.rows)
    torn = "" if frames.torn_line is None else f", line {frames.torn_line} cut after {frames.torn_col} cells"
    if expected is not None and got > expected:
        return [f"{got} frames read, more than the {expected} of the header's Total Exported Frames"]
    if frames.torn_line is None and (expected is None or got == expected):
        return []
    what = f"{got} of the {expected} frames the header announces (Total Exported Frames)" if expected is not None \
        else f"{got} frames"
    if not allow:
        raise ValueError(f"{path.name}: truncated export: {what}{torn}; export it again from the take, or pass "
                         f"--allow-truncated to import the {got} complete frames")
    return [f"truncated export: imported {what}{torn}"]


def _frame_times(meta: MotiveMeta, frames: _Frames) -> tuple[list[int], str, list[str]]:
    """Relative capture times [ns]: Frame / Export Frame Rate when the Time column follows it, else Frame / Capture
    Frame Rate (an export at a lower rate may keep the capture's frame numbers), else the Time column as written."""
    col = [round(t * 1e9) for _, _, t, _ in frames.rows]
    misfit = None
    for key in ("Export Frame Rate", "Capture Frame Rate"):
        rate = meta.float_value(key)
        if rate is None:
            continue
        times, misfit_here = _times_from_frames(frames, rate, key)
        if times is not None:
            return times, f"Frame / {key}", []
        misfit = misfit or misfit_here
    if misfit is None:
        return col, "Time column", ["no frame rate in the header: times from the Time column as written"]
    return col, "Time column", [f"{misfit}: times from the Time column as written"]


def _times_from_frames(frames: _Frames, rate: float, key: str) -> tuple[list[int] | None, str]:
    f0, t0 = frames.rows[0][1], frames.rows[0][2]
    # The Time column counts from frame 0 (frame 72210 at 100 Hz is 722.1 s) or from the first exported frame.
    offset = 0.0 if abs(f0 / rate - t0) <= TIME_COLUMN_TOLERANCE_S else t0 - f0 / rate
    for line, f, t, _ in frames.rows:
        if abs(offset + f / rate - t) > TIME_COLUMN_TOLERANCE_S:
            return None, (f"line {line}: Time {t!r} does not follow Frame {f} / {key} {rate:g} (off by "
                          f"{(t - offset - f / rate) * 1e3:.3f} ms)")
    return [round((offset + f / rate) * 1e9) for _, f, _, _ in frames.rows], ""


def _records(frames: _Frames, t_rel_ns: list[int], t_base_ns: int, frame: MocapFrame, meta: MotiveMeta,
             plan: _Plan, err: _Err) -> tuple[list[MocapRecord], list[int]]:
    records: list[MocapRecord] = []
    line_of: list[int] = []
    deg = math.pi / 180.0
    scale, euler, to_ned = meta.scale, meta.euler, frame.to_ned
    for (line, seq, _t, row), t_rel in zip(frames.rows, t_rel_ns, strict=True):
        t_ns = t_base_ns + t_rel
        for body, src, cols in plan.bodies:
            line_of.append(line)
            cells = [row[plan.pos[c]].strip() for c in cols]
            empty = [not v for v in cells]
            if all(empty):
                records.append(MocapRecord(body, seq, t_ns, t_ns, t_ns, False, None, None))
                continue
            if any(empty):
                c = cols[empty.index(True)]
                raise err(line, c + 1, f"rigid body {src!r}: blank cell while the frame's other cells are filled")
            v = _numbers(cells, cols, line, src, err)
            p = (v[0] * scale, v[1] * scale, v[2] * scale)
            if euler:
                q = quat_from_motive_euler(euler, {"X": v[3] * deg, "Y": v[4] * deg, "Z": v[5] * deg})
            else:
                q = (v[6], v[3], v[4], v[5])  # Motive X, Y, Z, W -> (w, x, y, z)
                n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
                if abs(n - 1.0) > UNIT_TOLERANCE:
                    raise err(line, cols[3] + 1, f"rigid body {src!r}: quaternion norm {n:.6g} is not 1")
                q = quat_normalize(q)
            p_ned, q_ned = to_ned(p, q)
            records.append(MocapRecord(body, seq, t_ns, t_ns, t_ns, True, p_ned, q_ned))
    return records, line_of


def _numbers(cells: list[str], cols: list[int], line: int, src: str, err: _Err) -> list[float]:
    out = []
    for x, c in zip(cells, cols, strict=True):
        try:
            v = float(x)
        except ValueError:
            raise err(line, c + 1, f"rigid body {src!r}: {x!r} is not a number") from None
        if not math.isfinite(v):
            raise err(line, c + 1, f"rigid body {src!r}: {x!r} is not finite")
        out.append(v)
    return out
