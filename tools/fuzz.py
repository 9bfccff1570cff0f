"""Fuzzing corpora and harnesses for the MAVLink inputs (issue 6, "Fuzzing").

One seeded generator feeds both the test suite's fixed-seed runs (``tests/fuzz``) and the longer
``pvtol bench fuzz`` run, so both exercise the same inputs; only the count differs.

Inputs are UDP datagrams, each tagged with a *kind* and, where the outcome is certain, the link counter it must
increment by exactly one (in brackets):

- ``valid``: well-formed telemetry from the vehicle, HEARTBEAT, ATTITUDE, ... (``rx_messages``);
- ``hostile``: well-formed frames from the vehicle with NaN/inf/huge/random-bit values or non-unit quaternions in
  what the loop reads (``invalid_values``), or extreme values in fields it only passes on (``rx_messages``);
- ``wrong_target``: a COMMAND_ACK from the vehicle addressed to another system or component (``wrong_target``);
- ``other_system`` / ``other_component``: valid frames from another system id, or another component of the
  vehicle's system (``other_system`` / ``other_component``);
- ``truncated``: a valid frame cut short (``parse_errors``);
- ``bitflip``: a valid frame with 1-3 flipped bits; ``random``: 1-300 random bytes; ``mixed``: several of the above
  in one datagram (any reject; every datagram must leave a counted trace).

A bit flip that changes the message id also changes the CRC_EXTRA byte the checksum covers, so MAVLink's 16-bit CRC
lets about one such frame in 2**16 through as a different, valid message; those are counted as ``crc_collisions``
(not failures): the value checks must still keep the snapshot sane, and only signing closes that gap.

``fuzz_link(link, link_corpus(seed, n))`` feeds a ``MavlinkLink``'s own datagram handler in-process
(``link.reader.ingest``, exactly what its reader thread calls for each datagram) and checks, per datagram: it
returns (no exception escapes, no handler error), it takes < ``hang_s`` of CPU time (and < 5 ``hang_s`` of wall
time), the expected counter grew by one, the sum of the outcome counters grew by >= 1 (every input leaves a
counted trace); every ``check_every`` datagrams: the snapshot is sane (finite attitude within the link's limits, a
unit quaternion, bounded mailboxes).
``send_udp`` sends a corpus over a real socket. The other two doors have their corpora beside this module:
``tools.fuzz_vehicle.vehicle_corpus`` (the frames a vehicle receives: setpoints, commands, parameters, with hostile
values) and ``tools.fuzz_mocap.mocap_payloads`` (a hostile native pose stream for the mocap input).
"""

from __future__ import annotations

import math
import operator
import random
import socket
import struct
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from interfaces.lockstep_wire import LK_POSE_SEQ_NAME, LK_POSE_SEQ_NAMES
from interfaces.mavlink import mavlink as M

KINDS = ("valid", "hostile", "wrong_target", "other_system", "other_component", "truncated", "bitflip", "random",
         "mixed")
DEFAULT_WEIGHTS = {"valid": 20, "hostile": 20, "wrong_target": 4, "other_system": 6, "other_component": 3,
                   "truncated": 12, "bitflip": 15, "random": 15, "mixed": 5}

OUTCOME_COUNTERS = ("rx_messages", "bad_crc", "parse_errors", "unknown_messages", "signature_rejected",
                    "other_system", "other_component", "invalid_values")
"""Link counters of which every datagram increments at least one (its counted trace)."""
REPORT_COUNTERS = (*OUTCOME_COUNTERS, "wrong_target", "ignored_heartbeats", "handler_errors")

F32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
HOSTILE_FLOATS = (math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, 1e30, -1e30, 1e6, -1e6, 1e-45)
"""Values that must never reach the loop's state (1e6 and 1e-45 only where they are out of range)."""

_PRINTABLE = "".join(chr(c) for c in range(32, 127))
PARAM_NAMES = ("MPC_THR_HOVER", "MOT_THST_HOVER", "GUID_OPTIONS", "COM_OF_LOSS_T", "SYSID_THISMAV", "X")


def f32(v: float) -> float:
    """``v`` as it survives a float32 field."""
    return struct.unpack("<f", struct.pack("<f", v))[0]


def random_f32(rng: random.Random) -> float:
    """Any float32 bit pattern: NaNs with payloads, infinities, denormals, huge and tiny values."""
    return struct.unpack("<f", rng.getrandbits(32).to_bytes(4, "little"))[0]


def hostile_value(rng: random.Random) -> float:
    return rng.choice(HOSTILE_FLOATS) if rng.random() < 0.7 else random_f32(rng)


def random_unit_q(rng: random.Random) -> tuple[float, float, float, float]:
    while True:
        q = [rng.gauss(0.0, 1.0) for _ in range(4)]
        n = math.sqrt(sum(v * v for v in q))
        if n > 1e-3:
            return tuple(v / n for v in q)  # type: ignore[return-value]


# ------------------------------------------------------------------------------------------------------ messages
def valid_telemetry(rng: random.Random, our_system: int = 1, our_component: int = 191):
    """A well-formed message a vehicle sends, with sane values."""
    t = rng.randrange(0, 2**32)
    k = rng.randrange(11)
    if k == 0:
        return M.MAVLink_heartbeat_message(
            rng.choice((M.MAV_TYPE_QUADROTOR, M.MAV_TYPE_GENERIC)),
            rng.choice((M.MAV_AUTOPILOT_PX4, M.MAV_AUTOPILOT_ARDUPILOTMEGA)),
            rng.choice((0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0x81, 0xC1)), rng.getrandbits(32),
            rng.randrange(9), 3)
    if k == 1:
        return M.MAVLink_attitude_message(t, rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5),
                                          rng.uniform(-math.pi, math.pi), *(rng.uniform(-10, 10) for _ in range(3)))
    if k == 2:
        return M.MAVLink_attitude_quaternion_message(t, *random_unit_q(rng), *(rng.uniform(-10, 10) for _ in range(3)),
                                                     [0.0, 0.0, 0.0, 0.0])
    if k == 3:
        return M.MAVLink_local_position_ned_message(t, *(rng.uniform(-100, 100) for _ in range(3)),
                                                    *(rng.uniform(-20, 20) for _ in range(3)))
    if k == 4:
        return M.MAVLink_extended_sys_state_message(rng.randrange(5), rng.randrange(5))
    if k == 5:
        text = "".join(rng.choice(_PRINTABLE) for _ in range(rng.randrange(1, 51)))
        return M.MAVLink_statustext_message(rng.randrange(8), text.encode(), rng.choice((0, 0, rng.randrange(1, 9))),
                                            rng.randrange(4))
    if k == 6:
        return M.MAVLink_command_ack_message(rng.choice((400, 176, 511, 512, 21)), rng.randrange(10),
                                             rng.randrange(101), 0, rng.choice((0, our_system)),
                                             rng.choice((0, our_component)))
    if k == 7:
        return M.MAVLink_param_value_message(rng.choice(PARAM_NAMES).encode(), rng.uniform(-10, 10),
                                             rng.choice((M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32)),
                                             1000, rng.randrange(1000))
    if k == 8:
        return M.MAVLink_named_value_int_message(t, LK_POSE_SEQ_NAME.encode(), rng.randrange(-1, 2**31))
    if k == 9:
        return M.MAVLink_timesync_message(rng.randrange(1, 2**62), rng.randrange(1, 2**62))  # an answer, not ours
    return M.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, 80, 0, 0, 0, 0, 0, 0)


def hostile_telemetry(rng: random.Random) -> tuple[object, str]:
    """A well-formed message from the vehicle with hostile values, and the counter it must increment."""
    t = rng.randrange(0, 2**32)
    k = rng.randrange(9)
    if k <= 2:  # ATTITUDE: at least one field hostile (out of range or non-finite)
        vals = [rng.uniform(-1, 1) for _ in range(6)]
        for i in rng.sample(range(6), rng.randrange(1, 7)):
            vals[i] = rng.choice((math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, 1e30, -1e30, 1e4 * rng.choice(
                (1, -1))))
        return M.MAVLink_attitude_message(t, *vals), "invalid_values"
    if k == 3:  # ATTITUDE_QUATERNION: non-unit, zero, scaled or non-finite
        q = list(random_unit_q(rng))
        how = rng.randrange(4)
        if how == 0:
            q = [0.0, 0.0, 0.0, 0.0]
        elif how == 1:
            s = rng.choice((2.0, 0.5, 1.01, 0.99, 1e20))
            q = [v * s for v in q]
        elif how == 2:
            q[rng.randrange(4)] = rng.choice((math.nan, math.inf, -math.inf))
        else:
            q = [random_f32(rng) for _ in range(4)]
            if all(math.isfinite(v) for v in q) and abs(math.sqrt(sum(v * v for v in q)) - 1) < 0.01:
                q = [2.0, 0.0, 0.0, 0.0]
        return M.MAVLink_attitude_quaternion_message(t, *q, 0.0, 0.0, 0.0, [0.0] * 4), "invalid_values"
    if k == 4:  # LOCAL_POSITION_NED
        vals = [rng.uniform(-1, 1) for _ in range(6)]
        for i in rng.sample(range(6), rng.randrange(1, 7)):
            vals[i] = rng.choice((math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, 1e30, -1e30))
        return M.MAVLink_local_position_ned_message(t, *vals), "invalid_values"
    # fields the loop does not take as state: extreme but representable; accepted, the snapshot must stay sane
    if k == 5:
        return M.MAVLink_heartbeat_message(rng.randrange(256), rng.randrange(256), rng.randrange(256),
                                           rng.choice((0, 2**32 - 1, rng.getrandbits(32))), rng.randrange(256),
                                           3), "rx_messages"
    if k == 6:
        raw = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 51)))
        return M.MAVLink_statustext_message(rng.randrange(256), raw, rng.randrange(2**16), rng.randrange(256)), \
            "rx_messages"
    if k == 7:
        name = bytes(rng.randrange(1, 256) for _ in range(rng.randrange(1, 17)))
        return M.MAVLink_param_value_message(name, hostile_value(rng), rng.randrange(256), rng.randrange(2**16),
                                             rng.randrange(2**16)), "rx_messages"
    return M.MAVLink_named_value_int_message(t, rng.choice(tuple(n.encode() for n in LK_POSE_SEQ_NAMES)),
                                             rng.choice((-(2**31), 2**31 - 1, -1, 0))), "rx_messages"


def wrong_target(rng: random.Random, our_system: int = 1, our_component: int = 191):
    """A COMMAND_ACK for another system, or for another component of ours (this dialect's TIMESYNC has no target
    fields, so an ACK is the one addressed telemetry the link reads)."""
    command = rng.choice((400, 176, 511))
    if rng.random() < 0.6:
        other_sys = rng.choice([s for s in (2, 3, 42, 255) if s != our_system])
        return M.MAVLink_command_ack_message(command, 0, 0, 0, other_sys, rng.choice((0, our_component)))
    other_comp = rng.choice([c for c in (1, 190, 250) if c != our_component])
    return M.MAVLink_command_ack_message(command, 0, 0, 0, our_system, other_comp)


# ------------------------------------------------------------------------------------------------------ framing
class Packer:
    """One pymavlink encoder per (system, component), random sequence numbers."""

    def __init__(self) -> None:
        self._enc: dict[tuple[int, int], object] = {}

    def pack(self, msg, system: int, component: int, rng: random.Random) -> bytes:
        enc = self._enc.get((system, component))
        if enc is None:
            enc = self._enc[(system, component)] = M.MAVLink(None, srcSystem=system, srcComponent=component)
        enc.seq = rng.randrange(256)
        return bytes(msg.pack(enc))


def truncate(frame: bytes, rng: random.Random) -> bytes:
    return frame[: rng.randrange(1, len(frame))]


def bitflip(frame: bytes, rng: random.Random, max_bits: int = 3) -> bytes:
    buf = bytearray(frame)
    for bit in rng.sample(range(len(buf) * 8), rng.randint(1, max_bits)):
        buf[bit // 8] ^= 1 << (bit % 8)
    return bytes(buf)


def random_bytes(rng: random.Random, max_len: int = 300) -> bytes:
    n = rng.randint(1, max_len)
    data = bytearray(rng.getrandbits(8 * n).to_bytes(n, "little"))
    if rng.random() < 0.3:  # sprinkle MAVLink 2 start bytes so the parser tries to frame the junk
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(n)] = 0xFD
    return bytes(data)


@dataclass(frozen=True, slots=True)
class FuzzInput:
    kind: str
    data: bytes
    expect: str | None  # the counter that must grow by exactly one, if certain


def link_corpus(seed: int, n: int, *, target: tuple[int, int] = (1, 1), ours: tuple[int, int] = (1, 191),
                weights: dict[str, int] | None = None, fresh: float = 0.3, pool: int = 1024) -> Iterator[FuzzInput]:
    """``n`` datagrams for a link that talks to vehicle ``target`` (system, component) as ``ours``.

    Packing a frame costs about as much as parsing it, so well-formed frames are drawn from a pool (``pool`` per
    kind) that a fraction ``fresh`` of draws refills with a new one; truncations and bit flips are always new.
    """
    rng = random.Random(seed)
    w = weights or DEFAULT_WEIGHTS
    kinds = [k for k in KINDS if w.get(k, 0) > 0]
    cum = _cumulative([w[k] for k in kinds])
    packer = Packer()
    tsys, tcomp = target
    other_systems = [s for s in range(1, 256) if s != tsys]
    other_components = [c for c in range(256) if c != tcomp]
    pools: dict[str, list[tuple[bytes, str]]] = {}

    def pooled(kind: str, make: Callable[[], tuple[bytes, str]]) -> tuple[bytes, str]:
        entries = pools.setdefault(kind, [])
        if len(entries) < 8 or rng.random() < fresh:
            item = make()
            if len(entries) < pool:
                entries.append(item)
            else:
                entries[rng.randrange(pool)] = item
            return item
        return entries[rng.randrange(len(entries))]

    def valid_frame() -> bytes:
        return pooled("valid", lambda: (packer.pack(valid_telemetry(rng, *ours), tsys, tcomp, rng), "rx_messages"))[0]

    def make_hostile() -> tuple[bytes, str]:
        msg, expect = hostile_telemetry(rng)
        return packer.pack(msg, tsys, tcomp, rng), expect

    def one(kind: str) -> FuzzInput:
        if kind == "valid":
            return FuzzInput(kind, valid_frame(), "rx_messages")
        if kind == "hostile":
            return FuzzInput(kind, *pooled("hostile", make_hostile))
        if kind == "wrong_target":
            return FuzzInput(kind, *pooled(kind, lambda: (packer.pack(wrong_target(rng, *ours), tsys, tcomp, rng),
                                                          "wrong_target")))
        if kind == "other_system":
            return FuzzInput(kind, *pooled(kind, lambda: (packer.pack(
                valid_telemetry(rng, *ours), rng.choice(other_systems), rng.randrange(256), rng), "other_system")))
        if kind == "other_component":
            return FuzzInput(kind, *pooled(kind, lambda: (packer.pack(
                valid_telemetry(rng, *ours), tsys, rng.choice(other_components), rng), "other_component")))
        frame = valid_frame()
        if kind == "truncated":
            return FuzzInput(kind, truncate(frame, rng), "parse_errors")
        if kind == "bitflip":
            return FuzzInput(kind, bitflip(frame, rng), None)
        if kind == "random":
            return FuzzInput(kind, random_bytes(rng), None)
        parts = [one(rng.choice(("valid", "hostile", "truncated", "bitflip", "random", "other_system"))).data
                 for _ in range(rng.randint(2, 5))]
        return FuzzInput("mixed", b"".join(parts), None)

    for _ in range(n):
        yield one(rng.choices(kinds, cum_weights=cum)[0])


def _cumulative(weights: list[int]) -> list[int]:
    out, total = [], 0
    for v in weights:
        total += v
        out.append(total)
    return out


# ------------------------------------------------------------------------------------------------------ checks
def snapshot_problems(link) -> list[str]:
    """What is wrong with the link's state after hostile input (empty when sane)."""
    from offboard.mavlink_link import (
        ANGLE_LIMIT_RAD,
        POSITION_LIMIT_M,
        RATE_LIMIT_RAD_S,
        UNIT_QUATERNION_TOLERANCE,
        VELOCITY_LIMIT_M_S,
    )

    out = []
    s = link.snapshot()

    def within(name, limit, *values):
        if not all(isinstance(v, float | int) and math.isfinite(v) and abs(v) <= limit for v in values):
            out.append(f"{name} not finite or out of range: {values!r}")

    if s.attitude is not None:
        a = s.attitude
        within("attitude angles", ANGLE_LIMIT_RAD, a.roll, a.pitch, a.yaw)
        within("attitude rates", RATE_LIMIT_RAD_S, a.rollspeed, a.pitchspeed, a.yawspeed)
    if s.attitude_q is not None:
        q = s.attitude_q.q_frd_ned
        within("attitude_q", 2.0, *q)
        if not out and abs(math.sqrt(sum(v * v for v in q)) - 1.0) > UNIT_QUATERNION_TOLERANCE:
            out.append(f"attitude_q not unit: {q!r}")
    if s.local_position is not None:
        lp = s.local_position
        within("local position", POSITION_LIMIT_M, *lp.position_ned)
        within("local velocity", VELOCITY_LIMIT_M_S, *lp.velocity_ned)
    if not isinstance(s.mode, str) or not isinstance(s.flavour, str):
        out.append(f"mode/flavour not strings: {s.mode!r} {s.flavour!r}")
    if not all(isinstance(t.text, str) for t in s.statustexts):
        out.append("a STATUSTEXT is not a str")
    params, chunks, acks = len(link.params.mailbox), link.telemetry.open_statustext_chunks, len(link.commands.acks)
    if params > 4096 or chunks > 9 or acks > 65536:
        out.append(f"mailboxes grew: params {params}, chunks {chunks}, acks {acks}")
    if any(getattr(s.counters, k) < 0 for k in REPORT_COUNTERS):
        out.append("a counter went negative")
    return out


@dataclass
class FuzzReport:
    datagrams: int = 0
    bytes: int = 0
    elapsed_s: float = 0.0
    max_datagram_s: float = 0.0  # wall clock (includes preemption on a loaded machine)
    max_datagram_cpu_s: float = 0.0  # this thread's CPU time: the work a datagram caused
    crashes: int = 0  # exceptions that escaped the handler, plus handler_errors counted inside the link
    hangs: int = 0  # datagrams that took more than hang_s of CPU or 5 * hang_s of wall time
    by_kind: Counter = field(default_factory=Counter)
    counters: dict[str, int] = field(default_factory=dict)  # deltas of REPORT_COUNTERS
    mismatches: list[str] = field(default_factory=list)  # broken expectations (first few kept)
    mismatch_count: int = 0
    insane: list[str] = field(default_factory=list)
    crc_collisions: int = 0  # bit-flipped frames that still passed the CRC (as some other valid frame)
    collision_examples: list[str] = field(default_factory=list)

    @property
    def frames_per_s(self) -> float:
        return self.datagrams / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def as_dict(self) -> dict:
        return {"datagrams": self.datagrams, "bytes": self.bytes, "elapsed_s": round(self.elapsed_s, 3),
                "frames_per_s": round(self.frames_per_s, 1), "max_datagram_ms": round(self.max_datagram_s * 1e3, 3),
                "max_datagram_cpu_ms": round(self.max_datagram_cpu_s * 1e3, 3),
                "crashes": self.crashes, "hangs": self.hangs, "by_kind": dict(sorted(self.by_kind.items())),
                "rejects": {k: v for k, v in self.counters.items() if k != "rx_messages"},
                "accepted": self.counters.get("rx_messages", 0), "mismatches": self.mismatch_count,
                "crc_collisions": self.crc_collisions,
                "insane": len(self.insane)}


def fuzz_link(link, inputs, *, check_every: int = 1000, hang_s: float = 1.0,
              on_progress: Callable[[int], None] | None = None) -> FuzzReport:
    """Feed ``inputs`` (``FuzzInput``s) to ``link``'s datagram handler in this thread; see the module docstring.

    The link must be idle otherwise (nobody sending to its socket), as its reader thread shares the parser.
    """
    rep = FuzzReport()
    perf_counter, thread_time = time.perf_counter, time.thread_time
    ingest = link.reader.ingest
    counters = link.reader.counters
    freeze = _counter_getter(counters)
    before0 = freeze()
    t_start = time.perf_counter()
    for i, inp in enumerate(inputs):
        before = freeze()
        c0 = thread_time()
        t0 = perf_counter()
        try:
            ingest(inp.data, None)
        except Exception as exc:  # noqa: BLE001 - the finding itself
            rep.crashes += 1
            _note(rep, f"#{i} {inp.kind}: {type(exc).__name__}: {exc}")
        dt = perf_counter() - t0
        dcpu = thread_time() - c0
        if dt > rep.max_datagram_s:
            rep.max_datagram_s = dt
        if dcpu > rep.max_datagram_cpu_s:
            rep.max_datagram_cpu_s = dcpu
        if dcpu > hang_s or dt > 5 * hang_s:
            rep.hangs += 1
        after = freeze()
        rep.datagrams += 1
        rep.bytes += len(inp.data)
        rep.by_kind[inp.kind] += 1
        traced = sum(after[j] - before[j] for j in _OUTCOME_IDX) if after != before else 0
        if traced < 1:
            _note(rep, f"#{i} {inp.kind}: left no counted trace ({inp.data[:24].hex()}...)")
        if inp.expect is not None:
            j = _IDX[inp.expect]
            if after[j] - before[j] != 1:
                deltas = {k: after[_IDX[k]] - before[_IDX[k]] for k in REPORT_COUNTERS
                          if after[_IDX[k]] != before[_IDX[k]]}
                _note(rep, f"#{i} {inp.kind}: expected {inp.expect} +1, got {deltas}")
        if after[_RX] != before[_RX] and inp.kind in ("truncated", "bitflip"):
            if inp.kind == "bitflip":  # MAVLink's 16-bit CRC: a few in 2**16 damaged frames pass as another frame
                rep.crc_collisions += 1
                if len(rep.collision_examples) < 5:
                    rep.collision_examples.append(inp.data.hex())
            else:
                _note(rep, f"#{i} {inp.kind}: a truncated frame was accepted ({inp.data.hex()})")
        if after[_ERR] != before[_ERR]:
            rep.crashes += after[_ERR] - before[_ERR]
            _note(rep, f"#{i} {inp.kind}: handler error {link.last_reader_error}")
        if check_every and (i + 1) % check_every == 0:
            rep.insane += snapshot_problems(link)
            if on_progress is not None:
                on_progress(i + 1)
    rep.elapsed_s = time.perf_counter() - t_start
    rep.insane += snapshot_problems(link)
    end = freeze()
    rep.counters = {k: end[_IDX[k]] - before0[_IDX[k]] for k in REPORT_COUNTERS}
    return rep


_IDX = {k: i for i, k in enumerate(REPORT_COUNTERS)}
_OUTCOME_IDX = tuple(_IDX[k] for k in OUTCOME_COUNTERS)
_RX, _ERR = _IDX["rx_messages"], _IDX["handler_errors"]


def _counter_getter(counters) -> Callable[[], tuple[int, ...]]:
    get = operator.attrgetter(*REPORT_COUNTERS)
    return lambda: get(counters)


def _note(rep: FuzzReport, text: str) -> None:
    rep.mismatch_count += 1
    if len(rep.mismatches) < 20:
        rep.mismatches.append(text)


def send_udp(sock: socket.socket, addr, inputs, *, burst: int = 64, settle: Callable[[int], bool] | None = None,
             pause_s: float = 0.0) -> tuple[int, int]:
    """Send ``inputs`` to ``addr``; after each ``burst`` datagrams call ``settle(total_bytes_sent)`` (which may wait
    for the receiver to catch up, so the loopback buffer never overflows). Returns (datagrams, bytes) sent."""
    n = total = 0
    for inp in inputs:
        sock.sendto(inp.data, addr)
        n += 1
        total += len(inp.data)
        if n % burst == 0:
            if settle is not None:
                settle(total)
            elif pause_s:
                time.sleep(pause_s)
    if settle is not None:
        settle(total)
    return n, total
