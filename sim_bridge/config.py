"""Configuration of the simulated vehicle: frozen dataclasses, loaded from TOML (``tomllib``).

Every section is a frozen dataclass whose fields declare their ranges (``interfaces.config_schema.setting``),
checked on construction; the loader rejects unknown keys and wrong types, and every message names the key
(``physics.rate_hz must be a finite number >= 50 and <= 20000, got -3``). docs/reference/configuration.md lists
every key (generated). A TOML file mirrors the dataclasses (``docs/simulated-vehicle/index.md`` has a full
example)::

    autopilot = "ardupilot"          # or "px4"
    psi_line_deg = 0.0               # heading of the flight line (0 = north)

    [mavlink]  connstr = "udpout:127.0.0.1:14540", udp_local_port = 14580, tcp_port = 5760, system_id = 1
    [airframe] mass_kg = 1.0, inertia_kgm2 = 0.025, arm_m = 0.2, motor_tau_s = 0.03, hover_thrust = 0.5
    [params]   MOT_THST_HOVER = 0.45, GUID_OPTIONS = 8       # initial MAVLink parameter values
    [sim]      initial_state = [-2.0, 0.0, 1.0, 0.0, 0.0, 0.0], start_in_offboard = true

(one key per line in real TOML). Angles are radians inside, degrees at this edge where named ``_deg``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path

from interfaces.config_schema import check, dumps, from_table, load_file, setting, to_dict
from interfaces.pose_wire import pose_key
from interfaces.zenoh_session import DEFAULT_LISTEN
from sim_bridge.airframe_config import AIRFRAME_DEFAULTS, SIH_T_MAX_N, AirframeConfig
from sim_bridge.attitude_control import AttitudeControlParams
from sim_bridge.autopilot import EmulationParams
from sim_bridge.flavours import flavour_by_name
from sim_bridge.params import ParamTable
from sim_bridge.sensors import BatteryParams, SensorParams
from sim_bridge.vertical_control import VerticalControlParams

__all__ = [
    "VehicleConfig",
    "MavlinkConfig",
    "ZenohConfig",
    "MocapConfig",
    "PhysicsConfig",
    "LockstepConfig",
    "AirframeConfig",
    "TelemetryConfig",
    "SimConfig",
    "AIRFRAME_DEFAULTS",
    "SIH_T_MAX_N",
    "load_config",
    "config_from_dict",
    "config_from_mapping",
    "config_to_dict",
    "config_to_toml",
    "DEFAULT_CONNSTR",
    "DEFAULT_BODY",
]

DEFAULT_CONNSTR = "udpout:127.0.0.1:14540"
DEFAULT_BODY = "pvtol"
_DROPOUT_MODES = ("untracked", "silent", "frozen")
"""``sim_bridge.mocap_emulator.DROPOUT_MODES`` (not imported: it pulls in Zenoh)."""


@dataclass(frozen=True, slots=True)
class MavlinkConfig:
    """The vehicle's MAVLink side (``sim_bridge.mavlink_endpoint``)."""

    connstr: str = DEFAULT_CONNSTR
    """pymavlink connection string of the main link. ``udpout:HOST:PORT`` (default) sends to the offboard program
    and answers whoever talks to the vehicle's port."""
    udp_local_port: int = setting(14580, ge=0, le=65535)
    """Local UDP port a ``udpout`` main link binds (PX4 SITL's offboard-link port); 0 = any free port."""
    tcp_port: int | None = setting(None, ge=0, le=65535)
    """Also serve MAVLink on this TCP port (a ground station's ``tcp:HOST:PORT``); absent = no TCP server."""
    tcp_bind: str = "127.0.0.1"
    """Address of the TCP server ("0.0.0.0" for other machines)."""
    system_id: int = setting(1, ge=1, le=255)
    """The vehicle's MAVLink system id."""
    component_id: int = setting(1, ge=1, le=255)
    """The vehicle's MAVLink component id (1: the autopilot)."""
    peer_timeout_s: float = setting(10.0, gt=0)
    """A UDP peer that has not sent anything for this long stops receiving telemetry."""
    signing_key_file: str | None = None
    """MAVLink 2 signing key file (32 raw bytes or 64 hex characters; all zeros = no key). Outgoing frames are
    signed while a key is installed; a SETUP_SIGNING's key is saved here (as PX4 saves it to its storage). Absent,
    or a file that does not exist yet: no key until a SETUP_SIGNING installs one."""
    require_signing: bool = setting(False)
    """While a key is installed, drop unsigned, badly signed and replayed frames (counted), except the autopilot's
    own exceptions (RADIO_STATUS, ...); PX4 MAV_SIGN_CFG = 2. False: check and count, accept anyway (MAV_SIGN_CFG 0)."""

    def __post_init__(self) -> None:
        if not isinstance(self.connstr, str) or not self.connstr.strip():
            raise ValueError(f"connstr must be a pymavlink connection string, got {self.connstr!r}")
        if self.signing_key_file is not None and (not isinstance(self.signing_key_file, str)
                                                  or not self.signing_key_file.strip()):
            raise ValueError(f"signing_key_file must be a file path, got {self.signing_key_file!r}")
        if not isinstance(self.tcp_bind, str) or not self.tcp_bind:
            raise ValueError(f"tcp_bind must be an address, got {self.tcp_bind!r}")
        check(self)


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    """The Zenoh session the emulated mocap publishes on (``interfaces.zenoh_session``)."""

    listen: tuple[str, ...] = DEFAULT_LISTEN
    """Zenoh endpoints to listen on."""
    connect: tuple[str, ...] = ()
    """Zenoh endpoints to connect to."""
    config_file: str | None = None
    """A Zenoh json5 config (TLS, authentication, ...), loaded first; listen/connect override its endpoints."""

    def __post_init__(self) -> None:
        for name in ("listen", "connect"):
            value = getattr(self, name)
            if not isinstance(value, tuple) or not all(isinstance(e, str) and "/" in e for e in value):
                raise ValueError(f"{name} must be a list of endpoints like tcp/127.0.0.1:7447, got {value!r}")
        if self.config_file is not None and not isinstance(self.config_file, str):
            raise ValueError(f"config_file must be a path, got {self.config_file!r}")


@dataclass(frozen=True, slots=True)
class MocapConfig:
    """The emulated motion-capture system (``sim_bridge.mocap_emulator``)."""

    enabled: bool = setting(True)
    """Publish poses at all."""
    body: str = DEFAULT_BODY
    """Rigid-body name (poses on mocap/<body>/pose)."""
    rate_hz: float = setting(120.0, gt=0, le=10_000)
    """Frame rate in sim time."""
    latency_s: float = setting(0.0, ge=0, le=10)
    """Capture-to-publish delay."""
    position_noise_m: float = setting(0.0, ge=0)
    """Standard deviation of the position noise."""
    attitude_noise_rad: float = setting(0.0, ge=0, le=1)
    """Standard deviation of the attitude noise."""
    dropouts: tuple[tuple[float, float, str], ...] = ()
    """Tracking-loss episodes: (t_start_s, duration_s, "untracked" | "silent" | "frozen") in sim time. ``frozen``:
    a stuck rigid body, the last tracked pose published again with fresh timestamps and seq, tracked."""
    seed: int = setting(0, ge=-(2**63), le=2**63 - 1)
    """Seeds the noise and, in a stream of their own, the occlusion bursts."""
    occlusion_rate_hz: float = setting(0.0, ge=0, le=100)
    """Random occlusion bursts per second of sim time (mean; 0 = none): short tracking losses of a few frames."""
    occlusion_mean_s: float = setting(0.05, gt=0, le=10)
    """Mean length of a burst (exponential, capped at ``occlusion_max_s``)."""
    occlusion_max_s: float = setting(0.15, gt=0, le=10)
    """Longest burst."""
    occlusion_mode: str = setting("untracked", choices=_DROPOUT_MODES)
    """What a burst publishes: "untracked" | "silent" | "frozen" (as ``dropouts``)."""
    jumps: tuple[tuple[float, ...], ...] = ()
    """Pose jumps: (t_start_s, duration_s, dx_m, dz_m[, dpitch_deg[, dyaw_deg]]) in sim time: the published pose is
    offset by dx along the flight line, dz up, dpitch nose-up, dyaw about the vertical, for duration_s (a marker
    swap) or, with duration_s = 0, for good (a re-zeroed rigid body)."""
    transport: str = setting("zenoh", choices=("zenoh", "natnet", "qtm"))
    """"zenoh": native v1 poses on mocap/<body>/pose; "natnet": streamed as OptiTrack Motive does over UDP
    (sim_bridge/natnet_server.py), for ``pvtol mocap-bridge`` to put on Zenoh; "qtm": served as Qualisys QTM does
    (QTM RT protocol, sim_bridge/qtm_server.py)."""
    natnet_host: str = "127.0.0.1"
    """Address of the NatNet server."""
    natnet_port: int = setting(1510, ge=0, le=65535)
    """NatNet command port (0: any free port, logged)."""
    natnet_multicast: bool = setting(False)
    """Send NatNet frames by multicast (else unicast to the clients that connected)."""
    natnet_version: str = setting("4.1", choices=("3.0", "3.1", "4.0", "4.1"))
    """The NatNet protocol version the server speaks."""
    qtm_port: int = setting(22222, ge=0, le=65534)
    """QTM base port (the RT port is base + 1; 0: any free port, logged)."""

    def pose_jumps(self) -> tuple[tuple, ...]:
        """``jumps`` as ``sim_bridge.mocap_emulator.PoseJump`` arguments (t_start_s, duration_s or None, dx_m,
        dy_m, dz_m, dpitch_rad, dyaw_rad)."""
        out = []
        for j in self.jumps:
            t, d, dx, dz, *ang = (*j, 0.0, 0.0)[:6]
            out.append((t, d if d > 0 else None, dx, 0.0, dz, math.radians(ang[0]), math.radians(ang[1])))
        return tuple(out)

    def __post_init__(self) -> None:
        try:
            pose_key(self.body)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"body: {exc}") from None
        check(self)
        for d in self.dropouts:
            if (
                len(d) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in d[:2])
                or d[2] not in _DROPOUT_MODES
                or not (0 <= d[0] < math.inf)
                or not (0 < d[1] < math.inf)
            ):
                raise ValueError(
                    f"dropouts entries must be [t_start_s >= 0, duration_s > 0, mode in {'|'.join(_DROPOUT_MODES)}], "
                    f"got {d!r}"
                )
        if self.occlusion_max_s < self.occlusion_mean_s:
            raise ValueError(
                f"occlusion_max_s must be >= occlusion_mean_s ({self.occlusion_mean_s!r}), got {self.occlusion_max_s!r}"
            )
        for i, j in enumerate(self.jumps):
            if (
                not isinstance(j, tuple)
                or not 4 <= len(j) <= 6
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in j)
                or j[0] < 0
                or j[1] < 0
            ):
                raise ValueError(
                    f"jumps[{i}] must be [t_start_s >= 0, duration_s >= 0 (0 = for good), dx_m, dz_m"
                    f"[, dpitch_deg[, dyaw_deg]]] (finite numbers), got {j!r}"
                )


@dataclass(frozen=True, slots=True)
class PhysicsConfig:
    rate_hz: float = setting(1000.0, ge=50, le=20_000)
    """Physics steps per simulated second."""
    max_lag_s: float = setting(0.1, gt=0)
    """Real time: when the loop falls further behind the wall clock, the missing steps are dropped (counted)."""

    def __post_init__(self) -> None:
        check(self)

    @property
    def dt_ns(self) -> int:
        return round(1e9 / self.rate_hz)


@dataclass(frozen=True, slots=True)
class LockstepConfig:
    """Lockstep with the offboard program (``sim_bridge.lockstep``): the sim clock waits for each answer."""

    enabled: bool = setting(False)
    """Run in lockstep (else in real time)."""
    timeout_s: float = setting(1.0, gt=0)
    """Wall-clock silence of a client that had answered before the vehicle drops to real time [s]."""
    resend_s: float = setting(0.1, gt=0)
    """Wall-clock period of re-sending the pending NAMED_VALUE_INT + ATTITUDE [s]."""
    spin_s: float = setting(0.0005, ge=0, le=0.1)
    """While waiting for the answer, busy-poll this long before blocking [s] (an answer that comes back within it
    finds the core still hot, which matters on virtual machines); 0 = block at once."""

    def __post_init__(self) -> None:
        check(self)


TELEMETRY_DEFAULTS = ("autopilot", "always_on")


@dataclass(frozen=True, slots=True)
class TelemetryConfig:
    """Stream rates at boot [Hz] (0 = off until a client asks with SET_MESSAGE_INTERVAL).

    ``defaults = "autopilot"``: what the flavour's autopilot sends unasked on this link (``sim_bridge.streams``:
    PX4's onboard-link list; ArduPilot Copter only the HEARTBEAT, plus its ``MAV1_*`` group rates); ``"always_on"``:
    this vehicle's old defaults (ATTITUDE 100, ATTITUDE_QUATERNION 100, LOCAL_POSITION_NED 30, ATTITUDE_TARGET 10,
    SYS_STATUS 1, EXTENDED_SYS_STATE 5 Hz). A rate given here overrides either. In lockstep ATTITUDE is the sync
    message: it is on from boot at ``attitude_hz`` (100 Hz when absent) whatever the defaults say.
    """

    defaults: str = setting("autopilot", choices=TELEMETRY_DEFAULTS)
    """Which streams are on at boot: "autopilot" or "always_on" (above)."""
    heartbeat_hz: float | None = setting(None, ge=0, le=10_000)
    """HEARTBEAT rate at boot (absent = as ``defaults`` says)."""
    attitude_hz: float | None = setting(None, ge=0, le=10_000)
    """ATTITUDE rate at boot (absent = as ``defaults`` says)."""
    attitude_quaternion_hz: float | None = setting(None, ge=0, le=10_000)
    """ATTITUDE_QUATERNION rate at boot (absent = as ``defaults`` says)."""
    local_position_ned_hz: float | None = setting(None, ge=0, le=10_000)
    """LOCAL_POSITION_NED rate at boot (absent = as ``defaults`` says)."""
    attitude_target_hz: float | None = setting(None, ge=0, le=10_000)
    """ATTITUDE_TARGET rate at boot (absent = as ``defaults`` says)."""
    highres_imu_hz: float | None = setting(None, ge=0, le=10_000)
    """HIGHRES_IMU rate at boot (absent = as ``defaults`` says)."""
    sys_status_hz: float | None = setting(None, ge=0, le=10_000)
    """SYS_STATUS rate at boot (absent = as ``defaults`` says)."""
    extended_sys_state_hz: float | None = setting(None, ge=0, le=10_000)
    """EXTENDED_SYS_STATE rate at boot (absent = as ``defaults`` says)."""
    battery_status_hz: float | None = setting(None, ge=0, le=10_000)
    """BATTERY_STATUS rate at boot (absent = as ``defaults`` says)."""
    vfr_hud_hz: float | None = setting(None, ge=0, le=10_000)
    """VFR_HUD rate at boot (absent = as ``defaults`` says)."""
    altitude_hz: float | None = setting(None, ge=0, le=10_000)
    """ALTITUDE rate at boot (absent = as ``defaults`` says)."""
    global_position_int_hz: float | None = setting(None, ge=0, le=10_000)
    """GLOBAL_POSITION_INT rate at boot (absent = as ``defaults`` says)."""
    ekf_status_report_hz: float | None = setting(None, ge=0, le=10_000)
    """EKF_STATUS_REPORT rate at boot (absent = as ``defaults`` says)."""
    home_position_hz: float | None = setting(None, ge=0, le=10_000)
    """HOME_POSITION rate at boot (absent = as ``defaults`` says)."""

    def __post_init__(self) -> None:
        check(self)
        if self.attitude_hz is not None and self.attitude_hz <= 0:
            raise ValueError("attitude_hz must be > 0 (ATTITUDE is the lockstep sync message)")


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Sim-only options (no real autopilot has them)."""

    initial_state: tuple[float, ...] | None = None
    """(x, xdot, z, zdot, theta, thetadot) at start; absent = landed at the origin, z = 0."""
    start_in_offboard: bool = setting(False)
    """Start armed in OFFBOARD / GUIDED_NOGPS with the setpoint stream counted as established (for paper-scenario
    comparisons that start in the air)."""
    reboot_at_s: float | None = setting(None, ge=0)
    """Fault: the emulated autopilot reboots at this sim time [s] (since the vehicle process started); absent = never.
    It goes silent (no MAVLink out, incoming dropped) with the motors off for ``reboot_duration_s`` while the world
    (physics, ground, mocap) goes on, then boots afresh: time_boot_ms from 0, disarmed, default mode, parameters and
    stream rates from this config, same system id. In lockstep the silent time passes in sim time without syncs."""
    reboot_duration_s: float = setting(2.0, gt=0, le=600)
    """How long the rebooting autopilot is silent [s] of sim time."""
    gps_location: tuple[float, ...] | None = None
    """(lat [deg], lon [deg], alt AMSL [m]): the vehicle has a GPS with a 3D fix there, as PX4's SIH SITL has (the
    setup MAVSDK-Python's examples are written for): the global origin and home are set at boot, SYS_STATUS reports
    the GPS (``sim_bridge.health``, ``sim_bridge.home``). Absent (the default) = indoors under mocap, no GPS."""

    def __post_init__(self) -> None:
        check(self)
        if self.initial_state is not None:
            s = self.initial_state
            if len(s) != 6 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in s
            ):
                raise ValueError(
                    f"initial_state must be 6 finite numbers (x, xdot, z, zdot, theta, thetadot), got {s!r}"
                )
            if s[2] < 0:
                raise ValueError(f"initial_state z must be >= 0 (the ground is z = 0), got {s[2]!r}")
        g = self.gps_location
        if g is not None and not (
            len(g) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in g)
            and abs(g[0]) <= 90 and abs(g[1]) <= 180
        ):
            raise ValueError(f"gps_location must be (lat deg, lon deg, alt m) on the earth, got {g!r}")


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """The simulated vehicle (``pvtol vehicle --config``): the autopilot it emulates and one table per part."""

    autopilot: str = "px4"
    """The emulated autopilot: "px4" or "ardupilot" (``sim_bridge.flavours``)."""
    psi_line_deg: float = setting(0.0, ge=-360, le=360)
    """Heading of the flight line (0 = north)."""
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    lockstep: LockstepConfig = field(default_factory=LockstepConfig)
    airframe: AirframeConfig = field(default_factory=AirframeConfig)
    attitude_control: AttitudeControlParams = field(default_factory=AttitudeControlParams)
    vertical_control: VerticalControlParams = field(default_factory=VerticalControlParams)
    emulation: EmulationParams = field(default_factory=EmulationParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    telemetry: TelemetryConfig = field(default_factory=TelemetryConfig)
    params: tuple[tuple[str, float], ...] = ()
    """Initial MAVLink parameter values by name (the flavour's names only)."""
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        try:
            flavour_by_name(self.autopilot)
        except ValueError as exc:
            raise ValueError(f"autopilot: {exc}") from None
        check(self)
        if not isinstance(self.params, tuple):
            raise ValueError(f"params must be a table of NAME = value, got {self.params!r}")
        self.param_table()  # validates names and values ("params.NAME: ...")
        try:
            self.airframe.resolved(self.autopilot)
        except ValueError as exc:
            raise ValueError(f"airframe.{exc}") from None
        if self.sim.start_in_offboard and self.sim.initial_state is None:
            raise ValueError("sim.start_in_offboard needs sim.initial_state (a vehicle in the air)")

    @property
    def psi_line_rad(self) -> float:
        return math.radians(self.psi_line_deg)

    @property
    def true_airframe(self) -> AirframeConfig:
        """``airframe`` with the flavour's defaults filled in (what the physics flies)."""
        return self.airframe.resolved(self.autopilot)

    def param_table(self) -> ParamTable:
        """A fresh parameter table: the flavour's real defaults (the hover parameter is NOT the airframe's true
        hover thrust: PX4 MPC_THR_HOVER 0.5, ArduPilot MOT_THST_HOVER 0.39), then the ``[params]`` overrides."""
        f = flavour_by_name(self.autopilot)
        return ParamTable(f.name, f.param_bytewise, self.params)

    def with_overrides(self, **sections) -> VehicleConfig:
        """``cfg.with_overrides(mavlink={"connstr": ...}, lockstep={"enabled": True}, autopilot="ardupilot")``."""
        changes = {}
        for name, value in sections.items():
            if name not in {f.name for f in fields(self)}:
                raise ValueError(f"{name}: unknown key")
            current = getattr(self, name)
            if is_dataclass(current) and isinstance(value, dict):
                try:
                    changes[name] = replace(current, **value)
                except (ValueError, TypeError) as exc:
                    raise ValueError(f"{name}.{exc}") from None
            else:
                changes[name] = value
        return replace(self, **changes)


# -- loading -------------------------------------------------------------------------------------------------------


def load_config(path: str | Path) -> VehicleConfig:
    """Read a TOML file; ``ValueError`` names the file and the offending key."""
    return load_file(VehicleConfig, path)


def config_from_dict(data: Mapping) -> VehicleConfig:
    """Build a ``VehicleConfig`` from a parsed TOML table (missing keys keep their defaults)."""
    return from_table(VehicleConfig, data)


config_from_mapping = config_from_dict
"""The old name (before both ends were called ``config_from_dict``), kept for callers outside this repository."""


def config_to_dict(cfg) -> dict:
    """JSON-ready nested dict of a config (``None`` values included)."""
    return to_dict(cfg)


def config_to_toml(cfg) -> str:
    """The config as a TOML file that loads back to it (absent values left out, ``params`` as a table)."""
    return dumps(to_dict(cfg, drop_none=True, pairs_as_tables=True))
