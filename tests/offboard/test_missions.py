"""Missions: the paper mission, set-points, smooth trajectories (derivatives vs numerical differentiation,
continuity), takeoff/land profiles, and the file errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.types import Reference
from offboard.missions import (
    Mission,
    MissionConfig,
    SetpointMission,
    SmoothMove1D,
    TrajectoryMission,
    build_mission,
    land_profile,
    load_mission,
    paper_mission,
    read_txz_csv,
    setpoints_from_csv,
    takeoff_profile,
)

X_FIELDS = ("x_d", "xdot_d", "xddot_d", "x3dot_d", "x4dot_d")
Z_FIELDS = ("z_d", "zdot_d", "zddot_d", "z3dot_d")


def test_paper_mission():
    m = paper_mission()
    assert isinstance(m, Mission)
    assert m.duration_s == 60.0 and m.start_position == (-2.0, 1.0)
    assert m.reference(0.0) == Reference.setpoint(2.0, 1.0)
    assert m.reference(19.999).x_d == 2.0
    assert m.reference(20.0).x_d == 4.0
    assert m.reference(40.0).x_d == 5.0
    assert m.reference(60.0).x_d == 5.0
    assert m.reference(-0.1) == Reference.setpoint(-2.0, 1.0)
    assert all(m.reference(t).z_d == 1.0 for t in (0, 10, 30, 50))


def test_setpoint_mission_validation():
    with pytest.raises(ValueError, match="increase strictly"):
        SetpointMission([(0, 1, 1), (0, 2, 1)])
    with pytest.raises(ValueError, match="at least one"):
        SetpointMission([])
    with pytest.raises(ValueError, match="setpoint 1: values must be finite"):
        SetpointMission([(0, 1, 1), (1, math.nan, 1)])
    with pytest.raises(ValueError, match="duration_s"):
        SetpointMission([(0, 1, 1), (10, 2, 1)], duration_s=5)
    m = SetpointMission([(5, 1, 2)], duration_s=10, start_position=(0, 1))
    assert m.reference(1).x_d == 0 and m.reference(6).x_d == 1


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_setpoints_from_csv_any_column_order(tmp_path):
    p = _write(tmp_path, "sp.csv", "# my set-points\n z , t, x\n1,0,2\n\n1,20,4\n")
    m = setpoints_from_csv(p, duration_s=30)
    assert m.setpoints == ((0.0, 2.0, 1.0), (20.0, 4.0, 1.0))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("t,x\n0,1\n", r"sp\.csv:1: header must name the columns t, x, z"),
        ("t,x,z\n0,1,1\n1,abc,1\n", r"sp\.csv:3: column 'x': not a number: 'abc'"),
        ("t,x,z\n0,1,1\n1,1\n", r"sp\.csv:3: expected 3 columns, got 2"),
        ("t,x,z\n0,1,1\n1,1,nan\n", r"sp\.csv:3: column 'z': not finite"),
        ("t,x,z\n0,1,1\n# c\n0,2,1\n", r"sp\.csv:4: column 't': times must increase strictly"),
        ("", r"sp\.csv: empty mission file"),
    ],
)
def test_bad_csv_names_line_and_column(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        read_txz_csv(_write(tmp_path, "sp.csv", text))


def test_missing_file(tmp_path):
    with pytest.raises(ValueError, match="cannot read mission file"):
        read_txz_csv(tmp_path / "nope.csv")


def _trajectory():
    t = np.linspace(0.0, 10.0, 11)
    x = np.array([0, 0.3, 1.0, 2.0, 2.5, 2.0, 1.0, 0.5, 0.5, 1.0, 1.2])
    z = 1.0 + 0.3 * np.sin(t / 2)
    return TrajectoryMission(np.column_stack([t, x, z]).tolist())


def test_trajectory_interpolates_and_holds_the_ends():
    tr = _trajectory()
    assert tr.reference(3.0).x_d == pytest.approx(2.0, abs=1e-12)
    assert tr.start_position == (0.0, 1.0) and tr.duration_s == 10.0
    start, end = tr.reference(0.0), tr.reference(10.0)
    assert start == Reference.setpoint(0.0, 1.0)
    assert end.x_d == pytest.approx(1.2) and end.xdot_d == 0.0
    # zero velocity and acceleration at the ends (hover in, hover out)
    eps = 1e-6
    near_start, near_end = tr.reference(eps), tr.reference(10.0 - eps)
    for r in (near_start, near_end):
        assert abs(r.xdot_d) < 1e-4 and abs(r.xddot_d) < 1e-3 and abs(r.zdot_d) < 1e-4


def _check_derivatives(ref_fn, t_values, fields, h=1e-4, rtol=2e-3, atol=2e-4):
    """Each derivative equals the central difference of the one below it."""
    for t in t_values:
        lo, hi = ref_fn(t - h), ref_fn(t + h)
        for lower, higher in zip(fields[:-1], fields[1:], strict=True):
            numeric = (getattr(hi, lower) - getattr(lo, lower)) / (2 * h)
            assert getattr(ref_fn(t), higher) == pytest.approx(numeric, rel=rtol, abs=atol), (t, higher)


def test_trajectory_derivatives_match_numerical_differentiation():
    tr = _trajectory()
    ts = np.random.default_rng(3).uniform(0.1, 9.9, 40)
    _check_derivatives(tr.reference, ts, X_FIELDS)
    _check_derivatives(tr.reference, ts, Z_FIELDS)


def test_trajectory_derivatives_are_continuous_at_the_knots():
    tr = _trajectory()
    for knot in range(1, 10):
        a, b = tr.reference(knot - 1e-9), tr.reference(knot + 1e-9)
        for f in X_FIELDS + Z_FIELDS:
            assert getattr(a, f) == pytest.approx(getattr(b, f), abs=1e-5), (knot, f)


def test_trajectory_from_csv_and_errors(tmp_path):
    p = _write(tmp_path, "traj.csv", "t,x,z\n0,0,1\n2,1,1.5\n4,2,1\n")
    tr = TrajectoryMission.from_csv(p)
    assert tr.reference(2.0).z_d == pytest.approx(1.5)
    with pytest.raises(ValueError, match="at least two rows"):
        TrajectoryMission.from_csv(_write(tmp_path, "one.csv", "t,x,z\n0,0,1\n"))
    assert isinstance(load_mission(p), TrajectoryMission)


def test_smooth_move_speed_bound_and_ends():
    for d in (0.1, 0.5, 3.0, -2.0):
        mv = SmoothMove1D(1.0, 1.0 + d, v_max=0.5, ramp_s=1.0)
        ts = np.linspace(0.0, mv.duration_s, 2001)
        speeds = [abs(mv.derivatives(t)[1]) for t in ts]
        assert max(speeds) <= 0.5 + 1e-9
        assert max(speeds) > 0.45  # uses the allowed speed
        assert mv.derivatives(0.0) == [1.0, 0, 0, 0, 0]
        assert mv.derivatives(mv.duration_s + 1)[0] == pytest.approx(1.0 + d)
    assert SmoothMove1D(0, 3, 0.5, 1.0).duration_s == pytest.approx(7.0)
    assert SmoothMove1D(2, 2, 0.5).duration_s == 0.0


@pytest.mark.parametrize("distance", [0.3, 3.0])
def test_smooth_move_derivatives_are_consistent_and_continuous(distance):
    mv = SmoothMove1D(0.0, distance, v_max=0.5, ramp_s=1.0)

    def ref(t):
        d = mv.derivatives(t)
        return Reference(d[0], 0.0, d[1], d[2], d[3], d[4])

    ts = np.linspace(0.01, mv.duration_s - 0.01, 57)
    _check_derivatives(ref, ts, X_FIELDS, atol=1e-3)
    # continuity up to the 4th derivative at every joint, including both ends
    joints = [0.0, mv.duration_s] + ([1.0, mv.duration_s - 1.0] if distance > 0.5 else [])
    for tj in joints:
        a, b = mv.derivatives(tj - 1e-7), mv.derivatives(tj + 1e-7)
        assert a == pytest.approx(b, abs=1e-4), tj


def test_takeoff_climbs_vertically_then_translates():
    tk = takeoff_profile((0.5, 0.0), (-2.0, 1.0), max_speed_mps=0.5)
    assert isinstance(tk, Mission)
    ts = np.linspace(0.0, tk.duration_s, 801)
    refs = [tk.reference(t) for t in ts]
    z_done = next(i for i, r in enumerate(refs) if r.z_d >= 1.0 - 1e-9)
    assert all(r.x_d == 0.5 for r in refs[:z_done])  # no horizontal motion before the climb ends
    assert max(abs(r.xdot_d) for r in refs) <= 0.5 + 1e-9
    assert max(abs(r.zdot_d) for r in refs) <= 0.5 + 1e-9
    end = tk.reference(tk.duration_s)
    assert (end.x_d, end.z_d, end.xdot_d, end.zdot_d) == (pytest.approx(-2.0), pytest.approx(1.0), 0.0, 0.0)
    assert tk.is_settled(tk.duration_s, -2.02, 1.01, 0.05)
    assert not tk.is_settled(tk.duration_s - 0.1, -2.0, 1.0, 0.05)
    assert not tk.is_settled(tk.duration_s, -1.8, 1.0, 0.05)
    _check_derivatives(tk.reference, ts[1:-1:7], X_FIELDS, atol=1e-3)
    _check_derivatives(tk.reference, ts[1:-1:7], Z_FIELDS, atol=1e-3)


def test_land_descends_at_the_controlled_rate_below_ground():
    ld = land_profile((1.0, 2.0), descent_speed_mps=0.3, z_ground=0.0, below_ground_m=0.3)
    mid = ld.reference(ld.duration_s / 2)
    assert mid.zdot_d == pytest.approx(-0.3) and mid.x_d == 1.0
    assert ld.reference(ld.duration_s + 5).z_d == pytest.approx(-0.3)
    assert max(abs(ld.reference(t).zdot_d) for t in np.linspace(0, ld.duration_s, 500)) <= 0.3 + 1e-9


def test_mission_config_and_load(tmp_path):
    assert build_mission(MissionConfig()).reference(25).x_d == 4.0
    m = build_mission(MissionConfig(kind="setpoints", setpoints=((0, 1, 1), (5, 2, 1)), duration_s=10))
    assert m.duration_s == 10 and m.reference(6).x_d == 2
    m = build_mission(MissionConfig(duration_s=70.0, start_x_m=0.0, start_z_m=1.5))
    assert m.duration_s == 70 and m.start_position == (0.0, 1.5)
    with pytest.raises(ValueError, match="duration_s must be > 0 and >= the last set-point time 40"):
        build_mission(MissionConfig(duration_s=30.0))
    _write(tmp_path, "t.csv", "t,x,z\n0,0,1\n5,1,1\n")
    toml = _write(tmp_path, "m.toml", '[mission]\nkind = "trajectory"\nfile = "t.csv"\n')
    assert isinstance(load_mission(toml), TrajectoryMission)  # relative to the TOML file
    toml2 = _write(tmp_path, "s.toml", 'kind = "setpoints"\nsetpoints = [[0, 1, 1], [3, 2, 1]]\nduration_s = 6\n')
    assert load_mission(toml2).reference(4).x_d == 2
    with pytest.raises(ValueError, match="unknown key 'mission.speed'"):
        load_mission(_write(tmp_path, "bad.toml", "speed = 3\n"))
    with pytest.raises(ValueError, match="mission.kind must be one of"):
        load_mission(_write(tmp_path, "bad2.toml", 'kind = "loop"\n'))
    with pytest.raises(ValueError, match="expected 'paper'"):
        load_mission(tmp_path / "x.json")
    assert load_mission("paper").duration_s == 60
    with pytest.raises(ValueError, match="file must name"):
        MissionConfig(kind="trajectory")
    with pytest.raises(ValueError, match="start_x_m and start_z_m"):
        MissionConfig(start_x_m=1.0)
