"""The configuration reference (docs/reference/configuration.md) comes from the config dataclasses and is current."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

from interfaces.config_reference import attribute_docs, section_markdown, unit_of
from interfaces.config_schema import field_types, optional_type
from offboard.config import OffboardConfig
from sim_bridge.config import VehicleConfig

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "gen_config_reference.py"


def _sections(cls, table=""):
    yield cls, table
    for f in dataclasses.fields(cls):
        inner, _ = optional_type(field_types(cls)[f.name])
        if dataclasses.is_dataclass(inner):
            yield from _sections(inner, f"{table}.{f.name}" if table else f.name)


def test_every_table_and_key_is_in_the_reference():
    for root in (OffboardConfig, VehicleConfig):
        text = section_markdown(root, "")
        for cls, table in _sections(root):
            if table:
                assert f"### `[{table}]`" in text, table
            for f in dataclasses.fields(cls):
                if not dataclasses.is_dataclass(optional_type(field_types(cls)[f.name])[0]):
                    assert f"| `{f.name}` |" in text, (table, f.name)


def test_a_row_holds_type_default_range_unit_and_doc():
    text = section_markdown(OffboardConfig, "")
    assert ("| `forward_mocap_rate_hz` | float | `30.0` | > 0 and <= 200 | Hz | Rate of the forwarded pose. |"
            in text)
    assert "| `component_id` | integer | `191` | [1, 255] |" in text
    assert "| `tilt_limit_deg` | float | `60.0` | > 0 and < 90 | deg |" in text  # declared in offboard.failsafe
    assert "| `hover_thrust` | float (optional) | absent | > 0 and < 1 |" in text
    vtext = section_markdown(VehicleConfig, "")
    assert "| `occlusion_mode` | string | `\"untracked\"` | one of untracked, silent, frozen |" in vtext
    assert "| `drag_kdv` | float (optional) | absent | >= 0 and <= 1000 | N/(m/s) |" in vtext  # unit declared


def test_units_come_from_the_names_and_docs_from_the_attribute_docstrings():
    units = {f.name: unit_of(f) for f in dataclasses.fields(VehicleConfig().airframe)}
    assert units["mass_kg"] == "kg" and units["inertia_kgm2"] == "kg m²" and units["motor_tau_s"] == "s"
    assert units["hover_thrust"] == ""
    docs = attribute_docs(type(VehicleConfig().physics))
    assert docs["rate_hz"] == "Physics steps per simulated second."


def test_the_committed_reference_is_current():
    run = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr


def test_check_fails_on_a_stale_file(tmp_path):
    stale = tmp_path / "configuration.md"
    stale.write_text((ROOT / "docs" / "reference" / "configuration.md").read_text().replace("Loop rate.", "Rate."))
    run = subprocess.run([sys.executable, str(SCRIPT), "--check", "--out", str(stale)], capture_output=True,
                         text=True, cwd=ROOT)
    assert run.returncode == 1 and "is stale" in run.stderr
    run = subprocess.run([sys.executable, str(SCRIPT), "--out", str(stale)], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0
    assert subprocess.run([sys.executable, str(SCRIPT), "--check", "--out", str(stale)]).returncode == 0
