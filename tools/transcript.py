"""MAVLink transcripts: one scripted sequence of requests, sent to a vehicle by a plain pymavlink client, and what the
vehicle answered, normalised so that two vehicles can be compared (``pvtol transcript``).

Why: the simulated vehicle was written by the same hands as the loop. Recorded against real ArduCopter and PX4
SITLs, the transcripts are committed as test data (``tests/sim_bridge/data/transcript-*.json``); the conformance tests
play the same script against ``pvtol vehicle`` and check that it answers the same way (issue 10), so CI keeps the
simulated vehicle honest without a SITL binary.

What the script asks, in order (``STEPS``): the heartbeat; which telemetry comes unasked; SET_MESSAGE_INTERVAL for
the streams the loop needs (and an absurdly fast one: is it capped?); the parameters the loop reads; a parameter
that does not exist; what a ground station asks besides flying (``tools.transcript_clients``: PING, mission counts,
MAVFTP, an unknown PARAM_SET, HOME_POSITION, the pre-arm bit); the offboard mode without a setpoint stream; after
1.5 s of idle setpoints, the offboard mode, arming in it, the landed state at thrust 0 on the ground, what the
autopilot does when the setpoints stop (offboard loss), disarming; the autopilot's LAND mode. Each step records
ACK results by name, rates as classes (``none``, ``<1 Hz``, ``~N Hz`` rounded), parameter values and types, and the
mode the heartbeat shows: what a client acts on, not timings to the millisecond.
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from pathlib import Path

from interfaces.mavlink import mavlink as M
from interfaces.mavlink import mavutil
from offboard import autopilot_flavour as af
from tools.transcript_clients import client_steps

QUIET = {"HEARTBEAT", "STATUSTEXT", "COMMAND_ACK", "PARAM_VALUE", "TIMESYNC", "BAD_DATA", "MESSAGE_INTERVAL"}
"""Messages that are not telemetry streams (or that the probe itself provoked)."""

PARAMS = {af.PX4: ("MPC_THR_HOVER", "COM_OF_LOSS_T", "COM_DISARM_LAND", "COM_OBL_RC_ACT"),
          af.ARDUPILOT: ("MOT_THST_HOVER", "GUID_OPTIONS", "GUID_TIMEOUT", "ATC_ANGLE_BOOST", "DISARM_DELAY")}


RATE_CLASSES = (1, 2, 5, 10, 20, 30, 50, 100, 200, 250, 500, 1000, 2000)


def rate_class(n: int, seconds: float) -> str:
    """A measured rate as a class two vehicles can share: ``none``, ``<1 Hz`` or ``~N Hz`` with N the nearest (on a
    log scale) of ``RATE_CLASSES``, so 45 and 55 Hz are both ``~50 Hz``."""
    if n == 0:
        return "none"
    hz = n / seconds
    if hz < 0.75:
        return "<1 Hz"
    nearest = min(RATE_CLASSES, key=lambda c: abs(math.log(hz / c)))
    return f"~{nearest} Hz"


class Probe:
    """A pymavlink client for one vehicle (``connstr``); every request waits a bounded time for its answer."""

    def __init__(self, connstr: str, *, target_system: int = 1, target_component: int = 1) -> None:
        self.conn = mavutil.mavlink_connection(connstr, source_system=245, source_component=190)
        self.ts, self.tc = target_system, target_component
        self.flavour = af.UNKNOWN

    def close(self) -> None:
        self.conn.close()

    def _recv(self, timeout: float, types=None):
        msg = self.conn.recv_match(type=types, blocking=True, timeout=timeout)
        if msg is not None and (msg.get_srcSystem() != self.ts or msg.get_srcComponent() != self.tc):
            return None
        return msg

    def collect(self, seconds: float) -> Counter:
        """Message types from the vehicle over ``seconds`` (our own heartbeat keeps a GCS link alive)."""
        seen: Counter = Counter()
        end = time.monotonic() + seconds
        next_hb = 0.0
        while (now := time.monotonic()) < end:
            if now >= next_hb:
                self.heartbeat()
                next_hb = now + 1.0
            msg = self._recv(min(0.2, end - now))
            if msg is not None:
                seen[msg.get_type()] += 1
        return seen

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def wait_heartbeat(self, timeout: float = 10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.heartbeat()
            msg = self._recv(1.0, "HEARTBEAT")
            if msg is not None:
                self.flavour = af.detect_flavour(msg.autopilot)
                return msg
        return None

    def command(self, command: int, *params: float, timeout: float = 1.5) -> str:
        """COMMAND_LONG; the ACK result by name (``TIMEOUT`` without one). IN_PROGRESS waits for the final one."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.ts, self.tc, command, 0, *p)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self._recv(end - time.monotonic(), "COMMAND_ACK")
            if msg is not None and msg.command == command:
                name = M.enums["MAV_RESULT"][msg.result].name.removeprefix("MAV_RESULT_")
                if name != "IN_PROGRESS":
                    return name
        return "TIMEOUT"

    def param(self, name: str, timeout: float = 1.5) -> dict:
        self.conn.mav.param_request_read_send(self.ts, self.tc, name.encode(), -1)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self._recv(end - time.monotonic(), "PARAM_VALUE")
            if msg is not None and msg.param_id == name:
                raw = bytes(msg.get_msgbuf()[10:14])
                value = af.decode_param_value(raw, msg.param_type, af.uses_bytewise_params(self.flavour))
                return {"value": round(float(value), 6), "type": M.enums["MAV_PARAM_TYPE"][msg.param_type].name}
        return {"value": None, "type": None}

    def mode(self) -> tuple[str, bool]:
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            msg = self._recv(1.0, "HEARTBEAT")
            if msg is not None:
                name, _ = af.decode_mode(self.flavour, msg.base_mode, msg.custom_mode, msg.type)
                return name, bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        return "no heartbeat", False

    def stream_idle(self, seconds: float, thrust: float = 0.0) -> None:
        """Level, ``thrust`` SET_ATTITUDE_TARGET at 50 Hz for ``seconds`` (what an offboard client streams)."""
        end = time.monotonic() + seconds
        next_hb = 0.0
        while (now := time.monotonic()) < end:
            if now >= next_hb:
                self.heartbeat()
                next_hb = now + 1.0
            self.conn.mav.set_attitude_target_send(int(now * 1000) & 0xFFFFFFFF, self.ts, self.tc, 7,
                                                   (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, thrust)
            self._recv(0.02)

    def landed_state(self, seconds: float = 2.0) -> str:
        end = time.monotonic() + seconds
        state = "none"
        while time.monotonic() < end:
            msg = self._recv(0.5, "EXTENDED_SYS_STATE")
            if msg is not None:
                state = af.LANDED_STATE_NAMES.get(msg.landed_state, str(msg.landed_state))
        return state


def record(connstr: str, *, prearm_timeout_s: float = 60.0) -> dict:
    """Run the script against the vehicle at ``connstr``; the transcript as a JSON-ready dict."""
    probe = Probe(connstr)
    steps: dict = {}
    try:
        hb = probe.wait_heartbeat()
        if hb is None:
            raise RuntimeError(f"no heartbeat on {connstr}")
        flavour = probe.flavour
        mode, armed = af.decode_mode(flavour, hb.base_mode, hb.custom_mode, hb.type)
        steps["heartbeat"] = {"autopilot": int(hb.autopilot), "type": int(hb.type), "mode": mode, "armed": armed}
        unasked = probe.collect(3.0)
        steps["unrequested_streams"] = {k: rate_class(v, 3.0) for k, v in sorted(unasked.items()) if k not in QUIET}
        for name, hz in (("ATTITUDE", 50.0), ("EXTENDED_SYS_STATE", 5.0), ("ATTITUDE_QUATERNION", 20.0)):
            mid = getattr(M, f"MAVLINK_MSG_ID_{name}")
            result = probe.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz)
            got = probe.collect(2.0)[name]
            steps[f"interval {name} {hz:g} Hz"] = {"ack": result, "rate": rate_class(got, 2.0)}
        result = probe.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 1.0)  # 1 us: 1 MHz
        got = probe.collect(2.0)["ATTITUDE"]
        steps["interval ATTITUDE 1 us"] = {"ack": result, "capped": got / 2.0 < 5000, "rate": rate_class(got, 2.0)}
        probe.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 1e6 / 50)
        for name in PARAMS.get(flavour, ()):
            steps[f"param {name}"] = probe.param(name)
        steps["param PVTOL_NO_SUCH"] = probe.param("PVTOL_NO_SUCH")
        steps.update(client_steps(probe))
        wait_prearm(probe, prearm_timeout_s)
        off = af.offboard_mode_params(flavour)
        ack = probe.command(M.MAV_CMD_DO_SET_MODE, *off)
        first = probe.mode()[0]
        probe.collect(2.0)  # no setpoint comes: does the autopilot stay in the mode (PX4 COM_OF_LOSS_T)?
        steps["offboard without setpoints"] = {"ack": ack, "mode": first, "mode_2s_later": probe.mode()[0]}
        _reset_mode(probe, flavour)
        probe.stream_idle(1.5)
        steps["offboard after 1.5 s of setpoints"] = {"ack": probe.command(M.MAV_CMD_DO_SET_MODE, *off),
                                                      "mode": probe.mode()[0]}
        probe.stream_idle(0.5)
        steps["arm in offboard"] = {"ack": probe.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
                                    "armed": probe.mode()[1]}
        probe.stream_idle(3.0)
        steps["armed on the ground at thrust 0"] = {"landed_state": probe.landed_state(1.0), "armed": probe.mode()[1]}
        probe.collect(3.5)  # the setpoints stop: PX4 COM_OF_LOSS_T (1 s), ArduPilot GUID_TIMEOUT (3 s)
        mode, armed = probe.mode()
        steps["setpoints stop for 3.5 s, armed on the ground"] = {"mode": mode, "armed": armed}
        probe.stream_idle(0.5)
        steps["disarm on the ground"] = {"ack": probe.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0),
                                         "armed": probe.mode()[1]}
        land = af.land_mode_params(flavour)
        steps["land mode on the ground, disarmed"] = {"ack": probe.command(M.MAV_CMD_DO_SET_MODE, *land),
                                                      "mode": probe.mode()[0]}
    finally:
        probe.close()
    return {"flavour": flavour, "connstr": connstr, "steps": steps}


def wait_prearm(probe: Probe, timeout_s: float) -> bool:
    """Until SYS_STATUS says the pre-arm checks pass (ArduCopter SITL: ~25 s after start)."""
    probe.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYS_STATUS, 5e5)
    end = time.monotonic() + timeout_s
    bit = M.MAV_SYS_STATUS_PREARM_CHECK
    while time.monotonic() < end:
        probe.heartbeat()
        msg = probe._recv(1.0, "SYS_STATUS")
        if msg is not None and not (msg.onboard_control_sensors_present & bit):
            return True  # the vehicle does not report pre-arm state: nothing to wait for
        if msg is not None and msg.onboard_control_sensors_health & bit:
            return True
    return False


def _reset_mode(probe: Probe, flavour: str) -> None:
    """Back to the boot mode family (PX4 Hold, ArduPilot STABILIZE) so the next step starts where a client does."""
    if flavour == af.PX4:
        probe.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 3)  # AUTO.LOITER
    else:
        probe.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0)  # STABILIZE


def save(transcript: dict, path: str | Path) -> None:
    Path(path).write_text(json.dumps(transcript, indent=1, sort_keys=False) + "\n")


def compare(reference: dict, candidate: dict, *, ignore: tuple[str, ...] = ()) -> list[str]:
    """Differences, one line each, of ``candidate`` from ``reference`` (steps and fields of the reference only;
    ``ignore`` lists ``step`` or ``step/field`` names that differ on purpose)."""
    out = []
    for step, fields in reference["steps"].items():
        if step in ignore:
            continue
        got = candidate["steps"].get(step)
        if got is None:
            out.append(f"{step}: missing")
            continue
        if step == "unrequested_streams":
            if set(fields) != set(got):
                out.append(f"{step}: {sorted(got)} != {sorted(fields)}")
            continue
        for key, want in fields.items():
            if f"{step}/{key}" in ignore:
                continue
            if got.get(key) != want:
                out.append(f"{step}/{key}: {got.get(key)!r} != {want!r}")
    return out
