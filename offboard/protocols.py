"""What the offboard loop needs of the three things it is handed: the vehicle link, the pose input and the ticker.

Static interfaces (``typing.Protocol``): ``offboard.mavlink_link.MavlinkLink`` is the link, whatever its transport
(UDP, stream, ``offboard.memory_transport``); ``offboard.mocap_input.MocapInput`` is the pose input, over a real Zenoh
session or ``interfaces.memory_channel.MemoryBus``; ``offboard.ticker.RealtimeTicker``,
``offboard.ticker.LockstepTicker`` and ``offboard.trigger.PoseTicker`` are the tickers. Unit tests hand the loop
and the tickers small fakes of just the part they use; nothing checks these at run time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from interfaces.pose_wire import PoseSample
    from offboard.link_types import Attitude, CommandResult, LinkSnapshot
    from offboard.message_rates import MessageRate
    from offboard.ticker import Tick


class LockstepLink(Protocol):
    """The part of the link the lockstep ticker uses."""

    def wait_attitude_after(self, time_boot_ms: int, timeout_s: float) -> Attitude | None: ...

    def snapshot(self) -> LinkSnapshot: ...


class VehicleLink(LockstepLink, Protocol):
    """The vehicle link as the loop, the vehicle preparation and the mocap forwarder use it."""

    @property
    def flavour(self) -> str: ...

    def message_rate(self, msg_id: int) -> MessageRate: ...

    def send_setpoint(self, sp, time_boot_ms: int | None = None) -> int: ...

    def send_message(self, msg) -> int: ...

    def command_long(self, command: int, params: Sequence[float] = (), **kw) -> CommandResult: ...

    def arm(self, force: bool = False, **kw) -> CommandResult: ...

    def disarm(self, force: bool = False, **kw) -> CommandResult: ...

    def set_offboard_mode(self, **kw) -> CommandResult: ...

    def land(self, *, fallback_nav_land: bool = True, **kw) -> CommandResult: ...

    def set_message_interval(self, msg_id: int, rate_hz: float | None, **kw) -> CommandResult: ...

    def read_param(self, name: str, **kw) -> float: ...

    def read_hover_thrust(self, **kw) -> float: ...

    def require_thrust_as_thrust(self, **kw) -> None: ...


class PoseInput(Protocol):
    """The newest pose of one body, and a wait for a given seq (the lockstep and pose-trigger tickers)."""

    def latest(self) -> tuple[PoseSample, int] | None:
        """The newest valid tracked sample and its receive time [ns], or ``None``."""
        ...

    def wait_for_seq(self, seq: int, timeout_s: float) -> bool: ...

    @property
    def last_seq(self) -> int: ...

    @property
    def rejects(self) -> dict[str, int]: ...


class Ticker(Protocol):
    """Where the loop's time comes from (``offboard.ticker``, ``offboard.trigger``)."""

    index: int
    overruns: int
    timeouts: int
    """Ticks that did not come (``next()`` returned ``None``): lockstep only, 0 for the real-time tickers."""

    def next(self) -> Tick | None: ...

    def set_resend(self, resend: Callable[[], None]) -> None:
        """What to call to re-send the last answer while the vehicle's sync does not come (lockstep); a real-time
        ticker never waits for the vehicle and ignores it."""
        ...

    def counters(self) -> dict[str, int]:
        """The ticker's own counters for ``FlightResult.counters`` (``offboard.loop_counters``)."""
        ...
