"""A whole loopback flight with the mocap going through NatNet: the vehicle streams as Motive does (UDP, unicast),
``pvtol mocap-bridge``'s loop puts it on Zenoh, the offboard loop flies on it (lockstep)."""

from __future__ import annotations

import threading

import pytest

from offboard.missions import SetpointMission
from tests.conftest import free_udp_port
from tools.mocap_bridge.config import BodySpec, MocapBridgeConfig
from tools.mocap_bridge.run import run as bridge_run

SHORT = SetpointMission([(0.0, 2.0, 1.0)], 10.0, (-2.0, 1.0))
"""Take-off, a 4 m step, landing: every phase of a flight on NatNet poses (a second segment added only frames)."""


class BridgeThread:
    def __init__(self, cfg: MocapBridgeConfig) -> None:
        self.cfg = cfg
        self.stop = threading.Event()
        self.result: dict = {}
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            self.result = bridge_run(self.cfg, stop=self.stop, on_status=None)
        except BaseException as exc:  # noqa: BLE001 - surfaced by the test
            self.error = exc

    def close(self) -> None:
        self.stop.set()
        self.thread.join(10)


@pytest.mark.parametrize("multicast", [False, True], ids=["unicast", "multicast"])
def test_loopback_flight_through_natnet_emulator_and_bridge(fly, monkeypatch, multicast):
    import tools.demo as demo

    natnet_port = free_udp_port()
    bridges: list[BridgeThread] = []
    real_fly_config = demo.fly_config

    def start_bridge(*a, **kw):
        # The endpoint the loop connects to is known here: the bridge listens on it (the vehicle opens no Zenoh).
        cfg = MocapBridgeConfig(server="127.0.0.1", port=natnet_port, interface="127.0.0.1",
                                bodies=(BodySpec.parse("pvtol"),), stamp="server",
                                zenoh_listen=(kw["zenoh_endpoint"],), timeout_s=60.0, status_s=0.0,
                                wait_subscriber_s=30.0, block_on_congestion=True)
        b = BridgeThread(cfg)
        b.thread.start()
        bridges.append(b)
        return real_fly_config(*a, **kw)

    monkeypatch.setattr(demo, "fly_config", start_bridge)
    mocap = {"transport": "natnet", "natnet_port": natnet_port, "natnet_multicast": multicast}
    try:
        result, summary = fly("hsc", mission=SHORT, vehicle={"mocap": mocap})
    finally:
        for b in bridges:
            b.close()
    bridge = bridges[0]
    assert bridge.error is None, bridge.error
    assert result.outcome == "completed", summary
    body = bridge.result["bodies"]["pvtol"]
    assert body["lost"] == 0 and body["late"] == 0 and body["restarts"] == 0, body
    assert body["published"] > 10 * 100  # 120 Hz over the 10 s mission and the take-off
    assert bridge.result["source"]["decode_errors"] == {}
    # every pose the vehicle announced arrived through NatNet before the loop ticked on it
    assert result.counters["lockstep_pose_waits_failed"] == 0, result.counters
    assert summary["metrics"]["max_abs_z_error_m"] < 0.3, summary["metrics"]
