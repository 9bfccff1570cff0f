"""The link's parts alone, without a socket: what each holds, through its public names (``offboard.link_*``).

The end-to-end behaviour over real UDP is ``test_mavlink_link.py``; this pins that each part works on its own
from what the facade hands it (a send callable, the telemetry, the counters).
"""

from __future__ import annotations

from interfaces.mavlink import mavlink as M
from offboard.link_commands import Commands
from offboard.link_lockstep import LK_POSE_SEQ_NAME, LockstepSync
from offboard.link_telemetry import Telemetry
from offboard.link_types import AckResult, MutableCounters

US, VEHICLE = (1, 191), (1, 1)


def _telemetry(counters: MutableCounters) -> Telemetry:
    return Telemetry(lambda: 10.0, counters, flavour_override="px4", heartbeat_timeout_s=3.0, statustext_depth=4)


def test_command_ack_mailbox_matches_by_command_and_addressee():
    counters = MutableCounters()
    telemetry = _telemetry(counters)
    sent = []
    acks = {}  # what the "vehicle" answers to each command id: (result, target system)

    def send(msg):  # the vehicle answers at once, on the reader's path
        sent.append(msg)
        result, target = acks[msg.command]
        ack = M.MAVLink_command_ack_message(msg.command, result, 0, 0, target, 191)
        telemetry.accept(ack, M.MAVLINK_MSG_ID_COMMAND_ACK, 10.0)
        return 0

    commands = Commands(send, telemetry, counters, lambda: "px4", target=VEHICLE, source=US)
    acks[M.MAV_CMD_COMPONENT_ARM_DISARM] = (M.MAV_RESULT_ACCEPTED, 1)
    r = commands.arm(timeout_s=0.05, retries=2)
    assert r.result is AckResult.ACCEPTED and r.attempts == 1 and sent[-1].param1 == 1.0
    acks[M.MAV_CMD_DO_SET_MODE] = (M.MAV_RESULT_ACCEPTED, 42)  # addressed to another system: not ours
    r = commands.set_offboard_mode(timeout_s=0.02, retries=1)
    assert r.result is AckResult.TIMEOUT and r.attempts == 2 and counters.wrong_target == 2
    assert [m.confirmation for m in sent[-2:]] == [0, 1]  # each re-send counts up
    assert counters.commands_sent == 3 and counters.command_retries == 1


def test_lockstep_pose_seq_rides_with_the_attitude_that_follows_it():
    counters = MutableCounters()
    telemetry = _telemetry(counters)
    lockstep = LockstepSync(telemetry)
    assert lockstep.wait_attitude_after(-1, 0.0) is None and lockstep.pose_seq() is None
    nvi = M.MAVLink_named_value_int_message(40, LK_POSE_SEQ_NAME[:10].encode(), 7)
    telemetry.accept(nvi, M.MAVLINK_MSG_ID_NAMED_VALUE_INT, 10.0)
    att = M.MAVLink_attitude_message(40, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    telemetry.accept(att, M.MAVLINK_MSG_ID_ATTITUDE, 10.0)
    got = lockstep.wait_attitude_after(39, 0.0)
    assert got is not None and got.time_boot_ms == 40 and got.lk_pose_seq == 7 and got.lk_pose_seq_time_boot_ms == 40
    assert lockstep.wait_attitude_after(40, 0.0) is None  # nothing newer yet
    snap = telemetry.snapshot()
    assert snap.lk_pose_seq == 7 and snap.attitude_age_s == 0.0 and snap.flavour == "px4"
    assert telemetry.message_rate(M.MAVLINK_MSG_ID_ATTITUDE).count == 1


def test_snapshot_counters_are_those_at_the_snapshot():
    import copy
    import dataclasses
    import pickle

    import pytest

    from offboard.link_types import LinkCounters

    counters = MutableCounters()
    telemetry = _telemetry(counters)
    counters.rx_messages = 5
    snap = telemetry.snapshot()
    counters.rx_messages = 9
    counters.bad_crc = 1
    for s in (snap, pickle.loads(pickle.dumps(snap)), copy.deepcopy(snap), dataclasses.replace(snap)):
        assert s.counters == LinkCounters(rx_messages=5) and s == snap
    assert dataclasses.asdict(snap)["counters"]["rx_messages"] == 5 and "counters=LinkCounters(" in repr(snap)
    frozen = counters.freeze()
    assert telemetry.snapshot().counters == frozen == LinkCounters(rx_messages=9, bad_crc=1)
    assert list(vars(frozen)) == [f.name for f in dataclasses.fields(LinkCounters)]
    with pytest.raises(dataclasses.FrozenInstanceError):
        frozen.rx_messages = 0
    counters.rx_mesages = 1  # a misspelt counter (no slots to stop it): the next freeze names it
    with pytest.raises(AttributeError, match="rx_mesages"):
        counters.freeze()
