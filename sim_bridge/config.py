"""Configuration of the simulated vehicle: frozen dataclasses, loaded from TOML (``tomllib``).

Every section is a frozen dataclass whose ``__post_init__`` checks its ranges; the loader rejects unknown keys and
wrong types, and every message names the key (``physics.rate_hz must be > 0, got -3``). A TOML file mirrors the
dataclasses (see ``docs/readme/30-vehicle.md`` for a full example)::

    autopilot = "ardupilot"          # or "px4"
    psi_line_deg = 0.0               # heading of the flight line (0 = north)

    [mavlink]  connstr = "udpout:127.0.0.1:14540", udp_local_port = 14580, tcp_port = 5760, system_id = 1
    [airframe] mass_kg = 1.0, inertia_kgm2 = 1.0, arm_m = 0.25, motor_tau_s = 0.03, hover_thrust = 0.5
    [params]   MOT_THST_HOVER = 0.45, GUID_OPTIONS = 8       # initial MAVLink parameter values
    [sim]      initial_state = [-2.0, 0.0, 1.0, 0.0, 0.0, 0.0], start_in_offboard = true

(one key per line in real TOML). Angles are radians inside, degrees at this edge where named ``_deg``.
"""

from __future__ import annotations

import math
import tomllib
import types
import typing
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path

from controllers.types import G
from interfaces.pose_wire import pose_key
from interfaces.zenoh_session import DEFAULT_LISTEN
from sim_bridge.attitude_control import AttitudeControlParams
from sim_bridge.autopilot import EmulationParams
from sim_bridge.flavours import flavour_by_name
from sim_bridge.params import ParamTable
from sim_bridge.plant import PlantParams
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
    "load_config",
    "config_from_mapping",
    "DEFAULT_CONNSTR",
    "DEFAULT_BODY",
]

DEFAULT_CONNSTR = "udpout:127.0.0.1:14540"
DEFAULT_BODY = "pvtol"
_DROPOUT_MODES = ("untracked", "silent", "frozen")
"""``sim_bridge.mocap_emulator.DROPOUT_MODES`` (not imported: it pulls in Zenoh)."""


def _num(obj, name: str, *, lo: float | None = None, hi: float | None = None, lo_open=False) -> float:
    v = getattr(obj, name)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo:g}, got {v!r}")
    if hi is not None and v > hi:
        raise ValueError(f"{name} must be <= {hi:g}, got {v!r}")
    return v


def _int(obj, name: str, lo: int, hi: int) -> int:
    v = getattr(obj, name)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")
    return v


@dataclass(frozen=True, slots=True)
class MavlinkConfig:
    connstr: str = DEFAULT_CONNSTR
    """pymavlink connection string of the main link. ``udpout:HOST:PORT`` (default) sends to the offboard program
    and answers whoever talks to the vehicle's port."""
    udp_local_port: int = 14580
    """Local UDP port a ``udpout`` main link binds (PX4 SITL's offboard-link port); 0 = any free port."""
    tcp_port: int | None = None
    """Also serve MAVLink on this TCP port (a ground station's ``tcp:HOST:PORT``); absent = no TCP server."""
    tcp_bind: str = "127.0.0.1"
    """Address of the TCP server ("0.0.0.0" for other machines)."""
    system_id: int = 1
    component_id: int = 1
    peer_timeout_s: float = 10.0
    """A UDP peer that has not sent anything for this long stops receiving telemetry [s]."""
    signing_key_file: str | None = None
    """MAVLink 2 signing key file (32 raw bytes or 64 hex characters; all zeros = no key). Outgoing frames are
    signed while a key is installed; a SETUP_SIGNING's key is saved here (as PX4 saves it to its storage). Absent,
    or a file that does not exist yet: no key until a SETUP_SIGNING installs one."""
    require_signing: bool = False
    """While a key is installed, drop unsigned, badly signed and replayed frames (counted), except the autopilot's
    own exceptions (RADIO_STATUS, ...); PX4 MAV_SIGN_CFG = 2. False: check and count, accept anyway (MAV_SIGN_CFG 0)."""

    def __post_init__(self) -> None:
        if not isinstance(self.connstr, str) or not self.connstr.strip():
            raise ValueError(f"connstr must be a pymavlink connection string, got {self.connstr!r}")
        if self.signing_key_file is not None and (not isinstance(self.signing_key_file, str)
                                                  or not self.signing_key_file.strip()):
            raise ValueError(f"signing_key_file must be a file path, got {self.signing_key_file!r}")
        if not isinstance(self.require_signing, bool):
            raise ValueError(f"require_signing must be true or false, got {self.require_signing!r}")
        _int(self, "udp_local_port", 0, 65535)
        if self.tcp_port is not None:
            _int(self, "tcp_port", 0, 65535)
        if not isinstance(self.tcp_bind, str) or not self.tcp_bind:
            raise ValueError(f"tcp_bind must be an address, got {self.tcp_bind!r}")
        _int(self, "system_id", 1, 255)
        _int(self, "component_id", 1, 255)
        _num(self, "peer_timeout_s", lo=0, lo_open=True)


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    listen: tuple[str, ...] = DEFAULT_LISTEN
    connect: tuple[str, ...] = ()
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
    enabled: bool = True
    body: str = DEFAULT_BODY
    rate_hz: float = 120.0
    latency_s: float = 0.0
    position_noise_m: float = 0.0
    attitude_noise_rad: float = 0.0
    dropouts: tuple[tuple[float, float, str], ...] = ()
    """Tracking-loss episodes: (t_start_s, duration_s, "untracked" | "silent" | "frozen") in sim time. ``frozen``:
    a stuck rigid body, the last tracked pose published again with fresh timestamps and seq, tracked."""
    seed: int = 0
    """Seeds the noise and, in a stream of their own, the occlusion bursts."""
    occlusion_rate_hz: float = 0.0
    """Random occlusion bursts per second of sim time (mean; 0 = none): short tracking losses of a few frames."""
    occlusion_mean_s: float = 0.05
    """Mean length of a burst [s] (exponential, capped at ``occlusion_max_s``)."""
    occlusion_max_s: float = 0.15
    """Longest burst [s]."""
    occlusion_mode: str = "untracked"
    """What a burst publishes: "untracked" | "silent" | "frozen" (as ``dropouts``)."""
    jumps: tuple[tuple[float, ...], ...] = ()
    """Pose jumps: (t_start_s, duration_s, dx_m, dz_m[, dpitch_deg[, dyaw_deg]]) in sim time: the published pose is
    offset by dx along the flight line, dz up, dpitch nose-up, dyaw about the vertical, for duration_s (a marker
    swap) or, with duration_s = 0, for good (a re-zeroed rigid body)."""
    transport: str = "zenoh"
    """"zenoh": native v1 poses on mocap/<body>/pose; "natnet": streamed as OptiTrack Motive does over UDP
    (sim_bridge/natnet_server.py), for ``pvtol mocap-bridge`` to put on Zenoh; "qtm": served as Qualisys QTM does
    (QTM RT protocol, sim_bridge/qtm_server.py)."""
    natnet_host: str = "127.0.0.1"
    natnet_port: int = 1510
    """NatNet command port (0: any free port, logged)."""
    natnet_multicast: bool = False
    natnet_version: str = "4.1"
    qtm_port: int = 22222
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
        if not isinstance(self.enabled, bool):
            raise ValueError(f"enabled must be true or false, got {self.enabled!r}")
        try:
            pose_key(self.body)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"body: {exc}") from None
        _num(self, "rate_hz", lo=0, hi=10_000, lo_open=True)
        _num(self, "latency_s", lo=0, hi=10)
        _num(self, "position_noise_m", lo=0)
        _num(self, "attitude_noise_rad", lo=0, hi=1)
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
        _int(self, "seed", -(2**63), 2**63 - 1)
        _num(self, "occlusion_rate_hz", lo=0, hi=100)
        _num(self, "occlusion_mean_s", lo=0, hi=10, lo_open=True)
        _num(self, "occlusion_max_s", lo=0, hi=10, lo_open=True)
        if self.occlusion_max_s < self.occlusion_mean_s:
            raise ValueError(
                f"occlusion_max_s must be >= occlusion_mean_s ({self.occlusion_mean_s!r}), got {self.occlusion_max_s!r}"
            )
        if self.transport not in ("zenoh", "natnet", "qtm"):
            raise ValueError(f"transport must be zenoh, natnet or qtm, got {self.transport!r}")
        _int(self, "natnet_port", 0, 65535)
        _int(self, "qtm_port", 0, 65534)
        if not isinstance(self.natnet_multicast, bool):
            raise ValueError(f"natnet_multicast must be true or false, got {self.natnet_multicast!r}")
        if self.natnet_version not in ("3.0", "3.1", "4.0", "4.1"):
            raise ValueError(f"natnet_version must be 3.0, 3.1, 4.0 or 4.1, got {self.natnet_version!r}")
        if self.occlusion_mode not in _DROPOUT_MODES:
            raise ValueError(f"occlusion_mode must be one of {', '.join(_DROPOUT_MODES)}, got {self.occlusion_mode!r}")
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
    rate_hz: float = 1000.0
    """Physics steps per simulated second."""
    max_lag_s: float = 0.1
    """Real time: when the loop falls further behind the wall clock, the missing steps are dropped (counted)."""

    def __post_init__(self) -> None:
        _num(self, "rate_hz", lo=50, hi=20_000)
        _num(self, "max_lag_s", lo=0, lo_open=True)

    @property
    def dt_ns(self) -> int:
        return round(1e9 / self.rate_hz)


@dataclass(frozen=True, slots=True)
class LockstepConfig:
    enabled: bool = False
    timeout_s: float = 1.0
    """Wall-clock silence of a client that had answered before the vehicle drops to real time [s]."""
    resend_s: float = 0.1
    """Wall-clock period of re-sending the pending NAMED_VALUE_INT + ATTITUDE [s]."""
    spin_s: float = 0.0005
    """While waiting for the answer, busy-poll this long before blocking [s] (an answer that comes back within it
    finds the core still hot, which matters on virtual machines); 0 = block at once."""

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"enabled must be true or false, got {self.enabled!r}")
        _num(self, "timeout_s", lo=0, lo_open=True)
        _num(self, "resend_s", lo=0, lo_open=True)
        _num(self, "spin_s", lo=0, hi=0.1)


AIRFRAME_DEFAULTS = {
    # PX4 SIH (sih_params.c, sih.cpp generate_force_and_torques): T = SIH_T_MAX (5 N) x u per motor, linear; the
    # hover thrust is m g / (4 x 5 N) (0.4905 for 1 kg), computed from mass_kg and g_m_s2.
    # Linear drag: _Fa_E = -SIH_KDV v_E (1 N/(m/s)), _Ma_B = -SIH_KDW w_B (0.025 N m/(rad/s)).
    "px4": {"hover_thrust": None, "motor_thrust_expo": 0.0, "motor_spin_min": 0.0, "motor_spin_max": 1.0,
            "drag_kdv": 1.0, "drag_kdw": 0.025},
    # ArduPilot SITL quad (SIM_Frame.h default_model: propExpo 0.65, spin_min 0.15, spin_max 0.95;
    # SIM_Motor.cpp calc_thrust): hovers at thrust ~0.367 (CTUN.ThO measured on the real SITL).
    # SIM_Frame.cpp's quadratic and momentum drag are not emulated: no drag.
    "ardupilot": {"hover_thrust": 0.367, "motor_thrust_expo": 0.65, "motor_spin_min": 0.15, "motor_spin_max": 0.95,
                  "drag_kdv": 0.0, "drag_kdw": 0.0},
}
"""Per-flavour defaults of the ``[airframe]`` keys that are absent (None): the real simulators' airframes."""
SIH_T_MAX_N = 5.0
"""PX4 SIH_T_MAX: thrust of one motor at full command [N] (4 motors)."""


@dataclass(frozen=True, slots=True)
class AirframeConfig:
    """The physical vehicle (the plant's parameters, ``sim_bridge.plant.PlantParams``), its true hover thrust and
    its motors' thrust curve (``sim_bridge.thrust_curve``).

    Defaults: the paper's m = 1 kg, J = 1 kg m^2 with the plant's flight preset (arm 0.25 m, motor lag 0.03 s);
    ``f_max_n`` defaults to ``m g / (2 hover_thrust)`` per motor (pair), so full throttle is both motors at their
    limit. Keys left absent take the flavour's real simulator (``AIRFRAME_DEFAULTS``, ``resolved``): PX4 SIH's linear
    motors with hover thrust m g / 20 N, the ArduPilot SITL quad's expo-0.65 motors hovering at 0.367.
    """

    mass_kg: float = 1.0
    inertia_kgm2: float = 1.0
    """TRUE pitch moment of inertia [kg m^2] (the laws assume the paper's J = 1)."""
    tuned_inertia_kgm2: float | None = None
    """The inertia the emulated autopilot's attitude loop is tuned for (its torque = this x the commanded angular
    acceleration); absent = ``inertia_kgm2`` (tuned for the airframe it flies, which hides an inertia error from
    everything but the laws' own model). Set it to the nominal 1.0 with another ``inertia_kgm2`` for an inertia
    error the autopilot does not know either (its pitch loop then runs J_tuned / J times as fast)."""
    arm_m: float = 0.25
    eps: float = 0.0
    g_m_s2: float = G
    hover_thrust: float | None = None
    """TRUE normalized thrust that holds the vehicle when the autopilot's thrust linearisation matches the motors
    (then thrust -> force is linear through it); absent = the flavour's (PX4: m g / 20 N, ArduPilot 0.367)."""
    motor_thrust_expo: float | None = None
    """The motors' true thrust curve exponent (SITL propExpo; 0 = linear); absent = the flavour's (0 / 0.65)."""
    motor_spin_min: float | None = None
    """Motor command where thrust starts (SITL spin_min); absent = the flavour's (0 / 0.15)."""
    motor_spin_max: float | None = None
    """Motor command where thrust saturates (SITL spin_max); absent = the flavour's (1 / 0.95)."""
    drag_kdv: float | None = None
    """Linear drag on the velocity [N/(m/s)] (PX4 SIH_KDV); absent = the flavour's (PX4 1.0, ArduPilot 0); 0 keeps
    the paper's plant exact."""
    drag_kdw: float | None = None
    """Linear angular damping [N m/(rad/s)] (PX4 SIH_KDW); absent = the flavour's (PX4 0.025, ArduPilot 0)."""
    motor_limits: bool = True
    f_max_n: float | None = None
    """Per-motor (pair) force limit [N]; absent = m g / (2 hover_thrust)."""
    motor_tau_s: float = 0.03
    motor_efficiency: tuple[float, float] = (1.0, 1.0)
    """Fraction of its command each motor (pair) delivers, (front, rear) (Eq. 8: motor 1 is the FRONT pair), each
    in (0, 1]: e.g. [1.0, 0.8] for a weak rear motor. Its force limit shrinks with it."""

    def __post_init__(self) -> None:
        _num(self, "mass_kg", lo=0, lo_open=True)
        _num(self, "inertia_kgm2", lo=0, lo_open=True)
        if self.tuned_inertia_kgm2 is not None:
            _num(self, "tuned_inertia_kgm2", lo=0, lo_open=True)
        eff = self.motor_efficiency
        if not (
            isinstance(eff, tuple)
            and len(eff) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 1 for v in eff)
        ):
            raise ValueError(f"motor_efficiency must be [front, rear], each in (0, 1], got {eff!r}")
        _num(self, "arm_m", lo=0, lo_open=True)
        _num(self, "eps")
        _num(self, "g_m_s2", lo=0)
        if self.hover_thrust is not None:
            _num(self, "hover_thrust", lo=0.05, hi=0.95)
        if self.motor_thrust_expo is not None:
            _num(self, "motor_thrust_expo", lo=-1, hi=1)
        for name in ("motor_spin_min", "motor_spin_max"):
            if getattr(self, name) is not None:
                _num(self, name, lo=0, hi=1)
        for name in ("drag_kdv", "drag_kdw"):
            if getattr(self, name) is not None:
                _num(self, name, lo=0, hi=1000)
        lo, hi = self.motor_spin_min, self.motor_spin_max
        if lo is not None and hi is not None and lo >= hi:
            raise ValueError(f"motor_spin_min must be < motor_spin_max, got {lo!r} >= {hi!r}")
        if not isinstance(self.motor_limits, bool):
            raise ValueError(f"motor_limits must be true or false, got {self.motor_limits!r}")
        if self.f_max_n is not None:
            _num(self, "f_max_n", lo=0, lo_open=True)
        _num(self, "motor_tau_s", lo=0, hi=1)

    def resolved(self, autopilot: str = "px4") -> AirframeConfig:
        """A copy with every absent key set to the flavour's default (``AIRFRAME_DEFAULTS``)."""
        flavour_by_name(autopilot)
        changes = {k: v for k, v in AIRFRAME_DEFAULTS[autopilot].items() if getattr(self, k) is None}
        if "hover_thrust" in changes and changes["hover_thrust"] is None:
            hover = self.mass_kg * self.g_m_s2 / (4 * SIH_T_MAX_N)
            if not 0.05 <= hover <= 0.95:
                raise ValueError(f"hover_thrust: PX4 SIH's m g / (4 x {SIH_T_MAX_N:g} N) = {hover:.3f} is out of "
                                 f"[0.05, 0.95] for mass_kg = {self.mass_kg!r}; set airframe.hover_thrust")
            changes["hover_thrust"] = hover
        try:
            return replace(self, **changes) if changes else self
        except ValueError as exc:  # e.g. a spin_min given above the flavour's spin_max
            raise ValueError(f"{exc} (with the {autopilot} defaults)") from None

    def plant_params(self, autopilot: str = "px4") -> PlantParams:
        if self.hover_thrust is None:
            return self.resolved(autopilot).plant_params(autopilot)
        f_max = None
        if self.motor_limits:
            f_max = self.f_max_n if self.f_max_n is not None else self.mass_kg * self.g_m_s2 / (2 * self.hover_thrust)
        return PlantParams(
            m=self.mass_kg,
            J=self.inertia_kgm2,
            l=self.arm_m,
            g=self.g_m_s2,
            eps=self.eps,
            f_max=f_max,
            motor_tau_s=self.motor_tau_s,
            motor_efficiency=(float(self.motor_efficiency[0]), float(self.motor_efficiency[1])),
            drag_kdv=float(self.drag_kdv or 0.0),
            drag_kdw=float(self.drag_kdw or 0.0),
        )

    @property
    def autopilot_inertia_kgm2(self) -> float:
        """The inertia the emulated autopilot's attitude loop scales its torque with."""
        return self.inertia_kgm2 if self.tuned_inertia_kgm2 is None else self.tuned_inertia_kgm2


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

    defaults: str = "autopilot"
    heartbeat_hz: float | None = None
    attitude_hz: float | None = None
    attitude_quaternion_hz: float | None = None
    local_position_ned_hz: float | None = None
    attitude_target_hz: float | None = None
    highres_imu_hz: float | None = None
    sys_status_hz: float | None = None
    extended_sys_state_hz: float | None = None
    battery_status_hz: float | None = None
    vfr_hud_hz: float | None = None
    altitude_hz: float | None = None
    global_position_int_hz: float | None = None
    ekf_status_report_hz: float | None = None
    home_position_hz: float | None = None

    def __post_init__(self) -> None:
        if self.defaults not in TELEMETRY_DEFAULTS:
            raise ValueError(f"defaults must be one of {', '.join(TELEMETRY_DEFAULTS)}, got {self.defaults!r}")
        for f in fields(self):
            if f.name != "defaults" and getattr(self, f.name) is not None:
                _num(self, f.name, lo=0, hi=10_000)
        if self.attitude_hz is not None and self.attitude_hz <= 0:
            raise ValueError("attitude_hz must be > 0 (ATTITUDE is the lockstep sync message)")


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Sim-only options (no real autopilot has them)."""

    initial_state: tuple[float, ...] | None = None
    """(x, xdot, z, zdot, theta, thetadot) at start; absent = landed at the origin, z = 0."""
    start_in_offboard: bool = False
    """Start armed in OFFBOARD / GUIDED_NOGPS with the setpoint stream counted as established (for paper-scenario
    comparisons that start in the air)."""
    reboot_at_s: float | None = None
    """Fault: the emulated autopilot reboots at this sim time [s] (since the vehicle process started); absent = never.
    It goes silent (no MAVLink out, incoming dropped) with the motors off for ``reboot_duration_s`` while the world
    (physics, ground, mocap) goes on, then boots afresh: time_boot_ms from 0, disarmed, default mode, parameters and
    stream rates from this config, same system id. In lockstep the silent time passes in sim time without syncs."""
    reboot_duration_s: float = 2.0
    """How long the rebooting autopilot is silent [s] of sim time."""

    def __post_init__(self) -> None:
        if self.reboot_at_s is not None:
            _num(self, "reboot_at_s", lo=0)
        _num(self, "reboot_duration_s", lo=0, hi=600, lo_open=True)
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
        if not isinstance(self.start_in_offboard, bool):
            raise ValueError(f"start_in_offboard must be true or false, got {self.start_in_offboard!r}")


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    autopilot: str = "px4"
    psi_line_deg: float = 0.0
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
        _num(self, "psi_line_deg", lo=-360, hi=360)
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
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except OSError as exc:
        raise ValueError(f"config {str(p)!r}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"config {str(p)!r}: not valid TOML: {exc}") from None
    try:
        return config_from_mapping(data)
    except ValueError as exc:
        raise ValueError(f"config {str(p)!r}: {exc}") from None


def config_from_mapping(data: dict) -> VehicleConfig:
    return _build(VehicleConfig, data, "")


def _build(cls, data, path: str):
    if not isinstance(data, dict):
        raise ValueError(f"{path.rstrip('.') or 'config'} must be a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    known = [f.name for f in fields(cls)]
    for key in data:
        if key not in known:
            raise ValueError(
                f"{path}{key}: unknown key (known in {path.rstrip('.') or 'the top level'}: {', '.join(known)})"
            )
    kwargs = {}
    for name in known:
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], f"{path}{name}")
    try:
        return cls(**kwargs)
    except ValueError as exc:
        msg = str(exc)
        if path and not msg.startswith(path):
            msg = f"{path}{msg}"
        raise ValueError(msg) from None


def _convert(tp, value, path: str):
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        non_none = [a for a in args if a is not type(None)]
        return _convert(non_none[0], value, path)
    if is_dataclass(tp):
        return _build(tp, value, f"{path}.")
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{path} must be a number, got {value!r}")
        try:
            return float(value)
        except OverflowError:  # an integer beyond a double's range
            raise ValueError(f"{path} must be a number in the double range, got an integer of "
                             f"{len(str(abs(value)))} digits") from None
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{path} must be an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{path} must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{path} must be a string, got {value!r}")
        return value
    if origin is tuple:
        if path.endswith("params") and isinstance(value, dict):
            for k, v in value.items():
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise ValueError(f"{path}.{k} must be a number, got {v!r}")
            return tuple((k, v) for k, v in value.items())
        if not isinstance(value, list):
            raise ValueError(f"{path} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{path} must have {len(args)} entries, got {value!r}")
        return tuple(_convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
    raise ValueError(f"{path}: unsupported configuration type {tp!r}")  # pragma: no cover
