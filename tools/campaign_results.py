"""A campaign's results file: JSON Lines, one row per flight, appended (and flushed to disk) as each flight ends.

The first line names the campaign (``{"campaign": {...}}``: the arguments that decide which flights it has); every
other line is one flight's row (``id``, ``seed``, ``draw``, ``law``, ``fault``, ``outcome``, ``metrics``,
``failsafes``, ``log``, ...). A re-run with the same arguments opens the same file, keeps its rows and flies only
the flights without one: a campaign killed midway loses at most the flights that were in the air. A line cut off by
the kill is ignored (and the next row starts on a fresh line); a row whose flight ended in ``error`` (the harness
failed, not the flight) is flown again.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

__all__ = ["ResultsFile", "campaign_key"]


def campaign_key(spec: dict) -> str:
    """12 hex digits naming the campaign ``spec`` (a JSON-able dict): same arguments, same key, same file."""
    text = json.dumps(spec, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


class ResultsFile:
    """``ResultsFile(path, spec)``: open (or create) the results of the campaign ``spec``; ``rows`` holds the rows
    already there (by flight id), ``append(row)`` adds one. A file written for another campaign is refused."""

    def __init__(self, path: str | Path, spec: dict) -> None:
        self.path = Path(path)
        self.spec = spec
        self.rows: dict[str, dict] = {}
        self.ignored_lines = 0
        needs_newline = False
        if self.path.exists() and self.path.stat().st_size > 0:
            needs_newline = self._read()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text(json.dumps({"campaign": spec}, sort_keys=True, default=str) + "\n", encoding="utf-8")
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed by close()
        if needs_newline:
            self._file.write("\n")

    def _read(self) -> bool:
        text = self.path.read_text(encoding="utf-8", errors="replace")
        lines = text.split("\n")
        try:
            head = json.loads(lines[0])
        except json.JSONDecodeError:
            raise ValueError(f"{self.path}: not a campaign results file (first line is not JSON)") from None
        if not isinstance(head, dict) or json.dumps(head.get("campaign"), sort_keys=True, default=str) != json.dumps(
                self.spec, sort_keys=True, default=str):
            raise ValueError(f"{self.path}: results of another campaign (other arguments); use another --results")
        for line in lines[1:]:
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                self.ignored_lines += 1  # cut off by a kill
                continue
            if isinstance(row, dict) and "id" in row and row.get("outcome") != "error":
                self.rows[row["id"]] = row
        return not text.endswith("\n")

    def append(self, row: dict) -> None:
        self._file.write(json.dumps(row, sort_keys=True, default=str) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())
        if row.get("outcome") != "error":
            self.rows[row["id"]] = row

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> ResultsFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
