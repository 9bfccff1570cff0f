"""The header of a Motive CSV export: the metadata row and the asset header rows, found by label or by content.

Motive 1.22 and later label the asset rows in their second cell (``,Type,Rigid Body,...``, ``,Name,...``,
``,ID,...``, Motive 3 adds ``,Parent,...``); Motive 1.21 and 1.2 write the same rows with both leading cells empty
(``,,Rigid Body,...``). So a row is taken by its label when it has one, else by its content: the row of asset
types (every cell one of ``ASSET_TYPES``), the row of quantities (``Rotation``, ``Position``, ...), and, in
Motive's order, the unlabelled rows after the type row are the names and then the IDs. The axis row starts with
``Frame`` (``Frame, Time (Seconds), X, Y, Z, W, ...``; 1.21 writes ``Time``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

ASSET_TYPES = frozenset({"Rigid Body", "Rigid Body Marker", "Marker", "Bone", "Bone Marker", "Skeleton",
                         "Force Plate", "Analog", "Device", "Trained Markerset", "Trained Markerset Marker"})
QUANTITIES = frozenset({"Rotation", "Position", "Mean Marker Error", "Marker Quality", "Error Per Marker",
                        "Mean Marker Quality", "Marker Error"})
LABELS = ("Type", "Name", "ID", "Parent")
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
LENGTH_UNITS_M = {"meters": 1.0, "meter": 1.0, "m": 1.0, "centimeters": 0.01, "cm": 0.01, "millimeters": 0.001,
                  "mm": 0.001}

Err = Callable[[int, "int | None", str], ValueError]


@dataclass
class MotiveMeta:
    values: dict[str, str]
    line: int
    col: dict[str, int]
    rotation_type: str = "Quaternion"
    euler: str | None = None
    units: str = "Meters"
    scale: float = 1.0
    space: str = "Global"

    def int_value(self, key: str) -> int | None:
        try:
            return int(float(self.values.get(key, "")))
        except ValueError:
            return None

    def float_value(self, key: str) -> float | None:
        try:
            v = float(self.values.get(key, ""))
        except ValueError:
            return None
        return v if v > 0 and v == v and v != float("inf") else None


@dataclass
class RigidBodyColumns:
    name: str
    first_col: int
    rot: dict[str, int] = field(default_factory=dict)
    pos: dict[str, int] = field(default_factory=dict)


def parse_meta(row: list[str], line: int, err: Err) -> MotiveMeta:
    if row[0].strip() != "Format Version":
        raise err(line, 1, f"expected 'Format Version' (a Motive CSV exported with header information), "
                           f"found {row[0]!r}")
    values: dict[str, str] = {}
    col: dict[str, int] = {}
    for i in range(0, len(row) - 1, 2):
        key = row[i].strip()
        if key:
            values[key] = row[i + 1].strip()
            col[key] = i + 2
    m = MotiveMeta(values, line, col)
    m.rotation_type = values.get("Rotation Type", "Quaternion")
    if m.rotation_type != "Quaternion" and m.rotation_type.upper() not in EULER_ORDERS:
        raise err(line, col.get("Rotation Type"),
                  f"Rotation Type {m.rotation_type!r} is not Quaternion or one of {', '.join(EULER_ORDERS)}")
    m.euler = None if m.rotation_type == "Quaternion" else m.rotation_type.upper()
    m.units = values.get("Length Units", "Meters")
    scale = LENGTH_UNITS_M.get(m.units.strip().lower())
    if scale is None:
        raise err(line, col.get("Length Units"), f"Length Units {m.units!r} is not Meters, Centimeters or Millimeters")
    m.scale = scale
    m.space = values.get("Coordinate Space", "Global")
    if m.space.lower() != "global":
        raise err(line, col.get("Coordinate Space"),
                  f"Coordinate Space {m.space!r}: only Global exports hold world poses (export with World/Global)")
    return m


def _label(row: list[str]) -> str:
    for cell in row[:2]:
        if cell.strip():
            return cell.strip()
    return ""


def _cells(row: list[str]) -> list[str]:
    return [c.strip() for c in row[2:] if c.strip()]


def read_header_rows(reader, err: Err) -> dict[str, tuple[int, list[str]]]:
    """Rows ``Type``, ``Name``, ``ID`` (optional), ``Quantity`` and ``Frame`` (the axis row), each (line, cells)."""
    rows: dict[str, tuple[int, list[str]]] = {}
    unlabelled: list[tuple[int, list[str]]] = []
    for row in reader:
        label = _label(row)
        line = reader.line_num
        if label == "Frame":
            rows["Frame"] = (line, row)
            break
        if not any(c.strip() for c in row):
            continue
        cells = _cells(row)
        if label in LABELS:
            rows.setdefault(label, (line, row))
        elif label and _is_number(row[0]):
            raise err(line, 1, "data before the 'Frame, Time' header row")
        elif cells and any(c in QUANTITIES for c in cells) and all(c in QUANTITIES for c in cells):
            rows.setdefault("Quantity", (line, row))
        elif not label and cells and all(c in ASSET_TYPES for c in cells) and "Type" not in rows:
            rows["Type"] = (line, row)
        elif not label:
            unlabelled.append((line, row))
    if "Frame" not in rows:
        raise err(reader.line_num, None, "no 'Frame, Time' header row (Motive CSV header rows: Type, Name, ID, "
                                         "Rotation/Position, Frame/Time)")
    if "Type" not in rows:
        raise err(rows["Frame"][0], None, "no row of asset types (Rigid Body, Marker, ...) above the 'Frame' row")
    # Unlabelled names and IDs (Motive 1.21): the rows right after the type row, in Motive's order.
    after_type = [r for r in unlabelled if r[0] > rows["Type"][0]]
    for key in ("Name", "ID"):
        if key not in rows and after_type:
            rows[key] = after_type.pop(0)
    if "Name" not in rows:
        raise err(rows["Type"][0] + 1, None, "no row of asset names below the row of asset types")
    if "Quantity" not in rows:
        raise err(rows["Frame"][0], None, "no Rotation/Position header row above the 'Frame' row")
    axes = rows["Frame"][1]
    if len(axes) < 2 or not axes[1].strip().startswith("Time"):
        raise err(rows["Frame"][0], 2, f"expected 'Time (Seconds)', found {axes[1] if len(axes) > 1 else ''!r}")
    return rows


def rigid_body_columns(rows: dict[str, tuple[int, list[str]]], meta: MotiveMeta,
                       err: Err) -> list[RigidBodyColumns]:
    types, names, quantities = rows["Type"][1], rows["Name"][1], rows["Quantity"][1]
    axis_line, axes = rows["Frame"]

    def cell(r: list[str], c: int) -> str:
        return r[c].strip() if c < len(r) else ""

    bodies: dict[str, RigidBodyColumns] = {}
    for c in range(2, len(axes)):
        q_name = cell(quantities, c)
        if cell(types, c) != "Rigid Body" or q_name not in ("Rotation", "Position"):
            continue  # markers, bones, Mean Marker Error, Marker Quality, ...
        name = cell(names, c)
        if not name:
            raise err(rows["Name"][0], c + 1, "rigid body column without a name")
        b = bodies.setdefault(name, RigidBodyColumns(name, c + 1))
        target = b.rot if q_name == "Rotation" else b.pos
        allowed = "XYZ" if q_name == "Position" or meta.euler else "XYZW"
        axis = cell(axes, c).upper()
        if axis not in allowed or len(axis) != 1:
            raise err(axis_line, c + 1, f"rigid body {name!r} {q_name} axis {cell(axes, c)!r} is not one of "
                                        f"{', '.join(allowed)}")
        if axis in target:
            raise err(axis_line, c + 1, f"rigid body {name!r} has two {q_name} {axis} columns")
        target[axis] = c
    if not bodies:
        raise err(rows["Type"][0], None, "no Rigid Body columns (export with Rigid Bodies on)")
    rot_axes = "XYZ" if meta.euler else "XYZW"
    for b in bodies.values():
        for q_name, target, wanted in (("Rotation", b.rot, rot_axes), ("Position", b.pos, "XYZ")):
            missing = [a for a in wanted if a not in target]
            if missing:
                raise err(axis_line, b.first_col, f"rigid body {b.name!r} has no {q_name} {'/'.join(missing)} "
                                                  f"column (Rotation Type {meta.rotation_type})")
    return list(bodies.values())


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
