"""``[mocap] transport = "natnet"`` (``pvtol vehicle --mocap natnet``): the vehicle's mocap streamed as Motive does."""

from __future__ import annotations

import argparse
import time

import pytest

from offboard.mocap_input import MocapInput
from sim_bridge.config import MocapConfig
from tests.conftest import free_tcp_port, free_udp_port
from tests.sim_bridge.helpers import start_vehicle, vehicle_config
from tests.tools.natnet_fixtures import BridgeThread, session_to
from tools.mocap_bridge.config import BodySpec, MocapBridgeConfig


def test_config_and_cli():
    with pytest.raises(ValueError, match="transport must be one of zenoh, natnet, qtm"):
        MocapConfig(transport="udp")
    with pytest.raises(ValueError, match="natnet_version must be"):
        MocapConfig(transport="natnet", natnet_version="2.9")
    from tools.commands import vehicle as cmd

    parser = argparse.ArgumentParser()
    cmd.add_parser(parser.add_subparsers())
    args = parser.parse_args(["vehicle", "--mocap", "natnet", "--natnet-port", "0", "--natnet-multicast"])
    cfg = cmd.build_config(args)
    assert (cfg.mocap.transport, cfg.mocap.natnet_port, cfg.mocap.natnet_multicast) == ("natnet", 0, True)


@pytest.mark.realtime
def test_realtime_vehicle_through_natnet_and_the_bridge():
    port = free_udp_port()
    cfg, _ = vehicle_config("px4", lockstep=False)
    cfg = cfg.with_overrides(mocap={"enabled": True, "transport": "natnet", "natnet_port": port, "latency_s": 0.004})
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    v = start_vehicle(cfg)
    try:
        bridge_cfg = MocapBridgeConfig(port=port, interface="127.0.0.1", bodies=(BodySpec.parse("pvtol"),),
                                       zenoh_listen=(endpoint,), status_s=0.0, wait_subscriber_s=5.0)
        with BridgeThread(bridge_cfg) as bridge, session_to(endpoint) as session, \
                MocapInput(session, "pvtol") as mocap:
            time.sleep(2.0)
            n0 = mocap.accepted
            time.sleep(1.0)
            rate = mocap.accepted - n0
            sample, t_rx = mocap.latest()
        truth_t, state = v.truth()
    finally:
        v.stop()
        v.close()
    assert bridge.error is None
    assert 100 <= rate <= 130  # the emulator's 120 Hz
    # capture time = receive minus Motive's latency figure: the emulated 4 ms plus the vehicle's own stamping
    assert 0.004 <= (t_rx - sample.t_capture_ns) * 1e-9 < 0.1
    assert sample.position_ned[0] == pytest.approx(state[0], abs=1e-4)  # on the ground at its initial x
    assert v.stats()["mocap"]["published"] > 300
