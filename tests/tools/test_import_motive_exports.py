"""Motive CSV exports as real versions and locales write them (issue 12): each file is built here in the exporter's
layout from the known motion of ``mocap_fixtures``, then edited the way that Motive version or that accident shapes
it. Layouts: Motive's "Data Export: CSV" page (header rows Type/Name/ID/Rotation|Position/Frame,Time), the 1.2/1.21
layout with unlabelled header rows (``,,Rigid Body,...``: what Garth Zeglin's ``optitrack.csv_reader`` for "1.2 or
1.21" reads by position), Motive 3's ``TimeCode`` column, and the ``Capture Start Time`` cell in the Windows locale's
AM/PM designator.
"""

from __future__ import annotations

import subprocess
import sys
from datetime import datetime
from pathlib import Path

import pytest
from mocap_fixtures import quat_close, truth, write_motive_csv

from tools.importers import ImportConfig, import_file
from tools.importers.start_time import parse_capture_start, parse_start_time_option
from tools.mocap_log import read_mocap_log

REPO = Path(__file__).resolve().parents[2]


def _edit(path: Path, fn) -> None:
    lines = path.read_text().split("\n")
    path.write_text("\n".join(fn(lines)))


def _to_121(lines: list[str]) -> list[str]:
    """Motive 1.21: version 1.21, header rows without their Type/Name/ID label, axis row 'Frame,Time'."""
    out = []
    for ln in lines:
        if ln.startswith("Format Version,1.23"):
            ln = ln.replace("Format Version,1.23", "Format Version,1.21", 1)
        for label in ("Type", "Name", "ID"):
            if ln.startswith(f",{label},"):
                ln = ",," + ln[len(label) + 2:]
        if ln.startswith("Frame,Time (Seconds)"):
            ln = "Frame,Time" + ln[len("Frame,Time (Seconds)"):]
        out.append(ln)
    return out


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tools.cli", "import", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=120)


def _check(records, expected, *, tol=1e-12):
    assert [r.seq for r in records] == [f for f, _, _ in expected]
    for r, (_f, t, tracked) in zip(records, expected, strict=True):
        assert r.tracked == tracked
        if tracked:
            p, q = truth(t)
            assert r.position_ned == pytest.approx(p, abs=tol)
            assert quat_close(r.q_frd_ned, q, tol)


def test_motive_121_unlabelled_header_rows(tmp_path):
    src = tmp_path / "take121.csv"
    expected = write_motive_csv(src, n_frames=120, occluded={"drone": range(40, 45)})
    _edit(src, _to_121)
    assert ",Type," not in src.read_text() and "\n,,Rigid Body," in src.read_text()
    out = tmp_path / "o.mcap"
    result = import_file(ImportConfig(src, out))
    assert result.samples == 120 and result.untracked == 5 and result.warnings == []
    _check(read_mocap_log(out).records, expected["drone"])


def test_motive_3_timecode_column_and_parent_row(tmp_path):
    src = tmp_path / "take3.csv"
    expected = write_motive_csv(src, n_frames=50)

    def motive3(lines):
        out = []
        for ln in lines:
            if ln.startswith((",Type,", ",Name,", ",ID,", ",,")):
                head, _, rest = ln.partition(",")
                label, _, rest = rest.partition(",")
                ln = f"{head},{label},,{rest}"  # an extra (empty) cell above the TimeCode column
            elif ln.startswith("Frame,Time (Seconds)"):
                ln = ln.replace("Frame,Time (Seconds)", "Frame,Time (Seconds),TimeCode", 1)
            elif ln[:1].isdigit():
                f, t, rest = ln.split(",", 2)
                ln = f"{f},{t},15:26:46:{int(f) % 120:02d}.00,{rest}"
            out.append(ln)
        out.insert(out.index(next(x for x in out if x.startswith(",ID,"))) + 1, ",Parent,,," + ",".join([""] * 4))
        return out

    _edit(src, motive3)
    out = tmp_path / "o.mcap"
    import_file(ImportConfig(src, out))
    _check(read_mocap_log(out).records, expected["drone"])


def test_truncated_export_is_refused_or_imported_with_the_count(tmp_path):
    """The issue's file: 712 frames announced, cut inside frame 357's last cell (``1.051119`` became ``1.0``)."""
    src = tmp_path / "cut.csv"
    write_motive_csv(src, n_frames=712, extra_columns=False, precision=6)
    text = src.read_text()
    lines = text.split("\n")
    data0 = next(i for i, ln in enumerate(lines) if ln[:1].isdigit())
    cut_line = lines[data0 + 357]
    last_cell = cut_line.rsplit(",", 1)[1]
    cut_at = len("\n".join(lines[:data0 + 357])) + 1 + len(cut_line) - len(last_cell) + 3  # keep "0.0" of "0.000123"
    src.write_text(text[:cut_at])
    r = _cli(str(src), "--out", str(tmp_path / "a.mcap"))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "truncated export: 357 of the 712 frames" in r.stderr and "--allow-truncated" in r.stderr
    assert not (tmp_path / "a.mcap").exists()
    r = _cli(str(src), "--out", str(tmp_path / "b.mcap"), "--allow-truncated")
    assert r.returncode == 0, r.stderr
    assert "warning: truncated export: imported 357 of the 712 frames" in r.stderr
    assert f"line {data0 + 358} cut after" in r.stderr
    log = read_mocap_log(tmp_path / "b.mcap")
    assert [x.seq for x in log.records] == list(range(357))  # the torn frame is not read as a shorter number


def test_fewer_whole_frames_than_announced(tmp_path):
    src = tmp_path / "short.csv"
    write_motive_csv(src, n_frames=100)
    _edit(src, lambda lines: lines[:-31] + [""])  # 30 whole frames missing, file ends with a line end
    with pytest.raises(ValueError, match=r"truncated export: 70 of the 100 frames"):
        import_file(ImportConfig(src, tmp_path / "o.mcap"))


def test_frame_number_timing_instead_of_a_millisecond_time_column(tmp_path):
    src = tmp_path / "ms.csv"
    write_motive_csv(src, n_frames=240, rate_hz=120.0)

    def round_ms(lines):
        out = []
        for ln in lines:
            if ln[:1].isdigit():
                f, t, rest = ln.split(",", 2)
                ln = f"{f},{float(t):.3f},{rest}"
            out.append(ln)
        return out

    _edit(src, round_ms)
    out = tmp_path / "o.mcap"
    result = import_file(ImportConfig(src, out))
    assert result.warnings == []
    recs = read_mocap_log(out).records
    steps = {b.t_capture_ns - a.t_capture_ns for a, b in zip(recs, recs[1:], strict=False)}
    assert steps <= {8_333_333, 8_333_334}  # exact 1/120 s, not 8/8/9 ms
    assert read_mocap_log(out).metadata["pvtol.mocap_log"]["time_source"] == "Frame / Export Frame Rate"


def test_partial_export_frames_from_72210(tmp_path):
    """A working-range export: frame numbers start at 72210, Time is frame / rate (722.1 s at 100 Hz)."""
    src = tmp_path / "range.csv"
    write_motive_csv(src, n_frames=50, rate_hz=100.0)

    def shift(lines):
        out = []
        for ln in lines:
            if ln[:1].isdigit():
                f, t, rest = ln.split(",", 2)
                ln = f"{int(f) + 72210},{(int(f) + 72210) / 100:g},{rest}"
            out.append(ln)
        return out

    _edit(src, shift)
    out = tmp_path / "o.mcap"
    import_file(ImportConfig(src, out, start_time_ns=0))
    recs = read_mocap_log(out).records
    assert recs[0].seq == 72210 and recs[0].t_capture_ns == 722_100_000_000
    assert recs[1].t_capture_ns - recs[0].t_capture_ns == 10_000_000


def test_time_column_off_the_frame_numbers_is_used_with_a_warning(tmp_path):
    src = tmp_path / "odd.csv"
    write_motive_csv(src, n_frames=30)
    _edit(src, lambda ls: [ln.replace(",0.1,", ",0.1007,", 1) if ln.startswith("24,") else ln for ln in ls])
    result = import_file(ImportConfig(src, tmp_path / "o.mcap"))
    assert any("does not follow Frame 24" in w for w in result.warnings)


@pytest.mark.parametrize(("cell", "hour"), [
    ("2024-05-14 03.24.18.123 PM", 15), ("2024-05-14 03.24.18.123 DU.", 15), ("2024-05-14 03.24.18.123 de.", 3),
    ("2024-05-14 03.24.18.123 下午", 15), ("2024-05-14 下午 03.24.18.123", 15), ("2024-05-14 03.24.18.123 P.M.", 15),
    ("2024-05-14 03.24.18.123 p. m.", 15), ("2024-05-14 12.24.18.123 a. m.", 0), ("2024-05-14 15.24.18.123", 15),
    ("2024-05-14 03.24.18.123 오후", 15), ("2024-05-14 03.24.18.123 午前", 3),
])
def test_capture_start_time_in_any_locale(cell, hour):
    ns, warning = parse_capture_start(cell)
    assert warning is None
    assert ns == int(datetime(2024, 5, 14, hour, 24, 18).timestamp()) * 1_000_000_000 + 123_000_000


def test_unknown_am_pm_marker_warns_and_start_time_overrides(tmp_path):
    src = tmp_path / "loc.csv"
    write_motive_csv(src, n_frames=10)
    _edit(src, lambda ls: [ls[0].replace("2024-05-14 03.24.18.123 PM", "2024-05-14 03.24.18.123 ΜΕΣ")] + ls[1:])
    r = _cli(str(src), "--out", str(tmp_path / "a.mcap"))
    assert r.returncode == 0 and "warning: Capture Start Time" in r.stderr and "--start-time" in r.stderr
    r = _cli(str(src), "--out", str(tmp_path / "b.mcap"), "--start-time", "2024-05-14T15:24:18.5+00:00")
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    first = read_mocap_log(tmp_path / "b.mcap").records[0]
    assert first.t_capture_ns == parse_start_time_option("2024-05-14T15:24:18.5Z") == 1_715_700_258_500_000_000
    r = _cli(str(src), "--out", str(tmp_path / "c.mcap"), "--start-time", "yesterday")
    assert r.returncode != 0 and "Traceback" not in r.stderr and "--start-time 'yesterday'" in r.stderr


def test_duplicate_frames_dropped_backwards_refused(tmp_path):
    src = tmp_path / "dup.csv"
    write_motive_csv(src, n_frames=40)
    lines = src.read_text().split("\n")
    i = next(k for k, ln in enumerate(lines) if ln.startswith("20,"))
    dup = lines[:i + 1] + [lines[i]] + lines[i + 1:]
    src.write_text("\n".join(dup))
    result = import_file(ImportConfig(src, tmp_path / "a.mcap"))
    assert result.samples == 40 and any("dropped 1 duplicate sample(s)" in w and f"line {i + 2}" in w
                                        for w in result.warnings)
    back = lines[:i + 1] + [lines[i - 5]] + lines[i + 1:]  # frame 15 again after frame 20: two takes joined
    src.write_text("\n".join(back))
    r = _cli(str(src), "--out", str(tmp_path / "b.mcap"))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert f"line {i + 2}: body 'drone': time goes backwards" in r.stderr and "--drop-backwards" in r.stderr
    r = _cli(str(src), "--out", str(tmp_path / "b.mcap"), "--drop-backwards")
    assert r.returncode == 0 and "dropped 1 sample(s) whose time went backwards" in r.stderr


def test_non_utf8_byte_names_its_line_and_encoding_option(tmp_path):
    src = tmp_path / "latin.csv"
    write_motive_csv(src, n_frames=300)
    raw = src.read_bytes().replace(b"Take 2024", b"Sch\xe4rfe 2024", 1)  # cp1252 in the take name, line 1
    src.write_bytes(raw)
    r = _cli(str(src), "--out", str(tmp_path / "a.mcap"))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "line 1, column" in r.stderr and "0xe4" in r.stderr and "--encoding cp1252" in r.stderr
    r = _cli(str(src), "--out", str(tmp_path / "a.mcap"), "--encoding", "cp1252")
    assert r.returncode == 0, r.stderr
    deep = b"\n".join(raw.split(b"\n")[:200] + [b"# \x93quoted\x94"] + raw.split(b"\n")[200:])
    src.write_bytes(deep.replace(b"Sch\xe4rfe", b"Scharfe"))
    r = _cli(str(src), "--out", str(tmp_path / "b.mcap"))
    assert r.returncode != 0 and "line 201, column 3: byte 0x93" in r.stderr


def test_export_at_half_the_capture_rate_keeps_capture_frame_numbers(tmp_path):
    """Captured at 240 Hz, exported at 120 Hz with the capture's frame numbers (0, 2, 4, ...): Frame / 240."""
    src = tmp_path / "half.csv"
    write_motive_csv(src, n_frames=60, rate_hz=240.0)

    def every_other(lines):
        out = []
        for ln in lines:
            if ln.startswith("Format Version"):
                ln = ln.replace("Export Frame Rate,240.000000", "Export Frame Rate,120.000000").replace(
                    "Total Exported Frames,60", "Total Exported Frames,30")
            elif ln[:1].isdigit() and int(ln.split(",", 1)[0]) % 2:
                continue
            out.append(ln)
        return out

    _edit(src, every_other)
    out = tmp_path / "o.mcap"
    result = import_file(ImportConfig(src, out, start_time_ns=0))
    assert result.warnings == [] and result.samples == 30
    log = read_mocap_log(out)
    assert log.metadata["pvtol.mocap_log"]["time_source"] == "Frame / Capture Frame Rate"
    assert [r.t_capture_ns for r in log.records][:3] == [0, 8_333_333, 16_666_667]
