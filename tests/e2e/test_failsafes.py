"""Each failsafe triggered against the simulated vehicle, and the action seen on it.

Over real MAVLink + Zenoh where the trigger or the action is on the wires: hostile poses from a third Zenoh peer, the
mocap going silent or untracked (one flight per flavour), a second client on the vehicle's TCP port, signals and a
killed process, the real-time ones. The loop's own failsafes on what it computes (geofence, tilt, thrust saturation,
a NaN command) fly in memory (tests/e2e/conftest.py: the same lockstep flight bit for bit, a fraction of the CPU)."""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

from controllers import registry
from controllers.types import Command
from interfaces.mavlink import mavlink as M
from interfaces.mavlink import mavutil
from interfaces.pose_wire import PoseSample, encode_pose, pose_key
from interfaces.zenoh_session import open_session
from offboard.config import OffboardConfig, ThrustConfig
from offboard.failsafe import Geofence
from offboard.flight_log import read_flight_log
from offboard.missions import SetpointMission
from tests.conftest import free_tcp_port, free_udp_port
from tools.demo import merge, to_toml, vehicle_process, vehicle_settings

SHORT = SetpointMission([(0.0, 2.0, 1.0), (20.0, 4.0, 1.0)], 30.0, (-2.0, 1.0))
ONE_STEP = SetpointMission([(0.0, 2.0, 1.0)], 10.0, (-2.0, 1.0))
"""SHORT's first segment: take-off, a 4 m step and its settling, landing."""


def kinds(result) -> set[str]:
    return {f["kind"] for f in result.failsafes}


def modes_after(result, event_type: str, value: str) -> list[str]:
    """Vehicle modes logged after the first event of ``event_type`` whose 'to'/'kind' is ``value``."""
    log = read_flight_log(result.log_path)
    t0 = next(e["t"] for e in result.events if e["type"] == event_type and value in (e.get("to"), e.get("kind")))
    return [t["inputs"]["mode"] for t in log.ticks if t["t"] > t0]


def _land_mode(autopilot: str) -> str:
    return "LAND"


# ------------------------------------------------------------------------------------------------ mocap
class Injector:
    """A third Zenoh peer publishing hostile payloads on the vehicle's pose key, every ``period_s``."""

    def __init__(self, endpoint: str, body: str = "pvtol", period_s: float = 0.003) -> None:
        self.endpoint, self.key, self.period_s = endpoint, pose_key(body), period_s
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _payloads(self) -> list[bytes]:
        nan_pos = struct.pack("<BBHIqq3d4d", 1, 1, 0, 7, 0, 0, math.nan, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        bad_q = encode_pose(PoseSample(8, 0, 0, True, (0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0)))[:48] + struct.pack(
            "<4d", 2.0, 0.0, 0.0, 0.0)
        stale = encode_pose(PoseSample(0, 0, 0, True, (9.0, 0.0, -9.0), (1.0, 0.0, 0.0, 0.0)))
        wrong_version = b"\x02" + stale[1:]
        return [nan_pos, bad_q, stale, wrong_version, b"\x01" * 13]

    def _run(self) -> None:
        with open_session(connect=[self.endpoint]) as session:
            pub = session.declare_publisher(self.key)
            payloads = self._payloads()
            while not self._stop.is_set():
                for p in payloads:
                    pub.put(p)
                    self.sent += 1
                time.sleep(self.period_s)

    def __enter__(self) -> Injector:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5)


def test_hostile_poses_are_rejected_and_the_flight_completes(fly, monkeypatch):
    endpoints: list[str] = []
    import tools.demo as demo

    real_fly_config = demo.fly_config

    def spy(*a, **kw):
        endpoints.append(kw["zenoh_endpoint"])
        return real_fly_config(*a, **kw)

    monkeypatch.setattr(demo, "fly_config", spy)
    holder: dict = {}

    def on_status(s: dict) -> None:
        # Start the injector once the vehicle's Zenoh endpoint exists (the flight has begun).
        if "inj" not in holder and endpoints:
            holder["inj"] = Injector(endpoints[0]).__enter__()

    try:
        # NS: Eq. 9 holds the altitude within ~1 cm on the realistic vehicle, so a junk pose reaching the estimate
        # would show (the HSC's own altitude wanders by 7 cm there). One segment: junk payloads arrive from
        # take-off to landing (every ~3 ms of wall time, each kind), so every check rejects many; a second segment
        # would add only CPU.
        result, summary = fly("ns", mission=ONE_STEP, on_status=on_status)
    finally:
        if "inj" in holder:
            holder["inj"].__exit__(None, None, None)
    assert holder["inj"].sent > 100
    assert result.outcome == "completed", summary
    rejects = result.counters["mocap_rejects"]
    for reason in ("nonfinite", "quaternion", "version", "size"):
        assert rejects.get(reason, 0) > 0, rejects
    assert rejects.get("stale_seq", 0) + rejects.get("time_backwards", 0) > 0, rejects
    assert summary["metrics"]["max_abs_z_error_m"] < 0.05  # the junk never reached the estimate


def test_mocap_lost_triggers_autopilot_land(fly):
    # The emulator goes silent at t = 14 s of vehicle time (mission under way) for good.
    result, summary = fly("hsc", mission=SHORT, vehicle={"mocap": {"dropouts": [[14.0, 100.0, "silent"]]}})
    assert result.outcome == "failsafe", summary
    assert "mocap_stale" in kinds(result)
    modes = modes_after(result, "state", "failsafe_land")
    assert any("LAND" in (m or "") for m in modes), set(modes)
    assert result.final_state == "done"  # the autopilot landed and disarmed


def test_untracked_mocap_triggers_land_on_ardupilot(fly):
    result, summary = fly("ns", autopilot="ardupilot", mission=SHORT,
                          vehicle={"mocap": {"dropouts": [[14.0, 100.0, "untracked"]]}})
    assert result.outcome == "failsafe", summary
    assert "mocap_stale" in kinds(result)
    modes = modes_after(result, "state", "failsafe_land")
    assert any("LAND" in (m or "") for m in modes), set(modes)


# ------------------------------------------------------------------------------------------------ vehicle
@pytest.mark.realtime  # a real-time flight
def test_vehicle_reboot_in_real_time_is_attitude_stale_then_stop(fly):
    # Real time, so the loop lives through the vehicle's 2.5 s of silence: ATTITUDE is stale after 0.2 s (LAND; the
    # LAND command goes unanswered), then the fresh boot (time_boot_ms from 0, disarmed): the loop notices the
    # reboot, stops commanding and never re-arms.
    result, summary = fly("ns", mission=SHORT, lockstep=False, max_duration_s=60.0,
                          vehicle={"sim": {"reboot_at_s": 9.0, "reboot_duration_s": 2.5}})
    assert [f["kind"] for f in result.failsafes][:1] == ["attitude_stale"], summary
    reboot = [e for e in result.events if e["type"] == "vehicle_reboot"]
    assert len(reboot) == 1 and result.counters["vehicle_reboots"] == 1
    stale_t = result.failsafes[0]["t"]
    assert 2.0 < reboot[0]["t"] - stale_t < 3.5  # the 2.5 s of silence, give or take the machine
    assert result.final_state == "done"
    assert any("vehicle rebooted" in (e.get("reason") or "") for e in result.events if e["type"] == "state")
    log = read_flight_log(result.log_path)
    assert all(t["command"] is None for t in log.ticks if t["t"] >= reboot[0]["t"])  # no law after the reboot
    assert log.ticks[-1]["t"] - reboot[0]["t"] < 0.1  # the run ends there: nothing is re-armed


@pytest.mark.realtime  # a real-time flight: its timing is the wall clock's
def test_heartbeat_lost_lands(tmp_path):
    """Real time; a relay between the vehicle and the loop starts dropping the vehicle's HEARTBEATs mid-mission (the
    rest of the telemetry keeps flowing): heartbeat_lost after 3 s, and the autopilot is asked to LAND."""
    from offboard.fly import run as fly_run
    from sim_bridge.udp_relay import LossyRelay
    from tools.demo import fly_config, wait_listening

    off_port, local_port = free_udp_port(), free_udp_port()
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    cfg = fly_config("hsc", params="sim", udp_port=off_port, zenoh_endpoint=endpoint, lockstep=False,
                     autopilot="px4")
    blocked: dict = {}
    with LossyRelay(0, ("127.0.0.1", off_port)) as relay:
        settings = vehicle_settings("px4", udp_port=relay.listen_port, local_port=local_port, zenoh_listen=endpoint,
                                    lockstep=False, body=cfg.body)
        with vehicle_process(to_toml(settings), tmp_path) as proc:
            wait_listening(proc, tmp_path / "vehicle.log")

            def on_status(s: dict) -> None:
                if s["state"] == "mission" and s["t"] > blocked.setdefault("t_mission", s["t"]) + 2.0 \
                        and "t" not in blocked:
                    relay.block("down", [M.MAVLINK_MSG_ID_HEARTBEAT])
                    blocked["t"] = s["t"]

            result = fly_run(cfg, mission=SetpointMission([(0.0, 2.0, 1.0)], 8.0, (-2.0, 1.0)),
                             log_path=tmp_path / "hb.mcap", on_status=on_status, max_duration_s=60.0)
        counts = relay.counters.as_dict()
    assert "t" in blocked and counts["blocked"]["down"] >= 1
    assert result.outcome == "failsafe"
    first = result.failsafes[0]
    assert first["kind"] == "heartbeat_lost", result.failsafes
    # heartbeat_timeout_s (3 s) after the last one that got through, which came up to one 1 Hz period before the
    # block (and the machine may be loaded)
    assert 1.9 < first["t"] - blocked["t"] < 4.3
    # The mode is in the HEARTBEAT, which is blocked: the landing shows in the telemetry that still flows.
    log = read_flight_log(result.log_path)
    t_land = next(e["t"] for e in result.events if e["type"] == "state" and e["to"] == "failsafe_land")
    assert max(t["estimate"]["z"] for t in log.ticks if t["estimate"] and t["t"] <= t_land) > 0.8  # flying at 1 m
    assert log.ticks[-1]["estimate"]["z"] < 0.05 and log.ticks[-1]["inputs"]["landed_state"] == 1  # on the ground


# ------------------------------------------------------------------------------------------------ geofence, thrust
def test_geofence_breach_lands(fly):
    base = OffboardConfig()
    base = replace(base, failsafe=replace(base.failsafe, geofence=Geofence(x_max_m=3.0)))
    result, summary = fly("hsc", mission=SHORT, base=base, transport="memory")
    assert result.outcome == "failsafe", summary
    assert kinds(result) == {"geofence"}
    breach = next(f for f in result.failsafes if f["kind"] == "geofence")
    assert "x_max_m" in breach["detail"]
    assert any("LAND" in (m or "") for m in modes_after(result, "state", "failsafe_land"))


def test_tilt_beyond_the_limit_lands(fly):
    # NLB through the autopilot's attitude loop (type_mask 7) on an airframe 40x heavier in pitch than the autopilot
    # is tuned for (the paper's J = 1 kg m^2 on PX4 SIH's tuning for 0.025) overshoots: it pitched to 37 deg and
    # crashed with the default 60 deg limit (docs/flying/the-loop.md, failsafes). A limit just above the 35 deg
    # setpoint envelope catches it.
    base = OffboardConfig()
    base = replace(base, attitude=replace(base.attitude, torque_setpoint="attitude"),
                   failsafe=replace(base.failsafe, tilt_limit_deg=36.0))
    result, summary = fly("nlb", mission=SHORT, base=base, transport="memory",
                          vehicle={"airframe": {"inertia_scale": 40.0}})
    assert result.outcome == "failsafe", summary
    assert [f["kind"] for f in result.failsafes][0] == "tilt"
    assert "36.0 deg" in result.failsafes[0]["detail"]
    assert any("LAND" in (m or "") for m in modes_after(result, "failsafe", "tilt"))


def test_thrust_saturated_too_long_lands(fly):
    # The vehicle needs 0.65 to hover but reports MPC_THR_HOVER = 0.5, and we allow at most 0.6: it cannot climb.
    # NS: its classical altitude loop (Eq. 9) keeps raising u1 with the error; the HSC's u1 is bounded by design
    # (sigma1_z + sigma2_z above g, thrust <= 0.52 here), so it could not saturate.
    base = replace(OffboardConfig(), thrust=ThrustConfig(thrust_max=0.6))
    result, summary = fly("ns", mission=SHORT, base=base, transport="memory",
                          vehicle={"airframe": {"hover_thrust": 0.65}, "params": [["MPC_THR_HOVER", 0.5]]})
    assert result.outcome == "failsafe", summary
    assert "thrust_saturated" in kinds(result)
    assert result.stats.thrust_clamps > 250  # > 1 s at 250 Hz before it fired


def test_thrust_limits_below_hover_abort_before_arming(fly):
    result, summary = fly("hsc", mission=SHORT, base=replace(OffboardConfig(), thrust=ThrustConfig(thrust_max=0.45)))
    assert result.outcome == "aborted"
    error = next(e for e in result.events if e["type"] == "error")
    assert "hover_thrust=0.5" in error["reason"] and "thrust_max=0.45" in error["reason"]
    log = read_flight_log(result.log_path)
    assert not any(t["inputs"]["armed"] for t in log.ticks)


# ------------------------------------------------------------------------------------------------ NaN command
class NanAfter:
    """HSC until mission time 3 s, then NaN: a law bug the loop must never forward."""

    name = "nan_after"
    presets = ("sim",)

    def __init__(self) -> None:
        self._hsc = registry.get("hsc")

    def preset(self, name):
        return self._hsc.preset(name)

    def compute(self, t, state, ref, params):
        if ref.x_d > 1.5 and t > 3.0:
            return Command(math.nan, math.nan)
        return self._hsc.compute(t, state, ref, params)


def test_nan_command_is_never_sent_and_lands(fly, monkeypatch):
    from types import MappingProxyType

    monkeypatch.setattr(registry, "LAWS", MappingProxyType({**registry.LAWS, "nan_after": NanAfter()}))
    result, summary = fly("nan_after", mission=SHORT, transport="memory")
    assert result.outcome == "failsafe", summary
    assert "command_nonfinite" in kinds(result)
    log = read_flight_log(result.log_path)
    sent = [t["setpoint"] for t in log.ticks if t["setpoint"] is not None]
    assert sent and all(math.isfinite(v) for sp in sent for v in (*sp["q_frd_ned"], sp["thrust"]))


# ------------------------------------------------------------------------------------------------ second client
class GroundStation:
    """A second MAVLink client on the vehicle's TCP port (as QGroundControl would be)."""

    def __init__(self, port: int, connect_timeout_s: float = 15.0) -> None:
        deadline = time.monotonic() + connect_timeout_s
        while True:  # the vehicle process may still be starting its TCP server (slow on a loaded machine)
            try:
                self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                                       source_component=190)
                break
            except ConnectionRefusedError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        self.mode = None
        self.armed = False
        self.alt = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        # A ground station asks for what it shows: ArduPilot streams nothing unasked on a port whose SRn_ (MAVn_)
        # rates are 0 (GCS_Common.cpp), PX4 streams LOCAL_POSITION_NED on its own.
        for _ in range(3):
            self.conn.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                            float(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED), 1e5, 0, 0, 0, 0, 0)
            time.sleep(0.05)

    def _read(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is None:
                continue
            if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
                self.mode = mavutil.mode_string_v10(m)
                self.armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            elif m.get_type() == "LOCAL_POSITION_NED":
                self.alt = -m.z

    def wait(self, pred, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if pred():
                return True
            time.sleep(0.02)
        return False

    def set_mode(self, autopilot: str, mode: str) -> None:
        if autopilot == "px4":
            main, sub = {"hold": (4, 3), "land": (4, 6)}[mode]
            params = (1, main, sub)
        else:
            params = (1, {"hold": 2, "land": 9}[mode], 0)
        self.conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, *params, 0, 0, 0, 0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_pilot_takes_over_from_a_second_client(fly, autopilot):
    gcs_port = free_tcp_port()
    gcs: dict = {}

    def on_status(s: dict) -> None:
        if "g" not in gcs:
            gcs["g"] = GroundStation(gcs_port)
        g = gcs["g"]
        if s["state"] == "mission" and s["t"] > 9.0 and "sent" not in gcs:
            g.set_mode(autopilot, "hold")  # the pilot switches to a hold mode mid-mission
            gcs["sent"] = s["t"]
        if s["state"] == "pilot_override" and "landing" not in gcs:
            g.set_mode(autopilot, "land")  # ...and later lands it by hand
            gcs["landing"] = s["t"]

    try:
        result, summary = fly("hsc", autopilot=autopilot, mission=SHORT, on_status=on_status,
                              vehicle={"mavlink": {"tcp_port": gcs_port}})
    finally:
        if "g" in gcs:
            gcs["g"].close()
    assert result.outcome == "pilot_override", summary
    assert result.final_state == "done"
    log = read_flight_log(result.log_path)
    override = [t for t in log.ticks if t["state"] == "pilot_override"]
    assert len(override) > 50
    # Stop commanding: the law no longer runs, nothing but idle answers (lockstep sync) after the takeover.
    assert all(t["command"] is None for t in override)
    assert all(t["setpoint"] is None or t["setpoint"]["thrust"] == 0.0 for t in override)
    assert not any(t["inputs"]["in_offboard"] for t in override[5:])


def test_killed_loop_vehicle_lands_on_its_own(tmp_path):
    """SIGKILL the `pvtol fly` process mid-flight: the vehicle's own offboard-loss failsafe lands and disarms it,
    and the loop's flight log is still readable up to (almost) the kill."""
    udp, local, gcs_port = free_udp_port(), free_udp_port(), free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    settings = merge(vehicle_settings("px4", udp_port=udp, local_port=local, zenoh_listen=endpoint, lockstep=True),
                     {"mavlink": {"tcp_port": gcs_port}})
    log_path = tmp_path / "killed.mcap"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    with vehicle_process(to_toml(settings), tmp_path):
        fly_proc = subprocess.Popen(
            [sys.executable, "-m", "tools.cli", "fly", "--controller", "hsc", "--lockstep", "--mavlink",
             f"udpin:127.0.0.1:{udp}", "--zenoh-connect", endpoint, "--log", str(log_path)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        g = None
        try:
            time.sleep(1.0)
            g = GroundStation(gcs_port)
            assert g.wait(lambda: g.alt > 0.8 and g.mode == "OFFBOARD", 60), (g.mode, g.alt)
            time.sleep(0.5)
            fly_proc.send_signal(signal.SIGKILL)
            fly_proc.wait(5)
            t_kill = time.monotonic()
            assert g.wait(lambda: "LAND" in (g.mode or ""), 10), g.mode
            assert g.wait(lambda: not g.armed, 30), (g.mode, g.alt)
            assert g.alt < 0.1
            assert time.monotonic() - t_kill < 30
        finally:
            if fly_proc.poll() is None:
                fly_proc.kill()
            if g is not None:
                g.close()
    log = read_flight_log(log_path)
    assert log.truncated  # killed: no footer
    assert any(t["state"] == "takeoff" or t["state"] == "mission" for t in log.ticks)


def _fly_cli(udp, endpoint, log_path, *extra):
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    return subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "fly", "--controller", "ns", "--json", "--mavlink",
         f"udpin:127.0.0.1:{udp}", "--zenoh-connect", endpoint, "--log", str(log_path), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)


def test_sigint_mid_mission_hands_the_vehicle_to_the_autopilot_land_and_exits_within_seconds(tmp_path):
    """SIGINT to `pvtol fly` mid-mission (issue 10: a flight program must always be stoppable): it asks the
    autopilot for its LAND, exits within a few seconds (1, mission not completed), and the autopilot lands and
    disarms by itself."""
    udp, local, gcs_port = free_udp_port(), free_udp_port(), free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    settings = merge(vehicle_settings("ardupilot", udp_port=udp, local_port=local, zenoh_listen=endpoint,
                                      lockstep=True), {"mavlink": {"tcp_port": gcs_port}})
    log_path = tmp_path / "stopped.mcap"
    with vehicle_process(to_toml(settings), tmp_path):
        fly_proc = _fly_cli(udp, endpoint, log_path, "--lockstep")
        g = None
        try:
            time.sleep(1.0)
            g = GroundStation(gcs_port)
            assert g.wait(lambda: g.alt > 0.9 and g.mode == "GUIDED_NOGPS", 60), (g.mode, g.alt)
            t_sig = time.monotonic()
            fly_proc.send_signal(signal.SIGINT)
            out, err = fly_proc.communicate(timeout=30)
            exit_s = time.monotonic() - t_sig
            assert g.wait(lambda: g.mode == "LAND", 10), g.mode
            assert g.wait(lambda: not g.armed, 60), (g.mode, g.alt)
            assert g.alt < 0.1
        finally:
            if fly_proc.poll() is None:
                fly_proc.kill()
            if g is not None:
                g.close()
    assert exit_s < 5.0, (exit_s, err[-500:])
    assert fly_proc.returncode == 1
    summary = json.loads(out)
    assert summary["outcome"] == "aborted" and summary["final_state"] == "done"
    assert summary["autopilot"] == "ardupilot"  # detected from the heartbeat
    log = read_flight_log(log_path)
    transitions = [(e["from"], e["to"], e["reason"]) for e in log.events if e["type"] == "state"]
    assert transitions[-2][0] in ("takeoff", "mission") and transitions[-2][1] == "stopping"
    assert "stop requested" in transitions[-2][2]
    assert transitions[-1][:2] == ("stopping", "done") and "answered" in transitions[-1][2]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_a_stop_signal_ends_pvtol_fly_at_once_while_it_waits_for_a_vehicle(tmp_path, sig):
    """No vehicle at all (WAIT_INPUTS, the link never hears anything): one signal ends it at once, exit 1."""
    fly_proc = _fly_cli(free_udp_port(), f"tcp/127.0.0.1:{free_tcp_port()}", tmp_path / "waiting.mcap")
    try:
        # The flight log is opened after the signal handlers are installed (tools/commands/fly.py): from then on a
        # signal is the program's to handle (a fixed sleep lost the race on a loaded machine: killed by the default
        # handler during the imports).
        deadline = time.monotonic() + 60.0
        while not (tmp_path / "waiting.mcap").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)  # Zenoh session, link: then the loop waits for inputs
        t_sig = time.monotonic()
        fly_proc.send_signal(sig)
        out, err = fly_proc.communicate(timeout=20)
        exit_s = time.monotonic() - t_sig
    finally:
        if fly_proc.poll() is None:
            fly_proc.kill()
    assert exit_s < 3.0, (exit_s, err[-500:])
    assert fly_proc.returncode == 1
    summary = json.loads(out)
    assert summary["outcome"] == "aborted" and summary["final_state"] == "aborted" and summary["landing"] is None


def test_the_watchdog_ends_the_program_when_something_outside_the_loop_blocks():
    """A stop that the loop never sees (blocked elsewhere): the process exits by force, 1.5 s after a second
    signal, at once after a third (tools/commands/fly.py StopFlag)."""
    from tools.commands.fly import SECOND_STOP_GRACE_S, StopFlag

    exits = []
    flag = StopFlag(exit_fn=exits.append)
    flag.trigger(signal.SIGINT)
    flag.trigger(signal.SIGINT)
    time.sleep(SECOND_STOP_GRACE_S + 0.5)
    assert exits == [128 + signal.SIGINT]  # the second signal's 1.5 s watchdog (the first one's 8 s still runs)
    flag.trigger(signal.SIGTERM)
    assert exits[-1] == 128 + signal.SIGTERM and flag.count == 3
    flag.close()
