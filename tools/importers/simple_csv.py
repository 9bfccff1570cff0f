"""Hand-made CSV logs: ``t,x,y,z,qw,qx,qy,qz`` in NED/FRD -> mocap-log samples.

- ``t`` in seconds (any origin), position in metres NED, quaternion (w, x, y, z) rotating body FRD into NED.
- A header row naming the columns is optional (without one the order above is assumed); with a header the columns
  may come in any order and an optional ``body`` column holds the body name (several bodies in one file).
  Extra named columns are ignored.
- Blank pose cells on a row = an untracked (occluded) sample; ``#`` starts a comment line.
- The body name defaults to the file name (sanitised); rename it with ``--body OLD=NEW``.
- ``start_time_ns`` (``--start-time``) moves the first sample to that Unix time, keeping the spacing.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from interfaces.frames import quat_normalize
from tools.importers import BodyNamer, ImportedLog
from tools.importers.textfile import DEFAULT_ENCODING, text_lines
from tools.importers.timeline import T_MAX_NS, beyond_range
from tools.mocap_log import MocapRecord

COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
UNIT_TOLERANCE = 1e-2


def read_simple_csv(path: str | Path, *, rename=(), start_time_ns: int | None = None,
                    encoding: str = DEFAULT_ENCODING) -> ImportedLog:
    path = Path(path)

    def err(line: int, col: int | None, msg: str) -> ValueError:
        return ValueError(f"{path.name}: line {line}" + (f", column {col}" if col is not None else "") + f": {msg}")

    namer = BodyNamer(rename)
    default_body = path.stem
    records: list[MocapRecord] = []
    line_of: list[int] = []
    seq: dict[str, int] = {}
    index: dict[str, int] | None = None
    reader = csv.reader(text_lines(path, encoding))
    try:
        for row in reader:
            line = reader.line_num
            if not row or not any(c.strip() for c in row) or row[0].lstrip().startswith("#"):
                continue
            cells = [c.strip() for c in row]
            if index is None:
                if _is_number(cells[0]):
                    index = {name: i for i, name in enumerate(COLUMNS)}
                else:
                    names = [c.lower() for c in cells]
                    missing = [c for c in COLUMNS if c not in names]
                    if missing:
                        raise err(line, None, f"header lacks column(s) {', '.join(missing)} "
                                              f"(expected {','.join(COLUMNS)}[,body])")
                    index = {name: i for i, name in enumerate(names)}
                    continue
            body_src = default_body
            if "body" in index:
                c = index["body"]
                body_src = cells[c] if c < len(cells) else ""
                if not body_src:
                    raise err(line, c + 1, "empty body name")
            body = namer(body_src)
            vals = _row_values(cells, index, lambda col, msg, line=line: err(line, col, msg))
            if vals["t"] is None:
                raise err(line, index["t"] + 1, "empty time")
            if abs(vals["t"]) > T_MAX_NS / 1e9:
                raise err(line, None, beyond_range(vals["t"]))
            t_ns = round(vals["t"] * 1e9)
            line_of.append(line)
            n = seq.get(body, 0)
            seq[body] = n + 1
            pose = [vals[k] for k in COLUMNS[1:]]
            if all(v is None for v in pose):
                records.append(MocapRecord(body, n, t_ns, t_ns, t_ns, False, None, None))
                continue
            if any(v is None for v in pose):
                name = COLUMNS[1 + pose.index(None)]
                raise err(line, index[name] + 1, f"blank {name} while other pose cells are filled")
            q = (vals["qw"], vals["qx"], vals["qy"], vals["qz"])
            norm = math.sqrt(sum(c * c for c in q))  # type: ignore[operator]
            if abs(norm - 1.0) > UNIT_TOLERANCE:
                raise err(line, index["qw"] + 1, f"quaternion norm {norm:.6g} is not 1")
            records.append(MocapRecord(body, n, t_ns, t_ns, t_ns, True,
                                       (vals["x"], vals["y"], vals["z"]), quat_normalize(q)))  # type: ignore[arg-type]
    except csv.Error as exc:
        raise err(reader.line_num, None, f"malformed CSV ({exc})") from None
    namer.check_unused()
    if not records:
        raise err(1, None, "no data rows")
    if start_time_ns is not None:
        shift = start_time_ns - records[0].t_capture_ns
        records = [MocapRecord(r.body, r.seq, r.t_capture_ns + shift, r.t_publish_ns + shift, r.t_receive_ns + shift,
                               r.tracked, r.position_ned, r.q_frd_ned) for r in records]
    return ImportedLog(records, {"csv_columns": ",".join(COLUMNS), "frame": "NED/FRD (as given)"},
                       dict(namer.mapping), where=lambda i: f"{path.name}: line {line_of[i]}")


def _row_values(cells: list[str], index: dict[str, int], err) -> dict[str, float | None]:
    """The row's ``COLUMNS`` as finite floats (None: a blank cell); ``err(column, message)`` makes the error."""
    vals: dict[str, float | None] = {}
    for name in COLUMNS:
        c = index[name]
        v = cells[c] if c < len(cells) else ""
        if not v:
            vals[name] = None
            continue
        try:
            x = float(v)
        except ValueError:
            raise err(c + 1, f"{name} {v!r} is not a number") from None
        if not math.isfinite(x):
            raise err(c + 1, f"{name} {v!r} is not finite")
        vals[name] = x
    return vals


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
