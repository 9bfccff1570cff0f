"""Assemble README.md from docs/readme/*.md (one file per section, owned by the issue that built it).

Edit the sections, then run `python scripts/build_readme.py`; tests/test_readme.py fails when README.md is stale.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ORDER = ("00-intro", "20-results", "30-vehicle", "31-clients", "35-mocap", "40-offboard", "42-live-view",
         "45-real-autopilots", "50-logs", "70-reliability", "75-faults", "60-development")
CONTENTS = """Contents: [Results of the paper's scenario](#results-the-papers-simulation-scenario) ·
[Simulated vehicle](#simulated-vehicle-pvtol-vehicle) ·
[Ground stations and SDKs](#ground-stations-and-sdks-mavsdk-mavproxy) · [Mocap over Zenoh](#mocap-over-zenoh) ·
[Flying](#flying-pvtol-demo-and-pvtol-fly) · [Real autopilots](#real-autopilots-arducopter-and-px4-sitl) ·
[Logs](#logs-record-import-replay) · [Reliability](#reliability) ·
[Development](#development)
"""
FOOTER = "\n<!-- Assembled from docs/readme/*.md by scripts/build_readme.py: edit those files, not this one. -->\n"


def build() -> str:
    parts = []
    for i, name in enumerate(ORDER):
        path = ROOT / "docs" / "readme" / f"{name}.md"
        if path.exists():
            parts.append(path.read_text(encoding="utf-8").rstrip("\n") + "\n")
        if i == 0:
            parts.append(CONTENTS)
    return "\n".join(parts) + FOOTER


if __name__ == "__main__":
    text = build()
    if "--check" in sys.argv:
        sys.exit(0 if (ROOT / "README.md").read_text(encoding="utf-8") == text else 1)
    (ROOT / "README.md").write_text(text, encoding="utf-8")
