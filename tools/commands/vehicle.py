"""``pvtol vehicle``: run the simulated vehicle (emulated PX4 or ArduPilot over MAVLink 2, mocap over Zenoh).

Argument parsing only: the options become a :class:`sim_bridge.config.VehicleConfig` (TOML file first, then the
command-line overrides) and :func:`sim_bridge.vehicle_main.run` does the work until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import threading

from tools.commands._foxglove import add_foxglove_argument, open_live_view

_LEVELS = ("debug", "info", "warning", "error")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "vehicle",
        help="run the simulated vehicle (PX4/ArduPilot-like MAVLink 2 endpoint, mocap on Zenoh)",
        description=(
            "Simulated PVTOL vehicle. Default: PX4 flavour, real time, MAVLink to udpout:127.0.0.1:14540 from local "
            "UDP port 14580 (the PX4 SITL layout; the vehicle also answers whoever talks to it), mocap published on "
            "Zenoh mocap/pvtol/pose, listening on tcp/127.0.0.1:7447. Everything else comes from --config FILE.toml."
        ),
    )
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), help="flavour to emulate (default px4)")
    p.add_argument("--mavlink", metavar="CONNSTR", help="pymavlink connection string (default udpout:127.0.0.1:14540)")
    p.add_argument(
        "--udp-local-port", type=int, metavar="N", help="local port of a udpout link (default 14580, 0 = any)"
    )
    p.add_argument("--tcp-port", type=int, metavar="N", help="also serve MAVLink on TCP port N (ground station)")
    z = p.add_mutually_exclusive_group()
    z.add_argument("--zenoh-listen", action="append", metavar="EP", help="Zenoh endpoint to listen on (repeatable)")
    z.add_argument("--zenoh-connect", action="append", metavar="EP", help="Zenoh endpoint to connect to (repeatable)")
    p.add_argument("--body", metavar="NAME", help="mocap body name (key mocap/NAME/pose, default pvtol)")
    p.add_argument("--mocap-rate", type=float, metavar="HZ", help="mocap rate (default 120)")
    p.add_argument("--no-mocap", action="store_true", help="do not publish mocap (no Zenoh session)")
    p.add_argument("--mocap", choices=("zenoh", "natnet", "qtm"), default=None,
                   help="mocap transport: zenoh (native poses, default), natnet (streamed as OptiTrack Motive "
                        "does) or qtm (served as Qualisys QTM does), for pvtol mocap-bridge")
    p.add_argument("--natnet-port", type=int, metavar="N", help="NatNet command port (default 1510)")
    p.add_argument("--natnet-multicast", action="store_true", help="stream NatNet multicast (default unicast)")
    p.add_argument("--qtm-port", type=int, metavar="N", help="QTM base port (default 22222: RT port 22223)")
    p.add_argument("--physics-rate", type=float, metavar="HZ", help="physics steps per simulated second (default 1000)")
    p.add_argument("--lockstep", action="store_true", help="lockstep with the offboard loop (docs/contracts.md)")
    p.add_argument(
        "--signing-key-file", metavar="FILE",
        help="MAVLink 2 signing key (32 raw bytes or 64 hex chars; a SETUP_SIGNING's key is saved there)",
    )
    p.add_argument(
        "--require-signing", action="store_true",
        help="with a key, drop unsigned, badly signed and replayed frames (counted)",
    )
    add_foxglove_argument(p, "the published mocap poses and the true pose")
    p.add_argument("--config", metavar="FILE.toml",
                   help="TOML configuration (every key: docs/reference/configuration.md)")
    p.add_argument("--log-level", choices=_LEVELS, default="info")
    p.add_argument("--json", action="store_true", help="print the run statistics as JSON on exit")
    p.set_defaults(func=handler)


def build_config(args: argparse.Namespace):
    """The VehicleConfig of the parsed arguments (``ValueError`` names the bad key)."""
    from sim_bridge.config import VehicleConfig, load_config

    cfg = load_config(args.config) if args.config else VehicleConfig()
    over: dict = {}
    if args.autopilot:
        over["autopilot"] = args.autopilot
    mav = {}
    if args.mavlink:
        mav["connstr"] = args.mavlink
    if args.udp_local_port is not None:
        mav["udp_local_port"] = args.udp_local_port
    if args.tcp_port is not None:
        mav["tcp_port"] = args.tcp_port
    if args.signing_key_file:
        mav["signing_key_file"] = args.signing_key_file
    if args.require_signing:
        mav["require_signing"] = True
    if mav:
        over["mavlink"] = mav
    if args.zenoh_listen:
        over["zenoh"] = {"listen": tuple(args.zenoh_listen)}
    elif args.zenoh_connect:
        over["zenoh"] = {"listen": (), "connect": tuple(args.zenoh_connect)}
    mocap = {}
    if args.body:
        mocap["body"] = args.body
    if args.mocap_rate is not None:
        mocap["rate_hz"] = args.mocap_rate
    if args.no_mocap:
        mocap["enabled"] = False
    if args.mocap is not None:
        mocap["transport"] = args.mocap
    if args.natnet_port is not None:
        mocap["natnet_port"] = args.natnet_port
    if args.natnet_multicast:
        mocap["natnet_multicast"] = True
    if args.qtm_port is not None:
        mocap["qtm_port"] = args.qtm_port
    if mocap:
        over["mocap"] = mocap
    if args.physics_rate is not None:
        over["physics"] = {"rate_hz": args.physics_rate}
    if args.lockstep:
        over["lockstep"] = {"enabled": True}
    try:
        return cfg.with_overrides(**over)
    except ValueError as exc:
        raise ValueError(f"command line: {exc}") from None


def handler(args: argparse.Namespace) -> int:
    from sim_bridge.vehicle_main import run

    cfg = build_config(args)
    live = None
    if args.foxglove is not None:
        if not cfg.mocap.enabled:
            raise ValueError("--foxglove shows the mocap stream and the true pose at its instants: drop --no-mocap")
        live = open_live_view(args.foxglove, psi_line_rad=cfg.psi_line_rad)
    logging.basicConfig(level=getattr(logging, args.log_level.upper()), format="%(asctime)s %(name)s: %(message)s")
    stop = threading.Event()

    def on_signal(signum, _frame) -> None:
        logging.getLogger("sim_bridge.vehicle").info("signal %d: stopping", signum)
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        stats = run(cfg, stop_event=stop, on_mocap=None if live is None else live.vehicle_tap(cfg.mocap.body))
    finally:
        if live is not None:
            live.close()
        for s, h in previous.items():
            signal.signal(s, h)
    if args.json:
        print(json.dumps(stats, indent=2, default=str))
    else:
        rtf = stats.get("realtime_factor")
        print(
            f"vehicle {stats['autopilot']}: {stats['sim_time_s']:.2f} s simulated in {stats['wall_time_s']:.2f} s"
            f" ({rtf:.2f}x), mode {stats['mode']}, {'armed' if stats['armed'] else 'disarmed'}"
            if rtf
            else f"vehicle {stats['autopilot']}: stopped"
        )
        signing = stats.get("mavlink", {}).get("signing")
        if signing and (signing["enabled"] or signing["required"] or any(signing["rejected"].values())):
            rejected = ", ".join(f"{k} {v}" for k, v in signing["rejected"].items())
            print(f"signing {'on' if signing['enabled'] else 'off'}"
                  f"{', required' if signing['required'] else ''}: {signing['signed_accepted']} signed frames "
                  f"accepted; refused: {rejected}")
    return 0
