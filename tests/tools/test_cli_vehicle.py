"""``pvtol vehicle``: starts, talks MAVLink, stops cleanly on SIGINT/SIGTERM, rejects bad configuration by key."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import free_udp_port
from tests.sim_bridge.helpers import Client, M
from tools.cli import build_parser
from tools.commands.vehicle import build_config

REPO = Path(__file__).resolve().parents[2]


def _pvtol(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "tools.cli", *args],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_cli_runs_and_exits_cleanly_on_signal(sig):
    port = free_udp_port()
    c = Client(port, "ardupilot")
    p = _pvtol(
        "vehicle",
        "--autopilot",
        "ardupilot",
        "--mavlink",
        f"udpout:127.0.0.1:{port}",
        "--udp-local-port",
        "0",
        "--no-mocap",
    )
    try:
        hb = c.wait_for("HEARTBEAT", 15.0)
        assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        p.send_signal(sig)
        out, err = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
        c.close()
    assert p.returncode == 0, err
    assert "vehicle ardupilot:" in out and "simulated" in out
    assert "vehicle up: ardupilot" in err  # it logs what it does


def test_cli_rejects_bad_config_naming_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('autopilot = "px4"\n[physics]\nrat_hz = 500\n')
    p = _pvtol("vehicle", "--config", str(bad))
    out, err = p.communicate(timeout=30)
    assert p.returncode == 2
    assert "physics.rat_hz" in err and "unknown key" in err
    bad.write_text("[airframe]\nhover_thrust = 1.5\n")
    p = _pvtol("vehicle", "--config", str(bad))
    out, err = p.communicate(timeout=30)
    assert p.returncode == 2 and "airframe.hover_thrust" in err
    bad.write_text("[params]\nMPC_THR_HOVER = 0.4\nGUID_OPTIONS = 8\n")
    p = _pvtol("vehicle", "--config", str(bad))
    out, err = p.communicate(timeout=30)
    assert p.returncode == 2 and "params.GUID_OPTIONS" in err


def test_cli_options_become_the_config(tmp_path):
    toml = tmp_path / "v.toml"
    toml.write_text('autopilot = "ardupilot"\n[params]\nGUID_OPTIONS = 8\n[mocap]\nrate_hz = 240.0\n')
    parser = build_parser()
    args = parser.parse_args(
        [
            "vehicle",
            "--config",
            str(toml),
            "--lockstep",
            "--zenoh-connect",
            "tcp/127.0.0.1:7448",
            "--body",
            "quad1",
            "--physics-rate",
            "500",
            "--tcp-port",
            "5760",
        ]
    )
    cfg = build_config(args)
    assert cfg.autopilot == "ardupilot" and cfg.lockstep.enabled
    assert cfg.zenoh.connect == ("tcp/127.0.0.1:7448",) and cfg.zenoh.listen == ()
    assert cfg.mocap.body == "quad1" and cfg.mocap.rate_hz == 240.0
    assert cfg.physics.rate_hz == 500.0 and cfg.mavlink.tcp_port == 5760
    assert dict(cfg.params) == {"GUID_OPTIONS": 8}
    # defaults: the PX4 SITL layout
    cfg = build_config(parser.parse_args(["vehicle"]))
    assert cfg.mavlink.connstr == "udpout:127.0.0.1:14540" and cfg.mavlink.udp_local_port == 14580
    assert cfg.zenoh.listen == ("tcp/127.0.0.1:7447",) and not cfg.lockstep.enabled
    with pytest.raises(ValueError, match="mocap.body"):
        build_config(parser.parse_args(["vehicle", "--body", "bad/name"]))
