"""Fault injection: the lossy UDP relay (real sockets) and faulted lockstep flights through ``tools.faults``.

The relay's faults and the reboot fly over UDP + Zenoh (the relay and a vehicle that goes silent are socket
matters); the vehicle-side faults (mocap dropout, a heavier vehicle) fly in memory, the same flight bit for bit
(tests/tools/test_memory_flight.py) at a fraction of the CPU."""

from __future__ import annotations

import json
import socket
import threading
import time
from dataclasses import replace

import pytest

from sim_bridge.udp_relay import LossyRelay
from tests.conftest import free_udp_port
from tools import faults as F
from tools.cli import main as cli_main


# ------------------------------------------------------------------------------------------------ relay (UDP)
def _pair():
    """A fake vehicle socket and a fake offboard socket (bound at a free port) on loopback."""
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    offboard = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    off_port = free_udp_port()
    offboard.bind(("127.0.0.1", off_port))
    offboard.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    offboard.settimeout(0.3)
    vehicle.settimeout(0.3)
    return vehicle, offboard, off_port


def _drain(sock) -> list[bytes]:
    got = []
    while True:
        try:
            got.append(sock.recvfrom(65535)[0])
        except TimeoutError:
            return got


def _send_down(n: int, **kw) -> tuple[list[bytes], LossyRelay]:
    vehicle, offboard, off_port = _pair()
    got: list[bytes] = []
    # Read while sending: a socket's receive buffer holds only a few hundred small datagrams.
    reader = threading.Thread(target=lambda: got.extend(_drain(offboard)))
    with vehicle, offboard, LossyRelay(0, ("127.0.0.1", off_port), **kw) as relay:
        reader.start()
        for i in range(n):
            vehicle.sendto(b"msg-%05d" % i, ("127.0.0.1", relay.listen_port))
            if i % 10 == 9:
                time.sleep(0.001)
        reader.join()
    return got, relay


def test_relay_forwards_both_ways_without_faults():
    vehicle, offboard, off_port = _pair()
    with vehicle, offboard, LossyRelay(0, ("127.0.0.1", off_port)) as relay:
        vehicle.sendto(b"hello", ("127.0.0.1", relay.listen_port))
        data, relay_addr = offboard.recvfrom(100)
        assert data == b"hello"
        offboard.sendto(b"answer", relay_addr)  # the offboard side answers whoever sent (udpin)
        assert vehicle.recvfrom(100)[0] == b"answer"
    c = relay.counters.as_dict()
    assert c["forwarded"] == {"up": 1, "down": 1} and c["dropped"] == {"up": 0, "down": 0}


def test_relay_drops_at_the_seeded_rate_and_is_reproducible():
    n = 2000
    got_a, relay_a = _send_down(n, loss_down=0.3, seed=7)
    got_b, _ = _send_down(n, loss_down=0.3, seed=7)
    got_c, _ = _send_down(n, loss_down=0.3, seed=8)
    dropped = relay_a.counters.dropped["down"]
    assert relay_a.counters.received["down"] == n
    assert len(got_a) == n - dropped
    assert 0.25 * n < dropped < 0.35 * n
    assert got_a == got_b  # same seed, same content: the same datagrams are lost
    assert got_a != got_c


def test_relay_duplicates_and_reorders():
    n = 1000
    got, relay = _send_down(n, duplicate_p=0.2, seed=1)
    dup = relay.counters.duplicated["down"]
    assert 0.15 * n < dup < 0.25 * n and len(got) == n + dup
    got, relay = _send_down(n, reorder_p=0.2, seed=1)
    assert sorted(got) == sorted(b"msg-%05d" % i for i in range(n))  # nothing lost
    assert relay.counters.reordered["down"] > 0.1 * n
    assert got != sorted(got)


def test_relay_mavlink_seq_byte_does_not_change_the_decision():
    # Two MAVLink 2 frames that differ only in the sequence byte get the same first-occurrence draw.
    frame = bytes([0xFD, 3, 0, 0, 0, 1, 1, 30, 0, 0, 1, 2, 3, 0, 0])
    other = frame[:4] + b"\x07" + frame[5:]
    r1 = LossyRelay(0, ("127.0.0.1", 9), seed=3)
    r2 = LossyRelay(0, ("127.0.0.1", 9), seed=3)
    try:
        first = r1.fates.decide("down", frame)  # (copies, may reorder, jitter draw): the jitter shows the draw
        assert first == r2.fates.decide("down", other)
        assert r1.fates.decide("down", frame) != first  # a re-send (next occurrence) gets a fresh draw
    finally:
        r1.close()
        r2.close()


def test_relay_rejects_bad_probabilities():
    with pytest.raises(ValueError, match="loss_up"):
        LossyRelay(0, ("127.0.0.1", 9), loss_up=1.5)


def test_wilson_interval():
    lo, hi = F.wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert F.wilson(0, 0) == (0.0, 1.0)


# ------------------------------------------------------------------------------------------------ flights
def _short(duration_s: float = 3.0):
    from offboard.missions import SetpointMission

    return SetpointMission([(0.0, -1.0, 1.0)], duration_s, (-2.0, 1.0))


def test_ten_percent_downlink_loss_still_completes(tmp_path):
    # Lost vehicle -> loop datagrams (syncs, telemetry) are recovered by the vehicle's re-sends: deterministic.
    fault = F.Fault("down-10%", relay={"loss_down": 0.10, "seed": 0})
    s = F.fly_faulted("ns", fault, mission=_short(2.0), out_dir=tmp_path)
    assert s["outcome"] == "completed", s.get("end_reason")
    assert s["relay"]["dropped"]["down"] > 0.05 * s["relay"]["received"]["down"]
    assert s["metrics"]["max_abs_z_error_m"] < 0.1


def test_ten_percent_mavlink_loss_both_ways_still_completes(tmp_path):
    s = F.fly_faulted("ns", F.FAULTS["mavlink-loss-10%"], mission=_short(2.0), out_dir=tmp_path)
    assert s["outcome"] == "completed", s.get("end_reason")


def test_two_second_mocap_dropout_triggers_the_mocap_failsafe(tmp_path):
    s = F.fly_faulted("lb", F.FAULTS["mocap-dropout-2s"], mission=_short(10.0), out_dir=tmp_path,
                      transport="memory")
    assert s["outcome"] == "failsafe"
    assert "mocap_stale" in s["failsafes"]


def _paper_exact():
    from offboard.config import OffboardConfig

    cfg = OffboardConfig()
    return _short_takeoff(replace(cfg, assist=replace(cfg.assist, enabled=False)))


def test_heavier_vehicle_gives_ns_a_steady_altitude_offset(tmp_path):
    # NS as published (paper-exact) has no integral action: the 20 % heavier vehicle hangs below the reference, so
    # far that the takeoff never reaches the mission start (the loop lands after takeoff_timeout_s).
    s = F.fly_faulted("ns", F.FAULTS["mass+20%"], mission=_short(2.0), out_dir=tmp_path, base=_paper_exact(),
                      transport="memory")
    assert s["outcome"] != "completed"
    assert "mission start not reached" in s["end_reason"]
    assert s["steady_z_error_m"] < -0.05


def test_hover_estimate_removes_the_heavier_vehicles_offset(tmp_path):
    # The same paper-exact flight with only [thrust] estimate_hover: the thrust map learns the true hover thrust in
    # the air and the mission starts and completes (the campaign's answer to the lift-error cells; `pvtol fly`'s
    # default [assist] includes it).
    base = _paper_exact()
    base = replace(base, thrust=replace(base.thrust, estimate_hover=True))
    s = F.fly_faulted("ns", F.FAULTS["mass+20%"], mission=_short(2.0), out_dir=tmp_path, base=base,
                      transport="memory")
    assert s["outcome"] == "completed", s.get("end_reason")
    assert abs(s["steady_z_error_m"]) < 0.05  # it passed the 5 cm takeoff gate; without the estimate: 0.49 m
    from offboard.flight_log import read_flight_log

    hover = [t["hover_thrust"] for t in read_flight_log(s["log"]).ticks if "hover_thrust" in t]
    # MPC_THR_HOVER says 0.5; SIH's 1.2 kg hovers at 1.2 x 0.4905 = 0.589
    assert hover[0] == pytest.approx(0.5, abs=0.01) and hover[-1] == pytest.approx(0.589, abs=0.02)


def test_vehicle_reboot_mid_flight_ends_in_a_crash_without_hanging(tmp_path):
    # The autopilot reboots 1 s into the mission: silent for 1 s of sim time, motors off (it falls from 1 m), then a
    # fresh boot with time_boot_ms from 0, disarmed. The loop's lockstep ticker follows the new clock, and the loop
    # sees the vehicle on the ground, disarmed and out of offboard during MISSION: outcome crash, at once.
    # the mission starts ~9-11 s in (take-off, then the hover settle of offboard.assist): reboot 2 s after that
    fault = F.Fault("reboot", {"sim": {"reboot_at_s": 13.0, "reboot_duration_s": 1.0}})
    t0 = time.monotonic()
    s = F.fly_faulted("ns", fault, mission=_short(3.0), out_dir=tmp_path, max_duration_s=30.0)
    assert s["outcome"] == "crash", (s.get("end_reason"), s.get("transitions"))
    assert "crash" in s["failsafes"]
    ended = [float(tr.split()[0][2:]) for tr in s["transitions"] if "mission->done" in tr]
    assert ended and abs(ended[0] - 13.0) < 0.02, s["transitions"]  # at the first tick of the new boot
    assert any("vehicle rebooted during mission" in tr for tr in s["transitions"]), s["transitions"]
    assert s["counters"]["vehicle_reboots"] == 1 and s["counters"]["lockstep_reboots"] == 1
    # a hang guard, not a speed bound: the end at 13.0 s of sim time is asserted above (43 s of wall at load 15)
    assert time.monotonic() - t0 < 180.0


def test_every_matrix_cell_and_monte_carlo_draw_is_a_valid_vehicle_config(tmp_path):
    import random

    from sim_bridge.config import load_config
    from tools.demo import merge, to_toml, vehicle_settings

    names = [f.name for f in F.fault_matrix()]
    for new in ("mocap-occlusions", "mocap-frozen-0.5s", "mocap-jump-x0.2m", "mocap-swap-z0.2m-1s", "inertia+50%",
                "inertia-50%", "weak-motor-front-80%", "vehicle-reboot", "mavlink-latency-5ms",
                "mavlink-jitter-5ms", "mavlink-dup-10%", "mavlink-reorder-10%"):
        assert new in names
    assert len(set(names)) == len(names) and names[0] == "nominal"
    draws = F.monte_carlo_faults(200, seed=1)
    for fault in F.fault_matrix() + draws[:40]:
        settings = merge(vehicle_settings("px4", udp_port=14540, local_port=0, zenoh_listen="tcp/127.0.0.1:7447",
                                          lockstep=True), fault.vehicle)
        path = tmp_path / "v.toml"
        path.write_text(to_toml(settings))
        load_config(path)  # raises naming the key if a cell is malformed
    # the Monte Carlo is realistic: the lift error (true / reported hover thrust) within +-5 %, mostly within 2 %
    lift = [d.vehicle["airframe"]["hover_thrust"] / F.REPORTED_HOVER - 1.0 for d in draws]
    assert max(abs(v) for v in lift) <= 0.05 + 1e-9
    assert 0.55 < sum(abs(v) <= 0.02 for v in lift) / len(lift) < 0.8
    assert 0.3 < sum("occlusion_rate_hz" in d.vehicle["mocap"] for d in draws) / len(draws) < 0.7
    assert F.monte_carlo_faults(3, seed=1) == draws[:3]
    assert F.random_fault(random.Random(0), 7) == F.random_fault(random.Random(0), 7)


def _short_takeoff(cfg):
    # room for the take-off controller's hover settle (3-20 s, offboard.assist) before the mission starts
    return replace(cfg, sequence=replace(cfg.sequence, takeoff_timeout_s=30.0, land_timeout_s=10.0))


# ------------------------------------------------------------------------------------------------ CLI
def test_cli_rejects_unknown_law_and_fault(capsys):
    assert cli_main(["faults", "--controller", "pid", "--quick"]) == 2
    assert cli_main(["faults", "--faults", "nope", "--quick"]) == 2
    assert "unknown" in capsys.readouterr().err


def test_cli_quick_campaign_one_law_two_faults(tmp_path, capsys):
    rc = cli_main(["faults", "--controller", "ns", "--faults", "nominal,mocap-latency-20ms", "--quick", "--json",
                   "--out", str(tmp_path)])
    out = capsys.readouterr()
    assert rc == 0, out.err
    doc = json.loads(out.out)
    assert [r["fault"] for r in doc["rows"]] == ["nominal", "mocap-latency-20ms"]
    assert all(r["outcome"] == "completed" for r in doc["rows"])
    assert "2/2" in out.err
    assert F.markdown_table(doc["flights"]).count("\n| ns |") == 2


def test_relay_fate_ignores_what_only_counts_or_stamps_a_frame():
    """Sequence number, checksum (it covers the sequence number) and signature (its timestamp follows the wall
    clock) do not change a frame's fate: how many frames the sender sent before, wall-clock re-sends included, must
    not decide which of the later ones are lost (it made lossy lockstep flights differ run to run)."""
    from interfaces.mavlink import mavlink as M
    from sim_bridge.udp_relay import RelayFates

    def frames(signed: bool, first_seq: int, stamp: int) -> list[bytes]:
        mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
        mav.seq = first_seq
        if signed:
            mav.signing.secret_key = bytes(range(32))
            mav.signing.sign_outgoing = True
            mav.signing.timestamp = stamp
        out = []
        for t_ms in range(0, 400, 4):
            buf = mav.named_value_int_encode(t_ms, b"lk_pose_se", t_ms // 8).pack(mav)
            buf += mav.attitude_encode(t_ms, 0.0, 0.01 * t_ms, 0.0, 0.0, 0.0, 0.0).pack(mav)
            mav.seq = (mav.seq + 3) % 256
            out.append(buf)
        return out

    for signed in (False, True):
        a, b = frames(signed, 0, 10**9), frames(signed, 77, 2 * 10**9)
        assert a[5] != b[5]  # other sequence numbers, checksums (and signatures)
        fa, fb = RelayFates(loss_down=0.3, seed=2), RelayFates(loss_down=0.3, seed=2)
        fates_a = [fa.decide("down", d)[0] for d in a]
        assert fates_a == [fb.decide("down", d)[0] for d in b]
        assert 0 < fates_a.count(0) < len(a)
