"""``pvtol fly --foxglove``: the flight log mirrored live over Foxglove's WebSocket protocol, read by a real client.

The client speaks the protocol as Foxglove does (``foxglove_client``).
"""

from __future__ import annotations

import json
import struct

import pytest

pytest.importorskip("websocket")
pytest.importorskip("foxglove")

from foxglove_client import FoxgloveClient  # noqa: E402

from interfaces.pose_wire import PoseSample  # noqa: E402
from offboard.flight_log import FlightLogWriter, read_flight_log  # noqa: E402
from tools.foxglove_live import SCENE_TOPIC, LiveView  # noqa: E402


def _tick(i: int) -> dict:
    return {"t": 0.01 * i, "index": i, "state": "mission", "reference": {"x_d": 2.0, "z_d": 1.0}}


def _pose(i: int) -> PoseSample:
    return PoseSample(i, 1000 + i, 2000 + i, True, (0.1 * i, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0))


def _write_round(log: FlightLogWriter, i: int) -> None:
    log.log_tick(_tick(i))
    log.log_pose("pvtol", _pose(i), 3000 + i)


def test_live_view_serves_the_flight_log_topics_and_a_scene(tmp_path):
    with LiveView(port=0) as live:
        log = FlightLogWriter.open(tmp_path / "f.mcap", tee=live.tee)
        log.log_config({"controller": "hsc"})
        _write_round(log, 0)
        fox = FoxgloveClient(live.port)
        fox.wait_for_channels(["/pvtol/tick", "/mocap/pvtol/pose", SCENE_TOPIC, "/pvtol/config"])
        channels = fox.channels
        tick_ch = channels["/pvtol/tick"]
        assert (tick_ch["encoding"], tick_ch["schemaName"], tick_ch["schemaEncoding"]) == ("json", "pvtol.Tick",
                                                                                            "jsonschema")
        assert json.loads(tick_ch["schema"])["title"] == "pvtol.Tick"
        assert channels["/mocap/pvtol/pose"]["schemaName"] == "pvtol.MocapPose"
        fox.subscribe(["/pvtol/tick", "/mocap/pvtol/pose", SCENE_TOPIC])
        # the subscription reaches the server a moment later: write until the first mirrored tick, then 3 more
        i = 0
        while not fox.got["/pvtol/tick"] and i < 500:
            i += 1
            _write_round(log, i)
            fox.receive(lambda got: got["/pvtol/tick"], 0.05)
        first = fox.json("/pvtol/tick")[0]["index"]
        for k in range(i + 1, i + 4):
            _write_round(log, k)
        last = i + 3
        fox.receive(lambda got: len(got["/pvtol/tick"]) >= last + 1 - first and got[SCENE_TOPIC]
                    and got["/mocap/pvtol/pose"] and json.loads(got["/mocap/pvtol/pose"][-1])["seq"] == last, 5)
        fox.close()
        log.close()
    ticks = fox.json("/pvtol/tick")
    # nothing lost once subscribed: every round from the first mirrored one
    assert [t["index"] for t in ticks] == list(range(first, last + 1))
    poses = fox.json("/mocap/pvtol/pose")
    assert [p["seq"] for p in poses][-3:] == [last - 2, last - 1, last]
    assert poses[-1]["position_ned"] == pytest.approx([0.1 * last, 0.0, -1.0])
    # the live payloads are the file's: the same JSON
    in_file = [t for t in read_flight_log(tmp_path / "f.mcap").ticks if t["index"] >= first]
    assert ticks == in_file
    scene = fox.got[SCENE_TOPIC][-1]
    assert b"vehicle" in scene and b"setpoint" in scene
    # the set-point sphere at the tick's reference: x_d 2 m north, z_d 1 m up (down = -1)
    assert struct.pack("<d", 2.0) in scene and struct.pack("<d", -1.0) in scene
    assert live.errors == 0
