"""Fly ``pvtol fly`` against a real autopilot's SITL: start it (``scripts/sitl/``), republish its ground truth as
mocap (``pvtol mocap-from-mavlink``), wait until it is ready to arm, fly one law, stop everything.

This is the harness of the opt-in ``sitl`` tests (``tests/sitl/``) and of ``pvtol sitl``; the binaries are the
user's (built from ArduPilot / PX4 source, paths in environment variables, ``SitlBinaries.from_env``). Every
process is its own; each is stopped (SIGTERM, then SIGKILL) however the flight ends.

Ports: the scripts' layouts (ArduCopter: SIMSTATE on udp 14550, ``pvtol fly`` on 14540, a ground station on tcp
5762; PX4 SIH instance 0: HIL_STATE_QUATERNION on the GCS link to 14550, ``pvtol fly`` on 14540), a free Zenoh port.
One SITL at a time per machine (PX4 sends every instance's GCS link to 14550).

Priority: the flights are real time, so when the harness may (root, or ``PVTOL_SITL_NICE`` set) it runs the SITL,
the mocap bridge and the loop at ``nice -10``: on a 2-core machine a test suite running beside them otherwise
stalled the loop for up to 1.1 s (both staleness failsafes fired). On a machine loaded beyond that (load 8 on 2
cores: four helper sessions' test suites at nice 10 still starved the mocap bridge for 0.2 s during take-off),
``PVTOL_SITL_RTPRIO`` gives them real-time round-robin scheduling instead.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = {"ardupilot": ROOT / "scripts" / "sitl" / "arducopter.sh", "px4": ROOT / "scripts" / "sitl" / "px4-sih.sh"}
MOCAP_SOURCE = {"ardupilot": "simstate", "px4": "hil_state"}
ENV = {"ardupilot": ("PVTOL_ARDUCOPTER", "PVTOL_ARDUCOPTER_DEFAULTS"), "px4": ("PVTOL_PX4", "PVTOL_PX4_ETC")}
FLY_PORT = 14540
GCS_PORT = 14550
READY_TIMEOUT_S = {"ardupilot": 90.0, "px4": 60.0}
"""ArduCopter SITL passes its pre-arm checks ~25 s after start (GPS and EKF settling); PX4 SIH in ~10 s."""
MAV_SYS_STATUS_PREARM_CHECK = 1 << 28


@dataclass(frozen=True, slots=True)
class SitlBinaries:
    """Where the SITLs are: ``missing(autopilot)`` says which environment variable is unset, for a skip reason."""

    env: dict

    @classmethod
    def from_env(cls) -> SitlBinaries:
        return cls({k: os.environ.get(k, "") for names in ENV.values() for k in names})

    def missing(self, autopilot: str) -> str | None:
        for name in ENV[autopilot]:
            path = self.env.get(name, "")
            if not path:
                return f"{name} is not set (the {autopilot} SITL, built from source; see docs/flying/real-sitl.md)"
            if not Path(path).exists():
                return f"{name}={path} does not exist"
        return None


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _priority() -> list[str]:
    """The command prefix that raises the flight's processes (module docstring): ``PVTOL_SITL_RTPRIO=N`` runs them
    round-robin real-time at priority N (``chrt -r``), for a machine that is busier than ``nice`` can hold off."""
    if rtprio := os.environ.get("PVTOL_SITL_RTPRIO", ""):
        return ["chrt", "-r", rtprio]
    nice = os.environ.get("PVTOL_SITL_NICE", "-10" if os.geteuid() == 0 else "")
    return ["nice", "-n", nice] if nice else []


def _child_env(extra: dict | None = None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.update(extra or {})
    return env


@contextmanager
def _process(args: list[str], log_path: Path, env: dict, cwd: Path | None = None):
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                cwd=cwd, start_new_session=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)


def wait_ready(connstr: str, timeout_s: float) -> dict:
    """Listen on ``connstr`` until the vehicle's SYS_STATUS says its pre-arm checks pass (the bit both autopilots
    set, ``MAV_SYS_STATUS_PREARM_CHECK``); returns what was seen (heartbeat autopilot, seconds waited)."""
    from interfaces.mavlink import mavutil

    t0 = time.monotonic()
    conn = mavutil.mavlink_connection(connstr, source_system=250, source_component=190)
    seen: dict = {"ready": False}
    asked = 0.0
    try:
        while time.monotonic() - t0 < timeout_s:
            msg = conn.recv_match(type=["HEARTBEAT", "SYS_STATUS"], blocking=True, timeout=1.0)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                seen["autopilot"] = int(msg.autopilot)
                if time.monotonic() - asked > 2.0:  # ArduCopter streams nothing on a port until asked
                    asked = time.monotonic()
                    conn.mav.command_long_send(msg.get_srcSystem(), 1, 511, 0,
                                               float(mavutil.mavlink.MAVLINK_MSG_ID_SYS_STATUS), 5e5, 0, 0, 0, 0, 0)
            elif msg.get_type() == "SYS_STATUS":
                present = msg.onboard_control_sensors_present & MAV_SYS_STATUS_PREARM_CHECK
                if present and msg.onboard_control_sensors_health & MAV_SYS_STATUS_PREARM_CHECK:
                    seen["ready"] = True
                    break
    finally:
        conn.close()
    seen["waited_s"] = round(time.monotonic() - t0, 1)
    return seen


def fly_sitl(autopilot: str, controller: str, *, work_dir: str | Path, binaries: SitlBinaries | None = None,
             fly_args: tuple[str, ...] = (), timeout_s: float = 420.0) -> dict:
    """One flight: SITL + mocap bridge + ``pvtol fly --json``; returns the fly summary plus ``sitl`` details
    (ready wait, logs). ``RuntimeError`` when a process dies or the flight outlives ``timeout_s``."""
    binaries = binaries or SitlBinaries.from_env()
    if (why := binaries.missing(autopilot)) is not None:
        raise RuntimeError(why)
    work = Path(work_dir)
    work.mkdir(parents=True, exist_ok=True)
    zenoh_ep = f"tcp/127.0.0.1:{_free_port()}"
    env = _child_env(binaries.env)
    py = sys.executable
    with ExitStack() as stack:
        prio = _priority()
        sitl = stack.enter_context(_process([*prio, "bash", str(SCRIPTS[autopilot]), str(work / "sitl")],
                                            work / "sitl.log", env))
        stack.enter_context(_process(
            [*prio, py, "-m", "tools.cli", "mocap-from-mavlink", "--mavlink", f"udpin:127.0.0.1:{GCS_PORT}", "--source",
             MOCAP_SOURCE[autopilot], "--body", "quad", "--zenoh-listen", zenoh_ep, "--rate", "100"],
            work / "mocap.log", env))
        ready = _wait_sitl_ready(autopilot, sitl)
        fly_log = stack.enter_context(open(work / "fly.log", "wb"))
        fly = subprocess.Popen(
            [*prio, py, "-m", "tools.cli", "fly", "--controller", controller, "--autopilot", autopilot, "--mavlink",
             f"udpin:0.0.0.0:{FLY_PORT}", "--zenoh-connect", zenoh_ep, "--body", "quad", "--json", "--log",
             str(work / "flight.mcap"), *fly_args],
            stdout=subprocess.PIPE, stderr=fly_log, env=env, text=True)
        try:
            out, _ = fly.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            fly.send_signal(signal.SIGINT)
            out, _ = fly.communicate(timeout=30)
            raise RuntimeError(f"{autopilot} {controller}: pvtol fly still running after {timeout_s} s") from None
    try:
        summary = json.loads(out)
    except json.JSONDecodeError:
        tail = (work / "fly.log").read_text(errors="replace")[-800:]
        raise RuntimeError(f"{autopilot} {controller}: pvtol fly printed no JSON (exit {fly.returncode}): "
                           f"{tail}") from None
    summary["sitl"] = {"ready": ready, "exit": fly.returncode, "work_dir": str(work)}
    return summary


def _wait_sitl_ready(autopilot: str, sitl: subprocess.Popen) -> dict:
    # ArduCopter: listen on its ground-station TCP port; PX4: briefly share nothing, just wait its boot time
    # (its GCS link goes to the mocap bridge's port, and the offboard port is the loop's).
    t0 = time.monotonic()
    if autopilot == "ardupilot":
        deadline = t0 + 20.0
        while True:  # the TCP port opens a moment after the process starts
            if sitl.poll() is not None:
                raise RuntimeError(f"ArduCopter SITL exited at start (code {sitl.returncode})")
            try:
                with socket.create_connection(("127.0.0.1", 5762), timeout=1.0):
                    break
            except OSError:
                if time.monotonic() > deadline:
                    raise RuntimeError("ArduCopter SITL: tcp:5762 never opened") from None
                time.sleep(0.5)
        ready = wait_ready("tcp:127.0.0.1:5762", READY_TIMEOUT_S[autopilot])
    else:
        time.sleep(15.0)
        ready = {"ready": None, "waited_s": round(time.monotonic() - t0, 1)}
    if sitl.poll() is not None:
        raise RuntimeError(f"{autopilot} SITL exited (code {sitl.returncode})")
    return ready


@contextmanager
def running_sitl(autopilot: str, work_dir: str | Path, binaries: SitlBinaries | None = None):
    """A SITL started by ``scripts/sitl/`` for as long as the block runs; yields the ``pvtol fly`` port's connection
    string for a client (``udpin:0.0.0.0:14540``), once the SITL is ready to arm."""
    binaries = binaries or SitlBinaries.from_env()
    if (why := binaries.missing(autopilot)) is not None:
        raise RuntimeError(why)
    work = Path(work_dir)
    work.mkdir(parents=True, exist_ok=True)
    with _process([*_priority(), "bash", str(SCRIPTS[autopilot]), str(work / "sitl")], work / "sitl.log",
                  _child_env(binaries.env)) as sitl:
        _wait_sitl_ready(autopilot, sitl)
        yield f"udpin:0.0.0.0:{FLY_PORT}"
