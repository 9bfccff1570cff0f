"""What the vehicle link hands out and counts: errors, telemetry records, counters, the snapshot, command and
parameter results (``offboard.mavlink_link`` and its parts, ``offboard.link_*``).

Plain data and pure functions, no I/O: split from the link so each of its parts can be read by name.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields
from operator import attrgetter

from interfaces.mavlink import mavlink
from interfaces.records import one_call_init

# --------------------------------------------------------------------------------------------------- errors


class LinkError(RuntimeError):
    """Any failure of the vehicle link; the message names what was wrong."""


class NotConnectedError(LinkError):
    """No vehicle address yet (``udpin:`` before the first vehicle frame) or the link is closed."""


class CommandError(LinkError):
    """A command the caller required to succeed did not (see ``CommandResult.raise_for_result``)."""


class ParamError(LinkError):
    """A parameter could not be read or set."""


class VehicleConfigError(LinkError):
    """The vehicle is configured in a way the offboard runtime cannot fly (hover thrust, GUID_OPTIONS, ...)."""


class SetpointError(LinkError, ValueError):
    """A setpoint that must not reach the wire (non-finite, thrust out of [0, 1], THROTTLE_IGNORE)."""


# --------------------------------------------------------------------------------------------------- records


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class Attitude:
    """Newest ATTITUDE [rad, rad/s] with its local receive time ``t_rx`` [s, link clock].

    ``lk_pose_seq`` is the lockstep NAMED_VALUE_INT value that arrived before this ATTITUDE (``None`` if none did);
    ``lk_pose_seq_time_boot_ms`` is that message's own time stamp (equal to ``time_boot_ms`` when in step).
    """

    time_boot_ms: int
    roll: float
    pitch: float
    yaw: float
    rollspeed: float
    pitchspeed: float
    yawspeed: float
    t_rx: float
    lk_pose_seq: int | None = None
    lk_pose_seq_time_boot_ms: int | None = None


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class AttitudeQuaternion:
    """Newest ATTITUDE_QUATERNION: ``q_frd_ned`` (w, x, y, z), body rates [rad/s]."""

    time_boot_ms: int
    q_frd_ned: tuple[float, float, float, float]
    rollspeed: float
    pitchspeed: float
    yawspeed: float
    t_rx: float


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class LocalPosition:
    """Newest LOCAL_POSITION_NED [m, m/s]."""

    time_boot_ms: int
    position_ned: tuple[float, float, float]
    velocity_ned: tuple[float, float, float]
    t_rx: float


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str
    t_rx: float


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class HeartbeatRecord:
    autopilot: int
    vehicle_type: int
    base_mode: int
    custom_mode: int
    system_status: int
    flavour: str
    mode: str
    in_offboard: bool
    armed: bool
    t_rx: float


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class ExtendedStateRecord:
    landed_state: int
    vtol_state: int
    t_rx: float


@dataclass(frozen=True)
class LinkCounters:
    """Monotonic counters since the link opened. (No ``slots``: ``MutableCounters.freeze`` fills one in a single
    ``__dict__`` assignment.)"""

    rx_bytes: int = 0
    rx_messages: int = 0  # accepted frames from the target system/component
    bad_crc: int = 0
    parse_errors: int = 0  # junk bytes, bad lengths, truncated datagrams, undecodable frames
    unknown_messages: int = 0  # ids the dialect does not know
    signature_rejected: int = 0  # unsigned (when required) or badly signed frames dropped
    signed_accepted: int = 0
    other_system: int = 0  # frames from any other system id, dropped
    other_component: int = 0  # frames from another component of the target system, dropped
    ignored_heartbeats: int = 0  # subset of the two above that were HEARTBEATs
    invalid_values: int = 0  # target telemetry with NaN/inf or out-of-range values (or a non-unit quaternion), dropped
    wrong_target: int = 0  # target COMMAND_ACK / TIMESYNC requests addressed to another system or component, ignored
    signature_old_timestamp: int = 0  # subset of signature_rejected: correctly signed but too old (replay)
    handler_errors: int = 0
    tx_messages: int = 0
    tx_errors: int = 0
    tx_no_peer: int = 0
    heartbeats_sent: int = 0
    setpoints_sent: int = 0
    setpoints_rejected: int = 0
    commands_sent: int = 0  # COMMAND_LONG transmissions, retries included
    command_retries: int = 0
    param_requests: int = 0
    timesync_answered: int = 0
    timesync_responses: int = 0
    statustext_callback_errors: int = 0


class MutableCounters:
    __slots__ = tuple(f.name for f in fields(LinkCounters))

    def __init__(self) -> None:
        for name in self.__slots__:
            setattr(self, name, 0)

    def freeze(self) -> LinkCounters:
        """The counters now, frozen (``frozen_counters(self.values())``)."""
        return frozen_counters(_read_counters(self))

    def values(self) -> tuple[int, ...]:
        """The counters now, in field order: one call reads them all."""
        return _read_counters(self)


_read_counters = attrgetter(*MutableCounters.__slots__)


def frozen_counters(values: tuple[int, ...]) -> LinkCounters:
    """The ``LinkCounters`` of ``values`` (``MutableCounters.values``). A frozen dataclass's ``__init__`` sets each
    of its fields with ``object.__setattr__``, one C call each (~0.1-0.2 ms on a loaded machine): this sets the
    instance's ``__dict__`` in one (``LinkCounters`` has no ``__post_init__``; every field is given, so the result
    equals ``LinkCounters(**values)``)."""
    frozen = object.__new__(LinkCounters)
    object.__setattr__(frozen, "__dict__", dict(zip(MutableCounters.__slots__, values, strict=True)))
    return frozen


@dataclass(frozen=True)
class LinkSnapshot:
    """Everything the loop reads from the vehicle, at time ``t`` [s, link clock]. Ages are ``t - t_rx``. (No
    ``slots``: the link builds one a tick with ``link_snapshot``.)"""

    t: float
    connected: bool  # a target heartbeat arrived within heartbeat_timeout_s
    heartbeat_age_s: float | None
    flavour: str  # "px4" | "ardupilot" | "unknown" (override or detected)
    autopilot: int | None
    vehicle_type: int | None
    base_mode: int | None
    custom_mode: int | None
    system_status: int | None
    armed: bool
    mode: str
    in_offboard: bool  # PX4 OFFBOARD / ArduPilot GUIDED_NOGPS
    landed_state: int | None  # MAV_LANDED_STATE
    landed_state_name: str | None
    attitude: Attitude | None
    attitude_age_s: float | None
    attitude_q: AttitudeQuaternion | None
    attitude_q_age_s: float | None
    local_position: LocalPosition | None
    local_position_age_s: float | None
    statustexts: tuple[StatusText, ...]
    lk_pose_seq: int | None
    timesync_rtt_s: float | None
    timesync_offset_ns: int | None  # vehicle clock - our wire clock, from our own TIMESYNC requests
    counters: LinkCounters

    def __getattr__(self, name: str):
        # Reached only for a name the instance's __dict__ lacks: the counters of a snapshot from link_snapshot,
        # frozen from the values it read at the snapshot on first use. The loop takes a snapshot a tick and never
        # reads its counters; freezing 31 of them every tick was ~3 % of a tick's compute.
        d = self.__dict__
        if name == "counters" and _COUNTER_VALUES in d:
            counters = d["counters"] = frozen_counters(d[_COUNTER_VALUES])  # two threads: two equal records
            return counters
        raise AttributeError(f"'LinkSnapshot' object has no attribute {name!r}")


_SNAPSHOT_FIELDS = frozenset(f.name for f in fields(LinkSnapshot)) - {"counters"}
_COUNTER_VALUES = "_counter_values"


def link_snapshot(values: dict, counter_values: tuple[int, ...]) -> LinkSnapshot:
    """The ``LinkSnapshot`` of ``values`` (every field but ``counters`` by name; the dict becomes the snapshot's
    own) and the link's ``counter_values`` at the snapshot (``MutableCounters.values``; ``counters`` is frozen from
    them when first read).

    The link takes one snapshot a loop tick, and a frozen dataclass's ``__init__`` sets each of its 25 fields with
    ``object.__setattr__``, one C call each (~0.1 ms a tick on a loaded machine); this sets the instance's
    ``__dict__`` in one. ``TypeError`` unless the names are exactly the fields (none has a default)."""
    if values.keys() != _SNAPSHOT_FIELDS:
        raise TypeError(f"LinkSnapshot fields differ: {sorted(values.keys() ^ _SNAPSHOT_FIELDS)}")
    values[_COUNTER_VALUES] = counter_values
    snap = object.__new__(LinkSnapshot)
    object.__setattr__(snap, "__dict__", values)
    return snap


class AckResult(enum.Enum):
    """COMMAND_ACK result (MAV_RESULT values) plus the link's own outcomes (negative)."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5  # returned only if the final ACK never came
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8
    UNSUPPORTED_MAV_FRAME = 9
    TIMEOUT = -1  # no ACK after every attempt
    UNKNOWN = -2  # a result code this dialect does not know

    @classmethod
    def from_mav(cls, value: int) -> AckResult:
        try:
            return cls(int(value))
        except ValueError:
            return cls.UNKNOWN


@dataclass(frozen=True, slots=True)
class CommandResult:
    command: int
    result: AckResult
    attempts: int  # transmissions (1 + retries used)
    elapsed_s: float
    mav_result: int | None = None  # raw COMMAND_ACK.result
    progress: int | None = None
    result_param2: int | None = None

    @property
    def ok(self) -> bool:
        return self.result is AckResult.ACCEPTED

    def raise_for_result(self) -> CommandResult:
        if not self.ok:
            raise CommandError(
                f"command {command_name(self.command)} ({self.command}): {self.result.name} "
                f"after {self.attempts} attempt(s), {self.elapsed_s:.3f} s"
            )
        return self


@dataclass(frozen=True, slots=True)
class ParamValue:
    name: str
    value: float | int  # int for integer MAV_PARAM_TYPEs
    param_type: int
    index: int
    count: int


@dataclass(frozen=True, slots=True)
class GuidedOptionsCheck:
    ok: bool
    value: int | None
    message: str


@dataclass(frozen=True, slots=True)
class RawParam:
    name: str
    raw: bytes
    param_type: int
    index: int
    count: int


def command_name(command: int) -> str:
    entry = mavlink.enums.get("MAV_CMD", {}).get(command)
    return entry.name if entry is not None else f"MAV_CMD({command})"
