"""The configuration reference, generated from the config dataclasses (``interfaces.config_schema``).

One Markdown table per TOML table: key, type, default, range, unit, description. The range comes from the field's
``setting(...)`` declaration, the unit from it or from the name's suffix, the description from the attribute
docstring under the field (read from the source with ``ast``, as Sphinx autodoc and griffe do) and the section's
text from the class docstring. ``scripts/gen_config_reference.py`` writes docs/reference/configuration.md with it.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import re
import textwrap
import typing

from interfaces.config_schema import field_types, is_pairs, optional_type, spec_of, toml_value

__all__ = ["section_markdown", "unit_of", "attribute_docs"]

UNIT_SUFFIXES = (
    ("_deg_s", "deg/s"), ("_rad_s2", "rad/s²"), ("_rad_s", "rad/s"), ("_m_s2", "m/s²"), ("_kgm2", "kg m²"),
    ("_per_s2", "1/s²"), ("_per_s", "1/s"), ("_rad_per_m", "rad/m"), ("_rad_per_mps", "rad/(m/s)"),
    ("_mps", "m/s"), ("_m_s", "m/s"), ("_hz", "Hz"), ("_pct", "%"), ("_ohm", "Ω"), ("_mah", "mAh"), ("_ms", "ms"),
    ("_us", "µs"), ("_deg", "deg"), ("_rad", "rad"), ("_kg", "kg"), ("_mb", "MiB"), ("_n", "N"), ("_m", "m"),
    ("_s", "s"), ("_v", "V"), ("_a", "A"),
)
"""Name suffix -> unit (DESIGN.md: units live in names), longest first."""


def unit_of(f: dataclasses.Field) -> str:
    spec = spec_of(f)
    if spec is not None and spec.unit is not None:
        return spec.unit
    for suffix, unit in UNIT_SUFFIXES:
        if f.name.endswith(suffix):
            return unit
    return ""


@functools.cache
def attribute_docs(cls) -> dict[str, str]:
    """``{field: docstring}`` of the string literals that follow annotated fields in the class body."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):  # pragma: no cover - classes made at run time
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    out = {}
    for stmt, nxt in zip(body, body[1:], strict=False):
        if (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            out[stmt.target.id] = inspect.cleandoc(nxt.value.value)
    return out


def class_doc(cls) -> str:
    doc = cls.__doc__ or ""
    if doc.startswith(cls.__name__ + "("):  # the signature dataclasses puts there when there is no docstring
        return ""
    return inspect.cleandoc(doc)


def _type_name(tp) -> str:
    inner, optional = optional_type(tp)
    name = {bool: "bool", int: "integer", float: "float", str: "string"}.get(inner)
    if name is None and typing.get_origin(inner) is tuple:
        name = "table (NAME = number)" if is_pairs(typing.get_args(inner)) else "array"
    if name is None:
        name = getattr(inner, "__name__", str(inner))
    return name + (" (optional)" if optional else "")


def _cell(text: str) -> str:
    """A docstring as one Markdown table cell: reST ``code`` becomes `code`, and outside code a ``<`` that would open
    an HTML tag is escaped (a bare ``mocap/<body>/pose`` would otherwise vanish from the page; ``<= 200`` stays)."""
    parts = " ".join(text.split()).replace("``", "`").split("`")
    for i in range(0, len(parts), 2):  # even parts lie outside code spans
        parts[i] = re.sub(r"<(?=[A-Za-z/!])", "&lt;", parts[i])
    return "`".join(parts).replace("|", "\\|")


def _default(v) -> str:
    if v is None:
        return "absent"
    if isinstance(v, tuple):
        v = [list(e) if isinstance(e, tuple) else e for e in v]
    try:
        return f"`{toml_value(v)}`"
    except ValueError:
        return f"`{v!r}`"


def section_markdown(cls, table: str, level: int = 3) -> str:
    """The reference of ``cls`` as the TOML table ``table`` ("" = top level) and, after it, each sub-table."""
    instance = cls()
    hints = field_types(cls)
    docs = attribute_docs(cls)
    title = f"`[{table}]`" if table else "top level"
    parts = [f"{'#' * level} {title}\n"]
    doc = class_doc(cls)
    if doc:
        parts.append(doc + "\n")
    rows, subs = [], []
    for f in dataclasses.fields(cls):
        inner, _ = optional_type(hints[f.name])
        if dataclasses.is_dataclass(inner):
            subs.append((inner, f"{table}.{f.name}" if table else f.name))
            continue
        spec = spec_of(f)
        rng = spec.range_text(integer=inner is int) if spec is not None and inner is not bool else ""
        value = getattr(instance, f.name)
        if typing.get_origin(inner) is tuple and is_pairs(typing.get_args(inner)):
            value = dict(value)
        rows.append(f"| `{f.name}` | {_type_name(hints[f.name])} | {_default(value)} | "
                    f"{_cell(rng)} | {unit_of(f)} | {_cell(docs.get(f.name, ''))} |")
    if rows:
        parts.append("| key | type | default | range | unit | description |\n|---|---|---|---|---|---|\n"
                     + "\n".join(rows) + "\n")
    text = "\n".join(parts)
    for sub, name in subs:
        text += "\n" + section_markdown(sub, name, level)
    return text
