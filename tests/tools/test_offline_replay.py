"""Offline controller replay (``tools.offline_replay``) on real demo flight logs: the same law reproduces the logged
commands, another law does not, mocap-only logs fly a given mission, and the CLI wiring."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flight_fixtures import demo_flights, short_mission

from offboard.estimator import PlanarEstimator
from offboard.flight_log import read_flight_log
from tools.cli import main
from tools.mocap_log import MocapLogWriter, read_mocap_log
from tools.offline_replay import replay_offline

LAW_STATES = ("takeoff", "mission", "land")

# The session cache of demo flights lives in one worker: these modules share it there (scripts/test.sh runs
# pytest-xdist with --dist loadgroup), so the flights are flown once per run, not once per worker.
pytestmark = pytest.mark.xdist_group("demo_flights")


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    return demo_flights(tmp_path_factory)


@pytest.fixture(scope="module")
def logged(flights):
    """The flight logs as read by ``offboard.flight_log`` (read once)."""
    return {law: read_flight_log(f.log) for law, f in flights.items()}


def _commanded_ticks(log):
    return [t for t in log.ticks if t["state"] in LAW_STATES and t["command"] is not None]


def _cmds(ticks, key, source=lambda t: t["command"]):
    return np.array([math.nan if source(t)[key] is None else source(t)[key] for t in ticks], dtype=float)


@pytest.mark.parametrize("name", ["hsc", "lb", "lb-paper"])
def test_same_law_reproduces_the_logged_commands(flights, logged, tmp_path, name):
    """Bit for bit, with the augmentation too: the take-off controller's ticks, the hover-thrust estimate, the
    disturbance observer and the attitude alignment evolve from the same inputs in the same order."""
    flight = flights[name]
    law = flight.law
    out = tmp_path / "offline.mcap"
    res = replay_offline(flight.log, law, "sim", out)
    logged = logged[name]
    ticks = _commanded_ticks(logged)
    assert res.mode == "flight" and res.same_law and not res.truncated and not res.warnings
    assert len(res.records) == len(ticks) > 3000  # takeoff + 8 s mission + landing at 250 Hz
    assert [r["t"] for r in res.records] == [t["t"] for t in ticks]
    # Bit for bit in practice (deterministic estimator, law and conversion; JSON round-trips floats; the LB's
    # torque -> attitude integrator is seeded at the same tick from the same estimate): the tolerance only
    # leaves room for float rounding, never for a modelling difference.
    for key in ("u1", "u2", "theta_d", "thetadot_d"):
        np.testing.assert_allclose(_cmds(res.records, key), _cmds(ticks, key), rtol=0, atol=1e-12, equal_nan=True)
    thrust = np.array([r["setpoint"]["thrust"] for r in res.records])
    np.testing.assert_allclose(thrust, [t["setpoint"]["thrust"] for t in ticks], rtol=0, atol=1e-12)
    q = np.array([r["setpoint"]["q_frd_ned"] for r in res.records])
    np.testing.assert_allclose(q, [t["setpoint"]["q_frd_ned"] for t in ticks], rtol=0, atol=1e-12)
    law_ticks = [r for r in res.records if not r.get("assist")]
    assert len(law_ticks) >= 2000 and (name == "lb-paper") == (len(law_ticks) == len(res.records))
    if law == "lb":  # rates setpoints (type_mask 128) carry the integrated pitch rate
        assert {r["setpoint"]["type_mask"] for r in law_ticks} == {128}
        rated = [i for i, r in enumerate(res.records) if r["setpoint"]["body_rates_frd"] is not None]
        rates = np.array([res.records[i]["setpoint"]["body_rates_frd"] for i in rated])
        np.testing.assert_allclose(rates, [ticks[i]["setpoint"]["body_rates_frd"] for i in rated], rtol=0,
                                   atol=1e-12)
        assert all(r["command"]["theta_d"] is None for r in law_ticks)  # LB imposes no attitude
    c = res.comparison
    assert c["ticks"] == len(ticks) and c["u1"] <= 1e-12 and c["u2"] <= 1e-12
    assert (c["theta_d"] is None) == (name == "lb-paper")  # the take-off controller imposes one
    # the estimate is recomputed and equal, too
    for key in ("x", "z", "xdot", "theta", "thetadot"):
        np.testing.assert_allclose([r["estimate"][key] for r in res.records], [t["estimate"][key] for t in ticks],
                                   rtol=0, atol=1e-12)

    # the output is a flight log: config, ticks, events and the consumed poses, original order and times
    back = read_flight_log(out)
    assert not back.truncated and len(back.ticks) == len(ticks)
    assert back.config["controller"] == law and back.config["offline"]["logged_controller"] == law
    assert len(back.poses) == len(logged.poses) == res.poses_used
    assert [e for e in back.events if e["type"] == "state"] == [e for e in logged.events if e["type"] == "state"]
    assert back.events[0]["type"] == "offline_replay"
    assert back.ticks[100]["logged"]["command"] == ticks[100]["command"]
    replayed = {t["index"] for t in ticks}
    assert back.log_times_ns["ticks"] == [lt for lt, t in zip(logged.log_times_ns["ticks"], logged.ticks,
                                                                  strict=True) if t["index"] in replayed]
    if law == "lb":  # ... which replays offline to itself (once is enough)
        again = replay_offline(out, law, "sim", None, write=False)
        assert again.same_law and again.comparison["ticks"] == len(ticks)
        assert again.comparison["u1"] == 0.0 and again.comparison["u2"] == 0.0


def test_a_different_law_commands_differently(flights, logged):
    res = replay_offline(flights["hsc"].log, "lb", None, None, write=False)
    assert res.params == "sim" and not res.same_law and res.logged_controller == "hsc"
    c = res.comparison
    assert c["ticks"] == len(res.records) > 3000
    assert c["u2"] > 0.1 and c["u1"] > 0.1  # N m, N: a different law, not rounding
    assert c["theta_d"] in (None, 0.0)  # LB imposes no attitude (the take-off controller's ticks are equal)
    assert {r["setpoint"]["type_mask"] for r in res.records if not r["assist"]} == {128}
    assert {r["setpoint"]["type_mask"] for r in res.records if r["assist"]} == {7}  # the take-off controller's
    # the other way round: the HSC on the LB flight gives an attitude and differs too
    res2 = replay_offline(flights["lb"].log, "hsc", None, None, write=False)
    assert res2.out_path is None
    assert all(r["command"]["theta_d"] is not None for r in res2.records)
    assert res2.comparison["u2"] > 0.1
    # the inputs (and so the estimate) are the logged flight's: open loop
    ticks = _commanded_ticks(logged["lb"])
    assert [r["estimate"]["x"] for r in res2.records] == [t["estimate"]["x"] for t in ticks]


def test_attitude_rates_are_rebuilt_from_the_logged_pitch_rate():
    """The tick logs roll, pitch, yaw and the estimate's thetadot, not the body rates: q = thetadot cos(roll),
    r = -thetadot sin(roll) give the same Euler pitch rate back, to about one rounding, at any roll."""
    rng = np.random.default_rng(1)
    for roll, thetadot in zip(rng.uniform(-0.5, 0.5, 200), rng.uniform(-3, 3, 200), strict=True):
        est = PlanarEstimator()
        est.update_mocap(0.0, (0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0))
        est.update_attitude(0.0, roll, 0.1, 0.0, 0.0, thetadot * math.cos(roll), -thetadot * math.sin(roll))
        assert est.estimate(0.0).state.thetadot == pytest.approx(thetadot, rel=4e-16, abs=1e-300)


def test_mocap_only_log_flies_the_given_mission(flights, logged, tmp_path):
    """A mocap log (the flight's poses, as `pvtol record` would have them) replayed through the same law on the
    same mission: the attitude now comes from the mocap quaternion and ticks are re-timed from the first pose, so
    the commands are close to the logged ones, not equal."""
    flight = flights["lb-paper"]  # the law alone: what a replay of poses can reproduce
    mocap = tmp_path / "mocap.mcap"
    with MocapLogWriter(mocap) as w:
        w.write_all(read_mocap_log(flight.log).records)
    logged = logged["lb-paper"]
    t_mission = next(e["t"] for e in logged.events if e.get("to") == "mission")
    t0 = logged.poses[0]["t_capture_ns"] * 1e-9
    res = replay_offline(mocap, "lb", None, tmp_path / "mocap-lb.mcap", mission=short_mission(),
                         mission_start_s=t_mission - t0)
    assert res.mode == "mocap" and res.comparison is None and res.logged_controller is None
    assert len(res.records) == 2000 and all(r["state"] == "mission" for r in res.records)  # 8 s at 250 Hz
    mission = [t for t in logged.ticks if t["mission"]]
    lt = np.array([t["t_phase"] for t in mission])
    ot = np.array([r["t_phase"] for r in res.records])
    # ticks on the first pose's grid (1 ms off the loop's here): compare with the interpolated logged commands
    for key, scale in (("u1", 9.81), ("u2", np.max(np.abs(_cmds(mission, "u2"))))):
        err = np.abs(_cmds(res.records, key) - np.interp(ot, lt, _cmds(mission, key)))
        assert np.median(err) < 1e-3 * scale and np.max(err) < 0.1 * scale, key
    back = read_flight_log(tmp_path / "mocap-lb.mcap")
    assert back.config["estimator"]["attitude_source"] == "mocap" and len(back.ticks) == 2000
    # mission options belong to mocap-only logs
    with pytest.raises(ValueError, match="mocap-only"):
        replay_offline(flight.log, "lb", None, None, mission="paper", write=False)


def test_truncated_flight_log_still_replays(flights, logged, tmp_path):
    data = flights["hsc"].log.read_bytes()
    cut = tmp_path / "crashed.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    res = replay_offline(cut, "hsc", None, None, write=False)
    assert res.truncated and any("truncated" in w for w in res.warnings)
    assert 0 < len(res.records) < len(_commanded_ticks(logged["hsc"]))
    assert res.comparison["u1"] == 0.0


def test_bad_inputs_name_the_problem(tmp_path, flights):
    with pytest.raises(ValueError, match="does not exist"):
        replay_offline(tmp_path / "nope.mcap", "hsc", None, None)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="not an MCAP file"):
        replay_offline(junk, "hsc", None, None)
    with pytest.raises(ValueError, match="unknown control law"):
        replay_offline(flights["hsc"].log, "pid", None, None)
    with pytest.raises(ValueError, match="params"):
        replay_offline(flights["hsc"].log, "hsc", "fast", None, write=False)
    with pytest.raises(ValueError, match="overwrite"):
        replay_offline(flights["hsc"].log, "hsc", None, flights["hsc"].log)


def test_cli(flights, tmp_path, capsys):
    data = flights["hsc"].log.read_bytes()
    log = tmp_path / "part.mcap"  # the first part of the flight is enough for the wiring (and quicker)
    log.write_bytes(data[: len(data) // 3])
    out = tmp_path / "cli.mcap"
    assert main(["replay", str(log), "--offline", "--controller", "nlb", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "offline through nlb/sim" in captured.out and "max |diff|" in captured.out and out.is_file()
    assert "warning: the log is truncated" in captured.err
    assert read_flight_log(out).config["controller"] == "nlb"
    assert main(["replay", str(flights["hsc"].log), "--controller", "hsc"]) == 2
    assert "--controller needs --offline" in capsys.readouterr().err
    assert main(["replay", str(flights["hsc"].log), "--offline", "--speed", "max"]) == 2
    assert "--speed does not apply to --offline" in capsys.readouterr().err
    assert main(["replay", str(flights["hsc"].log), "--offline", "--mission", "paper"]) == 2
    assert "mocap-only" in capsys.readouterr().err
