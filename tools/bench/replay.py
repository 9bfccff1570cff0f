"""Mocap-log tools: Motive import speed, replay throughput at --speed max with zero loss, timing at --speed 1.

Steps (all in a temporary directory, through a real Zenoh session on loopback):

1. generate a Motive CSV export of ``--minutes`` at ``--rate`` Hz (one rigid body, quaternions, millimetres,
   6 decimals, with Mean Marker Error and three rigid-body-marker columns as a real export has) and time
   ``pvtol import`` of it;
2. replay the imported log at ``--speed max`` to a subscriber in a separate process, which counts every sample and
   checks the order: samples/s, real-time factor, lost samples (must be 0);
3. replay a ``--timing-seconds`` window at ``--speed 1``: the replay's own publish lateness against the schedule
   (p50/p99/max) and, at the subscriber, receive time minus the re-stamped capture time (= the due time at
   speed 1), i.e. lateness including the transport;
4. same-run baselines: the same timing window with ``spin_s=0`` (sleep only, no final spin) and with a 0.25 ms
   spin (the default is 1 ms);
5. ``pvtol replay --lockstep`` on a ``--lockstep-seconds`` window (the CLI's path: replay and consumer in this
   process, two Zenoh sessions on loopback, the HSC on the paper's mission at 250 Hz, output written): sync points
   per second and the real-time factor.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tools.importers import ImportConfig, import_file
from tools.replay import DEFAULT_SPIN_S, ReplayConfig, replay
from tools.replay_lockstep_run import LockstepConfig, run_lockstep

REPO = Path(__file__).resolve().parents[2]

_SUBSCRIBER = r"""
import json, sys, threading, time
from interfaces.pose_wire import decode_pose
from interfaces.zenoh_session import open_session
ep, n, timeout = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
lat, seqs, done = [], [], threading.Event()
def cb(sample):
    t = time.time_ns()
    p = decode_pose(sample.payload.to_bytes())
    lat.append(t - p.t_capture_ns)
    seqs.append(p.seq)
    if len(seqs) >= n:
        done.set()
with open_session(listen=(ep,)) as session:
    sub = session.declare_subscriber("mocap/**", cb)
    print("ready", flush=True)
    done.wait(timeout)
    time.sleep(0.2)
    sub.undeclare()
lat.sort()
def pct(p):
    return lat[min(len(lat) - 1, int(round((len(lat) - 1) * p / 100)))] / 1e6 if lat else float("nan")
ordered = all(b > a for a, b in zip(seqs, seqs[1:]))
print(json.dumps({"received": len(seqs), "ordered": ordered, "lat_p50_ms": pct(50), "lat_p99_ms": pct(99),
                  "lat_max_ms": lat[-1] / 1e6 if lat else float("nan")}), flush=True)
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the generated Motive take (default 10)")
    parser.add_argument("--rate", type=float, default=240.0, help="frame rate of the take [Hz] (default 240)")
    parser.add_argument("--timing-seconds", type=float, default=10.0,
                        help="window replayed at --speed 1 for the timing numbers (default 10 s = 2400 samples)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the sleep-only baseline run")
    parser.add_argument("--lockstep-seconds", type=float, default=30.0,
                        help="window replayed with --lockstep (default 30 s of the take)")


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def write_motive_take(path: Path, minutes: float, rate_hz: float) -> int:
    """A realistic single-body Motive export (what the import benchmark parses); returns the frame count."""
    n = int(round(minutes * 60 * rate_hz))
    cols = ["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"]
    head = [
        f"Format Version,1.23,Take Name,bench,Take Notes,,Capture Frame Rate,{rate_hz:.6f},"
        f"Export Frame Rate,{rate_hz:.6f},Capture Start Time,2024-05-14 03.24.18.123 PM,Capture Start Frame,0,"
        f"Total Frames in Take,{n},Total Exported Frames,{n},Rotation Type,Quaternion,Length Units,Millimeters,"
        "Coordinate Space,Global",
        "",
        ",Type," + ",".join(["Rigid Body"] * 8 + ["Rigid Body Marker"] * 12),
        ",Name," + ",".join(["drone"] * 8 + [f"drone:Marker{i}" for i in (1, 2, 3) for _ in range(4)]),
        ",ID," + ",".join(["1"] * 8 + [f'"1-{i}"' for i in (1, 2, 3) for _ in range(4)]),
        ",," + ",".join(cols + ["Position", "Position", "Position", "Marker Quality"] * 3),
        "Frame,Time (Seconds)," + ",".join(list("XYZWXYZ") + [""] + ["X", "Y", "Z", ""] * 3),
    ]
    with open(path, "w") as f:
        f.write("\n".join(head) + "\n")
        for i in range(n):
            t = i / rate_hz
            half = 0.15 * math.sin(0.5 * t)
            x, z, y = 1000 * math.sin(0.3 * t), 800 * math.cos(0.2 * t), 1200 + 300 * math.sin(t)
            markers = ",".join(f"{x + d:.6f},{y:.6f},{z - d:.6f},0.990000" for d in (30.0, -30.0, 45.0))
            f.write(f"{i},{t:.6f},0.000000,{math.sin(half):.6f},0.000000,{math.cos(half):.6f},"
                    f"{x:.6f},{y:.6f},{z:.6f},0.000210,{markers}\n")
    return n


def _subscriber(endpoint: str, n: int, timeout_s: float) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-c", _SUBSCRIBER, endpoint, str(n), str(timeout_s)],
        cwd=REPO, stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    line = proc.stdout.readline()
    if line.strip() != "ready":
        proc.kill()
        raise RuntimeError("benchmark subscriber did not start")
    return proc


def _replay_to_subscriber(cfg_kw: dict, expected: int, timeout_s: float) -> tuple[dict, object]:
    endpoint = _free_endpoint()
    proc = _subscriber(endpoint, expected, timeout_s)
    try:
        stats = replay(ReplayConfig(connect=(endpoint,), wait_subscriber_s=10.0, **cfg_kw))
        out, _ = proc.communicate(timeout=timeout_s + 10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return json.loads(out.strip().splitlines()[-1]), stats


def run(args: argparse.Namespace) -> dict:
    result: dict = {"rate_hz": args.rate, "minutes": args.minutes}
    with tempfile.TemporaryDirectory(prefix="pvtol-bench-replay-") as d:
        csv_path, log_path = Path(d) / "take.csv", Path(d) / "take.mcap"
        n = write_motive_take(csv_path, args.minutes, args.rate)
        t0 = time.perf_counter()
        imp = import_file(ImportConfig(csv_path, log_path))
        import_s = time.perf_counter() - t0
        result["import"] = {
            "frames": n, "csv_mb": csv_path.stat().st_size / 1e6, "mcap_mb": log_path.stat().st_size / 1e6,
            "seconds": import_s, "frames_per_s": n / import_s, "samples": imp.samples,
        }

        sub, st = _replay_to_subscriber({"log": log_path, "speed": None}, n, timeout_s=120.0)
        result["speed_max"] = {
            "samples": st.published, "received": sub["received"], "lost": st.published - sub["received"],
            "ordered": sub["ordered"], "wall_s": st.wall_s, "samples_per_s": st.rate_hz,
            "realtime_factor": st.realtime_factor,
        }

        window = {"log": log_path, "speed": 1.0, "end_s": args.timing_seconds}
        expected = int(args.timing_seconds * args.rate) + 1
        sub, st = _replay_to_subscriber(window, expected, timeout_s=args.timing_seconds + 30)
        t = st.timing_ms()
        result["speed_1"] = {
            "samples": st.published, "received": sub["received"], "publish_late_p50_ms": t["p50"],
            "publish_late_p99_ms": t["p99"], "publish_late_max_ms": t["max"], "receive_late_p50_ms": sub["lat_p50_ms"],
            "receive_late_p99_ms": sub["lat_p99_ms"], "receive_late_max_ms": sub["lat_max_ms"],
        }
        if not args.no_baseline:
            for name, spin in (("baseline_sleep_only", 0.0), ("baseline_spin_0.25ms", 0.00025)):
                timeout = args.timing_seconds + 30
                sub, st = _replay_to_subscriber({**window, "spin_s": spin}, expected, timeout_s=timeout)
                t = st.timing_ms()
                result[name] = {
                    "samples": st.published, "publish_late_p50_ms": t["p50"], "publish_late_p99_ms": t["p99"],
                    "publish_late_max_ms": t["max"], "receive_late_p99_ms": sub["lat_p99_ms"],
                }
        if args.lockstep_seconds > 0:
            lk = run_lockstep(LockstepConfig(log_path, controller="hsc", out=Path(d) / "lockstep.mcap",
                                             end_s=args.lockstep_seconds, listen=(_free_endpoint(),)))
            r, c = lk.replay, lk.consumer
            result["lockstep"] = {
                "window_s": r.window_s, "ticks": lk.offline.ticks, "sync_points": r.sync_points,
                "published": r.published, "received": c.received, "rejected": c.rejected, "wall_s": r.wall_s,
                "sync_points_per_s": r.sync_rate_hz, "realtime_factor": r.realtime_factor,
            }
    return result


def format_table(result: dict) -> str:
    imp, mx, s1 = result["import"], result["speed_max"], result["speed_1"]
    lines = [
        f"pvtol bench replay  ({result['minutes']:g} min take at {result['rate_hz']:g} Hz, one rigid body)",
        "",
        "| measurement | value |",
        "|---|---|",
        f"| import Motive CSV ({imp['frames']} frames, {imp['csv_mb']:.1f} MB -> {imp['mcap_mb']:.1f} MB MCAP) "
        f"| {imp['seconds']:.2f} s ({imp['frames_per_s']:.0f} frames/s) |",
        f"| replay --speed max: throughput | {mx['samples_per_s']:.0f} samples/s "
        f"({mx['realtime_factor']:.0f}x real time) |",
        f"| replay --speed max: lost / out of order | {mx['lost']} of {mx['samples']} / "
        f"{'none' if mx['ordered'] else 'YES'} |",
        f"| replay --speed 1: publish lateness p50 / p99 / max ({s1['samples']} samples) "
        f"| {s1['publish_late_p50_ms']:.3f} / {s1['publish_late_p99_ms']:.3f} / {s1['publish_late_max_ms']:.3f} ms |",
        f"| replay --speed 1: at the subscriber p50 / p99 / max | {s1['receive_late_p50_ms']:.3f} / "
        f"{s1['receive_late_p99_ms']:.3f} / {s1['receive_late_max_ms']:.3f} ms |",
    ]
    for key, label in (("baseline_sleep_only", "sleep only, no spin"), ("baseline_spin_0.25ms", "0.25 ms spin")):
        b = result.get(key)
        if b:
            lines.append(
                f"| baseline ({label}): publish lateness p50 / p99 / max | {b['publish_late_p50_ms']:.3f} / "
                f"{b['publish_late_p99_ms']:.3f} / {b['publish_late_max_ms']:.3f} ms |"
            )
    lines.append(f"| (default spin before each due time: {DEFAULT_SPIN_S * 1e3:.2f} ms) | |")
    lk = result.get("lockstep")
    if lk:
        lines.append(
            f"| replay --lockstep ({lk['window_s']:.1f} s window, HSC at 250 Hz, output written): rate "
            f"| {lk['sync_points_per_s']:.0f} sync points/s ({lk['realtime_factor']:.1f}x real time; "
            f"{lk['sync_points']} sync points, {lk['published']} poses, {lk['published'] - lk['received']} lost, "
            f"{lk['wall_s']:.2f} s) |")
    return "\n".join(lines)
