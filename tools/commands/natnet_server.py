"""``pvtol natnet-server``: play a mocap log over UDP as OptiTrack Motive streams it (NatNet), for mocap-bridge."""

from __future__ import annotations

import argparse
import signal

VERSIONS = ("3.0", "3.1", "4.0", "4.1")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "natnet-server",
        help="play a mocap log as a NatNet (OptiTrack Motive) server over UDP",
        description=("Answers NatNet commands on the command port (connect, data descriptions, keep-alive, echo, "
                     "Bitstream) and streams the log's frames, unicast to connected clients or multicast."),
    )
    p.add_argument("log", help="mocap log (MCAP, as pvtol record / pvtol import write it)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=1510, help="command port (default 1510; 0 = any, printed)")
    p.add_argument("--data-port", type=int, default=1511, help="multicast data port (default 1511)")
    p.add_argument("--multicast", action="store_true", help="stream to the multicast group (default unicast)")
    p.add_argument("--multicast-address", default="239.255.42.99")
    p.add_argument("--version", choices=VERSIONS, default="4.1", help="NatNet stream version (default 4.1)")
    p.add_argument("--up", choices=("y", "z"), default="y", help="Motive's up axis (default y)")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (0: as fast as possible)")
    p.add_argument("--stamps", choices=("now", "log"), default="now",
                   help="now: the server clock at sending (default); log: the log's own times")
    p.add_argument("--clock-hz", type=int, default=10_000_000, help="host clock frequency (default 10 MHz)")
    p.add_argument("--loop", action="store_true", help="play the log again and again")
    p.add_argument("--wait-client", type=float, default=10.0, metavar="S",
                   help="unicast: wait up to S seconds for a client before playing (default 10)")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from interfaces.frames import UP_AXES, MocapFrame
    from interfaces.natnet import parse_version
    from tools.natnet_play import play, serve_log

    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        server, records = serve_log(args.log, host=args.host, command_port=args.port, data_port=args.data_port,
                                    multicast=args.multicast, multicast_address=args.multicast_address,
                                    version=parse_version(args.version), clock_frequency_hz=args.clock_hz)
    except (OSError, ValueError) as exc:
        print(f"pvtol natnet-server: {exc}")
        return 1
    with server:
        mode = f"multicast {args.multicast_address}:{server.data_port}" if args.multicast else "unicast"
        print(f"natnet-server: NatNet {args.version} {mode}, command port {server.command_port}, "
              f"{len(server.bodies)} bodies ({', '.join(b.name for b in server.bodies)})", flush=True)
        try:
            if not args.multicast and not server.wait_for_client(args.wait_client):
                print(f"pvtol natnet-server: no client connected within {args.wait_client:g} s")
                return 1
            out = play(records, server, frame=MocapFrame(UP_AXES[args.up]), speed=args.speed, stamps=args.stamps,
                       loop=args.loop)
        except KeyboardInterrupt:
            return 0
    print(f"natnet-server: {out['frames']} frames sent ({server.counters['sent']} datagrams)")
    return 0
