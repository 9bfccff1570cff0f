"""Fuzzing corpus for the offboard mocap input: a seeded stream of hostile native pose payloads."""

from __future__ import annotations

import math
import random
import struct

_POSE = struct.Struct("<BBHIqq3d4d")
_Q0 = (math.cos(0.1), 0.0, math.sin(0.1), 0.0)


def _pose(seq: int, t: int, version: int = 1, flags: int = 1, pos=(1.0, 2.0, -3.0), q=_Q0) -> bytes:
    return _POSE.pack(version, flags, 0, seq % (1 << 32), t, t, *pos, *q)


def mocap_payloads(seed: int, n: int) -> list[bytes]:
    """A seeded stream of native pose payloads for ``offboard.mocap_input``: valid poses with seq and capture time
    that mostly advance (sometimes repeat or go back), wrong sizes, NaN/inf fields, wrong versions, non-unit
    quaternions and untracked frames."""
    rng = random.Random(seed)
    out, seq, t = [], 0, 0
    for _ in range(n):
        k = rng.random()
        seq += rng.choice((1, 1, 1, 0, -1, 2))
        t += rng.choice((1000, 1000, 0, -5000, 2000))
        if k < 0.4:
            out.append(_pose(seq, t, pos=tuple(rng.uniform(-5, 5) for _ in range(3))))
        elif k < 0.55:
            out.append(bytes(rng.getrandbits(8) for _ in range(rng.choice((0, 1, 79, 80, 81, 200)))))
        elif k < 0.7:
            fields = list(_POSE.unpack(_pose(seq, t)))
            fields[rng.randrange(6, 13)] = rng.choice((math.nan, math.inf, -math.inf))
            out.append(_POSE.pack(*fields))
        elif k < 0.8:
            out.append(_pose(seq, t, version=rng.randrange(2, 256)))
        elif k < 0.9:
            s = rng.choice((0.0, 0.5, 1.5, 1e10))
            out.append(_pose(seq, t, q=tuple(v * s for v in _Q0)))
        else:
            out.append(_pose(seq, t, flags=0, pos=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0)))
    return out
