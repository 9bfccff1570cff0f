"""``pvtol mocap-from-mavlink``: the pose of any MAVLink vehicle republished as native v1 mocap on Zenoh.

Lets the offboard loop fly an external simulator (ArduPilot or PX4 SITL, Gazebo, ...) with the same mocap input as a
real flight. Sources (``--source``):

- ``simstate``: ArduPilot SITL ground truth. SIM_STATE (lat/lon/alt and the true quaternion) when the vehicle sends
  it; otherwise SIMSTATE (lat/lng and the true roll/pitch/yaw; it has no altitude, so Down comes from
  LOCAL_POSITION_NED).
- ``hil_state``: PX4 SITL ground truth, HIL_STATE_QUATERNION (lat/lon/alt and the true quaternion).
- ``local``: the autopilot's estimate, LOCAL_POSITION_NED + ATTITUDE_QUATERNION (any vehicle).
- ``auto``: asks for all of them and takes the first ground truth that arrives (HIL_STATE_QUATERNION, SIM_STATE or
  SIMSTATE); after ``auto_wait_s`` without one it falls back to ``local``. The choice is then kept for the run.

Geodetic positions become local NED around the first fix (``interfaces.frames.ned_from_geodetic``). The SITLs' ground
truth is coarse: latitude/longitude in int32 1e-7 deg (1.1 cm), ArduPilot's SIM_STATE altitude in cm, and a pose
that repeats until the next physics update; the loop's velocity filter turns such steps into velocity spikes that
no real mocap (sub-millimetre) produces. Where the message also carries the true velocity (HIL_STATE_QUATERNION
vx/vy/vz, SIM_STATE vn/ve/vd) the position is therefore the truth velocity integrated and pulled to the quantized
position with time constant ``smooth_tau_s`` (``PositionSmoother``; 0 turns it off). The bridge
sends only SET_MESSAGE_INTERVAL commands (COMMAND_LONG 511), re-sent every ``request_retry_s`` until the first pose
is published: nothing that changes the vehicle's state, no heartbeat (which could mask a GCS failsafe).

Stamps (``stamp``): ``receive`` (default, real time) puts ``time.time_ns()`` at the MAVLink arrival as
``t_capture_ns`` (the vehicle's clock is not realtime; the loopback MAVLink hop is not counted); ``boot`` puts the
vehicle's time since boot (``time_boot_ms`` / ``time_usec``) in both stamps, for lockstep-like runs.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import zenoh

from interfaces.frames import Quat, Vec3, ned_from_geodetic, quat_from_euler
from interfaces.mavlink import mavlink, mavutil
from interfaces.pose_wire import SEQ_MODULUS, PoseSample, encode_pose, pose_key
from interfaces.zenoh_session import DEFAULT_LISTEN, open_session

SOURCES = ("auto", "simstate", "hil_state", "local")
STAMPS = ("receive", "boot")

MSG_LOCAL = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_ATT_Q = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
MSG_HIL_Q = mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
MSG_SIM_STATE = mavlink.MAVLINK_MSG_ID_SIM_STATE
MSG_SIMSTATE = mavlink.MAVLINK_MSG_ID_SIMSTATE

REQUESTED_MESSAGES: dict[str, tuple[int, ...]] = {
    "local": (MSG_LOCAL, MSG_ATT_Q),
    "hil_state": (MSG_HIL_Q, MSG_ATT_Q),  # ATTITUDE_QUATERNION only for its time_boot_ms (PX4 sends time_usec 0)
    "simstate": (MSG_SIM_STATE, MSG_SIMSTATE, MSG_LOCAL),
    "auto": (MSG_HIL_Q, MSG_SIM_STATE, MSG_SIMSTATE, MSG_LOCAL, MSG_ATT_Q),
}
"""Message ids whose interval the bridge sets, per source."""


@dataclass(frozen=True, slots=True)
class MocapFromMavlinkConfig:
    """Options of ``pvtol mocap-from-mavlink`` (see the module docstring)."""

    mavlink: str
    """pymavlink connection string, e.g. ``udpin:0.0.0.0:14550``, ``tcp:127.0.0.1:5760``."""
    source: str = "auto"
    body: str = "vehicle"
    rate_hz: float = 50.0
    """Requested message rate and the maximum publication rate [Hz]."""
    zenoh_listen: tuple[str, ...] = ()
    zenoh_connect: tuple[str, ...] = ()
    zenoh_config: str | None = None
    stamp: str = "receive"
    target_system: int = 1
    target_component: int = 1
    """Vehicle ids: only its messages are used (0 = any component); commands go to them."""
    source_system: int = 255
    source_component: int = 190
    duration_s: float | None = None
    """Stop after this many wall-clock seconds (None: until interrupted)."""
    auto_wait_s: float = 1.0
    request_retry_s: float = 2.0
    smooth_tau_s: float = 0.5
    """Quantized ground truth smoothed with the true velocity (module docstring); 0 = off."""

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"mocap-from-mavlink source {self.source!r} must be one of {', '.join(SOURCES)}")
        if self.stamp not in STAMPS:
            raise ValueError(f"mocap-from-mavlink stamp {self.stamp!r} must be one of {', '.join(STAMPS)}")
        if not math.isfinite(self.rate_hz) or not (0 < self.rate_hz <= 1000):
            raise ValueError(f"mocap-from-mavlink rate_hz {self.rate_hz!r} must be in (0, 1000]")
        pose_key(self.body)  # validates the body name
        for name in ("target_system", "source_system"):
            if not (1 <= getattr(self, name) <= 255):
                raise ValueError(f"mocap-from-mavlink {name} {getattr(self, name)!r} must be in 1..255")
        for name in ("target_component", "source_component"):
            if not (0 <= getattr(self, name) <= 255):
                raise ValueError(f"mocap-from-mavlink {name} {getattr(self, name)!r} must be in 0..255")
        if self.duration_s is not None and not (self.duration_s > 0):
            raise ValueError(f"mocap-from-mavlink duration_s {self.duration_s!r} must be > 0")
        if not (self.smooth_tau_s >= 0 and math.isfinite(self.smooth_tau_s)):
            raise ValueError(f"mocap-from-mavlink smooth_tau_s must be >= 0, got {self.smooth_tau_s!r}")
        if not (self.auto_wait_s >= 0) or not (self.request_retry_s > 0):
            raise ValueError("mocap-from-mavlink auto_wait_s must be >= 0 and request_retry_s > 0")


@dataclass(frozen=True, slots=True)
class MavlinkPose:
    source: str
    position_ned: Vec3
    q_frd_ned: Quat
    t_boot_ns: int | None
    """The vehicle's time since boot of the newest timed message, None before one arrived."""


def _unit_quat(w: float, x: float, y: float, z: float) -> Quat | None:
    vals = (float(w), float(x), float(y), float(z))
    if not all(math.isfinite(v) for v in vals):
        return None
    n = math.sqrt(sum(v * v for v in vals))
    if not (0.5 < n < 1.5):
        return None
    return (vals[0] / n, vals[1] / n, vals[2] / n, vals[3] / n)


class PositionSmoother:
    """Complementary filter of a quantized position with a velocity (module docstring): ``update(p, v, t_ns)``."""

    def __init__(self, tau_s: float) -> None:
        self.tau_s = float(tau_s)
        self._p: list[float] | None = None
        self._t_ns: int | None = None

    def update(self, p: Vec3, v: Vec3, t_ns: int) -> Vec3:
        if self.tau_s <= 0 or not all(math.isfinite(c) for c in v):
            return p
        if self._p is None or self._t_ns is None or not 0 < t_ns - self._t_ns < 500_000_000:
            self._p, self._t_ns = list(p), t_ns
            return p
        dt = (t_ns - self._t_ns) * 1e-9
        self._t_ns = t_ns
        k = dt / (self.tau_s + dt)
        for i in range(3):
            predicted = self._p[i] + v[i] * dt
            self._p[i] = predicted + k * (p[i] - predicted)
        return (self._p[0], self._p[1], self._p[2])


class PoseAssembler:
    """Builds NED/FRD poses from a vehicle's MAVLink messages (no I/O; ``feed`` one message at a time)."""

    def __init__(self, source: str = "auto", auto_wait_s: float = 1.0, smooth_tau_s: float = 0.5) -> None:
        if source not in SOURCES:
            raise ValueError(f"pose source {source!r} must be one of {', '.join(SOURCES)}")
        self.requested = source
        self.source: str | None = None if source == "auto" else source
        """The source in use (None while ``auto`` has not decided)."""
        self._auto_wait_ns = round(auto_wait_s * 1e9)
        self._t_first_ns: int | None = None
        self._t_boot_ns: int | None = None
        self._att_q: Quat | None = None
        self._local: Vec3 | None = None
        self._origin: tuple[float, float, float] | None = None
        self._sim_state_seen = False
        self._smoother = PositionSmoother(smooth_tau_s)
        self.invalid = 0
        """Messages dropped for a NaN/zero quaternion or position."""

    def _geodetic(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
        if self._origin is None:
            self._origin = (lat_deg, lon_deg, alt_m)
        return ned_from_geodetic(lat_deg, lon_deg, alt_m, *self._origin)

    def _decide(self, msg_type: str, now_ns: int) -> None:
        if self.source is not None:
            return
        if msg_type == "HIL_STATE_QUATERNION":
            self.source = "hil_state"
        elif msg_type in ("SIM_STATE", "SIMSTATE"):
            self.source = "simstate"
        elif (
            self._t_first_ns is not None
            and now_ns - self._t_first_ns >= self._auto_wait_ns
            and self._local is not None
            and self._att_q is not None
        ):
            self.source = "local"

    def feed(self, msg, now_ns: int) -> MavlinkPose | None:
        """Take one message (a pymavlink message object); returns a pose when this message completes one."""
        t = msg.get_type()
        if self._t_first_ns is None:
            self._t_first_ns = now_ns
        if hasattr(msg, "time_boot_ms"):
            self._t_boot_ns = int(msg.time_boot_ms) * 1_000_000
        if t == "ATTITUDE_QUATERNION":
            q = _unit_quat(msg.q1, msg.q2, msg.q3, msg.q4)
            if q is None:
                self.invalid += 1
            else:
                self._att_q = q
        elif t == "LOCAL_POSITION_NED":
            p = (float(msg.x), float(msg.y), float(msg.z))
            if all(math.isfinite(v) for v in p):
                self._local = p
            else:
                self._local = None  # never republish an older position as this message's
                self.invalid += 1
        self._decide(t, now_ns)
        source = self.source
        if source == "local" and t == "LOCAL_POSITION_NED":
            if self._local is not None and self._att_q is not None:
                return MavlinkPose("local", self._local, self._att_q, self._t_boot_ns)
        elif source == "hil_state" and t == "HIL_STATE_QUATERNION":
            if msg.time_usec:  # PX4 leaves it 0: keep the time of the other messages then
                self._t_boot_ns = int(msg.time_usec) * 1000
            q = _unit_quat(*msg.attitude_quaternion)
            if q is None:
                self.invalid += 1
                return None
            p = self._geodetic(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
            p = self._smoother.update(p, (msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01), now_ns)
            return MavlinkPose("hil_state", p, q, self._t_boot_ns)
        elif source == "simstate" and t == "SIM_STATE":
            self._sim_state_seen = True
            q = _unit_quat(msg.q1, msg.q2, msg.q3, msg.q4)
            lat = msg.lat_int * 1e-7 if getattr(msg, "lat_int", 0) else float(msg.lat)
            lon = msg.lon_int * 1e-7 if getattr(msg, "lon_int", 0) else float(msg.lon)
            if q is None or not all(math.isfinite(v) for v in (lat, lon, msg.alt)):
                self.invalid += 1
                return None
            p = self._smoother.update(self._geodetic(lat, lon, float(msg.alt)),
                                      (float(msg.vn), float(msg.ve), float(msg.vd)), now_ns)
            return MavlinkPose("simstate", p, q, self._t_boot_ns)
        elif source == "simstate" and t == "SIMSTATE" and not self._sim_state_seen:
            if self._local is None:
                return None  # no Down yet
            if not all(math.isfinite(v) for v in (msg.roll, msg.pitch, msg.yaw)):
                self.invalid += 1
                return None
            # SIMSTATE has no altitude: horizontal truth, Down from the vehicle's estimate.
            north, east, _ = self._geodetic(msg.lat * 1e-7, msg.lng * 1e-7, 0.0)
            q = quat_from_euler(float(msg.roll), float(msg.pitch), float(msg.yaw))
            return MavlinkPose("simstate", (north, east, self._local[2]), q, self._t_boot_ns)
        return None


@dataclass
class BridgeStats:
    received: int = 0
    published: int = 0
    rate_limited: int = 0
    requests_sent: int = 0
    acks: dict[int, int] = field(default_factory=dict)
    """COMMAND_ACK results of our SET_MESSAGE_INTERVAL commands, by MAV_RESULT."""
    source: str | None = None
    last_seq: int = -1

    def as_dict(self) -> dict:
        return {
            "received": self.received,
            "published": self.published,
            "rate_limited": self.rate_limited,
            "requests_sent": self.requests_sent,
            "acks": dict(self.acks),
            "source": self.source,
            "last_seq": self.last_seq,
        }


class MavlinkMocapBridge:
    """One MAVLink connection in, one Zenoh publisher out. Context manager; ``poll()`` does the work."""

    def __init__(
        self,
        cfg: MocapFromMavlinkConfig,
        *,
        session: zenoh.Session | None = None,
        clock_ns=time.time_ns,
    ) -> None:
        self.cfg = cfg
        self._clock_ns = clock_ns
        self.stats = BridgeStats()
        self._assembler = PoseAssembler(cfg.source, cfg.auto_wait_s, cfg.smooth_tau_s)
        self._min_period_ns = round(0.5e9 / cfg.rate_hz)
        self._last_pub_mono: int | None = None
        self._last_request_mono: int | None = None
        self._seq = 0
        self._own_session = session is None
        if session is None:
            listen = cfg.zenoh_listen or (() if cfg.zenoh_connect else DEFAULT_LISTEN)
            session = open_session(listen, cfg.zenoh_connect, cfg.zenoh_config)
        self._session = session
        self._conn = None
        try:
            self._publisher = session.declare_publisher(pose_key(cfg.body), express=True)
            self._conn = mavutil.mavlink_connection(
                cfg.mavlink, source_system=cfg.source_system, source_component=cfg.source_component
            )
        except Exception:
            self.close()
            raise

    @property
    def source(self) -> str | None:
        return self._assembler.source

    def request_streams(self) -> None:
        """SET_MESSAGE_INTERVAL for every message the source needs (the only thing the bridge ever sends)."""
        interval_us = 1e6 / self.cfg.rate_hz
        for msg_id in REQUESTED_MESSAGES[self._assembler.source or "auto"]:
            self._conn.mav.command_long_send(
                self.cfg.target_system,
                self.cfg.target_component,
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                float(msg_id),
                float(interval_us),
                0,
                0,
                0,
                0,
                0,
            )
            self.stats.requests_sent += 1

    def poll(self, timeout_s: float = 0.05) -> int:
        """Handle the messages that arrive within ``timeout_s``; returns the number of poses published."""
        mono = time.monotonic_ns()
        if self.stats.published == 0 and (
            self._last_request_mono is None or mono - self._last_request_mono >= self.cfg.request_retry_s * 1e9
        ):
            self.request_streams()
            self._last_request_mono = mono
        published = 0
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            msg = self._conn.recv_match(blocking=remaining > 0, timeout=max(remaining, 0.0))
            if msg is None:
                break
            published += self._handle(msg)
            if remaining <= 0:
                break
        return published

    def _handle(self, msg) -> int:
        if msg.get_type() == "BAD_DATA":
            return 0
        if msg.get_srcSystem() != self.cfg.target_system:
            return 0
        if self.cfg.target_component and msg.get_srcComponent() != self.cfg.target_component:
            return 0
        t_receive = self._clock_ns()
        self.stats.received += 1
        if msg.get_type() == "COMMAND_ACK" and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.stats.acks[msg.result] = self.stats.acks.get(msg.result, 0) + 1
            return 0
        pose = self._assembler.feed(msg, t_receive)
        self.stats.source = self._assembler.source
        if pose is None:
            return 0
        mono = time.monotonic_ns()
        if self._last_pub_mono is not None and mono - self._last_pub_mono < self._min_period_ns:
            self.stats.rate_limited += 1
            return 0
        if self.cfg.stamp == "boot":
            if pose.t_boot_ns is None:
                return 0
            t_capture = t_publish = pose.t_boot_ns
        else:
            t_capture = t_receive
            t_publish = self._clock_ns()
        sample = PoseSample(self._seq, t_capture, t_publish, True, pose.position_ned, pose.q_frd_ned)
        self._publisher.put(encode_pose(sample))
        self.stats.last_seq = self._seq
        self._seq = (self._seq + 1) % SEQ_MODULUS
        self._last_pub_mono = mono
        self.stats.published += 1
        return 1

    def close(self) -> None:
        if getattr(self, "_publisher", None) is not None:
            self._publisher.undeclare()
            self._publisher = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._own_session and self._session is not None:
            self._session.close()
        self._session = None

    def __enter__(self) -> MavlinkMocapBridge:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run(
    cfg: MocapFromMavlinkConfig,
    *,
    session: zenoh.Session | None = None,
    stop: threading.Event | None = None,
) -> dict:
    """Bridge until ``stop`` is set, ``cfg.duration_s`` elapsed or Ctrl-C; returns the counters."""
    deadline = None if cfg.duration_s is None else time.monotonic() + cfg.duration_s
    with MavlinkMocapBridge(cfg, session=session) as bridge:
        try:
            while not (stop is not None and stop.is_set()) and (deadline is None or time.monotonic() < deadline):
                bridge.poll(0.05)
        except KeyboardInterrupt:
            pass
        return bridge.stats.as_dict()
