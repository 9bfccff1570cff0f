"""What the vehicle link hands out and counts: errors, telemetry records, counters, the snapshot, command and
parameter results (``offboard.mavlink_link`` and its parts, ``offboard.link_*``).

Plain data and pure functions, no I/O: split from the link so each of its parts can be read by name.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields

from interfaces.mavlink import mavlink
from interfaces.records import from_fields, one_call_init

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


_COUNTER_NAMES = tuple(f.name for f in fields(LinkCounters))


class MutableCounters:
    """The live counters (``LinkCounters``' fields, incremented by the link's parts).

    No ``__slots__``: each link snapshot (each loop tick) freezes them, and copying the instance's ``__dict__`` is
    one C call where reading 31 slots was 31 (with ``object.__setattr__`` per field, ~0.1-0.2 ms a tick on a loaded
    machine; reading the slots alone was still ~1.5 % of a tick). The copy becomes the frozen ``LinkCounters``'
    own ``__dict__`` (no ``__post_init__``; every field is given, so the result equals ``LinkCounters(**values)``).
    What the slots caught, a misspelt counter, ``freeze`` catches instead: an unknown name raises there."""

    def __init__(self) -> None:
        for name in _COUNTER_NAMES:
            setattr(self, name, 0)

    def freeze(self) -> LinkCounters:
        """The counters now, frozen."""
        values = self.__dict__.copy()
        if len(values) != len(_COUNTER_NAMES):
            raise AttributeError(f"unknown link counters: {sorted(values.keys() - set(_COUNTER_NAMES))}")
        return from_fields(LinkCounters, values)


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


_SNAPSHOT_FIELDS = frozenset(f.name for f in fields(LinkSnapshot))


def link_snapshot(values: dict) -> LinkSnapshot:
    """The ``LinkSnapshot`` of ``values`` (every field by name; the dict becomes the snapshot's own).

    The link takes one snapshot a loop tick, and a frozen dataclass's ``__init__`` sets each of its 25 fields with
    ``object.__setattr__``, one C call each (~0.1 ms a tick on a loaded machine); this sets the instance's
    ``__dict__`` in one. ``TypeError`` unless the names are exactly the fields (none has a default)."""
    if values.keys() != _SNAPSHOT_FIELDS:
        raise TypeError(f"LinkSnapshot fields differ: {sorted(values.keys() ^ _SNAPSHOT_FIELDS)}")
    return from_fields(LinkSnapshot, values)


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
