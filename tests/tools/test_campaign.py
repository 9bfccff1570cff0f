"""Campaigns on Dask (``tools.campaign``): the results file and its resume (after a kill midway), a two-worker
LocalCluster run, per-worker ports for socket flights, ``--replay-draw``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from offboard.missions import SetpointMission
from tools.campaign import Campaign, run_campaign
from tools.campaign_ports import PortBlock
from tools.campaign_results import ResultsFile
from tools.cli import main as cli_main

REPO = Path(__file__).resolve().parents[2]
HANG_GUARD_S = 1200.0
"""How long a test waits for a campaign subprocess's rows before it gives up: a hang guard, not a timing bound.
Rows come within seconds on a quiet machine; at load 20+ under ``nice`` a subprocess got 8 CPU s in 240 s and wrote
no row, which failed the resume test that waited 240 s."""
SHORT = SetpointMission([(0.0, -1.0, 1.0)], 2.0, (-2.0, 1.0))
"""Take-off, 2 s of mission, landing: ~16 s of sim time, ~2 s of CPU in memory."""


def _mc(n: int, laws=("ns", "hsc"), **kw) -> Campaign:
    return Campaign(tuple(laws), kind="monte_carlo", n=n, seed=5, mission=SHORT, **kw)


def _facts(rows) -> list[tuple]:
    return [(r["id"], r["outcome"], r["metrics"], r["failsafes"], r["end_reason"]) for r in rows]


# ------------------------------------------------------------------------------------------------ results file
def test_results_file_keeps_rows_skips_a_cut_line_and_refuses_another_campaign(tmp_path):
    path = tmp_path / "r.jsonl"
    spec = {"laws": ["ns"], "n": 3}
    with ResultsFile(path, spec) as f:
        f.append({"id": "0:ns", "outcome": "completed"})
        f.append({"id": "1:ns", "outcome": "error"})  # the harness failed: flown again on resume
    with open(path, "a", encoding="utf-8") as raw:
        raw.write('{"id": "2:ns", "outc')  # a kill in the middle of a row
    with ResultsFile(path, spec) as f:
        assert set(f.rows) == {"0:ns"} and f.ignored_lines == 1
        f.append({"id": "2:ns", "outcome": "crash"})
    with ResultsFile(path, spec) as f:
        assert set(f.rows) == {"0:ns", "2:ns"}  # the row after the cut line starts on a line of its own
    with pytest.raises(ValueError, match="another campaign"):
        ResultsFile(path, {"laws": ["ns"], "n": 4})


def test_campaign_key_follows_the_arguments_that_decide_the_flights(tmp_path):
    a, b = _mc(3), _mc(3)
    assert a.default_results(tmp_path) == b.default_results(tmp_path)
    assert _mc(4).default_results(tmp_path) != a.default_results(tmp_path)
    assert _mc(3, paper_exact=True).default_results(tmp_path) != a.default_results(tmp_path)
    assert [t["id"] for t in a.tasks()] == ["0:ns", "0:hsc", "1:ns", "1:hsc", "2:ns", "2:hsc"]  # draw-major: paired


def test_port_blocks_are_disjoint_and_skip_taken_ports():
    import socket

    a, b = PortBlock(0), PortBlock(1)
    pa, pb = a.next(), b.next()
    ports_a = {pa.offboard_udp, pa.vehicle_udp, pa.relay_udp, pa.zenoh_tcp}
    assert all(p in a for p in ports_a) and not any(p in b for p in ports_a)
    assert all(p in b for p in (pb.offboard_udp, pb.vehicle_udp, pb.relay_udp, pb.zenoh_tcp))
    c = PortBlock(2)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", c.first))
        assert c.next().offboard_udp != c.first


# ------------------------------------------------------------------------------------------------ resume
_KILLABLE = textwrap.dedent("""
    import sys
    from offboard.missions import SetpointMission
    from tools.campaign import Campaign, run_campaign
    c = Campaign(("ns", "hsc"), kind="monte_carlo", n=2, seed=5,
                 mission=SetpointMission([(0.0, -1.0, 1.0)], 2.0, (-2.0, 1.0)))
    run_campaign(c, out_dir=sys.argv[1], results_path=sys.argv[2], inline=True, progress=False)
""")


@pytest.fixture(scope="module")
def one_process(tmp_path_factory):
    """The 2-draw campaign (4 flights) flown in one process, the reference the resumed and the Dask runs must equal
    (flown once for the module: a campaign's rows are a function of its spec). Its tests are one xdist_group, so
    they share it in one worker (the two Dask tests keep both cores busy with their own two workers anyway)."""
    return run_campaign(_mc(2), out_dir=tmp_path_factory.mktemp("one_process"), inline=True, progress=False)


@pytest.mark.xdist_group("campaign")
def test_a_campaign_killed_midway_resumes_without_redoing_or_losing_a_flight(tmp_path, one_process):
    """The smallest campaign with rows on both sides of the kill: 2 draws x 2 laws, killed after 2 rows (one
    flight in the air), so 2 are resumed and 2 flown (the one cut short among them)."""
    results = tmp_path / "results.jsonl"
    proc = subprocess.Popen([sys.executable, "-c", _KILLABLE, str(tmp_path), str(results)], cwd=REPO,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        deadline = time.monotonic() + HANG_GUARD_S
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and len(results.read_text().splitlines()) >= 1 + 2:  # the header and 2 rows
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the campaign ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    before = [json.loads(line) for line in results.read_text().splitlines()[1:] if line.endswith("}")]
    assert 2 <= len(before) < 4
    campaign = _mc(2)
    run = run_campaign(campaign, out_dir=tmp_path, results_path=results, inline=True, progress=False)
    assert run.resumed == len(before) and run.flown == 4 - len(before)  # nothing flown twice
    assert [r["id"] for r in run.rows] == [t["id"] for t in campaign.tasks()]  # nothing lost, in task order
    ids = [json.loads(line)["id"] for line in results.read_text().splitlines()[1:]]
    assert sorted(ids) == sorted(t["id"] for t in campaign.tasks())  # each flight's row exactly once
    assert _facts(run.rows) == _facts(one_process.rows)  # the resumed campaign is the uninterrupted one
    again = run_campaign(campaign, out_dir=tmp_path, results_path=results, inline=True, progress=False)
    assert again.flown == 0 and _facts(again.rows) == _facts(run.rows)


# ------------------------------------------------------------------------------------------------ Dask
@pytest.mark.slow
@pytest.mark.xdist_group("campaign")
def test_two_worker_local_cluster_flies_what_one_process_flies(tmp_path, one_process):
    dask_run = run_campaign(_mc(2), out_dir=tmp_path / "dask", workers=2, progress=False)
    assert dask_run.workers == 2 and dask_run.flown == 4
    assert {r["worker"] for r in dask_run.rows} == {"0", "1"}  # both workers flew
    assert _facts(dask_run.rows) == _facts(one_process.rows)  # seeded draws: the same flights wherever they fly
    assert all(Path(r["log"]).exists() for r in dask_run.rows)


@pytest.mark.slow
@pytest.mark.xdist_group("campaign")
def test_socket_flights_on_two_workers_use_their_own_ports_and_fly_as_in_memory(tmp_path, one_process):
    """Two UDP + Zenoh flights at a time, one per worker: each worker's ports come from its own block, and each
    flight is still the in-memory flight bit for bit (no crosstalk between the two on loopback). One draw (2
    flights, one per idle worker) is enough; its in-memory flights are the reference campaign's first draw (the
    draws of a seed do not depend on how many follow)."""
    udp = run_campaign(_mc(1, transport="udp"), out_dir=tmp_path / "udp", workers=2, progress=False)
    blocks = {r["worker"]: PortBlock(int(r["worker"])) for r in udp.rows}
    assert len(blocks) == 2
    for r in udp.rows:
        ports = r["ports"]
        assert all(p in blocks[r["worker"]] for p in ports.values())
        other = blocks[next(w for w in blocks if w != r["worker"])]
        assert not any(p in other for p in ports.values())
    assert _facts(udp.rows) == _facts(one_process.rows[:2])


# ------------------------------------------------------------------------------------------------ CLI
def test_cli_replay_draw_reproduces_the_campaigns_row(tmp_path, capsys, monkeypatch):
    # The claim is the replay, not the mission: --quick's 20 s mission replaced by SHORT (inline, so both the
    # campaign and the replay fly it here), half the sim time of each of the three flights.
    import tools.fault_flight

    monkeypatch.setattr(tools.fault_flight, "build_mission", lambda quick: SHORT)
    args = ["faults", "--controller", "ns", "--faults", "nominal,mocap-latency-20ms", "--quick", "--inline",
            "--out", str(tmp_path), "--json", "--no-progress"]
    assert cli_main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["campaign"]["flown"] == 2 and doc["campaign"]["transport"] == "memory"
    assert cli_main([*args, "--replay-draw", "1"]) == 0
    out = capsys.readouterr()
    replay = json.loads(out.out)
    assert replay["fault"] == "mocap-latency-20ms" and replay["flights"][0]["campaign_row"] == "same"
    assert replay["flights"][0]["metrics"] == doc["flights"][1]["metrics"]
    assert "draw 1 ns: same as" in out.err
    assert cli_main([*args, "--replay-draw", "7"]) == 2
    assert "draws 0..1" in capsys.readouterr().err


@pytest.mark.slow
def test_sigterm_ends_a_cluster_campaign_cleanly(tmp_path):
    """SIGTERM (or SIGINT, even inherited as ignored by a background job) ends ``pvtol faults`` as Ctrl-C: the
    LocalCluster is shut down, the rows written stay, exit 130."""
    results = tmp_path / "r.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "faults", "--controller", "ns", "--monte-carlo", "6",
                             "--quick", "--workers", "1", "--no-progress", "--out", str(tmp_path), "--results",
                             str(results)], cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        deadline = time.monotonic() + HANG_GUARD_S
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and len(results.read_text().splitlines()) >= 2:
                break
            time.sleep(0.1)
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)
        assert proc.wait(300) == 130, proc.stderr.read().decode()[-2000:]  # a hang guard: the cluster's shutdown
    finally:
        if proc.poll() is None:
            proc.kill()
    rows = [json.loads(line) for line in results.read_text().splitlines()[1:]]
    assert rows and all(r["outcome"] != "error" for r in rows)


@pytest.mark.slow
def test_a_lost_scheduler_ends_the_campaign_with_one_line_and_keeps_its_rows(tmp_path, tcp_port):
    """The scheduler of a ``--scheduler`` cluster dies mid-campaign (SIGKILL, as the OOM killer would): ``pvtol
    faults`` says so in one line (no traceback: distributed's own reconnect fails noisily, distributed 2026.11), exits
    2, and the rows written before stay for the resume (``tools.campaign.ClusterLost``)."""
    import shutil

    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or "dask"
    address = f"tcp://127.0.0.1:{tcp_port}"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    results = tmp_path / "r.jsonl"
    log = open(tmp_path / "dask.log", "wb")  # noqa: SIM115 - closed below
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
                                  "--dashboard-address", ":0"], stdout=log, stderr=subprocess.STDOUT, env=env)
    worker = subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                               "--local-directory", str(tmp_path)], stdout=log, stderr=subprocess.STDOUT, env=env)
    proc = None
    try:
        proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "faults", "--controller", "ns", "--monte-carlo",
                                 "4", "--quick", "--scheduler", address, "--no-progress", "--out", str(tmp_path),
                                 "--results", str(results)], cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)
        deadline = time.monotonic() + HANG_GUARD_S
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and len(results.read_text().splitlines()) >= 2:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        scheduler.kill()
        assert proc.wait(300) == 2  # a hang guard: the client's close after the loss
        err = proc.stderr.read().decode()
    finally:
        for p in (proc, worker, scheduler):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
        log.close()
    assert "Traceback" not in err, err[-3000:]
    assert "pvtol faults: error: lost the Dask scheduler" in err and "run the same command again to resume" in err
    rows = [json.loads(line) for line in results.read_text().splitlines()[1:]]
    assert 1 <= len(rows) < 4 and all(r["outcome"] != "error" for r in rows)
