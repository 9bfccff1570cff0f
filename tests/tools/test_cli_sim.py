"""``pvtol sim`` and ``pvtol bench controllers`` in-process, the --json schema, --plot output."""

from __future__ import annotations

import json

import pytest

from tests.tools.test_metrics import INDEX_KEYS, METRIC_KEYS
from tools import cli
from tools.plots import FIGURES

# Short and coarse: the schema does not depend on the horizon.
FAST = ["--dt", "0.01", "--t-end", "6", "--switch-times", "0,2,4"]



def _check_record(rec: dict, controller: str, params: str, dt: float, n_segments: int) -> None:
    assert {"controller", "params", "dt", "metrics"} <= set(rec)
    assert rec["controller"] == controller and rec["params"] == params and rec["dt"] == dt
    m = rec["metrics"]
    assert set(m) == METRIC_KEYS
    for axis in ("x", "z"):
        assert set(m[axis]) == INDEX_KEYS
        assert all(isinstance(v, float) and v >= 0.0 for v in m[axis].values())
    for key in METRIC_KEYS - {"x", "z", "settling_time_s"}:
        assert isinstance(m[key], float) and m[key] >= 0.0
    assert isinstance(m["settling_time_s"], list) and len(m["settling_time_s"]) == n_segments
    assert all(s is None or isinstance(s, float) for s in m["settling_time_s"])


def test_sim_json_one_controller_is_one_object(capsys):
    assert cli.main(["sim", "--controller", "hsc", "--json", *FAST]) == 0
    out = capsys.readouterr().out
    rec = json.loads(out)  # exactly one JSON document
    assert isinstance(rec, dict)
    _check_record(rec, "hsc", "sim", 0.01, 3)


def test_sim_json_all_is_a_list_of_four(capsys):
    assert cli.main(["sim", "--controller", "all", "--params", "exp", "--json", *FAST]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert isinstance(doc, list) and [r["controller"] for r in doc] == ["lb", "nlb", "ns", "hsc"]
    for rec in doc:
        _check_record(rec, rec["controller"], "exp", 0.01, 3)


def test_sim_default_scenario_json_for_one_law(capsys):
    assert cli.main(["sim", "--controller", "ns", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    _check_record(rec, "ns", "sim", 0.001, 3)
    assert all(s is not None and s < 20.0 for s in rec["metrics"]["settling_time_s"])
    assert rec["law_evaluations"] == 240000


def test_sim_table_names_every_law(capsys):
    assert cli.main(["sim", "--controller", "all", *FAST]) == 0
    out = capsys.readouterr().out
    for name in ("lb", "nlb", "ns", "hsc"):
        assert f"\n{name} " in out
    assert "IAE x" in out and "settling" in out


def test_sim_options_reach_the_plant(capsys):
    args = ["sim", "--controller", "nlb", "--json", "--eps", "0.1", "--mass-scale", "1.1", "--f-max", "8"]
    assert cli.main([*args, "--motor-tau", "0.04", "--control-rate", "50", *FAST]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["plant"]["eps"] == 0.1 and rec["plant"]["m"] == pytest.approx(1.1)
    assert rec["plant"]["f_max"] == 8.0 and rec["plant"]["motor_tau_s"] == 0.04
    assert rec["control_rate_hz"] == 50.0


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--x0", "1,2"], "--x0"),
        (["--setpoints", "2,a"], "--setpoints"),
        (["--dt", "-1"], "--dt"),
        (["--controller", "pid"], "--controller"),
    ],
)
def test_sim_bad_arguments_are_argparse_errors_naming_the_option(capsys, argv, option):
    base = ["sim"] if "--controller" in argv else ["sim", "--controller", "hsc"]
    with pytest.raises(SystemExit) as exc:
        cli.main([*base, *argv])
    assert exc.value.code == 2
    assert option in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--control-rate", "300"], "--control-rate"),
        (["--params", "nope"], "--params"),
        (["--setpoints", "2,4"], "--setpoints"),
        (["--switch-times", "0,40,20"], "--switch-times"),
        (["--t-end", "60.0005"], "--t-end"),
    ],
)
def test_sim_bad_values_give_one_line_naming_the_option(capsys, argv, option):
    assert cli.main(["sim", "--controller", "hsc", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pvtol sim: error: ") and option in err


def test_sim_plot_writes_the_six_figures(tmp_path, capsys):
    out = tmp_path / "figs"
    assert cli.main(["sim", "--controller", "all", "--plot", str(out), "--json", *FAST]) == 0
    json.loads(capsys.readouterr().out)  # plotting does not pollute stdout
    written = sorted(p.name for p in out.iterdir())
    assert written == sorted(FIGURES) and len(written) == 6
    for name in written:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_bench_controllers_json(capsys):
    argv = ["bench", "controllers", "--json", "--calls", "2000", "--batch", "100", "--scenario-repeats", "0"]
    assert cli.main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["laws"]) == {"lb", "nlb", "ns", "hsc"}
    assert res["calls"] == 2000
    for s in res["laws"].values():
        assert 0.0 < s["median_us"] <= s["p99_us"]
        assert s["median_us"] > res["baseline_empty_call"]["median_us"]
    assert res["scenario"]["per_law"] == {}


def test_bench_controllers_table_with_a_scenario(capsys):
    argv = ["bench", "controllers", "--calls", "1000", "--controllers", "ns", "--scenario-repeats", "1"]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "(empty fn)" in out and "\nns " in out and "sim s/wall s" in out


def test_bench_controllers_rejects_bad_arguments(capsys):
    assert cli.main(["bench", "controllers", "--calls", "10"]) == 2
    assert "--calls" in capsys.readouterr().err
    assert cli.main(["bench", "controllers", "--controllers", "lb,pid"]) == 2
    assert "--controllers" in capsys.readouterr().err
