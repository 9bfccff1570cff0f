"""Fixtures the mocap-log tests make themselves: a known motion and the files labs have (Motive CSV, NED CSV).

The known motion is defined in NED/FRD. Source-frame files are produced with the mappings of DESIGN.md written out
here independently of ``interfaces.frames`` (and Euler angles with scipy), so importing them checks the importers'
frame handling against the table rather than against itself.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

RATE_HZ = 240.0


def truth(t: float, body_index: int = 0) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """Known motion: NED position [m] and q_frd_ned (w, x, y, z) at time ``t`` [s]."""
    k = 1.0 + 0.5 * body_index
    pos = (0.5 * math.sin(math.pi * t * k) + body_index, 0.3 * math.cos(math.pi * t) - 0.2 * body_index,
           -1.0 - 0.2 * t)
    yaw, pitch, roll = 0.3 * t * k, 0.2 * math.sin(2.0 * t), 0.1 + 0.05 * body_index
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    return pos, (float(w), float(x), float(y), float(z))


def ned_to_yup(p, q):
    """DESIGN.md: Y-up position -> NED is (x, z, -y); quaternion (w, x, y, z) -> (w, x, z, -y). Inverted here."""
    n, e, d = p
    w, a, b, c = q
    return (n, -d, e), (w, a, -c, b)


def ned_to_zup(p, q):
    """DESIGN.md: Z-up position -> NED is (x, -y, -z); quaternion -> (w, x, -y, -z). Its own inverse."""
    return (p[0], -p[1], -p[2]), (q[0], q[1], -q[2], -q[3])


def quat_close(a, b, tol: float) -> bool:
    """Same attitude (q and -q are one rotation)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return min(np.max(np.abs(a - b)), np.max(np.abs(a + b))) <= tol


def _motive_header_rows(bodies: tuple[str, ...], rot_axes: list[str], extra_columns: bool) -> tuple[list[str], ...]:
    """Motive's five header rows (Type, Name, ID, quantity, axis), one column per value, frame and time first."""
    types, names, ids, quants, axes = ["", "Type"], ["", "Name"], ["", "ID"], ["", ""], ["Frame", "Time (Seconds)"]
    for i, b in enumerate(bodies):
        for a in rot_axes:
            types.append("Rigid Body"), names.append(b), ids.append(str(i + 1)), quants.append("Rotation")
            axes.append(a)
        for a in "XYZ":
            types.append("Rigid Body"), names.append(b), ids.append(str(i + 1)), quants.append("Position")
            axes.append(a)
        types.append("Rigid Body"), names.append(b), ids.append(str(i + 1)), quants.append("Mean Marker Error")
        axes.append("")
        if extra_columns:
            for a in "XYZ":
                types.append("Rigid Body Marker"), names.append(f"{b}:Marker1"), ids.append(f"{i + 1}-1")
                quants.append("Position"), axes.append(a)
            types.append("Rigid Body Marker"), names.append(f"{b}:Marker1"), ids.append(f"{i + 1}-1")
            quants.append("Marker Quality"), axes.append("")
    if extra_columns:
        for a in "XYZ":
            types.append("Marker"), names.append("Unlabeled 1000"), ids.append("0"), quants.append("Position")
            axes.append(a)
    return types, names, ids, quants, axes


def write_motive_csv(
    path: Path,
    *,
    bodies: tuple[str, ...] = ("drone",),
    n_frames: int = 480,
    rate_hz: float = RATE_HZ,
    units: str = "Millimeters",
    rotation_type: str = "Quaternion",
    up: str = "y",
    occluded: dict[str, range] | None = None,
    extra_columns: bool = True,
    blank_line_after_metadata: bool = True,
    precision: int | None = None,
) -> dict[str, list[tuple[int, float, bool]]]:
    """Write a Motive-style export of ``truth``; returns per body [(frame, t, tracked)].

    Per body: Rotation (X, Y, Z, W or the three Euler angles), Position X, Y, Z, Mean Marker Error, and (with
    ``extra_columns``) one Rigid Body Marker (X, Y, Z, Marker Quality) and an unlabeled Marker column.
    """
    occluded = occluded or {}
    scale = {"Meters": 1.0, "Centimeters": 100.0, "Millimeters": 1000.0}[units]
    euler = rotation_type != "Quaternion"
    rot_axes = ["X", "Y", "Z"] if euler else ["X", "Y", "Z", "W"]
    types, names, ids, quants, axes = _motive_header_rows(bodies, rot_axes, extra_columns)
    meta = [
        "Format Version", "1.23", "Take Name", "Take 2024-05-14 03.24.18 PM", "Take Notes", "",
        "Capture Frame Rate", f"{rate_hz:.6f}", "Export Frame Rate", f"{rate_hz:.6f}",
        "Capture Start Time", "2024-05-14 03.24.18.123 PM", "Capture Start Frame", "0",
        "Total Frames in Take", str(n_frames), "Total Exported Frames", str(n_frames),
        "Rotation Type", rotation_type, "Length Units", units, "Coordinate Space", "Global",
    ]

    def fmt(v: float) -> str:
        return repr(float(v)) if precision is None else f"{v:.{precision}f}"

    lines = [",".join(meta)]
    if blank_line_after_metadata:
        lines.append("")
    for r in (types, names, ids, quants, axes):
        lines.append(",".join(f'"{c}"' if "-" in c else c for c in r))
    out: dict[str, list[tuple[int, float, bool]]] = {b: [] for b in bodies}
    to_src = ned_to_yup if up == "y" else ned_to_zup
    for f in range(n_frames):
        t = f / rate_hz
        row = [str(f), repr(t)]
        for i, b in enumerate(bodies):
            occ = f in occluded.get(b, range(0))
            out[b].append((f, t, not occ))
            if occ:
                row += [""] * (len(rot_axes) + 3 + 1)
                if extra_columns:
                    row += ["", "", "", ""]
                continue
            p_ned, q_ned = truth(t, i)
            p, q = to_src(p_ned, q_ned)
            if euler:
                ang = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_euler(rotation_type.upper(), degrees=True)
                by_axis = dict(zip(rotation_type.upper(), ang, strict=True))
                rot = [by_axis["X"], by_axis["Y"], by_axis["Z"]]
            else:
                rot = [q[1], q[2], q[3], q[0]]
            row += [fmt(v) for v in rot] + [fmt(v * scale) for v in p] + ["0.000123"]
            if extra_columns:
                row += [fmt(p[0] * scale + 1.0), fmt(p[1] * scale), fmt(p[2] * scale), "0.98"]
        if extra_columns:
            row += ["12.5", "", "3.25"]
        lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n")
    return out


def write_ned_csv(path: Path, n: int = 100, rate_hz: float = 100.0, header: bool = True, occluded=range(0)) -> None:
    lines = ["t,x,y,z,qw,qx,qy,qz"] if header else []
    for i in range(n):
        t = i / rate_hz
        if i in occluded:
            lines.append(f"{t!r},,,,,,,")
            continue
        p, q = truth(t)
        lines.append(",".join(repr(float(v)) for v in (t, *p, *q)))
    path.write_text("\n".join(lines) + "\n")


class Collector:
    """A Zenoh subscriber callback that keeps every sample with its receive time (tests only)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.items: list[tuple[int, str, bytes]] = []

    def __call__(self, sample) -> None:
        t = time.perf_counter_ns()
        with self.lock:
            self.items.append((t, str(sample.key_expr), sample.payload.to_bytes()))

    def wait_for(self, n: int, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if len(self.items) >= n:
                    return True
            time.sleep(0.01)
        return False
