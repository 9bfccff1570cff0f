"""The in-memory transport (``tools.memory_flight``): the wires themselves, and the whole flight against the UDP +
Zenoh lockstep flight it stands in for, bit for bit."""

from __future__ import annotations

import pytest

from interfaces.memory_channel import DatagramPipe, MemoryBus
from interfaces.pose_wire import PoseSample, decode_pose, encode_pose, pose_key
from offboard.flight_log import read_flight_log
from offboard.memory_transport import MemoryTransport
from offboard.missions import SetpointMission
from sim_bridge.memory_relay import MemoryRelay
from sim_bridge.udp_relay import RelayFates
from tools import faults as F

LAWS = ("lb", "nlb", "ns", "hsc")
SHORT = SetpointMission([(0.0, -1.0, 1.0), (2.0, -1.5, 1.0)], 4.0, (-2.0, 1.0))
"""Take-off, 4 s of mission with a step, landing: every state of a flight, ~20 s of sim time."""


# ------------------------------------------------------------------------------------------------ the wires
def test_pipe_keeps_datagrams_whole_and_in_order():
    pipe = DatagramPipe()
    pipe.offboard.bind()
    for i in range(5):
        pipe.vehicle.send(b"d%d" % i)
    pipe.offboard.send(b"up")
    assert [pipe.offboard.recv() for _ in range(6)] == [b"d0", b"d1", b"d2", b"d3", b"d4", None]
    assert pipe.vehicle.recv() == b"up" and pipe.vehicle.recv() is None
    assert pipe.offboard.peer_address == pipe.vehicle.address


def test_offboard_end_drops_what_comes_before_it_is_bound():
    # As UDP to a port nobody has bound yet: the lockstep vehicle starts first and re-sends its sync until answered.
    pipe = DatagramPipe()
    pipe.vehicle.send(b"early")
    got = []
    pipe.offboard.deliver_to(lambda data, addr: got.append((data, addr)))
    pipe.vehicle.send(b"late")
    assert got == [(b"late", ("memory", "vehicle"))]
    assert pipe.offboard.dropped_unbound == 1


def test_closed_end_receives_nothing_and_transport_learns_the_vehicle():
    pipe = DatagramPipe()
    t = MemoryTransport(pipe.offboard)
    with pytest.raises(Exception, match="no vehicle address"):
        t.write(b"x")  # as udpin before the first vehicle frame
    t.peer = pipe.offboard.peer_address  # what the link's reader.ingest does on a target frame
    t.write(b"x")
    assert pipe.vehicle.recv() == b"x"
    t.close()
    pipe.vehicle.send(b"after close")
    assert pipe.offboard.recv() is None
    with pytest.raises(OSError):
        t.wait_readable(0.0)


def test_driven_coroutine_runs_until_it_waits_and_resumes_on_each_send():
    pipe = DatagramPipe()
    pipe.offboard.bind()
    seen = []

    def vehicle():
        end = pipe.vehicle
        end.send(b"sync 0")
        while True:
            data = end.recv()
            if data is None:
                end.wait(1.0)  # hands the thread back at once
                continue
            if data == b"stop":
                return "stopped"
            seen.append(data)
            end.send(b"sync after " + data)

    pipe.drive(pipe.vehicle, vehicle)
    assert pipe.offboard.recv() == b"sync 0"  # it ran up to its first wait
    pipe.offboard.send(b"answer 0")  # resumes it: the reply is there when send returns
    assert seen == [b"answer 0"] and pipe.offboard.recv() == b"sync after answer 0"
    pipe.offboard.send(b"stop")
    assert pipe.finish() is None  # already ended with the send
    assert pipe.error is None


def test_memory_relay_draws_as_the_udp_relay_and_releases_what_it_held():
    frames = [bytes([0xFD, 3, 0, 0, i % 256, 1, 1, 30, 0, 0, 1, 2, i % 7, 0, 0]) for i in range(400)]
    fates = RelayFates(loss_down=0.2, duplicate_p=0.1, seed=4)
    relay = MemoryRelay(loss_down=0.2, duplicate_p=0.1, seed=4)
    for f in frames:
        copies, _, _ = fates.decide("down", f)
        assert relay.forward("vehicle", f) == [f] * copies
    assert relay.counters.as_dict() == {**fates.counters.as_dict(), "forwarded": relay.counters.as_dict()["forwarded"]}
    held = MemoryRelay(reorder_p=1.0, seed=0)
    assert held.forward("offboard", b"a") == []  # held back
    assert held.forward("offboard", b"b") == [b"b", b"a"]  # goes right after the next one
    assert held.forward("vehicle", b"c") == [] and held.release_held() == [("offboard", b"c")]


def test_bus_delivers_the_native_payload_at_once():
    bus = MemoryBus()
    pub = bus.declare_publisher(pose_key("pvtol"), express=True)
    assert not pub.matching_status.matching
    got = []
    sub = bus.declare_subscriber(pose_key("pvtol"), lambda s: got.append(decode_pose(s.payload.to_bytes())))
    assert pub.matching_status.matching
    sample = PoseSample(7, 10, 20, True, (1.0, 2.0, -3.0), (1.0, 0.0, 0.0, 0.0))
    pub.put(encode_pose(sample))
    bus.declare_publisher(pose_key("other")).put(encode_pose(sample))
    assert got == [sample]
    sub.undeclare()
    pub.put(encode_pose(sample))
    assert got == [sample]


# ------------------------------------------------------------------------------------------------ the flight
def _ticks(log_path) -> list[dict]:
    """The log's tick records without the one wall-clock field (``timing.compute_us``)."""
    out = []
    for t in read_flight_log(log_path).ticks:
        t = dict(t)
        t["timing"] = {k: v for k, v in t["timing"].items() if k != "compute_us"}
        out.append(t)
    return out


def _held_lockstep(summary) -> bool:
    """A UDP flight whose handshake never fell back on the wall clock (no sync or pose wait ran out): the
    deterministic reference. On a loaded machine the socket path can miss that at the start."""
    c = summary["counters"]
    return not c.get("lockstep_timeouts") and not c.get("lockstep_pose_waits_failed")


def _udp_reference(law, fault, tmp_path, **kw):
    for attempt in range(3):
        s = F.fly_faulted(law, fault, mission=SHORT, out_dir=tmp_path / f"udp{attempt}", transport="udp", **kw)
        if _held_lockstep(s):
            return s
    pytest.fail(f"the UDP lockstep flight kept falling back on the wall clock: {s['counters']}")


def _assert_identical(udp: dict, mem: dict) -> None:
    assert mem["outcome"] == udp["outcome"] == "completed", (mem.get("end_reason"), udp.get("end_reason"))
    assert mem["metrics"] == udp["metrics"]
    assert mem["failsafes"] == udp["failsafes"] and mem["transitions"] == udp["transitions"]
    a, b = _ticks(udp["log"]), _ticks(mem["log"])
    assert len(a) == len(b) > 4000
    assert a == b  # inputs, estimates, references, commands, setpoints, sim times: every tick, bit for bit
    la, lb = read_flight_log(udp["log"]), read_flight_log(mem["log"])
    assert la.events == lb.events and la.log_times_ns == lb.log_times_ns


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("law", LAWS)
def test_memory_flight_is_the_udp_flight_bit_for_bit(law, autopilot, tmp_path):
    udp = _udp_reference(law, F.FAULTS["nominal"], tmp_path, autopilot=autopilot)
    mem = F.fly_faulted(law, F.FAULTS["nominal"], mission=SHORT, out_dir=tmp_path / "mem", autopilot=autopilot,
                        transport="memory")
    _assert_identical(udp, mem)
    assert mem["transport"] == "memory" and udp["transport"] == "udp"


@pytest.mark.slow
def test_duplicating_relay_flies_the_same_in_memory(tmp_path):
    """The relay's draws depend on content and occurrence only, so the same datagrams are copied both ways."""
    fault = F.FAULTS["mavlink-dup-10%"]
    udp = _udp_reference("hsc", fault, tmp_path)
    mem = F.fly_faulted("hsc", fault, mission=SHORT, out_dir=tmp_path / "mem", transport="memory")
    _assert_identical(udp, mem)
    assert mem["relay"]["duplicated"]["down"] > 0.05 * mem["relay"]["received"]["down"]


@pytest.mark.slow
def test_signed_flight_in_memory_is_the_signed_udp_flight(tmp_path):
    """Both ends sign every frame and require signatures (pymavlink's signing state, as over UDP)."""
    from dataclasses import replace

    from offboard.config import OffboardConfig

    key_file = tmp_path / "key.hex"
    key_file.write_text(("5a" * 32) + "\n")
    base = OffboardConfig()
    base = replace(base, mavlink=replace(base.mavlink, signing_key_file=str(key_file), require_signing=True))
    fault = F.Fault("signed", {"mavlink": {"signing_key_file": str(key_file), "require_signing": True}})
    udp = _udp_reference("nlb", fault, tmp_path, base=base)
    mem = F.fly_faulted("nlb", fault, mission=SHORT, out_dir=tmp_path / "mem", transport="memory", base=base)
    _assert_identical(udp, mem)
    link = mem["counters"]["link"]
    assert link["signed_accepted"] == link["rx_messages"] > 4000


def test_lossy_memory_flight_is_reproducible(tmp_path):
    """Over UDP a lost command or parameter reply can outlast the vehicle's lockstep timeout and hand the flight
    to the wall clock; in memory the vehicle waits, so a lossy flight is a function of its seed."""
    fault = F.Fault("loss-5%", relay={"loss_up": 0.05, "loss_down": 0.05, "seed": 3})
    a = F.fly_faulted("ns", fault, mission=SHORT, out_dir=tmp_path / "a", transport="memory")
    b = F.fly_faulted("ns", fault, mission=SHORT, out_dir=tmp_path / "b", transport="memory")
    assert a["outcome"] == "completed"
    assert min(a["relay"]["dropped"].values()) > 0.02 * a["relay"]["received"]["down"]
    # (The drop counts themselves differ: re-sends and heartbeats are wall-clock timed, and each is a fresh draw.)
    assert _ticks(a["log"]) == _ticks(b["log"]) and a["metrics"] == b["metrics"]
