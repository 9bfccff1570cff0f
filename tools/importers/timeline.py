"""Checks every importer's samples go through: the time range the log and the wire can hold, time order, duplicates.

- Capture times are int64 nanoseconds on the wire (``interfaces.pose_wire``) and MCAP log times are uint64, so a log
  holds 0 .. 2**63-1 ns (year 2262). Times before 0 (a hand-made CSV with ``t`` from -5 s) are shifted, with a
  warning, so that the first is 0; times beyond the range are refused with a hint about units.
- Per body, a sample at the same capture time as the one before is a duplicate (an export that repeats a frame, a
  bag recorded twice): it is dropped and counted. A sample earlier than the one before means the file's timeline
  is broken (two takes pasted together, a clock jump): an error naming where, unless ``drop_backwards``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from tools.mocap_log import MocapRecord

T_MAX_NS = 2**63 - 1


def beyond_range(t_s: float) -> str:
    """The message for a time a log cannot hold."""
    return (f"time {t_s:.6g} s is beyond what a log holds (int64 nanoseconds: {T_MAX_NS / 1e9:.4g} s, the year "
            "2262); are the times in milliseconds or microseconds?")


def shift_to_valid_range(records: list[MocapRecord],
                         where: Callable[[int], str]) -> tuple[list[MocapRecord], str | None]:
    """Records with capture/receive times shifted so that none is negative; error if any is beyond ``T_MAX_NS``."""
    if not records:
        return records, None
    lo = min(min(r.t_capture_ns, r.t_receive_ns) for r in records)
    hi_i = max(range(len(records)), key=lambda i: max(records[i].t_capture_ns, records[i].t_receive_ns))
    hi = max(records[hi_i].t_capture_ns, records[hi_i].t_receive_ns)
    shift = -lo if lo < 0 else 0
    if hi + shift > T_MAX_NS:
        raise ValueError(f"{where(hi_i)}: {beyond_range(hi / 1e9)}")
    if not shift:
        return records, None
    out = [replace(r, t_capture_ns=r.t_capture_ns + shift, t_publish_ns=r.t_publish_ns + shift,
                   t_receive_ns=r.t_receive_ns + shift) for r in records]
    return out, (f"times start at {lo / 1e9:.9g} s (before 0, which a log cannot hold): all shifted by "
                 f"+{shift / 1e9:.9g} s")


def check_order(records: list[MocapRecord], where: Callable[[int], str], *,
                drop_backwards: bool = False) -> tuple[list[MocapRecord], list[str]]:
    """Drop per-body duplicates (same capture time) and, with ``drop_backwards``, samples earlier than the last kept
    one; without it, a backwards step is an error naming its place (``where(index)``)."""
    last: dict[str, tuple[int, int]] = {}
    kept: list[MocapRecord] = []
    dups: list[int] = []
    back: list[int] = []
    for i, r in enumerate(records):
        prev = last.get(r.body)
        if prev is not None:
            t_prev, i_prev = prev
            if r.t_capture_ns == t_prev:
                dups.append(i)
                continue
            if r.t_capture_ns < t_prev:
                if not drop_backwards:
                    raise ValueError(
                        f"{where(i)}: body {r.body!r}: time goes backwards by {(t_prev - r.t_capture_ns) / 1e9:.6g} s "
                        f"(after {where(i_prev)}); the file's timeline is broken (two recordings joined?). "
                        "Pass --drop-backwards to drop such samples")
                back.append(i)
                continue
        last[r.body] = (r.t_capture_ns, i)
        kept.append(r)
    warnings = []
    if dups:
        warnings.append(f"dropped {len(dups)} duplicate sample(s) (same body and capture time as the one before), "
                        f"first at {where(dups[0])}")
    if back:
        warnings.append(f"dropped {len(back)} sample(s) whose time went backwards, first at {where(back[0])}")
    return kept, warnings
