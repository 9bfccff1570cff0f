"""Session opening: config errors name what is wrong; peers on loopback find each other in milliseconds."""

from __future__ import annotations

import time

import pytest

from interfaces.zenoh_session import make_config, open_session, wait_for_subscribers


def test_config_errors_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="127.0.0.1:7447"):
        make_config(listen=["127.0.0.1:7447"])
    with pytest.raises(ValueError, match="mode"):
        make_config(mode="master")
    with pytest.raises(ValueError, match="does not exist"):
        make_config(config_file=tmp_path / "missing.json5")


def test_config_file_then_explicit_endpoints(tmp_path, zenoh_endpoint):
    path = tmp_path / "z.json5"
    path.write_text('{ mode: "client", scouting: { multicast: { enabled: false } } }')
    with open_session(listen=[zenoh_endpoint], config_file=path) as s:
        assert s.info.zid() is not None


@pytest.mark.realtime  # a wall-clock bound
def test_peers_match_quickly(zenoh_endpoint):
    t0 = time.monotonic()
    with open_session(listen=[zenoh_endpoint]) as a, open_session(connect=[zenoh_endpoint]) as b:
        pub = a.declare_publisher("mocap/x/pose")
        assert not wait_for_subscribers(pub, 0.02)
        sub = b.declare_subscriber("mocap/x/pose", lambda s: None)
        assert wait_for_subscribers(pub, 2.0)
        sub.undeclare()
        pub.undeclare()
    assert time.monotonic() - t0 < 2.0
