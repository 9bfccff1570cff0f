"""Fuzzing corpus for the simulated vehicle's MAVLink input: the frames a vehicle receives (setpoints, commands,
parameters), often with hostile values, framed and damaged as ``tools.fuzz`` does for the link."""

from __future__ import annotations

import math
import random
from collections.abc import Iterator

from interfaces.mavlink import mavlink as M
from tools.fuzz import PARAM_NAMES, FuzzInput, Packer, bitflip, hostile_value, random_bytes, random_unit_q, truncate

VEHICLE_COMMANDS = (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_LAND,
                    M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE,
                    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 31000, 0, 65535)


KNOWN_VEHICLE_CRASHES: dict[str, str] = {}
"""Vehicle-side findings not fixed yet; ``avoid`` keeps them out of a corpus. Empty: the one found
("huge_message_interval": SET_MESSAGE_INTERVAL above 2**31 - 1 us ended the vehicle loop) is fixed and tested."""


def vehicle_message(rng: random.Random, vehicle: tuple[int, int] = (1, 1), *, wrong_target_p: float = 0.15,
                    avoid: frozenset[str] = frozenset()):
    """A message a vehicle receives, often with hostile values; (message, addressed_to_someone_else).

    ``avoid``: names of ``KNOWN_VEHICLE_CRASHES`` whose trigger is left out (only that one value range)."""
    tsys, tcomp = vehicle
    wrong = rng.random() < wrong_target_p
    ts = rng.choice([s for s in (2, 7, 200) if s != tsys]) if wrong else rng.choice((0, tsys))
    tc = tcomp if wrong or rng.random() < 0.8 else 0

    def val() -> float:
        r = rng.random()
        if r < 0.4:
            return hostile_value(rng)
        if r < 0.5:
            return float(rng.randrange(-3, 300))
        return rng.uniform(-2, 2)

    k = rng.randrange(8)
    if k <= 1:
        q = [val() for _ in range(4)] if rng.random() < 0.6 else list(random_unit_q(rng))
        mask = rng.choice((7, 128, 64, 32, 255, 0, rng.randrange(256)))
        msg = M.MAVLink_set_attitude_target_message(rng.randrange(2**32), ts, tc, mask, q, val(), val(), val(),
                                                    val())
    elif k <= 4:
        command = rng.choice(VEHICLE_COMMANDS)
        params = [val() for _ in range(7)]
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL and "huge_message_interval" in avoid:
            params[1] = rng.choice((math.nan, math.inf, -math.inf, -1.0, 0.0, 1.0, 1e4, 1e6, 2.0e9))
        if k <= 3:
            msg = M.MAVLink_command_long_message(ts, tc, command, rng.randrange(256), *params)
        else:
            msg = M.MAVLink_command_int_message(ts, tc, rng.randrange(256), command, 0, 0, *params[:4],
                                                rng.randrange(-(2**31), 2**31), rng.randrange(-(2**31), 2**31),
                                                params[6])
    elif k == 5:
        msg = M.MAVLink_set_mode_message(ts, rng.randrange(256), rng.getrandbits(32))
    elif k == 6:
        name = (rng.choice(PARAM_NAMES).encode() if rng.random() < 0.5
                else bytes(rng.randrange(1, 256) for _ in range(rng.randrange(1, 17))))
        j = rng.randrange(3)
        if j == 0:
            msg = M.MAVLink_param_set_message(ts, tc, name, val(), rng.randrange(256))
        elif j == 1:
            msg = M.MAVLink_param_request_read_message(ts, tc, name, rng.choice((-1, 0, 5, 32767, -32768)))
        else:
            msg = M.MAVLink_param_request_list_message(ts, tc)
    else:
        msg = M.MAVLink_timesync_message(rng.choice((0, rng.randrange(2**62))), rng.randrange(-(2**62), 2**62))
        wrong = False  # TIMESYNC has no target in this dialect's v1 fields
    return msg, wrong


def vehicle_corpus(seed: int, n: int, *, vehicle: tuple[int, int] = (1, 1), sender: tuple[int, int] = (255, 190),
                   frames_p: float = 0.5, avoid: frozenset[str] = frozenset()) -> Iterator[FuzzInput]:
    """Datagrams for a vehicle: half hostile-valued well-formed frames (``expect`` = "wrong_target" when addressed
    to another system), the rest truncated, bit-flipped and random bytes."""
    rng = random.Random(seed)
    packer = Packer()
    for _ in range(n):
        msg, wrong = vehicle_message(rng, vehicle, avoid=avoid)
        frame = packer.pack(msg, *sender, rng)
        r = rng.random()
        if r < frames_p:
            yield FuzzInput("hostile", frame, "wrong_target" if wrong else None)
        elif r < frames_p + 0.2:
            yield FuzzInput("truncated", truncate(frame, rng), None)
        elif r < frames_p + 0.35:
            yield FuzzInput("bitflip", bitflip(frame, rng), None)
        else:
            yield FuzzInput("random", random_bytes(rng), None)
