"""``pvtol fly``: fly a PX4/ArduPilot quadcopter (or the simulated vehicle) from mocap, in longitudinal mode.

Argument parsing and the terminal only; the flight is :func:`offboard.fly.run`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import signal
import sys
import threading
from dataclasses import replace

from controllers.registry import LAWS
from tools.commands._foxglove import add_foxglove_argument, open_live_view


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("fly", help="fly a vehicle from mocap over MAVLink (offboard)",
                              description="Fly the selected law in longitudinal mode. 'q' or space on the terminal "
                                          "abort into a landing flown by the law (a second one asks the autopilot to "
                                          "LAND). SIGINT or SIGTERM stop the program within seconds in every state: "
                                          "airborne, it asks the autopilot to LAND first (armed on the ground, it "
                                          "disarms); a second one exits at once.")
    p.add_argument("--mavlink", metavar="CONNSTR", help="pymavlink connection string (default udpin:0.0.0.0:14540)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--zenoh-connect", metavar="EP", action="append", help="Zenoh endpoint to connect to")
    group.add_argument("--zenoh-listen", metavar="EP", action="append", help="Zenoh endpoint to listen on")
    p.add_argument("--zenoh-config", metavar="FILE.json5", help="Zenoh config file (TLS, auth, access control)")
    p.add_argument("--body", help="mocap body name (key mocap/<body>/pose)")
    p.add_argument("--controller", required=True, choices=sorted(LAWS), help="control law")
    p.add_argument("--params", help="parameter preset of the law (sim, exp, ...)")
    p.add_argument("--mission", help="'paper' (default), a t,x,z CSV trajectory or a mission TOML")
    p.add_argument("--rate", type=float, metavar="HZ", help="loop rate (default 250)")
    p.add_argument("--log", metavar="FILE", help="flight log (MCAP); default flight-<UTC time>.mcap")
    add_foxglove_argument(p, "the flight log")
    p.add_argument("--lockstep", action="store_true", help="advance with the simulated vehicle's clock")
    p.add_argument("--config", metavar="FILE.toml", help="TOML configuration (flags override it)")
    p.add_argument("--autopilot", choices=("auto", "px4", "ardupilot"), help="flavour (default: from heartbeat)")
    p.add_argument("--signing-key-file", metavar="FILE", help="MAVLink 2 signing key (32 bytes or 64 hex chars)")
    p.add_argument("--require-signing", action="store_true", help="drop unsigned or badly signed frames")
    p.add_argument("--forward-mocap", action="store_true",
                   help="forward the pose to the autopilot (VISION_POSITION_ESTIMATE on PX4, ODOMETRY on ArduPilot)")
    p.add_argument("--paper-exact", action="store_true",
                   help="the laws as published: no take-off controller, hover-thrust learning, disturbance observer "
                        "or attitude alignment ([assist] enabled = false)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON document")
    p.set_defaults(func=handler)


def build_config(args: argparse.Namespace):
    from offboard.config import OffboardConfig, load_config
    from offboard.missions import MissionConfig

    cfg = load_config(args.config) if args.config else OffboardConfig()
    top = {}
    if args.controller:
        top["controller"] = args.controller
        if not args.params and cfg.params not in _presets(args.controller):
            top["params"] = "sim"
    if args.params:
        top["params"] = args.params
    if args.rate:
        top["rate_hz"] = args.rate
    if args.lockstep:
        top["lockstep"] = True
    if args.body:
        top["body"] = args.body
    mav = {}
    if args.mavlink:
        mav["connstr"] = args.mavlink
    if args.autopilot:
        mav["flavour"] = args.autopilot
    if args.signing_key_file:
        mav["signing_key_file"] = args.signing_key_file
    if args.require_signing:
        mav["require_signing"] = True
    if args.forward_mocap:
        mav["forward_mocap"] = True
    if mav:
        top["mavlink"] = replace(cfg.mavlink, **mav)
    if args.zenoh_connect:
        top["zenoh"] = replace(cfg.zenoh, connect=tuple(args.zenoh_connect), listen=())
    elif args.zenoh_listen:
        top["zenoh"] = replace(cfg.zenoh, listen=tuple(args.zenoh_listen), connect=())
    if getattr(args, "paper_exact", False):
        top["assist"] = replace(cfg.assist, enabled=False)
    if args.mission and args.mission != "paper":
        top["mission"] = _mission_config(args.mission)
    elif args.mission == "paper":
        top["mission"] = MissionConfig()
    return replace(cfg, **top)


def _presets(name: str) -> tuple[str, ...]:
    from controllers.registry import get

    return get(name).presets


def _mission_config(spec: str):
    from offboard.missions import MissionConfig

    if spec.lower().endswith(".csv"):
        return MissionConfig(kind="trajectory", file=spec)
    if spec.lower().endswith(".toml"):
        import tomllib

        from offboard.config import config_from_dict

        with open(spec, "rb") as f:
            data = tomllib.load(f)
        return config_from_dict({"mission": data.get("mission", data)}).mission
    raise ValueError(f"--mission must be 'paper', a .csv trajectory or a .toml mission, got {spec!r}")


STOP_GRACE_S = 8.0
"""After a first SIGINT/SIGTERM the process exits by force if it has not ended within this time (the loop's own
STOPPING state ends in ``sequence.stop_timeout_s``, 3 s; this covers anything that blocks outside the loop)."""
SECOND_STOP_GRACE_S = 1.5
"""After a second one: the loop ends at once; this bounds the closing of the links."""


class AbortFlag:
    """'q'/space on a terminal set it (a landing flown by the law); the loop polls it each tick."""

    def __init__(self) -> None:
        self.count = 0
        self._stop = threading.Event()

    def __call__(self) -> bool:
        return self.count > 0

    def trigger(self, *_args) -> None:
        self.count += 1

    def watch_keys(self) -> None:
        if not sys.stdin.isatty():
            return
        threading.Thread(target=self._keys, daemon=True, name="pvtol-keys").start()

    def _keys(self) -> None:
        import termios
        import tty

        fd = sys.stdin.fileno()
        old = termios.tcgetattr(fd)
        try:
            tty.setcbreak(fd)
            while not self._stop.is_set():
                ready, _, _ = select.select([fd], [], [], 0.2)
                if ready and os.read(fd, 1) in (b"q", b" "):
                    self.trigger()
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, old)

    def close(self) -> None:
        self._stop.set()


class StopFlag:
    """SIGINT/SIGTERM: counted requests for the loop's STOPPING state, with a watchdog that ends the process by force
    if the program does not end by itself (``STOP_GRACE_S`` after the first, ``SECOND_STOP_GRACE_S`` after the
    second, at once on the third): a flight program must always be stoppable."""

    def __init__(self, exit_fn=os._exit) -> None:
        self.count = 0
        self._exit = exit_fn
        self._timers: list[threading.Timer] = []

    def __call__(self) -> bool:
        return self.count > 0

    def trigger(self, signum=None, _frame=None) -> None:
        self.count += 1
        if self.count >= 3:
            self._force(signum)
            return
        grace = STOP_GRACE_S if self.count == 1 else SECOND_STOP_GRACE_S
        timer = threading.Timer(grace, self._force, args=(signum,))
        timer.daemon = True
        timer.start()
        self._timers.append(timer)

    def _force(self, signum) -> None:
        try:
            sys.stderr.write(f"\npvtol fly: still running {len(self._timers)} stop request(s) later: exiting now\n")
            sys.stderr.flush()
        finally:
            self._exit(128 + int(signum or signal.SIGINT))

    def close(self) -> None:
        for timer in self._timers:
            timer.cancel()


def status_printer():
    if not sys.stderr.isatty():
        return None

    def show(s: dict) -> None:
        x = "-" if s["x"] is None else f"{s['x']:+.2f}"
        z = "-" if s["z"] is None else f"{s['z']:+.2f}"
        lat = "-" if s["latency_ms"] is None else f"{s['latency_ms']:.1f}"
        sys.stderr.write(f"\r{s['state']:<14} t={s['t']:7.1f}s x={x} z={z} latency={lat}ms "
                         f"ticks={s['ticks']} overruns={s['overruns']} mocap_rejects={s['mocap_rejects']}   ")
        sys.stderr.flush()

    return show


def handler(args: argparse.Namespace) -> int:
    from offboard.fly import run

    cfg = build_config(args)
    live = None
    if args.foxglove is not None:
        live = open_live_view(args.foxglove, psi_line_rad=math.radians(cfg.psi_line_deg))
    abort, stop = AbortFlag(), StopFlag()
    old = {sig: signal.signal(sig, stop.trigger) for sig in (signal.SIGINT, signal.SIGTERM)}
    abort.watch_keys()
    try:
        result = run(cfg, log_path=args.log, abort_requested=abort, stop_requested=stop, on_status=status_printer(),
                     zenoh_config_file=args.zenoh_config, log_tee=None if live is None else live.tee)
    finally:
        if live is not None:
            live.close()
        abort.close()
        for sig, h in old.items():
            signal.signal(sig, h)
        stop.close()
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    if result.counters.get("log_error"):
        print(f"warning: the flight log stopped in flight ({result.counters['log_error']}); it holds everything "
              f"up to its last flush; {result.counters.get('log_dropped', 0)} records were dropped", file=sys.stderr)
    from tools.demo import summarize

    summary = summarize(result, controller=cfg.controller, params=cfg.params, rate_hz=cfg.rate_hz,
                        autopilot=result.counters.get("flavour", cfg.mavlink.flavour), lockstep=cfg.lockstep,
                        wall_s=float("nan"))
    summary.pop("wall_s")
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"outcome: {summary['outcome']} (final state {summary['final_state']}); log: {summary['log']}")
        if summary["failsafes"]:
            print("failsafes: " + ", ".join(summary["failsafes"]))
        loop = summary["loop"]
        print(f"loop: {loop['ticks']} ticks at {loop['rate_hz']:g} Hz, {loop['overruns']} overruns, latency p50 "
              f"{_ms(loop['latency_ms']['p50'])} p99 {_ms(loop['latency_ms']['p99'])} ms")
    return 0 if result.outcome == "completed" else 1


def _ms(v) -> str:
    return "-" if v is None else f"{v:.2f}"
