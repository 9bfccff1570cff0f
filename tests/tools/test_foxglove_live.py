"""``pvtol fly --foxglove``: the flight log mirrored live over Foxglove's WebSocket protocol, read by a real client.

The client speaks the protocol as Foxglove does (subprotocol ``foxglove.sdk.v1``; JSON ``advertise`` /
``subscribe``; binary message data: opcode 1, uint32 subscription id, uint64 log time, payload).
"""

from __future__ import annotations

import json
import struct
import time

import pytest

websocket = pytest.importorskip("websocket")
pytest.importorskip("foxglove")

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
        time.sleep(0.2)  # the writer thread has created the channels
        ws = websocket.create_connection(f"ws://127.0.0.1:{live.port}", subprotocols=["foxglove.sdk.v1"], timeout=5)
        channels = {}
        deadline = time.monotonic() + 5
        while len(channels) < 4 and time.monotonic() < deadline:
            msg = ws.recv()
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    channels.update({c["topic"]: c for c in m["channels"]})
        assert {"/pvtol/tick", "/mocap/pvtol/pose", SCENE_TOPIC, "/pvtol/config"} <= set(channels)
        tick_ch = channels["/pvtol/tick"]
        assert (tick_ch["encoding"], tick_ch["schemaName"], tick_ch["schemaEncoding"]) == ("json", "pvtol.Tick",
                                                                                            "jsonschema")
        assert json.loads(tick_ch["schema"])["title"] == "pvtol.Tick"
        assert channels["/mocap/pvtol/pose"]["schemaName"] == "pvtol.MocapPose"
        subs = {1: "/pvtol/tick", 2: "/mocap/pvtol/pose", 3: SCENE_TOPIC}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": k, "channelId": channels[t]["id"]} for k, t in subs.items()]}))
        time.sleep(0.2)
        for i in range(1, 4):
            _write_round(log, i)
        got: dict[str, list[bytes]] = {t: [] for t in subs.values()}
        deadline = time.monotonic() + 5
        while (len(got["/pvtol/tick"]) < 3 or len(got["/mocap/pvtol/pose"]) < 3) and time.monotonic() < deadline:
            msg = ws.recv()
            if isinstance(msg, bytes) and msg[0] == 1:
                sub, _log_time = struct.unpack_from("<IQ", msg, 1)
                got[subs[sub]].append(msg[13:])
        ws.close()
        log.close()
    ticks = [json.loads(b) for b in got["/pvtol/tick"]]
    assert [t["index"] for t in ticks] == [1, 2, 3]
    poses = [json.loads(b) for b in got["/mocap/pvtol/pose"]]
    assert [p["seq"] for p in poses] == [1, 2, 3] and poses[-1]["position_ned"] == pytest.approx([0.3, 0.0, -1.0])
    # the live payloads are the file's: the same JSON
    in_file = [t for t in read_flight_log(tmp_path / "f.mcap").ticks if t["index"] >= 1]
    assert ticks == in_file
    assert got[SCENE_TOPIC] and b"vehicle" in got[SCENE_TOPIC][-1] and b"setpoint" in got[SCENE_TOPIC][-1]
    assert live.errors == 0
