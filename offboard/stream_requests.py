"""The telemetry the loop needs from the autopilot: asked for until it arrives, checked before arming.

Why it is more than one request at start-up (issue 10, real ArduCopter SITL): with ``udpin:`` the link does not know
the vehicle's address until its first datagram, so an early request cannot even be sent; ArduCopter streams nothing
on a port whose SRn_* rates are 0 (the default) and puts EXTENDED_SYS_STATE in no stream group at all
(``libraries/GCS_MAVLink/GCS_Common.cpp``: only SET_MESSAGE_INTERVAL schedules it); a request can be lost like any
datagram; a serial link may carry less than was asked. So each required stream is re-requested with
MAV_CMD_SET_MESSAGE_INTERVAL every ``retry_s`` until it arrives at its minimum rate, and the loop does not arm until
every one does (``StreamRequests.problems`` names what is missing and the parameter that fixes it).

The streams (``required_streams``):

- ATTITUDE at the loop rate (at least ``attitude_min_rate_hz``): pitch and pitch rate for every law, the attitude
  failsafe; in lockstep it is the sync message.
- EXTENDED_SYS_STATE at 10 Hz (at least 1 Hz): the landed state that ends the landing and detects a crash.

In lockstep the vehicle's clock stands still while it waits for us, so wall-clock rates mean nothing, and the sync
itself is an ATTITUDE: the streams are requested at the first tick (inline, answered before the vehicle moves on) and
gate nothing, so that a datagram the vehicle sent before our socket was bound cannot shift the flight in time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from interfaces.mavlink import mavlink as M
from offboard import autopilot_flavour as af

RETRY_S = 1.0
"""Re-request a missing stream this often [s, loop clock]."""


@dataclass(frozen=True, slots=True)
class StreamSpec:
    """One stream: ``name`` (the MAVLink message), ``msg_id``, ``rate_hz`` asked for, ``min_rate_hz`` needed."""

    name: str
    msg_id: int
    rate_hz: float
    min_rate_hz: float


def required_streams(loop_rate_hz: float, attitude_min_rate_hz: float) -> tuple[StreamSpec, ...]:
    """What ``pvtol fly`` needs (module docstring)."""
    return (
        StreamSpec("ATTITUDE", M.MAVLINK_MSG_ID_ATTITUDE, float(loop_rate_hz),
                   min(float(attitude_min_rate_hz), float(loop_rate_hz))),
        StreamSpec("EXTENDED_SYS_STATE", M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0, 1.0),
    )


def fix_hint(flavour: str, spec: StreamSpec, rate_hz: float) -> str:
    """What to change when ``spec`` does not arrive (``rate_hz`` 0) or arrives too slowly."""
    if rate_hz > 0:
        return ("the link or the autopilot's scheduler carries less than asked: a serial link's baud rate, PX4's "
                "MAV_n_RATE, or lower rate_hz / mavlink.attitude_min_rate_hz")
    if flavour == af.ARDUPILOT:
        if spec.msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return ("ArduPilot puts EXTENDED_SYS_STATE in no SRn_ stream group: SET_MESSAGE_INTERVAL must reach it "
                    "(SERIALn_PROTOCOL = 2 on the port pvtol fly talks to)")
        return ("ArduPilot streams nothing on a port whose SRn_ rates are 0: SET_MESSAGE_INTERVAL must reach it "
                "(SERIALn_PROTOCOL = 2 on the port pvtol fly talks to), or set SRn_EXTRA1 for ATTITUDE")
    if flavour == af.PX4:
        return "check that the PX4 MAVLink instance on this port runs in onboard mode (MAV_n_MODE) and is not " \
               "rate-limited (MAV_n_RATE)"
    return "no heartbeat flavour yet: check the connection string and the target system/component ids"


class StreamRequests:
    """Bookkeeping of the requests for ``specs``; the loop calls ``update`` each tick before arming.

    ``submit(name, fn)`` runs ``fn`` as a command job (``offboard.command_runner``) and returns the job;
    ``request(spec)`` sends one SET_MESSAGE_INTERVAL and returns its ``CommandResult``; ``measure(spec)`` returns
    the stream's ``MessageRate`` as the link hears it.
    """

    def __init__(self, specs: tuple[StreamSpec, ...], *, lockstep: bool, retry_s: float = RETRY_S) -> None:
        self.specs = specs
        self.lockstep = lockstep
        self.retry_s = float(retry_s)
        self.requests = {s.name: 0 for s in specs}
        self.last_result: dict[str, str] = {}
        self._jobs: dict[str, object] = {}
        self._last_t: dict[str, float] = {}

    def _satisfied(self, spec: StreamSpec, rate) -> bool:
        if self.lockstep:
            return True
        return rate.rate_hz >= spec.min_rate_hz

    def update(self, t: float, connected: bool, measure: Callable, request: Callable, submit: Callable) -> None:
        """(Re-)request every stream that is not arriving at its minimum rate, at most every ``retry_s``, once the
        vehicle's address is known (``connected``)."""
        for spec in self.specs:
            job = self._jobs.get(spec.name)
            if job is not None:
                if not job.done:
                    continue
                self.last_result[spec.name] = _job_outcome(job)
                self._jobs.pop(spec.name)
            # Ask once for the rate we want even if the stream already comes (PX4 streams ATTITUDE at 100 Hz
            # unasked; the loop wants its own rate), then again only while it is missing or too slow.
            if not connected or (self.requests[spec.name] and self._satisfied(spec, measure(spec))):
                continue
            last = self._last_t.get(spec.name)
            if last is not None and t - last < self.retry_s:
                continue
            self._last_t[spec.name] = t
            self.requests[spec.name] += 1
            self._jobs[spec.name] = submit(f"stream {spec.name}", lambda s=spec: request(s))

    def problems(self, measure: Callable, flavour: str) -> list[str]:
        """One line per stream below its minimum rate: what arrives, what the requests got, how to fix it."""
        out = []
        for spec in self.specs:
            rate = measure(spec)
            if self._satisfied(spec, rate):
                continue
            asked = self.requests[spec.name]
            result = self.last_result.get(spec.name, "no answer yet" if asked else "not sent yet")
            got = f"{rate.rate_hz:.0f} Hz" if rate.count else "nothing"
            out.append(f"{spec.name} at >= {spec.min_rate_hz:g} Hz: got {got} (SET_MESSAGE_INTERVAL sent {asked}x, "
                       f"last {result}); {fix_hint(flavour, spec, rate.rate_hz if rate.count else 0.0)}")
        return out

    def ok(self, measure: Callable) -> bool:
        return all(self._satisfied(s, measure(s)) for s in self.specs)


def _job_outcome(job) -> str:
    if job.error is not None:
        return f"error: {job.error}"
    result = getattr(job.result, "result", None)
    return getattr(result, "name", str(job.result))
