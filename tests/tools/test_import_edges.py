"""No traceback on any input (issue 12): hand-made CSVs with negative or huge times, non-UTF-8 bytes, Vicon and
pre-Motive OptiTrack exports (named, with a hint), and the offline replay's body message naming ``--body NAME``.

The Vicon files follow the layouts Vicon writes: Nexus exports start with the section name (``Trajectories``,
``Segments``, ...) then the frame rate, the subject:name row, ``Frame,Sub Frame,...`` and a units row; Tracker
exports start with ``Objects`` and the same rows (as AG6GR/Vicon_CSV reads them: names ``Global Angle obj:obj``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from mocap_fixtures import write_ned_csv

from tools.importers import ImportConfig, import_file
from tools.mocap_log import read_mocap_log

REPO = Path(__file__).resolve().parents[2]


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tools.cli", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=120)


def test_negative_times_are_shifted_with_a_warning(tmp_path):
    src = tmp_path / "neg.csv"
    src.write_text("t,x,y,z,qw,qx,qy,qz\n-1.5,0,0,-1,1,0,0,0\n-1.49,0,0,-1,1,0,0,0\n0.0,0,0,-1,1,0,0,0\n")
    r = _cli("import", str(src), "--out", str(tmp_path / "a.mcap"))
    assert r.returncode == 0, r.stderr
    assert "warning: times start at -1.5 s" in r.stderr and "shifted by +1.5 s" in r.stderr
    recs = read_mocap_log(tmp_path / "a.mcap").records
    assert [x.t_capture_ns for x in recs] == [0, 10_000_000, 1_500_000_000]


@pytest.mark.parametrize("t", ["1.9e10", "1e300", "18446744073.8"])
def test_times_beyond_the_log_range_are_one_error_line(tmp_path, t):
    src = tmp_path / "big.csv"
    src.write_text(f"t,x,y,z,qw,qx,qy,qz\n0.0,0,0,-1,1,0,0,0\n{t},0,0,-1,1,0,0,0\n")
    r = _cli("import", str(src), "--out", str(tmp_path / "a.mcap"))
    assert r.returncode != 0 and "Traceback" not in r.stderr and "struct" not in r.stderr
    assert "big.csv: line 3: time" in r.stderr and "milliseconds or microseconds" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_start_time_moves_a_simple_csv(tmp_path):
    src = tmp_path / "ned.csv"
    write_ned_csv(src, n=10)
    result = import_file(ImportConfig(src, tmp_path / "a.mcap", start_time_ns=1_700_000_000_000_000_000))
    recs = read_mocap_log(result.out).records
    assert recs[0].t_capture_ns == 1_700_000_000_000_000_000 and recs[1].t_capture_ns - recs[0].t_capture_ns == 10**7


def test_non_utf8_simple_csv_names_the_line(tmp_path):
    src = tmp_path / "bad.csv"
    write_ned_csv(src, n=500)
    lines = src.read_bytes().split(b"\n")
    lines[400] = b"# measured by J\xf6rg"
    src.write_bytes(b"\n".join(lines))
    r = _cli("import", str(src), "--out", str(tmp_path / "a.mcap"))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "bad.csv: line 401, column 16: byte 0xf6 is not utf-8 text" in r.stderr


def _vicon_nexus(path: Path) -> None:
    path.write_text("Segments\n100\n,,drone:drone,,,,,\nFrame,Sub Frame,RX,RY,RZ,TX,TY,TZ\n,,deg,deg,deg,mm,mm,mm\n"
                    "1,0,0.1,0.2,0.3,100.0,200.0,1000.0\n2,0,0.1,0.2,0.3,101.0,200.0,1000.0\n")


def _vicon_tracker(path: Path) -> None:
    path.write_text("Objects\n100\n,,Global Angle drone:drone,,,Global Position drone:drone,,\n"
                    "Frame,Sub Frame,RX,RY,RZ,TX,TY,TZ\n,,rad,rad,rad,mm,mm,mm\n1,0,0.01,0.02,0.03,100,200,1000\n")


def _optitrack_export_data(path: Path) -> None:
    path.write_text("comment,OptiTrack Export Data\ninfo,version,1.0\ninfo,framecount,2\nframe,0,0.0,1\n")


@pytest.mark.parametrize(("make", "needle"), [
    (_vicon_nexus, "Vicon Nexus/Tracker CSV export, which pvtol import does not read"),
    (_vicon_tracker, "Vicon Nexus/Tracker CSV export, which pvtol import does not read"),
    (_optitrack_export_data, "an OptiTrack export from before Motive"),
])
def test_unsupported_exports_are_named_with_a_hint(tmp_path, make, needle):
    src = tmp_path / "x.csv"
    make(src)
    r = _cli("import", str(src), "--out", str(tmp_path / "a.mcap"))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert needle in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "--format csv" in r.stderr or "export it as CSV" in r.stderr


def test_offline_replay_of_a_multi_body_log_names_the_body_option(tmp_path):
    src = tmp_path / "two.csv"
    src.write_text("t,x,y,z,qw,qx,qy,qz,body\n0,0,0,-1,1,0,0,0,a\n0,1,0,-1,1,0,0,0,b\n0.01,0,0,-1,1,0,0,0,a\n")
    log = tmp_path / "two.mcap"
    import_file(ImportConfig(src, log))
    r = _cli("replay", str(log), "--offline")
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "choose one with --body NAME" in r.stderr
