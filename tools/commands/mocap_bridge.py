"""``pvtol mocap-bridge``: stream a real mocap system (OptiTrack NatNet, Vicon, Qualisys, VRPN) onto Zenoh."""

from __future__ import annotations

import argparse
import json
import math
import signal

# Same as tools.mocap_bridge.config.SYSTEMS / STAMPS (a test checks it): building the parser imports nothing heavy.
SYSTEMS = ("natnet", "vicon", "qualisys", "vrpn", "optitrack", "mock")
STAMPS = ("latency", "server", "receive")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "mocap-bridge",
        help="stream a mocap system (NatNet, Vicon, Qualisys, VRPN) onto mocap/<body>/pose",
        description=(
            "Reads a motion-capture system and publishes each rigid body on Zenoh mocap/<body>/pose (native v1, "
            "NED/FRD). natnet: OptiTrack Motive through the built-in NatNet 3.x/4.x client (unicast or multicast, "
            "as Motive says); vicon, qualisys, vrpn, optitrack: through the motioncapture package "
            "(libmotioncapture). Prints a status line every second; exits 1 with the reason when nothing arrives."
        ),
    )
    p.add_argument("--system", choices=SYSTEMS, default="natnet", help="mocap system (default natnet)")
    p.add_argument("--server", default="127.0.0.1", metavar="HOST", help="mocap server host (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None,
                   help="NatNet command port (default 1510) or Qualisys RT port (default 22222)")
    p.add_argument("--body", action="append", default=[], metavar="SPEC",
                   help="publish only this body: NAME, NAME=OUT (rename) or #ID=OUT (NatNet streaming id); "
                        "repeatable; default: every body under its name")
    p.add_argument("--up", choices=("y", "z"), default=None,
                   help="the stream's up axis (default: natnet/optitrack y, others z)")
    p.add_argument("--yaw-offset", type=float, default=0.0, metavar="DEG",
                   help="NED heading of the mocap axis that maps to north (the room's orientation)")
    p.add_argument("--stamp", choices=STAMPS, default="latency",
                   help="capture time: latency (receive minus Motive's latency, default), server (Motive's clock, "
                        "ns), receive")
    g = p.add_argument_group("NatNet")
    g.add_argument("--interface", default="0.0.0.0", metavar="IP", help="local interface for multicast")
    mode = g.add_mutually_exclusive_group()
    mode.add_argument("--multicast", dest="multicast", action="store_true", default=None,
                      help="force multicast (default: as the server info says)")
    mode.add_argument("--unicast", dest="multicast", action="store_false", help="force unicast")
    g.add_argument("--multicast-address", default=None, metavar="GROUP")
    g.add_argument("--data-port", type=int, default=None, metavar="PORT")
    g.add_argument("--natnet-version", default=None, metavar="X.Y", help="force the stream version (e.g. 3.1)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on (repeatable; default tcp/127.0.0.1:7447 unless --zenoh-connect)")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh json5 config file (TLS, auth)")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                   help="fail when no frame arrived within S seconds of the start (default 5)")
    p.add_argument("--status", type=float, default=1.0, metavar="S", help="status line every S seconds (0: off)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--wait-subscriber", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds for a subscriber of every --body before streaming")
    p.add_argument("--block-on-congestion", action="store_true",
                   help="a full Zenoh queue blocks instead of dropping the sample (lockstep runs)")
    p.add_argument("--json", action="store_true", help="print the final counters as JSON")
    p.set_defaults(func=handler)


def _config(args: argparse.Namespace):
    from interfaces.natnet import parse_version
    from tools.mocap_bridge.config import BodySpec, MocapBridgeConfig

    return MocapBridgeConfig(
        system=args.system, server=args.server, port=args.port, interface=args.interface,
        multicast=args.multicast, multicast_address=args.multicast_address, data_port=args.data_port,
        natnet_version=None if args.natnet_version is None else parse_version(args.natnet_version),
        bodies=tuple(BodySpec.parse(b) for b in args.body), up=args.up,
        yaw_offset_rad=math.radians(args.yaw_offset), stamp=args.stamp,
        zenoh_listen=tuple(args.zenoh_listen), zenoh_connect=tuple(args.zenoh_connect),
        zenoh_config=args.zenoh_config, timeout_s=args.timeout, status_s=args.status, duration_s=args.duration,
        wait_subscriber_s=args.wait_subscriber, block_on_congestion=args.block_on_congestion,
    )


def handler(args: argparse.Namespace) -> int:
    from tools.mocap_bridge.config import MocapBridgeError
    from tools.mocap_bridge.run import run

    try:
        cfg = _config(args)
    except ValueError as exc:
        print(f"pvtol mocap-bridge: {exc}")
        return 2
    if cfg.system == "natnet":
        # SIGTERM ends the bridge like Ctrl-C (the loop returns its counters)
        signal.signal(signal.SIGTERM, signal.default_int_handler)
    else:
        # libmotioncapture's connect holds the GIL until the server answers (Vicon, OptiTrack): no Python handler
        # could run, so both signals end the process at once (no summary)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        stats = run(cfg, on_status=lambda line: print(line, flush=True))
    except MocapBridgeError as exc:
        print(f"pvtol mocap-bridge: {exc}", flush=True)
        return 1
    if args.json:
        print(json.dumps(stats))
    else:
        bodies = ", ".join(f"{n} {b['published']} ({b['untracked']} untracked, {b['lost']} lost)"
                           for n, b in stats["bodies"].items())
        print(f"mocap-bridge: {stats['frames']} frames from {stats['server']}; published {bodies or 'nothing'}")
    return 0 if stats["frames"] > 0 else 1
