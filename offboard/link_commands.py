"""The link's commands: COMMAND_LONG with its COMMAND_ACK mailbox, and the commands the loop sends by name.

The reader files each COMMAND_ACK of the target that is addressed to us or broadcast in a one-slot-per-command
mailbox (``on_ack``; one addressed to another system or component is counted in ``wrong_target``);
``command_long`` sends, waits on the mailbox for an ACK newer than its first send and re-sends on timeout. The
autopilot-specific parameters (mode numbers, force magic) come from ``offboard.autopilot_flavour``.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence

from interfaces.mavlink import mavlink
from offboard import autopilot_flavour as af
from offboard.link_telemetry import Telemetry
from offboard.link_types import AckResult, CommandResult, MutableCounters


class Commands:
    """``link.commands``. ``send`` is the link's ``send_message``; ``require_flavour`` raises ``LinkError`` while
    the autopilot is unknown; ``target`` / ``source``: (system, component)."""

    def __init__(self, send: Callable[[object], int], telemetry: Telemetry, counters: MutableCounters,
                 require_flavour: Callable[[], str], *, target: tuple[int, int], source: tuple[int, int]) -> None:
        self._send = send
        self._telemetry = telemetry
        self._c = counters
        self._require_flavour = require_flavour
        self._target_system, self._target_component = target
        self._sysid, self._compid = source
        self._lock = threading.Lock()
        self.acks: dict[int, tuple[int, object]] = {}
        """The newest ACK of each command id: (generation, COMMAND_ACK); one slot per id."""
        telemetry.route(mavlink.MAVLINK_MSG_ID_COMMAND_ACK, self.on_ack)

    def on_ack(self, msg, t_rx: float, gen: int) -> None:
        """Reader thread, under the telemetry lock."""
        tsys = getattr(msg, "target_system", 0)
        tcomp = getattr(msg, "target_component", 0)
        if (tsys in (0, self._sysid)) and (tcomp in (0, self._compid)):
            self.acks[int(msg.command)] = (gen, msg)
        else:
            self._c.wrong_target += 1

    def command_long(self, command: int, params: Sequence[float] = (), *, timeout_s: float = 0.5, retries: int = 3,
                     in_progress_timeout_s: float = 5.0) -> CommandResult:
        """COMMAND_LONG with COMMAND_ACK matching (by command id, from the target, addressed to us or broadcast).

        Up to ``1 + retries`` transmissions, ``timeout_s`` apart, ``confirmation`` incremented on each re-send. An
        IN_PROGRESS ACK stops re-sending and waits up to ``in_progress_timeout_s`` (refreshed by each further
        IN_PROGRESS) for the final ACK. Never raises for a negative result: see ``CommandResult.result`` (or call
        ``raise_for_result()``). Raises ``NotConnectedError`` when there is no vehicle address yet.
        """
        values = [float(v) for v in params]
        if len(values) > 7:
            raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(values)}")
        values += [0.0] * (7 - len(values))
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries!r}")
        command = int(command)
        with self._lock:
            t_start = time.monotonic()
            seen = self._telemetry.generation()  # only ACKs that arrive from now on count
            attempts = 0
            in_progress = None
            for confirmation in range(retries + 1):
                if attempts:
                    self._c.command_retries += 1
                self._send(mavlink.MAVLink_command_long_message(
                    self._target_system, self._target_component, command, confirmation & 0xFF, *values))
                self._c.commands_sent += 1
                attempts += 1
                deadline = time.monotonic() + timeout_s
                while True:
                    got = self._telemetry.wait_newer(self.acks, command, seen, deadline)
                    if got is None:
                        break
                    seen, ack = got
                    result = AckResult.from_mav(ack.result)
                    if result is AckResult.IN_PROGRESS:
                        in_progress = ack
                        deadline = time.monotonic() + in_progress_timeout_s
                        continue
                    return _result(command, result, attempts, t_start, ack)
                if in_progress is not None:
                    return _result(command, AckResult.IN_PROGRESS, attempts, t_start, in_progress)
            return CommandResult(command, AckResult.TIMEOUT, attempts, time.monotonic() - t_start)

    def arm(self, force: bool = False, **kw) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM(1); ``force`` skips the autopilot's checks (PX4 21196, ArduPilot 2989)."""
        magic = af.force_magic(self._require_flavour(), arm=True) if force else 0.0
        return self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, magic), **kw)

    def disarm(self, force: bool = False, **kw) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM(0); ``force`` (21196) disarms even in the air."""
        magic = af.force_magic(self._require_flavour(), arm=False) if force else 0.0
        return self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, magic), **kw)

    def set_offboard_mode(self, **kw) -> CommandResult:
        """MAV_CMD_DO_SET_MODE into PX4 OFFBOARD (1, 6, 0) or ArduPilot GUIDED_NOGPS (1, 20).

        PX4 only accepts it after >= 1 s of setpoints (DESIGN.md); stream first. ``wait_until(lambda s:
        s.in_offboard, ...)`` confirms it from the heartbeat.
        """
        return self.command_long(mavlink.MAV_CMD_DO_SET_MODE, af.offboard_mode_params(self._require_flavour()), **kw)

    def land(self, *, fallback_nav_land: bool = True, **kw) -> CommandResult:
        """Switch to the autopilot's own landing mode: DO_SET_MODE PX4 AUTO.LAND (1, 4, 6) / ArduPilot LAND (1, 9);
        if that is not accepted and ``fallback_nav_land``, MAV_CMD_NAV_LAND at the current position."""
        result = self.command_long(mavlink.MAV_CMD_DO_SET_MODE, af.land_mode_params(self._require_flavour()), **kw)
        if result.ok or not fallback_nav_land:
            return result
        nan = math.nan
        return self.command_long(mavlink.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, nan, nan, nan, nan), **kw)

    def set_mode_message(self, base_mode: int, custom_mode: int) -> None:
        """Legacy SET_MODE message (no reliable ACK; prefer DO_SET_MODE). For PX4 build ``custom_mode`` with
        ``autopilot_flavour.px4_custom_mode(main, sub)``."""
        self._send(mavlink.MAVLink_set_mode_message(self._target_system, int(base_mode), int(custom_mode)))

    def set_message_interval(self, msg_id: int, rate_hz: float | None, **kw) -> CommandResult:
        """MAV_CMD_SET_MESSAGE_INTERVAL: ``rate_hz`` > 0 sets 1e6/rate_hz us; 0 disables the stream (-1); None
        restores the autopilot's default (0)."""
        if rate_hz is None:
            interval = 0.0
        elif rate_hz == 0:
            interval = -1.0
        elif rate_hz > 0 and math.isfinite(rate_hz):
            interval = 1e6 / rate_hz
        else:
            raise ValueError(f"rate_hz must be > 0, 0 (disable) or None (default), got {rate_hz!r}")
        return self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), interval), **kw)

    def request_message(self, msg_id: int, **kw) -> CommandResult:
        """MAV_CMD_REQUEST_MESSAGE: ask for one instance of ``msg_id`` (it arrives through the reader)."""
        return self.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (float(msg_id),), **kw)


def _result(command: int, result: AckResult, attempts: int, t_start: float, ack) -> CommandResult:
    return CommandResult(command, result, attempts, time.monotonic() - t_start, int(ack.result), int(ack.progress),
                         int(ack.result_param2))
