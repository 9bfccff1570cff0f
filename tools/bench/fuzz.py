"""Fuzzing at length: frames/s and reject counts by reason for the offboard link, the vehicle and the mocap input.

The same seeded corpora as ``tests/fuzz`` (``tools.fuzz``), only more of them:

1. offboard link, in-process: ``--frames`` datagrams (default 10**6) through ``MavlinkLink``'s own datagram handler,
   every expectation checked per datagram (see ``tools.fuzz``);
2. offboard link, real UDP: ``--udp`` datagrams to a listening link, paced so the loopback buffer never overflows;
   the counts must equal the in-process counts of the same datagrams;
3. simulated vehicle, real UDP: ``--vehicle`` hostile datagrams into a ``VehicleServer`` hovering in OFFBOARD, then a
   command it must still answer (known vehicle crashes are left out unless ``--include-known-crashes``);
4. mocap input, real Zenoh: ``--mocap`` hostile pose payloads into a ``MocapInput``.

Crashes (exceptions escaping, or handler errors counted inside) and hangs (a datagram taking > 1 s of CPU or
5 s of wall time, a reader falling > 5 s behind, a vehicle that stops answering) must all be 0.
"""

from __future__ import annotations

import argparse
import math
import socket
import time

from tools.fuzz import REPORT_COUNTERS, fuzz_link, link_corpus, send_udp
from tools.fuzz_mocap import mocap_payloads
from tools.fuzz_vehicle import KNOWN_VEHICLE_CRASHES, vehicle_corpus


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=1_000_000, help="in-process link datagrams (default 10**6)")
    parser.add_argument("--udp", type=int, default=20_000, help="link datagrams over real UDP (default 20000)")
    parser.add_argument("--vehicle", type=int, default=10_000, help="vehicle datagrams over UDP (default 10000)")
    parser.add_argument("--mocap", type=int, default=20_000, help="mocap payloads over Zenoh (default 20000)")
    parser.add_argument("--seed", type=int, default=1, help="corpus seed (default 1)")
    parser.add_argument("--include-known-crashes", action="store_true",
                        help="also send the inputs of known, unfixed vehicle crashes")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench_link_inprocess(n: int, seed: int) -> dict:
    from offboard.mavlink_link import MavlinkLink

    with MavlinkLink(f"udpin:127.0.0.1:{_free_udp_port()}") as link:
        rep = fuzz_link(link, link_corpus(seed, n), check_every=5000)
    out = rep.as_dict()
    out["mismatch_examples"] = rep.mismatches[:5]
    out["crc_collision_examples"] = rep.collision_examples
    out["insane_examples"] = rep.insane[:5]
    return out


def bench_link_udp(n: int, seed: int) -> dict:
    from offboard.mavlink_link import MavlinkLink

    with MavlinkLink(f"udpin:127.0.0.1:{_free_udp_port()}") as ref:
        expected = fuzz_link(ref, link_corpus(seed, n), check_every=0).counters
    port = _free_udp_port()
    hangs = 0
    with MavlinkLink(f"udpin:127.0.0.1:{port}") as link, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        base_c = link.counters()
        base = {k: getattr(base_c, k) for k in REPORT_COUNTERS}

        def settle(total: int) -> None:
            nonlocal hangs
            deadline = time.monotonic() + 5.0
            while link.counters().rx_bytes - base_c.rx_bytes < total:
                if time.monotonic() > deadline:
                    hangs += 1
                    return
                time.sleep(0.0005)

        t0 = time.perf_counter()
        sent, total = send_udp(sock, ("127.0.0.1", port), link_corpus(seed, n), settle=settle)
        elapsed = time.perf_counter() - t0
        end = link.counters()
        got = {k: getattr(end, k) - base[k] for k in REPORT_COUNTERS}
        alive = link.reader.alive
    return {"datagrams": sent, "bytes": total, "elapsed_s": round(elapsed, 3),
            "frames_per_s": round(sent / elapsed, 1) if elapsed > 0 else 0.0,
            "lost_bytes": total - (end.rx_bytes - base_c.rx_bytes), "crashes": got["handler_errors"] + (not alive),
            "hangs": hangs, "rejects": {k: v for k, v in got.items() if k != "rx_messages"},
            "accepted": got["rx_messages"], "same_as_in_process": got == expected}


def bench_vehicle(n: int, seed: int, include_known: bool) -> dict:
    from interfaces.mavlink import mavlink as M
    from sim_bridge.config import VehicleConfig
    from sim_bridge.vehicle_main import VehicleServer

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    cfg = VehicleConfig().with_overrides(
        mavlink={"connstr": f"udpout:127.0.0.1:{sock.getsockname()[1]}", "udp_local_port": 0},
        mocap={"enabled": False}, zenoh={"listen": (f"tcp/127.0.0.1:{_free_tcp_port()}",)},
        sim={"initial_state": [0.0, 0.0, 1.0, 0.0, 0.0, 0.0], "start_in_offboard": True})
    avoid = frozenset() if include_known else frozenset(KNOWN_VEHICLE_CRASHES)
    enc = M.MAVLink(None, srcSystem=255, srcComponent=190)
    parser = M.MAVLink(None)
    parser.robust_parsing = True

    def answers(addr) -> bool:
        sock.setblocking(False)
        try:
            while True:
                sock.recvfrom(65535)
        except BlockingIOError:
            pass
        sock.setblocking(True)
        sock.sendto(bytes(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148.0, 0, 0, 0, 0, 0,
                                                         0).pack(enc)), addr)
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            sock.settimeout(max(0.001, deadline - time.monotonic()))
            try:
                data, _ = sock.recvfrom(65535)
            except TimeoutError:
                return False
            for m in parser.parse_buffer(data) or ():
                if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE and m.result == 0:
                    return True
        return False

    error = None
    try:
        v = VehicleServer(cfg).start()
        try:
            addr = v.udp_address
            before = v.stats()
            t0 = time.perf_counter()
            sent, total = send_udp(sock, addr, vehicle_corpus(seed, n, avoid=avoid), burst=32, pause_s=0.002)
            elapsed = time.perf_counter() - t0
            time.sleep(0.3)
            running = v.running
            answered = running and answers(addr)
            state_finite = all(math.isfinite(x) for x in v.truth()[1])
            after = v.stats()
        finally:
            try:
                v.stop()
            except RuntimeError as exc:  # the vehicle loop died: report it
                error = repr(exc.__cause__ or exc)
            v.close()
    finally:
        sock.close()
    link0, link1 = before["mavlink"]["links"]["udp"], after["mavlink"]["links"]["udp"]
    vc0, vc1 = before["vehicle_counters"], after["vehicle_counters"]
    rejects = {"bad_frames": link1["bad"] - link0["bad"],
               **{k: vc1[k] - vc0.get(k, 0) for k in ("wrong_target", "unhandled_messages", "commands_unsupported")},
               **{f"setpoint_{k}": v1 - before["setpoint_rejects"].get(k, 0)
                  for k, v1 in after["setpoint_rejects"].items()}}
    return {"datagrams": sent, "bytes": total, "elapsed_s": round(elapsed, 3),
            "frames_per_s": round(sent / elapsed, 1) if elapsed > 0 else 0.0,
            "accepted": link1["rx"] - link0["rx"], "rejects": rejects, "crashes": int(not running or error is not None),
            "hangs": int(running and not answered), "state_finite": state_finite, "error": error,
            "dropped_physics_steps": vc1["dropped_steps"] - vc0["dropped_steps"],
            "known_crashes_left_out": sorted(avoid)}


def bench_mocap(n: int, seed: int) -> dict:
    import zenoh

    from interfaces.zenoh_session import open_session, wait_for_subscribers
    from offboard.mocap_input import MocapInput

    payloads = mocap_payloads(seed, n)
    endpoint = f"tcp/127.0.0.1:{_free_tcp_port()}"
    hangs = 0
    with open_session(listen=[endpoint]) as pub_s, open_session(connect=[endpoint]) as sub_s, \
            MocapInput(sub_s, "fuzz") as mocap:
        # BLOCK: a burst must not be dropped by Zenoh's own queue (the default drops under congestion)
        pub = pub_s.declare_publisher(mocap.key, congestion_control=zenoh.CongestionControl.BLOCK)
        wait_for_subscribers(pub, 5.0)
        t0 = time.perf_counter()
        for p in payloads:
            pub.put(p)
        deadline = time.monotonic() + 30.0
        while mocap.received < n:
            if time.monotonic() > deadline:
                hangs += 1
                break
            time.sleep(0.001)
        elapsed = time.perf_counter() - t0
        pub.undeclare()
        rejects = {k: v for k, v in mocap.rejects.items() if v}
        received, accepted = mocap.received, mocap.accepted
    return {"datagrams": n, "received": received, "elapsed_s": round(elapsed, 3),
            "frames_per_s": round(received / elapsed, 1) if elapsed > 0 else 0.0, "accepted": accepted,
            "rejects": rejects, "crashes": 0, "hangs": hangs,
            "accounted": accepted + sum(rejects.values()) == received}


def run(args: argparse.Namespace) -> dict:
    out: dict = {"seed": args.seed}
    if args.frames > 0:
        out["link_in_process"] = bench_link_inprocess(args.frames, args.seed)
    if args.udp > 0:
        out["link_udp"] = bench_link_udp(args.udp, args.seed + 1)
    if args.vehicle > 0:
        out["vehicle_udp"] = bench_vehicle(args.vehicle, args.seed + 2, args.include_known_crashes)
    if args.mocap > 0:
        out["mocap_zenoh"] = bench_mocap(args.mocap, args.seed + 3)
    parts = [v for k, v in out.items() if isinstance(v, dict)]
    out["total"] = {"datagrams": sum(p["datagrams"] for p in parts), "crashes": sum(p["crashes"] for p in parts),
                    "hangs": sum(p["hangs"] for p in parts)}
    return out


def format_table(r: dict) -> str:
    lines = [f"pvtol bench fuzz (seed {r['seed']})",
             f"{'target':<22} {'inputs':>10} {'inputs/s':>10} {'accepted':>9} {'crashes':>8} {'hangs':>6}"]
    names = {"link_in_process": "link, in-process", "link_udp": "link, real UDP", "vehicle_udp": "vehicle, real UDP",
             "mocap_zenoh": "mocap input, Zenoh"}
    for key, name in names.items():
        p = r.get(key)
        if p is None:
            continue
        lines.append(f"{name:<22} {p['datagrams']:>10} {p['frames_per_s']:>10.0f} {p['accepted']:>9} "
                     f"{p['crashes']:>8} {p['hangs']:>6}")
    for key, name in names.items():
        p = r.get(key)
        if p is None:
            continue
        rejects = ", ".join(f"{k} {v}" for k, v in p["rejects"].items() if v)
        lines.append(f"  {name} rejects: {rejects or 'none'}")
        if key == "link_in_process":
            lines.append(f"  {name}: expectation mismatches {p['mismatches']}, insane snapshots {p['insane']}, "
                         f"bit-flipped frames that passed the 16-bit CRC {p['crc_collisions']}, "
                         f"slowest datagram {p['max_datagram_cpu_ms']:.2f} ms CPU ({p['max_datagram_ms']:.2f} ms wall)")
        if key == "link_udp":
            lines.append(f"  {name}: bytes lost {p['lost_bytes']}, counts equal in-process: {p['same_as_in_process']}")
        if key == "vehicle_udp":
            extra = f", error {p['error']}" if p["error"] else ""
            lines.append(f"  {name}: state finite {p['state_finite']}, physics steps dropped under the flood "
                         f"{p['dropped_physics_steps']}, left out: {', '.join(p['known_crashes_left_out']) or '-'}"
                         f"{extra}")
        if key == "mocap_zenoh":
            lines.append(f"  {name}: received {p['received']} of {p['datagrams']}, every one accounted: "
                         f"{p['accounted']}")
    t = r["total"]
    lines.append(f"total: {t['datagrams']} inputs, crashes {t['crashes']}, hangs {t['hangs']}")
    return "\n".join(lines)
