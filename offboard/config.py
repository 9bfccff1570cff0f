"""Configuration of an offboard run: frozen dataclasses, loaded from TOML and merged over the defaults.

``load_config(path)`` reads a TOML file; ``config_from_dict(data)`` does the same for a parsed table (the CLI merges
its flags with ``dataclasses.replace``). Every key is optional; an unknown key or a bad value raises ``ValueError``
naming the full key, e.g. ``failsafe.mocap_timeout_s must be a finite number > 0, got -1``. Units are in the names
(``_s``, ``_deg``, ``_m``, ``_hz``); angles are degrees in the file and radians in code (``psi_line``,
``attitude.tilt_max``). Example::

    rate_hz = 250
    controller = "hsc"
    params = "sim"
    body = "pvtol"
    psi_line_deg = 0.0

    [mavlink]
    connstr = "udpin:0.0.0.0:14540"

    [failsafe]
    mocap_timeout_s = 0.2
    [failsafe.geofence]
    x_min_m = -3.0

    [mission]
    kind = "setpoints"
    setpoints = [[0, 2, 1], [20, 4, 1], [40, 5, 1]]
    duration_s = 60

Sections and the module that owns each concept: ``estimator`` (``offboard.estimator.EstimatorConfig``),
``attitude`` (the torque -> attitude conversion and tilt limit), ``thrust`` (``offboard.thrust``), ``lateral``
(``offboard.longitudinal.LateralGains``), ``failsafe`` (``offboard.failsafe.FailsafeConfig``), ``mission``
(``offboard.missions.MissionConfig``), ``sequence`` (``offboard.flight_state.FsmConfig``), ``landing``
(``offboard.landing.LandingConfig``), ``assist`` (``offboard.assist.AssistConfig``: what makes the paper's laws
fly a real quad; ``enabled = false`` is a paper-exact run), ``log``
(``offboard.flight_log``), ``mavlink`` and ``zenoh`` (the links), ``loop`` (``offboard.trigger.LoopConfig``: what
starts a real-time tick).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from interfaces.pose_wire import pose_key
from offboard.assist import AssistConfig
from offboard.estimator import EstimatorConfig
from offboard.failsafe import FailsafeConfig
from offboard.flight_state import FsmConfig
from offboard.landing import LandingConfig
from offboard.longitudinal import LateralGains
from offboard.missions import MissionConfig
from offboard.trigger import LoopConfig

FLAVOURS = ("auto", "px4", "ardupilot")
POSE_FORMATS = ("native", "ros2")
TORQUE_SETPOINTS = ("auto", "rates", "attitude", "attitude_rates")
ANGLE_BOOST = ("auto", "on", "off")


def _number(name: str, v, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> None:
    ok = not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        bounds = []
        if lo is not None:
            bounds.append(f"{'>' if lo_open else '>='} {lo}")
        if hi is not None:
            bounds.append(f"<= {hi}")
        raise ValueError(f"{name} must be a finite number{' ' + ' and '.join(bounds) if bounds else ''}, got {v!r}")


def _integer(name: str, v, lo: int, hi: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")


@dataclass(frozen=True, slots=True)
class MavlinkConfig:
    """Vehicle link. ``connstr``: pymavlink connection string. Our ids: ``system_id`` 1, ``component_id`` 191
    (onboard computer, DESIGN.md); the vehicle's: ``target_system`` 1, ``target_component`` 1. ``flavour``:
    ``"auto"`` (from the heartbeat), ``"px4"`` or ``"ardupilot"``. ``command_timeout_s`` / ``command_retries``:
    COMMAND_LONG retries. ``forward_mocap``: send the pose as VISION_POSITION_ESTIMATE / ODOMETRY at
    ``forward_mocap_rate_hz``. ``signing_key_file``: MAVLink 2 signing key ("" = no signing);
    ``require_signing``: drop unsigned messages. ``attitude_min_rate_hz``: the loop asks for ATTITUDE at its own
    rate and does not arm until it arrives at least this fast (``offboard.stream_requests``)."""

    connstr: str = "udpin:0.0.0.0:14540"
    system_id: int = 1
    component_id: int = 191
    target_system: int = 1
    target_component: int = 1
    flavour: str = "auto"
    command_timeout_s: float = 0.5
    command_retries: int = 3
    forward_mocap: bool = False
    forward_mocap_rate_hz: float = 30.0
    signing_key_file: str = ""
    require_signing: bool = False
    attitude_min_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        if not isinstance(self.connstr, str) or not self.connstr:
            raise ValueError(f"connstr must be a non-empty string, got {self.connstr!r}")
        for name in ("system_id", "component_id", "target_system", "target_component"):
            _integer(name, getattr(self, name), 1, 255)
        if self.flavour not in FLAVOURS:
            raise ValueError(f"flavour must be one of {FLAVOURS}, got {self.flavour!r}")
        _number("command_timeout_s", self.command_timeout_s, lo=0, lo_open=True)
        _integer("command_retries", self.command_retries, 0, 100)
        _number("forward_mocap_rate_hz", self.forward_mocap_rate_hz, lo=0, hi=200, lo_open=True)
        _number("attitude_min_rate_hz", self.attitude_min_rate_hz, lo=1, hi=2000)
        if self.require_signing and not self.signing_key_file:
            raise ValueError("require_signing needs signing_key_file")


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    """Mocap input. ``connect`` / ``listen``: Zenoh endpoints (e.g. ``"tcp/127.0.0.1:7447"``); ``pose_format``:
    ``"native"`` (DESIGN.md v1 payload) or ``"ros2"`` (``geometry_msgs/msg/PoseStamped`` CDR); ``ros2_key``: the
    key expression of the ROS 2 topic (bridge naming), required for ``"ros2"``."""

    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    pose_format: str = "native"
    ros2_key: str = ""

    def __post_init__(self) -> None:
        for name in ("connect", "listen"):
            eps = getattr(self, name)
            if not all(isinstance(e, str) and "/" in e for e in eps):
                raise ValueError(f"{name} must list endpoints like 'tcp/127.0.0.1:7447', got {eps!r}")
        if self.pose_format not in POSE_FORMATS:
            raise ValueError(f"pose_format must be one of {POSE_FORMATS}, got {self.pose_format!r}")
        if self.pose_format == "ros2" and not self.ros2_key:
            raise ValueError("ros2_key must name the ROS 2 pose key expression when pose_format = 'ros2'")


@dataclass(frozen=True, slots=True)
class AttitudeConfig:
    """Torque -> attitude conversion (``offboard.attitude_interface``) and the setpoint tilt limit.

    ``tilt_max_deg``: setpoint tilt limit (pitch, and pitch+roll combined). ``pitch_rate_max_deg_s``: optional
    limit of the integrated reference rate (absent = none). ``torque_setpoint``: how a torque law (LB, NLB, NS)
    reaches the autopilot: ``"auto"`` (default: ``"rates"`` on PX4, ``"attitude_rates"`` on ArduPilot, see
    ``offboard.command_pipeline``), ``"rates"`` (body rates + thrust, type_mask 128: the integrated pitch rate goes
    to the autopilot's fast rate loop), ``"attitude"`` (attitude + thrust, type_mask 7: the integrated pitch goes
    through its slower attitude loop) or ``"attitude_rates"`` (attitude with the rates as feed-forward, type_mask 0:
    ArduPilot only). ``rate_lead_s``: rates mode only, adds ``(u2/J) * rate_lead_s`` to the pitch
    rate setpoint so a P rate loop of gain ``1/rate_lead_s`` produces the commanded angular acceleration at once (0 =
    off). ``attitude_gain_per_s``: rates mode only, the P gain [1/s] that turns roll/yaw errors into rate
    setpoints (the lateral and heading hold)."""

    tilt_max_deg: float = 35.0
    pitch_rate_max_deg_s: float | None = None
    torque_setpoint: str = "auto"
    rate_lead_s: float = 0.0
    attitude_gain_per_s: float = 6.5

    def __post_init__(self) -> None:
        _number("tilt_max_deg", self.tilt_max_deg, lo=0, hi=80, lo_open=True)
        if self.torque_setpoint not in TORQUE_SETPOINTS:
            raise ValueError(f"torque_setpoint must be one of {TORQUE_SETPOINTS}, got {self.torque_setpoint!r}")
        _number("rate_lead_s", self.rate_lead_s, lo=0, hi=1)
        _number("attitude_gain_per_s", self.attitude_gain_per_s, lo=0, lo_open=True)
        if self.pitch_rate_max_deg_s is not None:
            _number("pitch_rate_max_deg_s", self.pitch_rate_max_deg_s, lo=0, lo_open=True)

    @property
    def tilt_max(self) -> float:
        return math.radians(self.tilt_max_deg)

    @property
    def pitch_rate_max(self) -> float | None:
        return None if self.pitch_rate_max_deg_s is None else math.radians(self.pitch_rate_max_deg_s)


@dataclass(frozen=True, slots=True)
class ThrustConfig:
    """``offboard.thrust``: ``hover_thrust`` in (0, 1) overrides the vehicle's MPC_THR_HOVER / MOT_THST_HOVER
    (absent = read it from the vehicle); ``thrust_min`` / ``thrust_max`` clamp; ``roll_compensation``: send
    ``u1 / cos(roll)`` so the lateral regulator's roll does not cost longitudinal force; ``estimate_hover``: learn
    the hover thrust in flight (``offboard.hover_thrust``, time constant ``hover_estimate_tau_s``), starting from
    the vehicle's or the configured value (off by default here; ``[assist] enabled`` turns it on, as ``pvtol fly``
    does by default). ``angle_boost``: whether the autopilot divides the thrust by the cosine of the tilt, which
    the loop then undoes: ``"auto"`` (ArduPilot: its ``ATC_ANGLE_BOOST``, default on; PX4: off), ``"on"``,
    ``"off"``."""

    hover_thrust: float | None = None
    thrust_min: float = 0.0
    thrust_max: float = 1.0
    roll_compensation: bool = True
    estimate_hover: bool = False
    hover_estimate_tau_s: float = 2.0
    angle_boost: str = "auto"

    def __post_init__(self) -> None:
        if self.hover_thrust is not None:
            _number("hover_thrust", self.hover_thrust, lo=0, hi=1, lo_open=True)
            if self.hover_thrust >= 1.0:
                raise ValueError(f"hover_thrust must be < 1, got {self.hover_thrust!r}")
        _number("thrust_min", self.thrust_min, lo=0, hi=1)
        _number("thrust_max", self.thrust_max, lo=0, hi=1)
        if not self.thrust_min < self.thrust_max:
            raise ValueError(f"thrust_min must be < thrust_max, got {self.thrust_min} >= {self.thrust_max}")
        if self.hover_thrust is not None and not self.thrust_min < self.hover_thrust < self.thrust_max:
            raise ValueError(f"hover_thrust must lie between thrust_min and thrust_max, got {self.hover_thrust}")
        if not isinstance(self.roll_compensation, bool):
            raise ValueError(f"roll_compensation must be a bool, got {self.roll_compensation!r}")
        if not isinstance(self.estimate_hover, bool):
            raise ValueError(f"estimate_hover must be a bool, got {self.estimate_hover!r}")
        _number("hover_estimate_tau_s", self.hover_estimate_tau_s, lo=0.1, hi=100)
        if self.angle_boost not in ANGLE_BOOST:
            raise ValueError(f"angle_boost must be one of {ANGLE_BOOST}, got {self.angle_boost!r}")


@dataclass(frozen=True, slots=True)
class LogConfig:
    """Flight log (``offboard.flight_log``). ``path``: MCAP file ("" = ``flight-<UTC time>.mcap`` in the current
    directory); ``queue_size``: bounded queue between the loop and the writer thread (full = drop and count);
    ``flush_interval_s``: longest time data waits before it is handed to the OS (what a crash can lose);
    ``log_poses``: also log every received pose on ``/mocap/<body>/pose``; ``min_free_mb``: refuse to start (before
    anything is armed) when the log's file system has less free space [MiB] (a 10-minute 250 Hz flight logs ~20 MiB)."""

    path: str = ""
    queue_size: int = 8192
    flush_interval_s: float = 0.05
    log_poses: bool = True
    min_free_mb: float = 16.0

    def __post_init__(self) -> None:
        _integer("queue_size", self.queue_size, 16, 10_000_000)
        _number("flush_interval_s", self.flush_interval_s, lo=0, hi=0.2, lo_open=True)
        _number("min_free_mb", self.min_free_mb, lo=0, hi=1e9)


@dataclass(frozen=True, slots=True)
class OffboardConfig:
    """One offboard run. Top level: ``rate_hz`` (loop rate, 250), ``dt_min_s`` / ``dt_max_s`` (the measured
    ``dt`` is clamped to them), ``controller`` (``controllers.registry`` name) and ``params`` (its preset),
    ``lockstep`` (drive the loop by the vehicle's sim clock), ``lockstep_resend_s`` (lockstep: re-send the last
    answer after this much wall time with the vehicle's clock standing still, i.e. the answer was probably lost),
    ``lockstep_pose_timeout_s`` (lockstep: how long a tick waits for the pose the vehicle announced before it goes
    on without it; keep it below the vehicle's ``lockstep.timeout_s``), ``body`` (mocap body name),
    ``psi_line_deg`` (flight line heading, 0 = north)."""

    rate_hz: float = 250.0
    dt_min_s: float = 0.0001
    dt_max_s: float = 0.02
    controller: str = "hsc"
    params: str = "sim"
    lockstep: bool = False
    lockstep_resend_s: float = 0.15
    lockstep_pose_timeout_s: float = 0.5
    body: str = "pvtol"
    psi_line_deg: float = 0.0
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)
    thrust: ThrustConfig = field(default_factory=ThrustConfig)
    lateral: LateralGains = field(default_factory=LateralGains)
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    sequence: FsmConfig = field(default_factory=FsmConfig)
    landing: LandingConfig = field(default_factory=LandingConfig)
    assist: AssistConfig = field(default_factory=AssistConfig)
    log: LogConfig = field(default_factory=LogConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)

    def __post_init__(self) -> None:
        _number("rate_hz", self.rate_hz, lo=1, hi=2000)
        _number("dt_min_s", self.dt_min_s, lo=0, lo_open=True)
        _number("dt_max_s", self.dt_max_s, lo=0, lo_open=True)
        if not self.dt_min_s < 1.0 / self.rate_hz < self.dt_max_s:
            raise ValueError(f"dt_min_s < 1/rate_hz < dt_max_s must hold, got {self.dt_min_s}, "
                             f"{1.0 / self.rate_hz}, {self.dt_max_s}")
        from controllers.registry import get  # late: keeps importing this module cheap

        try:
            law = get(self.controller)
        except ValueError as exc:
            raise ValueError(f"controller: {exc}") from None
        if self.params not in law.presets:
            raise ValueError(f"params must be a preset of {self.controller!r} {law.presets}, got {self.params!r}")
        if not isinstance(self.lockstep, bool):
            raise ValueError(f"lockstep must be a bool, got {self.lockstep!r}")
        _number("lockstep_resend_s", self.lockstep_resend_s, lo=0.005, hi=5.0)
        _number("lockstep_pose_timeout_s", self.lockstep_pose_timeout_s, lo=0.01, hi=30.0)
        try:
            pose_key(self.body)
        except ValueError as exc:
            raise ValueError(f"body: {exc}") from None
        _number("psi_line_deg", self.psi_line_deg, lo=-360, hi=360)
        if self.attitude.tilt_max_deg >= self.failsafe.tilt_limit_deg:
            raise ValueError(f"attitude.tilt_max_deg must be below failsafe.tilt_limit_deg, got "
                             f"{self.attitude.tilt_max_deg} >= {self.failsafe.tilt_limit_deg}")

    @property
    def psi_line(self) -> float:
        """Flight-line heading [rad]."""
        return math.radians(self.psi_line_deg)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def law_params(self):
        """The frozen parameters of ``controller`` / ``params`` (``controllers.registry``)."""
        from controllers.registry import get

        return get(self.controller).preset(self.params)


# ----------------------------------------------------------------------------------------------------- loading
def load_config(path: str | Path) -> OffboardConfig:
    """Read a TOML file over the defaults. ``ValueError`` names the file and the full key of any problem; a
    relative ``mission.file`` stays relative to the current directory (use ``missions.build_mission`` with
    ``base_dir=path.parent`` to resolve it next to the config)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read config ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    try:
        return config_from_dict(data)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def config_from_dict(data: Mapping) -> OffboardConfig:
    """Build an ``OffboardConfig`` from a parsed TOML table (missing keys keep their defaults)."""
    return _build(OffboardConfig, data, "")


def config_to_dict(cfg) -> dict:
    """JSON/TOML-ready nested dict of a config (``None`` values included), for the ``/pvtol/config`` log."""
    out = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = config_to_dict(v)
        elif isinstance(v, tuple):
            out[f.name] = [list(e) if isinstance(e, tuple) else e for e in v]
        else:
            out[f.name] = v
    return out


def _build(cls, data, prefix: str):
    if not isinstance(data, Mapping):
        where = prefix.rstrip(".") or "config"
        raise ValueError(f"{where} must be a table, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for key, value in data.items():
        full = prefix + str(key)
        if key not in fields:
            raise ValueError(f"unknown key {full!r} (valid keys{' in ' + prefix.rstrip('.') if prefix else ''}: "
                             f"{', '.join(fields)})")
        kwargs[key] = _convert(hints[key], value, full)
    try:
        return cls(**kwargs)
    except ValueError as exc:
        msg = str(exc)
        first = msg.split(" ", 1)[0].rstrip(":")
        if first in fields or first.split(".", 1)[0] in fields:  # the message starts with the (dotted) key
            raise ValueError(prefix + msg) from None
        raise ValueError(f"{prefix.rstrip('.') or 'config'}: {msg}") from None


def _convert(tp, value, key: str):
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _convert(inner[0], value, key)
        raise TypeError(f"unsupported config type {tp!r} for {key}")  # pragma: no cover
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key + ".")
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{key} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{key} must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{key} must be a number, got {value!r}")
        try:
            return float(value)
        except OverflowError:  # an integer beyond a double's range
            raise ValueError(f"{key} must be a number in the double range, got an integer of "
                             f"{len(str(abs(value)))} digits") from None
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{key} must be a string, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ValueError(f"{key} must be an array, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{key} must have {len(args)} elements, got {len(value)}")
        return tuple(_convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
    raise TypeError(f"unsupported config type {tp!r} for {key}")  # pragma: no cover
