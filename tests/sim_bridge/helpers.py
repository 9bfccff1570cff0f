"""Test helpers: a pymavlink client of the simulated vehicle and a scripted lockstep driver.

The client is a plain pymavlink ``udpin`` link on a free loopback port; the vehicle is configured to send there
(``udpout``), exactly the PX4 SITL layout with a non-default port. Nothing here is a mock: real UDP, real Zenoh.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

from interfaces.frames import quat_from_euler
from interfaces.mavlink import mavlink, mavutil
from sim_bridge.airframe import Airframe
from sim_bridge.config import VehicleConfig
from sim_bridge.plant import Plant
from sim_bridge.vehicle_main import VehicleServer
from tests.conftest import free_tcp_port, free_udp_port

M = mavlink


def vehicle_config(autopilot: str = "px4", *, lockstep: bool | dict = True, mocap: bool = False, **sections) -> tuple:
    """(VehicleConfig sending to a fresh client port, client port). Sections are merged into the defaults here."""
    port = free_udp_port()
    lk = {"enabled": True, "timeout_s": 0.3, **lockstep} if isinstance(lockstep, dict) else {"enabled": lockstep}
    lk.setdefault("timeout_s", 0.3)
    over = {
        "autopilot": autopilot,
        "mavlink": {"connstr": f"udpout:127.0.0.1:{port}", "udp_local_port": 0},
        "lockstep": lk,
        "mocap": {"enabled": mocap},
        "zenoh": {"listen": (f"tcp/127.0.0.1:{free_tcp_port()}",)},
    }
    for k, v in sections.items():
        if isinstance(v, dict) and isinstance(over.get(k), dict):
            over[k] = {**over[k], **v}
        else:
            over[k] = v
    return VehicleConfig().with_overrides(**over), port


@dataclass
class Observed:
    heartbeat: object = None
    attitude: object = None
    lpn: object = None
    ext: object = None
    texts: list = field(default_factory=list)
    acks: list = field(default_factory=list)
    params: dict = field(default_factory=dict)
    modes: list = field(default_factory=list)


class Client:
    """pymavlink client: receives what the vehicle sends to ``port`` and answers to where it came from."""

    def __init__(self, port: int, autopilot: str = "px4") -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=191)
        self.autopilot = autopilot
        self.seen = Observed()

    def close(self) -> None:
        self.conn.close()

    # -- receiving --------------------------------------------------------------------------------------------------
    def _note(self, m) -> None:
        t = m.get_type()
        s = self.seen
        if t == "HEARTBEAT":
            s.heartbeat = m
            mode = self.mode_name(m)
            if not s.modes or s.modes[-1] != mode:
                s.modes.append(mode)
        elif t == "ATTITUDE":
            s.attitude = m
        elif t == "LOCAL_POSITION_NED":
            s.lpn = m
        elif t == "EXTENDED_SYS_STATE":
            s.ext = m
        elif t == "STATUSTEXT":
            s.texts.append(m.text)
        elif t == "COMMAND_ACK":
            s.acks.append(m)
        elif t == "PARAM_VALUE":
            s.params[m.param_id] = m

    def mode_name(self, hb) -> str:
        if self.autopilot == "px4":
            return mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode)
        return mavutil.mode_mapping_acm.get(hb.custom_mode, str(hb.custom_mode))

    def recv(self, timeout: float = 0.05):
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_type() != "BAD_DATA":
            self._note(m)
            return m
        return None

    def wait_for(self, type_: str, timeout: float = 3.0, cond=None):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.recv(min(0.05, max(0.0, deadline - time.monotonic())))
            if m is not None and m.get_type() == type_ and (cond is None or cond(m)):
                return m
        raise AssertionError(f"no {type_} within {timeout} s")

    # -- sending ----------------------------------------------------------------------------------------------------
    def command(self, command: int, *params: float, timeout: float = 3.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, command, 0, *p)
        return self.wait_for("COMMAND_ACK", timeout, lambda m: m.command == command)

    def arm(self, arm: bool = True, force: float = 0.0):
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0, force).result

    def set_mode(self, p2: float, p3: float = 0.0):
        return self.command(M.MAV_CMD_DO_SET_MODE, float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), p2, p3).result

    def setpoint(self, time_boot_ms: int, theta: float, thrust: float, *, type_mask: int = 7, q=None, rate=0.0):
        q = list(q) if q is not None else list(quat_from_euler(0.0, theta, 0.0))
        self.conn.mav.set_attitude_target_send(time_boot_ms, 1, 1, type_mask, q, 0.0, rate, 0.0, thrust)

    def heartbeat_now(self):
        """REQUEST_MESSAGE(HEARTBEAT): the vehicle sends one at once (also while it waits at a sync point)."""
        assert self.command(M.MAV_CMD_REQUEST_MESSAGE, 0.0).result == M.MAV_RESULT_ACCEPTED
        return self.wait_for("HEARTBEAT", 2.0)

    def set_interval(self, msg_id: int, hz: float):
        return self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), 1e6 / hz if hz > 0 else -1.0).result


NO_SETPOINT = "no-setpoint"
"""A tick result that answers the sync point with a SET_ATTITUDE_TARGET the vehicle refuses (THROTTLE_IGNORE): the
clock advances but the offboard stream does not (the vehicle counts any SET_ATTITUDE_TARGET as the answer)."""


class LockstepDriver:
    """Answers every ATTITUDE sync point of a lockstep vehicle (docs/contracts.md, client side).

    ``tick(T_s) -> (theta_sp, thrust) | None`` runs at every sync point (None: idle setpoint, thrust 0, level);
    it may call ``client.command(...)`` (the vehicle acknowledges without advancing). Everything the vehicle sends is
    recorded in ``client.seen``; ``trace`` keeps (T_ms, LPN z, ATTITUDE pitch) per tick.
    """

    def __init__(self, client: Client, rate_hz: float = 250.0, *, request_rate: bool = True) -> None:
        """``request_rate=False``: never ask for ATTITUDE at ``rate_hz`` (the vehicle must send it anyway)."""
        self.client = client
        self.rate_hz = rate_hz
        self.T_ms = -1
        self.trace: list[tuple[int, float, float, float]] = []
        self.lk_seq: int | None = None
        self._rate_set = not request_rate

    def step(self, tick, timeout: float = 3.0) -> int:
        """Wait for the next sync point, run ``tick``, answer; returns T_ms."""
        c = self.client
        deadline = time.monotonic() + timeout
        while True:
            m = c.recv(0.05)
            if m is None:
                if time.monotonic() > deadline:
                    raise AssertionError("no ATTITUDE sync point from the vehicle")
                continue
            t = m.get_type()
            if t == "NAMED_VALUE_INT" and m.name in ("lk_pose_seq", "lk_pose_se"):
                self.lk_seq = m.value
            if t == "ATTITUDE" and m.time_boot_ms > self.T_ms:
                break
        self.T_ms = T = m.time_boot_ms
        if not self._rate_set:
            self._rate_set = True
            assert c.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, self.rate_hz) == M.MAV_RESULT_ACCEPTED
        out = tick(T / 1000.0)
        if out is None:
            c.setpoint(T, 0.0, 0.0)
        elif out is NO_SETPOINT:
            c.setpoint(T, 0.0, 0.0, type_mask=7 | 64)
        else:
            c.setpoint(T, *out)
        lpn = c.seen.lpn
        self.trace.append((T, lpn.z if lpn else math.nan, lpn.vz if lpn else math.nan, m.pitch))
        return T

    def run_until(self, t_end_s: float, tick, stop=None) -> None:
        while True:
            T = self.step(tick)
            if t_end_s <= T / 1000.0 or (stop is not None and stop()):
                return


def start_vehicle(cfg: VehicleConfig) -> VehicleServer:
    return VehicleServer(cfg).start()


def hover_thrust_for(theta: float, hover: float = 0.5) -> float:
    return hover / math.cos(theta)


def running_vehicle(autopilot: str, params) -> Iterator[tuple[VehicleServer, Client]]:
    """A fixture's body (``yield from``): a started lockstep vehicle with ``params`` and a client; both closed."""
    cfg, port = vehicle_config(autopilot, params=params)
    client = Client(port, autopilot)
    vehicle = start_vehicle(cfg)
    yield vehicle, client
    vehicle.stop()
    vehicle.close()
    client.close()


def listed_param_names(c: Client, vehicle: VehicleServer, timeout_s: float = 2.0) -> set[str]:
    """PARAM_REQUEST_LIST, then the names of the PARAM_VALUEs that came (all the vehicle's, or those in time)."""
    c.conn.mav.param_request_list_send(1, 1)
    deadline = time.monotonic() + timeout_s
    while len(c.seen.params) < len(vehicle.params) and time.monotonic() < deadline:
        c.recv(0.05)
    return set(c.seen.params)


def altitude_up(c: Client) -> float:
    """Height above the start from the last LOCAL_POSITION_NED (0 before one arrived)."""
    return -c.seen.lpn.z if c.seen.lpn is not None else 0.0


def climb_rate_up(c: Client) -> float:
    """Upward speed from the last LOCAL_POSITION_NED (0 before one arrived)."""
    return -c.seen.lpn.vz if c.seen.lpn is not None else 0.0


def assert_airframe_steps_as_the_plant(params, seed: int, steps: int) -> tuple[Airframe, Plant]:
    """Random (u1, u2) in the air from one state: the airframe's state and motor forces equal the plant's, float
    for float, at every 1 ms step. Returns both for further checks."""
    state = (0.3, -0.2, 50.0, 0.4, 0.05, -0.1)
    forces = (0.5 * params.m * params.g,) * 2
    plant = Plant(params, state, motor_forces=forces)
    af = Airframe(params, 0.5, state, forces)
    rng = random.Random(seed)
    for _ in range(steps):
        u1 = rng.uniform(0.0, 2.5 * params.m * params.g)
        u2 = rng.uniform(-1.5, 1.5)
        plant.step(u1, u2, 0.001)
        af.step(u1, u2, 0.001)
        assert af.state6 == plant.state.as_tuple()
        assert (af.f1, af.f2) == plant.motor_forces
    return af, plant
