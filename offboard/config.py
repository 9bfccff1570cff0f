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

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from interfaces.config_schema import check, dumps, from_table, load_file, setting, to_dict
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


@dataclass(frozen=True, slots=True)
class MavlinkConfig:
    """Vehicle link (``offboard.mavlink_link``). Our ids default to system 1, component 191 (onboard computer,
    DESIGN.md); the vehicle's to 1, 1."""

    connstr: str = "udpin:0.0.0.0:14540"
    """pymavlink connection string of the vehicle link."""
    system_id: int = setting(1, ge=1, le=255)
    """Our MAVLink system id."""
    component_id: int = setting(191, ge=1, le=255)
    """Our MAVLink component id (191: onboard computer)."""
    target_system: int = setting(1, ge=1, le=255)
    """The vehicle's system id."""
    target_component: int = setting(1, ge=1, le=255)
    """The vehicle's component id."""
    flavour: str = setting("auto", choices=FLAVOURS)
    """The autopilot: "auto" (from its heartbeat), "px4" or "ardupilot"."""
    command_timeout_s: float = setting(0.5, gt=0)
    """How long a COMMAND_LONG waits for its COMMAND_ACK before it is sent again."""
    command_retries: int = setting(3, ge=0, le=100)
    """How many times a COMMAND_LONG is sent again."""
    forward_mocap: bool = setting(False)
    """Send the pose to the autopilot as VISION_POSITION_ESTIMATE / ODOMETRY."""
    forward_mocap_rate_hz: float = setting(30.0, gt=0, le=200)
    """Rate of the forwarded pose."""
    signing_key_file: str | None = None
    """MAVLink 2 signing key file (absent = no signing; "" is read as absent)."""
    require_signing: bool = setting(False)
    """Drop unsigned messages (needs ``signing_key_file``)."""
    attitude_min_rate_hz: float = setting(50.0, ge=1, le=2000)
    """The loop asks for ATTITUDE at its own rate and does not arm until it arrives at least this fast
    (``offboard.stream_requests``)."""

    def __post_init__(self) -> None:
        if not isinstance(self.connstr, str) or not self.connstr:
            raise ValueError(f"connstr must be a non-empty string, got {self.connstr!r}")
        if self.signing_key_file == "":  # the old spelling of "no key file": one representation, None
            object.__setattr__(self, "signing_key_file", None)
        check(self)
        if self.require_signing and not self.signing_key_file:
            raise ValueError("require_signing needs signing_key_file")


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    """Mocap input (``offboard.mocap_input``)."""

    connect: tuple[str, ...] = ()
    """Zenoh endpoints to connect to (e.g. "tcp/127.0.0.1:7447")."""
    listen: tuple[str, ...] = ()
    """Zenoh endpoints to listen on."""
    pose_format: str = setting("native", choices=POSE_FORMATS)
    """"native" (the DESIGN.md v1 payload) or "ros2" (``geometry_msgs/msg/PoseStamped`` CDR)."""
    ros2_key: str = ""
    """The key expression of the ROS 2 topic (Zenoh bridge naming), required for "ros2"."""

    def __post_init__(self) -> None:
        for name in ("connect", "listen"):
            eps = getattr(self, name)
            if not all(isinstance(e, str) and "/" in e for e in eps):
                raise ValueError(f"{name} must list endpoints like 'tcp/127.0.0.1:7447', got {eps!r}")
        check(self)
        if self.pose_format == "ros2" and not self.ros2_key:
            raise ValueError("ros2_key must name the ROS 2 pose key expression when pose_format = 'ros2'")


@dataclass(frozen=True, slots=True)
class AttitudeConfig:
    """Torque -> attitude conversion (``offboard.attitude_interface``) and the setpoint tilt limit."""

    tilt_max_deg: float = setting(35.0, gt=0, le=80)
    """Setpoint tilt limit (pitch, and pitch+roll combined); below ``failsafe.tilt_limit_deg``."""
    pitch_rate_max_deg_s: float | None = setting(None, gt=0)
    """Limit of the integrated reference rate (absent = none)."""
    torque_setpoint: str = setting("auto", choices=TORQUE_SETPOINTS)
    """How a torque law (LB, NLB, NS) reaches the autopilot: "auto" ("rates" on PX4, "attitude_rates" on
    ArduPilot, see ``offboard.command_pipeline``), "rates" (body rates + thrust, type_mask 128: the integrated
    pitch rate goes to the autopilot's fast rate loop), "attitude" (attitude + thrust, type_mask 7: the integrated
    pitch goes through its slower attitude loop) or "attitude_rates" (attitude with the rates as feed-forward,
    type_mask 0: ArduPilot only)."""
    rate_lead_s: float = setting(0.0, ge=0, le=1)
    """Rates mode only: adds (u2/J) x rate_lead_s to the pitch rate setpoint so a P rate loop of gain
    1/rate_lead_s produces the commanded angular acceleration at once (0 = off)."""
    attitude_gain_per_s: float = setting(6.5, gt=0)
    """Rates mode only: the P gain that turns roll/yaw errors into rate setpoints (the lateral and heading
    hold)."""

    def __post_init__(self) -> None:
        check(self)

    @property
    def tilt_max(self) -> float:
        return math.radians(self.tilt_max_deg)

    @property
    def pitch_rate_max(self) -> float | None:
        return None if self.pitch_rate_max_deg_s is None else math.radians(self.pitch_rate_max_deg_s)


@dataclass(frozen=True, slots=True)
class ThrustConfig:
    """Force -> normalized thrust (``offboard.thrust``)."""

    hover_thrust: float | None = setting(None, gt=0, lt=1)
    """Overrides the vehicle's MPC_THR_HOVER / MOT_THST_HOVER (absent = read it from the vehicle); between
    ``thrust_min`` and ``thrust_max``."""
    thrust_min: float = setting(0.0, ge=0, le=1)
    """Lower clamp of the normalized thrust."""
    thrust_max: float = setting(1.0, ge=0, le=1)
    """Upper clamp of the normalized thrust."""
    roll_compensation: bool = setting(True)
    """Send u1 / cos(roll) so the lateral regulator's roll does not cost longitudinal force."""
    estimate_hover: bool = setting(False)
    """Learn the hover thrust in flight (``offboard.hover_thrust``), starting from the vehicle's or the configured
    value (off by default here; ``[assist] enabled`` turns it on, as ``pvtol fly`` does by default)."""
    hover_estimate_tau_s: float = setting(2.0, ge=0.1, le=100)
    """Time constant of the hover-thrust estimate."""
    angle_boost: str = setting("auto", choices=ANGLE_BOOST)
    """Whether the autopilot divides the thrust by the cosine of the tilt, which the loop then undoes: "auto"
    (ArduPilot: its ATC_ANGLE_BOOST, default on; PX4: off), "on", "off"."""

    def __post_init__(self) -> None:
        check(self)
        if not self.thrust_min < self.thrust_max:
            raise ValueError(f"thrust_min must be < thrust_max, got {self.thrust_min} >= {self.thrust_max}")
        if self.hover_thrust is not None and not self.thrust_min < self.hover_thrust < self.thrust_max:
            raise ValueError(f"hover_thrust must lie between thrust_min and thrust_max, got {self.hover_thrust}")


@dataclass(frozen=True, slots=True)
class LogConfig:
    """Flight log (``offboard.flight_log``)."""

    path: str = ""
    """MCAP file ("" = flight-<UTC time>.mcap in the current directory)."""
    queue_size: int = setting(8192, ge=16, le=10_000_000)
    """Bounded queue between the loop and the writer thread (full = drop and count)."""
    flush_interval_s: float = setting(0.05, gt=0, le=0.2)
    """Longest time data waits before it is handed to the OS (what a crash can lose)."""
    log_poses: bool = True
    """Also log every received pose on /mocap/<body>/pose."""
    min_free_mb: float = setting(16.0, ge=0, le=1e9)
    """Refuse to start (before anything is armed) when the log's file system has less free space (a 10-minute
    250 Hz flight logs ~20 MiB)."""

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True, slots=True)
class OffboardConfig:
    """One offboard run (``pvtol fly --config``): the loop, the law, and one table per concept below."""

    rate_hz: float = setting(250.0, ge=1, le=2000)
    """Loop rate."""
    dt_min_s: float = setting(0.0001, gt=0)
    """The measured dt is clamped to [dt_min_s, dt_max_s]; dt_min_s < 1/rate_hz < dt_max_s."""
    dt_max_s: float = setting(0.02, gt=0)
    """Upper clamp of the measured dt."""
    controller: str = "hsc"
    """Control law (a ``controllers.registry`` name: lb, nlb, ns, hsc)."""
    params: str = "sim"
    """The law's parameter preset (the paper's Table 1 "sim" or "exp")."""
    lockstep: bool = setting(False)
    """Drive the loop by the vehicle's sim clock."""
    lockstep_resend_s: float = setting(0.15, ge=0.005, le=5.0)
    """Lockstep: re-send the last answer after this much wall time with the vehicle's clock standing still (the
    answer was probably lost)."""
    lockstep_pose_timeout_s: float = setting(0.5, ge=0.01, le=30.0)
    """Lockstep: how long a tick waits for the pose the vehicle announced before it goes on without it; keep it
    below the vehicle's ``lockstep.timeout_s``."""
    body: str = "pvtol"
    """Mocap body name (the pose arrives on mocap/<body>/pose)."""
    psi_line_deg: float = setting(0.0, ge=-360, le=360)
    """Flight line heading (0 = north)."""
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
        check(self)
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
        try:
            pose_key(self.body)
        except ValueError as exc:
            raise ValueError(f"body: {exc}") from None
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
    return load_file(OffboardConfig, path)


def config_from_dict(data: Mapping) -> OffboardConfig:
    """Build an ``OffboardConfig`` from a parsed TOML table (missing keys keep their defaults)."""
    return from_table(OffboardConfig, data)


def config_to_dict(cfg) -> dict:
    """JSON/TOML-ready nested dict of a config (``None`` values included), for the ``/pvtol/config`` log."""
    return to_dict(cfg)


def config_to_toml(cfg) -> str:
    """The config as a TOML file that loads back to it (absent values left out)."""
    return dumps(to_dict(cfg, drop_none=True))
