"""The real-SITL harness pieces CI can check without a SITL binary: the skip reasons, the transcript's rate classes
and comparison, and `pvtol sitl` / `pvtol transcript` refusing cleanly without binaries."""

from __future__ import annotations

from tools.cli import main
from tools.sitl import SitlBinaries
from tools.transcript import compare, rate_class


def test_missing_binaries_name_the_variable(tmp_path):
    b = SitlBinaries({"PVTOL_ARDUCOPTER": "", "PVTOL_ARDUCOPTER_DEFAULTS": "", "PVTOL_PX4": str(tmp_path / "px4"),
                      "PVTOL_PX4_ETC": str(tmp_path)})
    assert b.missing("ardupilot").startswith("PVTOL_ARDUCOPTER is not set")
    assert b.missing("px4") == f"PVTOL_PX4={tmp_path / 'px4'} does not exist"
    (tmp_path / "px4").write_text("")
    assert b.missing("px4") is None


def test_rate_classes_absorb_jitter_but_not_a_different_rate():
    assert rate_class(0, 2.0) == "none" and rate_class(1, 2.0) == "<1 Hz"
    assert rate_class(90, 2.0) == rate_class(110, 2.0) == "~50 Hz"
    assert rate_class(200, 2.0) == "~100 Hz" and rate_class(20, 2.0) == "~10 Hz"
    assert rate_class(500, 2.0) == "~250 Hz" and rate_class(2000, 2.0) == "~1000 Hz"


def test_compare_reports_each_difference_and_honours_the_ignore_list():
    ref = {"steps": {"a": {"ack": "ACCEPTED", "mode": "OFFBOARD"}, "unrequested_streams": {"ATTITUDE": "~100 Hz"},
                     "b": {"value": 0.5}}}
    got = {"steps": {"a": {"ack": "DENIED", "mode": "OFFBOARD"}, "unrequested_streams": {}}}
    diffs = compare(ref, got)
    assert diffs == ["a/ack: 'DENIED' != 'ACCEPTED'", "unrequested_streams: [] != ['ATTITUDE']", "b: missing"]
    assert compare(ref, got, ignore=("a/ack", "unrequested_streams", "b")) == []


def test_cli_without_binaries_is_one_clear_line(monkeypatch, capsys):
    for name in ("PVTOL_ARDUCOPTER", "PVTOL_ARDUCOPTER_DEFAULTS", "PVTOL_PX4", "PVTOL_PX4_ETC"):
        monkeypatch.delenv(name, raising=False)
    assert main(["sitl", "--autopilot", "px4", "--controller", "hsc"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "PVTOL_PX4 is not set" in err[0]
