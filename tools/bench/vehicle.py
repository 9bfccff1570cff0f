"""Simulated vehicle cost: physics steps/s, telemetry messages/s, lockstep sim s per wall s with a trivial client.

1. Physics, no I/O: ``Airframe.step`` (the inlined plant + ground contact) and ``VehicleModel.step`` (autopilot,
   attitude controller, airframe, estimator, battery), airborne in OFFBOARD with a setpoint every 4 steps, timed in
   batches with ``perf_counter_ns`` (median and p99 per step). Same-run baseline: the reference
   ``sim_bridge.plant.Plant.step`` on the same inputs.
2. Telemetry: build + pymavlink pack + UDP send of each stream message to a loopback socket (nobody reading), and
   the resulting messages/s. Same-run baseline: bare pymavlink ``attitude_encode(...).pack()`` + ``sendto``.
3. Lockstep: ``pvtol vehicle --lockstep`` in a child process (the full CLI vehicle, mocap on), and a trivial
   client here that sets ATTITUDE to ``--client-rate`` Hz and answers every sync point with one SET_ATTITUDE_TARGET
   (MAVLink only; it decodes only the ATTITUDE and NAMED_VALUE_INT frames, with pymavlink), then the same with the
   contract's Zenoh wait (the answer waits for the pose seq announced by ``lk_pose_seq``). ``--lockstep-runs`` runs
   of ``--lockstep-sim-s`` simulated seconds each, median reported.
   Same-run baseline: a bare pymavlink ATTITUDE -> SET_ATTITUDE_TARGET ping-pong between two processes, i.e. the
   round trip the handshake cannot beat, expressed as the real-time factor it would allow at the client rate.

The machine is shared: the 1-minute load average is printed with the numbers.
"""

from __future__ import annotations

import gc
import math
import os
import platform
import select
import signal
import socket
import statistics
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

TARGET_X_REALTIME = 20.0
REPO = Path(__file__).resolve().parents[2]


def add_arguments(parser) -> None:
    parser.add_argument("--steps", type=int, default=50_000, help="physics steps per measurement (default 50000)")
    parser.add_argument("--batch", type=int, default=100, help="steps per timed batch (default 100)")
    parser.add_argument("--messages", type=int, default=20_000, help="messages per telemetry measurement")
    parser.add_argument("--lockstep-runs", type=int, default=5, help="lockstep runs, median kept (0 = skip; default 5)")
    parser.add_argument("--lockstep-sim-s", type=float, default=20.0, help="simulated seconds per lockstep run")
    parser.add_argument("--client-rate", type=float, default=250.0, help="lockstep client tick rate [Hz] (default 250)")
    parser.add_argument("--pingpong", type=int, default=5000, help="round trips of the ping-pong baseline")
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")


# -- helpers --------------------------------------------------------------------------------------------------------


def _stats(samples: list[float]) -> dict:
    s = sorted(samples)
    med = statistics.median(s)
    return {
        "median_us": med,
        "p99_us": s[min(len(s) - 1, int(0.99 * len(s)))],
        "per_s": 1e6 / med if med > 0 else math.inf,
    }


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- 1. physics -----------------------------------------------------------------------------------------------------


def _bench_physics(steps: int, batch: int, autopilot: str) -> dict:
    from sim_bridge.airframe import Airframe
    from sim_bridge.config import SimConfig, VehicleConfig
    from sim_bridge.plant import Plant
    from sim_bridge.setpoints import decode_attitude_target
    from sim_bridge.vehicle_model import VehicleModel

    cfg = VehicleConfig(autopilot=autopilot, sim=SimConfig(initial_state=(0, 0, 1e4, 0, 0, 0), start_in_offboard=True))
    if autopilot == "ardupilot":
        cfg = cfg.with_overrides(params=(("GUID_OPTIONS", 8),))
    pp = cfg.true_airframe.plant_params()
    hover = 0.5 * pp.m * pp.g
    clock = time.perf_counter_ns
    n_batches = max(1, steps // batch)
    # airborne commands around hover: a small torque and a bit above weight (stays airborne for the whole run)
    u1, u2 = 1.02 * pp.m * pp.g, 0.01

    def timed(step) -> list[float]:
        out = []
        for _ in range(n_batches):
            t0 = clock()
            for _ in range(batch):
                step()
            out.append((clock() - t0) / batch / 1000.0)
        return out

    af = Airframe(pp, cfg.true_airframe.hover_thrust, (0, 0, 1e4, 0, 0, 0), (hover, hover))
    plant = Plant(pp, (0, 0, 1e4, 0, 0, 0), motor_forces=(hover, hover))
    sim = VehicleModel(cfg)
    sp = decode_attitude_target(0, 7, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.505)
    ap = sim.autopilot
    counter = [0]

    def vehicle_step():
        k = counter[0]
        counter[0] = k + 1
        if k & 3 == 0:
            ap.on_setpoint(sim.t, sp)
        sim.step()

    gc_was = gc.isenabled()
    gc.disable()
    try:
        res = {
            "airframe_step": _stats(timed(lambda: af.step(u1, u2, 0.001))),
            "vehicle_step": _stats(timed(vehicle_step)),
            "plant_step_reference": _stats(timed(lambda: plant.step(u1, u2, 0.001))),
        }
    finally:
        if gc_was:
            gc.enable()
    assert not sim.airframe.on_ground and ap.armed
    res["steps"] = n_batches * batch
    res["physics_rate_hz"] = cfg.physics.rate_hz
    res["x_realtime_physics_only"] = res["vehicle_step"]["per_s"] / cfg.physics.rate_hz
    return res


# -- 2. telemetry ---------------------------------------------------------------------------------------------------


def _bench_telemetry(messages: int, autopilot: str) -> dict:
    from interfaces.mavlink import mavlink
    from sim_bridge.config import VehicleConfig
    from sim_bridge.streams import boot_rates_hz
    from sim_bridge.vehicle_main import STREAM_IDS, VehicleServer

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink_port = sink.getsockname()[1]
    cfg = VehicleConfig(autopilot=autopilot).with_overrides(
        mavlink={"connstr": f"udpout:127.0.0.1:{sink_port}", "udp_local_port": 0}, mocap={"enabled": False}
    )
    v = VehicleServer(cfg)
    clock = time.perf_counter_ns
    per = {}
    try:
        ep = v.endpoint
        n = max(100, messages // len(STREAM_IDS))
        total_ns = 0
        total_n = 0
        for _key, (mid, name) in STREAM_IDS.items():
            build = v.messages.builders[mid]
            if build() is None:
                continue  # nothing to send in this state (HOME_POSITION without a home, ...)
            samples = []
            for _ in range(n // 50):
                t0 = clock()
                for _ in range(50):
                    ep.send(build())
                dt = clock() - t0
                samples.append(dt / 50 / 1000.0)
                total_ns += dt
                total_n += 50
                _drain(sink)
            per[name] = _stats(samples)
        # default-rate mix: what one simulated second of default telemetry costs
        boot = boot_rates_hz(cfg, v.params, lockstep=False)
        rates = {name: boot[key] for key, (_mid, name) in STREAM_IDS.items()}
        mix_us = sum(rates[name] * per[name]["median_us"] for name in per)
        # same-run baseline: bare pymavlink encode + pack + sendto
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        dest = ("127.0.0.1", sink_port)
        samples = []
        for i in range(n // 50):
            t0 = clock()
            for _ in range(50):
                out.sendto(mav.attitude_encode(i, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0).pack(mav), dest)
            samples.append((clock() - t0) / 50 / 1000.0)
            _drain(sink)
        out.close()
    finally:
        v.close()
        sink.close()
    return {
        "per_message": per,
        "messages_per_s": total_n / (total_ns * 1e-9),
        "default_mix_us_per_sim_s": mix_us,
        "default_mix_rates_hz": rates,
        "baseline_pymavlink_attitude_send": _stats(samples),
    }


def _drain(sock) -> None:
    sock.setblocking(False)
    try:
        while True:
            sock.recv(65535)
    except BlockingIOError:
        pass


# -- 3. lockstep ----------------------------------------------------------------------------------------------------

_ECHO = textwrap.dedent(
    """
    import socket, sys
    sys.path.insert(0, {repo!r})
    from interfaces.mavlink import mavlink
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", {port}))
    p = mavlink.MAVLink(None, 1, 1)
    while True:
        data, addr = s.recvfrom(65535)
        for m in p.parse_buffer(data) or []:
            if m.get_msgId() == 30 and m.time_boot_ms == 0xFFFFFFFF:
                sys.exit(0)
            s.sendto(p.set_attitude_target_encode(m.time_boot_ms, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.0).pack(p), addr)
    """
)


def _bench_pingpong(n: int = 5000) -> dict:
    from interfaces.mavlink import mavlink

    port = _free_udp_port()
    child = subprocess.Popen([sys.executable, "-c", _ECHO.format(repo=str(REPO), port=port)], cwd=REPO)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    p = mavlink.MAVLink(None, 1, 191)
    dest = ("127.0.0.1", port)
    try:
        s.settimeout(0.1)
        for _ in range(100):  # until the echo process is up (10 s at most)
            s.sendto(p.attitude_encode(0, 0, 0, 0, 0, 0, 0).pack(p), dest)
            try:
                s.recvfrom(65535)
                break
            except TimeoutError:
                continue
            except OSError:  # ECONNREFUSED before the echo socket exists
                time.sleep(0.05)
        s.settimeout(5.0)
        t0 = time.perf_counter()
        for i in range(n):
            s.sendto(p.attitude_encode(i, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0).pack(p), dest)
            data, _ = s.recvfrom(65535)
            p.parse_buffer(data)
        rt = (time.perf_counter() - t0) / n
        s.sendto(p.attitude_encode(0xFFFFFFFF, 0, 0, 0, 0, 0, 0).pack(p), dest)
    finally:
        s.close()
        try:
            child.wait(timeout=3)
        except subprocess.TimeoutExpired:
            child.kill()
    return {"round_trip_us": rt * 1e6}


def _spawn_lockstep_vehicle(autopilot: str, port: int, zenoh_listen: str) -> subprocess.Popen:
    """``pvtol vehicle --lockstep`` as its own process, sending to our UDP ``port``, its mocap on ``zenoh_listen``."""
    argv = [sys.executable, "-m", "tools.cli", "vehicle", "--lockstep", "--autopilot", autopilot,
            "--mavlink", f"udpout:127.0.0.1:{port}", "--udp-local-port", "0", "--zenoh-listen", zenoh_listen,
            "--log-level", "warning"]
    return subprocess.Popen(argv, cwd=REPO, stdout=subprocess.DEVNULL)


def _lockstep_run(sim_s: float, rate_hz: float, autopilot: str, mocap_wait: bool) -> dict:
    from interfaces.mavlink import mavlink
    from interfaces.pose_wire import decode_pose, pose_key
    from interfaces.zenoh_session import open_session

    port = _free_udp_port()
    zep = f"tcp/127.0.0.1:{_free_tcp_port()}"
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    child = _spawn_lockstep_vehicle(autopilot, port, zep)
    session = sub = None
    latest = [-1]
    cond = threading.Condition()
    try:
        if mocap_wait:
            session = open_session(connect=(zep,))

            def on_sample(sample):
                seq = decode_pose(bytes(sample.payload)).seq
                with cond:
                    latest[0] = seq
                    cond.notify_all()

            sub = session.declare_subscriber(pose_key("pvtol"), on_sample)
        p = mavlink.MAVLink(None, 1, 191)
        interval_set = False
        lk = -1
        t_start = None
        T0 = None
        T = 0
        ticks = 0
        end_ms = None
        waited_ms = 0.0
        while True:
            r, _, _ = select.select([sock], [], [], 20.0)
            if not r:
                raise RuntimeError("lockstep benchmark: the vehicle stopped answering")
            data, addr = sock.recvfrom(65535)
            for m in _decode_frames(p, data):
                mid = m.get_msgId()
                if mid == 251:  # NAMED_VALUE_INT lk_pose_seq
                    lk = m.value
                elif mid == 30:
                    T = m.time_boot_ms
                    if not interval_set:
                        interval_set = True
                        sock.sendto(p.command_long_encode(1, 1, 511, 0, 30, 1e6 / rate_hz, 0, 0, 0, 0, 0).pack(p), addr)
                    if mocap_wait and lk >= 0:
                        w0 = time.perf_counter()
                        want = lk
                        with cond:
                            cond.wait_for(lambda want=want: latest[0] >= want, timeout=2.0)
                        waited_ms += (time.perf_counter() - w0) * 1e3
                    sock.sendto(p.set_attitude_target_encode(T, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.0).pack(p), addr)
                    ticks += 1
                    if T0 is None and T >= 100:  # skip the start (rate change, first mocap match)
                        T0 = T
                        t_start = time.perf_counter()
                        end_ms = T0 + sim_s * 1000.0
            if end_ms is not None and end_ms <= T:
                break
        wall = time.perf_counter() - t_start
        sim = (T - T0) / 1000.0
        return {"sim_s": sim, "wall_s": wall, "x_realtime": sim / wall, "ticks": ticks, "client_wait_ms": waited_ms}
    finally:
        if sub is not None:
            sub.undeclare()
        if session is not None:
            session.close()
        child.send_signal(signal.SIGINT)
        try:
            child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            child.kill()
        sock.close()


def _decode_frames(parser, data: bytes) -> list:
    """The trivial client's reader: whole MAVLink 2 frames of one datagram, each decoded by pymavlink's ``decode``
    (the vehicle never splits a frame across datagrams); anything else goes through the stream parser."""
    out = []
    i, n = 0, len(data)
    while i < n and data[i] == 0xFD and i + 12 <= n:
        end = i + 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        if end > n:
            break
        if data[i + 7] in (30, 251) and data[i + 8] == 0 and data[i + 9] == 0:  # ATTITUDE, NAMED_VALUE_INT
            out.append(parser.decode(bytearray(data[i:end])))
        i = end
    if i < n:
        out.extend(parser.parse_buffer(data[i:]) or [])
    return out


def _bench_lockstep(runs: int, sim_s: float, rate_hz: float, autopilot: str, pingpong: int = 5000) -> dict:
    out = {"client_rate_hz": rate_hz, "sim_s_per_run": sim_s, "runs": runs}
    for name, wait in (("mavlink_only", False), ("with_mocap_wait", True)):
        rs = [_lockstep_run(sim_s, rate_hz, autopilot, wait) for _ in range(runs)]
        xs = [r["x_realtime"] for r in rs]
        out[name] = {
            "median_x_realtime": statistics.median(xs),
            "min_x_realtime": min(xs),
            "max_x_realtime": max(xs),
            "median_us_per_tick": statistics.median(r["wall_s"] / max(1, r["sim_s"] * rate_hz) * 1e6 for r in rs),
        }
    pp = _bench_pingpong(pingpong)
    pp["x_realtime_at_client_rate"] = 1e6 / (pp["round_trip_us"] * rate_hz)
    out["baseline_pingpong"] = pp
    out["target_x_realtime"] = TARGET_X_REALTIME
    out["meets_target"] = out["mavlink_only"]["median_x_realtime"] >= TARGET_X_REALTIME
    return out


# -- entry points ---------------------------------------------------------------------------------------------------


def run(args) -> dict:
    steps, batch = int(args.steps), int(args.batch)
    if steps < 1000 or not 1 <= batch <= steps:
        raise ValueError("--steps must be >= 1000 and --batch in [1, --steps]")
    if args.lockstep_runs < 0 or not args.lockstep_sim_s > 0 or not args.client_rate > 0:
        raise ValueError("--lockstep-runs must be >= 0, --lockstep-sim-s and --client-rate > 0")
    result = {
        "autopilot": args.autopilot,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "physics": _bench_physics(steps, batch, args.autopilot),
        "telemetry": _bench_telemetry(int(args.messages), args.autopilot),
    }
    if args.lockstep_runs:
        result["lockstep"] = _bench_lockstep(
            args.lockstep_runs, args.lockstep_sim_s, args.client_rate, args.autopilot, int(args.pingpong)
        )
    result["load_average_1min_after"] = os.getloadavg()[0]
    return result


def format_table(r: dict) -> str:
    ph = r["physics"]
    lines = [
        f"simulated vehicle ({r['autopilot']}), Python {r['python']} {r['machine']}, {r['cpus']} CPUs, "
        f"load average {r['load_average_1min']:.2f} -> {r['load_average_1min_after']:.2f}",
        "",
        f"physics, no I/O ({ph['steps']} steps, {ph['physics_rate_hz']:.0f} Hz physics)",
        f"{'':<28} {'median us':>10} {'p99 us':>8} {'steps/s':>10}",
    ]
    for key, label in (
        ("airframe_step", "Airframe.step (plant+ground)"),
        ("vehicle_step", "VehicleModel.step (all)"),
        ("plant_step_reference", "Plant.step (reference)"),
    ):
        s = ph[key]
        lines.append(f"{label:<28} {s['median_us']:>10.2f} {s['p99_us']:>8.2f} {s['per_s']:>10.0f}")
    lines.append(f"-> physics alone runs {ph['x_realtime_physics_only']:.0f}x real time")
    tm = r["telemetry"]
    lines += ["", "telemetry: build + pack + UDP send", f"{'message':<28} {'median us':>10} {'msgs/s':>10}"]
    for name, s in tm["per_message"].items():
        lines.append(f"{name:<28} {s['median_us']:>10.2f} {s['per_s']:>10.0f}")
    b = tm["baseline_pymavlink_attitude_send"]
    lines.append(f"{'(bare pymavlink ATTITUDE)':<28} {b['median_us']:>10.2f} {b['per_s']:>10.0f}")
    lines.append(
        f"-> {tm['messages_per_s']:.0f} messages/s overall; the default stream mix costs "
        f"{tm['default_mix_us_per_sim_s'] / 1e3:.2f} ms per simulated second"
    )
    lk = r.get("lockstep")
    if lk:
        lines += [
            "",
            f"lockstep, trivial client at {lk['client_rate_hz']:.0f} Hz, {lk['runs']} runs x "
            f"{lk['sim_s_per_run']:g} sim s (pvtol vehicle --lockstep in a child process, mocap on)",
            f"{'client':<28} {'median x':>9} {'min':>7} {'max':>7} {'us/tick':>8}",
        ]
        for key, label in (("mavlink_only", "MAVLink answer only"), ("with_mocap_wait", "waits for the Zenoh pose")):
            s = lk[key]
            lines.append(
                f"{label:<28} {s['median_x_realtime']:>9.1f} {s['min_x_realtime']:>7.1f} "
                f"{s['max_x_realtime']:>7.1f} {s['median_us_per_tick']:>8.0f}"
            )
        pp = lk["baseline_pingpong"]
        lines.append(
            f"{'(bare pymavlink ping-pong)':<28} {pp['x_realtime_at_client_rate']:>9.1f} {'':>7} {'':>7} "
            f"{pp['round_trip_us']:>8.0f}"
        )
        ok = "meets" if lk["meets_target"] else "MISSES"
        lines.append(f"-> {ok} the target of >= {lk['target_x_realtime']:.0f}x real time (MAVLink-only client)")
    return "\n".join(lines)
