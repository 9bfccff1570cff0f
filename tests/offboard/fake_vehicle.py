"""A small scripted vehicle for the MavlinkLink tests, over real UDP on loopback (no fixed ports).

The fake vehicle is a pymavlink ``udpout`` connection to the link's ``udpin`` port (as PX4 SITL talks to 14540),
sending heartbeats/telemetry and answering commands and parameters from a thread. It is an in-process fake for
these unit tests only (STYLE.md point 4); the end-to-end tests fly against ``sim_bridge``.
"""

from __future__ import annotations

import struct
import threading
import time

from interfaces.mavlink import mavlink, mavutil

PX4 = mavlink.MAV_AUTOPILOT_PX4
APM = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def bytewise(i: int) -> float:
    """A PX4 INT32 parameter as it travels in the float field."""
    return struct.unpack("<f", struct.pack("<i", i))[0]


PX4_PARAMS = {
    "MPC_THR_HOVER": (0.42, mavlink.MAV_PARAM_TYPE_REAL32),
    "MAV_SYS_ID": (bytewise(1), mavlink.MAV_PARAM_TYPE_INT32),
    "COM_RC_IN_MODE": (bytewise(-1), mavlink.MAV_PARAM_TYPE_INT32),  # bit pattern of a quiet NaN
    "SYS_AUTOSTART": (bytewise(4001), mavlink.MAV_PARAM_TYPE_INT32),
}
"""A PX4 parameter table: a float and INT32s sent bytewise (a quiet NaN bit pattern among them)."""


class FakeVehicle:
    """Scripted autopilot: answers COMMAND_LONG (per-command policy), PARAM_REQUEST_READ/PARAM_SET, TIMESYNC, and
    records everything it receives."""

    def __init__(self, port, *, autopilot=PX4, sysid=1, compid=1, signing_key=None, params=None, connstr=None):
        self.conn = mavutil.mavlink_connection(
            connstr or f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid
        )
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.autopilot = autopilot
        self.params = dict(params or {})  # name -> (wire float, MAV_PARAM_TYPE)
        self.policy = {}  # command id -> callable(msg) -> list of (delay_s, result) | None (ignore)
        self.received = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    # sending ---------------------------------------------------------
    def send(self, fn_name, *args, **kw):
        with self._lock:
            getattr(self.conn.mav, fn_name)(*args, **kw)

    def raw(self, data: bytes):
        with self._lock:
            self.conn.write(data)

    def heartbeat(self, custom_mode=0, base_mode=CUSTOM, vtype=mavlink.MAV_TYPE_QUADROTOR, autopilot=None):
        self.send(
            "heartbeat_send", vtype, self.autopilot if autopilot is None else autopilot, base_mode, custom_mode,
            mavlink.MAV_STATE_ACTIVE,
        )

    def attitude(self, t_ms, roll=0.01, pitch=-0.02, yaw=0.5):
        self.send("attitude_send", t_ms, roll, pitch, yaw, 0.1, 0.2, 0.3)

    def lk(self, t_ms, seq):
        self.send("named_value_int_send", t_ms, b"lk_pose_seq", seq)

    # receiving -------------------------------------------------------
    def messages(self, mtype):
        with self._lock:
            return [m for m in self.received if m.get_type() == mtype]

    def wait_for(self, mtype, n=1, timeout=10.0, pred=lambda m: True):  # a hang guard: it returns on arrival
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            got = [m for m in self.messages(mtype) if pred(m)]
            if len(got) >= n:
                return got
            time.sleep(0.005)
        raise AssertionError(f"fake vehicle got {len(self.messages(mtype))} {mtype}, wanted {n}")

    def _run(self):
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.02)
            except Exception:
                continue
            if m is None or m.get_type() == "BAD_DATA":
                continue
            with self._lock:
                self.received.append(m)
            self._answer(m)

    def _answer(self, m):
        t = m.get_type()
        if t == "COMMAND_LONG":
            policy = self.policy.get(m.command, lambda msg: [(0.0, mavlink.MAV_RESULT_ACCEPTED)])
            plan = policy(m)
            if plan is None:
                return
            for delay, result in plan:
                if delay:
                    time.sleep(delay)
                self.send(
                    "command_ack_send", m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()
                )
        elif t == "PARAM_REQUEST_READ":
            if m.param_id in self.params:
                value, ptype = self.params[m.param_id]
                self.send("param_value_send", m.param_id.encode(), value, ptype, len(self.params), 0)
        elif t == "PARAM_SET":
            self.params[m.param_id] = (m.param_value, m.param_type)
            self.send("param_value_send", m.param_id.encode(), m.param_value, m.param_type, len(self.params), 0)
        elif t == "TIMESYNC" and m.tc1 == 0:
            self.send("timesync_send", 777_000_000, m.ts1)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=1)
        self.conn.close()


def connect(link, fake, **hb):
    fake.heartbeat(**hb)
    assert link.wait_heartbeat(2.0), "link never saw the fake vehicle's heartbeat"
