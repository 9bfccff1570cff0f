"""Capture start times as Motive writes them, in any Windows locale, and the ``--start-time`` option.

Motive writes ``Capture Start Time`` (and the take name) as ``YYYY-MM-DD hh.mm.ss.fff`` followed, or in East Asian
locales preceded, by the locale's AM/PM designator: ``PM`` in English, ``du.`` / ``de.`` in Hungarian, ``下午`` /
``上午`` in Chinese, ``p. m.`` / ``a. m.`` in Spanish, ``오후`` in Korean, ``午後`` in Japanese, and none where the
clock has 24 hours (German ``15.24.18``). The time is the capture host's local time; it is read here as the
importing machine's local time (give ``--start-time`` with a UTC offset when they differ).
"""

from __future__ import annotations

import math
import re
from datetime import datetime

_PM = {"pm", "p", "du", "下午", "午後", "오후", "μμ", "م", "nm", "em", "odp", "ös", "ip", "nachm", "晚上", "中午"}
_AM = {"am", "a", "de", "上午", "午前", "오전", "πμ", "ص", "vm", "fm", "dop", "öö", "ap", "vorm", "凌晨", "早上"}
_DATE = re.compile(r"(\d{4})[-/.](\d{1,2})[-/.](\d{1,2})")
_TIME = re.compile(r"(\d{1,2})[.:](\d{2})[.:](\d{2})(?:[.,](\d{1,9}))?")


def _designator_key(text: str) -> str:
    return re.sub(r"[\s.]+", "", text).lower()


def parse_capture_start(value: str) -> tuple[int | None, str | None]:
    """``(unix time [ns] or None, warning or None)`` of a Motive ``Capture Start Time`` cell."""
    value = value.strip()
    if not value:
        return None, "no Capture Start Time in the header: capture times start at 0 (1970); give --start-time"
    d = _DATE.search(value)
    t = _TIME.search(value, d.end()) if d is not None else None
    if d is None or t is None:
        return None, (f"Capture Start Time {value!r} is not a date and time this importer reads: capture times "
                      "start at 0 (1970); give --start-time")
    rest = _designator_key(value[:d.start()] + value[d.end():t.start()] + value[t.end():])
    hour = int(t.group(1))
    warning = None
    if rest and hour <= 12:
        if rest in _PM:
            hour = hour % 12 + 12
        elif rest in _AM:
            hour = hour % 12
        else:
            warning = (f"Capture Start Time {value!r}: AM/PM marker {rest!r} is not one this importer knows: read "
                       f"as {hour:02d}:{t.group(2)}, which may be 12 hours off; give --start-time")
    frac = (t.group(4) or "0").ljust(9, "0")[:9]
    try:
        dt = datetime(int(d.group(1)), int(d.group(2)), int(d.group(3)), hour, int(t.group(2)), int(t.group(3)))
    except ValueError as exc:
        return None, f"Capture Start Time {value!r} is not a valid date and time ({exc}); give --start-time"
    return int(dt.timestamp()) * 1_000_000_000 + int(frac), warning


def parse_start_time_option(text: str) -> int:
    """``--start-time``: ISO 8601 (``2024-05-14T15:24:18.123+02:00``; no offset = local time) or Unix seconds."""
    s = text.strip()
    try:
        x = float(s)
    except ValueError:
        pass
    else:
        if not (math.isfinite(x) and 0 <= x < 9.2e9):
            raise ValueError(f"--start-time {text!r}: Unix seconds must be within 0 .. 9.2e9")
        return round(x * 1e9)
    try:
        dt = datetime.fromisoformat(s.replace("Z", "+00:00"))
    except ValueError:
        raise ValueError(f"--start-time {text!r} is neither ISO 8601 (2024-05-14T15:24:18.123+02:00) nor Unix "
                         "seconds") from None
    return int(dt.replace(microsecond=0).timestamp()) * 1_000_000_000 + dt.microsecond * 1000
