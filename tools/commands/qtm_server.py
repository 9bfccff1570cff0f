"""``pvtol qtm-server``: play a mocap log as Qualisys Track Manager streams it (QTM RT protocol), for mocap-bridge."""

from __future__ import annotations

import argparse
import signal


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "qtm-server",
        help="play a mocap log as a Qualisys QTM real-time server (TCP, UDP streaming)",
        description=("Answers the QTM RT protocol on the little-endian port (base port + 1): version, parameters "
                     "(6D bodies), StreamFrames over TCP or UDP, GetCurrentFrame; streams the log's 6D frames "
                     "(6D, 6DRes, 6DEuler, 6DEulerRes). sim_bridge/qtm_server.py says what is emulated."),
    )
    p.add_argument("log", help="mocap log (MCAP, as pvtol record / pvtol import write it)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=22222,
                   help="QTM base port (default 22222: the RT port is 22223; 0 = any, printed)")
    p.add_argument("--up", choices=("y", "z"), default="z", help="QTM's up axis (default z)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="capture rate reported in the parameters (default: the log's)")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (0: as fast as possible)")
    p.add_argument("--loop", action="store_true", help="play the log again and again")
    p.add_argument("--wait-client", type=float, default=10.0, metavar="S",
                   help="wait up to S seconds for a streaming client before playing (default 10; 0 = play at once)")
    p.set_defaults(func=handler)


def _rate_hz(records) -> float:
    times = sorted({r.t_capture_ns for r in records})
    if len(times) < 2:
        return 100.0
    return (len(times) - 1) / ((times[-1] - times[0]) * 1e-9)


def handler(args: argparse.Namespace) -> int:
    from interfaces.frames import UP_AXES, MocapFrame
    from sim_bridge.qtm_server import MAX_VERSION
    from tools.qtm_play import play, serve_log

    if args.port != 0 and not 0 < args.port < 65535:
        raise ValueError(f"--port {args.port}: the base port must be in 1..65534 (the RT port is base + 1)")
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        server, records = serve_log(args.log, host=args.host, port=0 if args.port == 0 else args.port + 1)
    except (OSError, ValueError) as exc:
        print(f"pvtol qtm-server: {exc}")
        return 1
    server.frequency_hz = args.rate or round(_rate_hz(records), 3)
    with server:
        print(f"qtm-server: QTM RT up to {MAX_VERSION[0]}.{MAX_VERSION[1]} on {server.host}:{server.port} (base "
              f"port {server.base_port}), {len(server.bodies)} bodies ({', '.join(server.bodies)}) at "
              f"{server.frequency_hz:g} Hz", flush=True)
        try:
            if args.wait_client > 0 and not server.wait_for_client(args.wait_client):
                print(f"pvtol qtm-server: no client streaming within {args.wait_client:g} s")
                return 1
            out = play(records, server, frame=MocapFrame(UP_AXES[args.up]), speed=args.speed, loop=args.loop)
        except KeyboardInterrupt:
            return 0
    print(f"qtm-server: {out['frames']} frames sent ({server.counters['sent']} packets)")
    return 0
