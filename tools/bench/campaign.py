"""Campaign scaling on Dask: flights per second with 1 and 2 LocalCluster workers, and on two simulated nodes.

Each configuration flies the same small Monte Carlo campaign (``--draws`` draws x ``--controller`` laws, the quick
mission, in memory; a fresh results file each time, so every flight is flown): ``LocalCluster`` with 1 worker, with
2 workers, and a running cluster of its own: one ``dask scheduler`` process and two ``dask worker`` processes
("nodes" a and b) with ``--nworkers`` worker processes each, all on this machine. Two rates: over the whole run
(``run_campaign``'s wall time: LocalCluster start-up and shutdown included) and in steady state (from the first row
to the last: (flights - 1) / that span).

The machine is shared: the 1-minute load average is printed with the numbers.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def add_arguments(parser) -> None:
    parser.add_argument("--draws", type=int, default=2, help="Monte Carlo draws per configuration (default 2)")
    parser.add_argument("--controller", default="all", help="laws (default all: 4 flights per draw)")
    parser.add_argument("--nworkers", type=int, default=2, help="worker processes per simulated node (default 2)")
    parser.add_argument("--seed", type=int, default=99, help="Monte Carlo seed (default 99)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _two_nodes(nworkers: int):
    """A scheduler and two ``dask worker`` processes (``--nworkers`` each) on loopback; yields its address."""
    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or "dask"
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    procs = []
    with tempfile.TemporaryDirectory(prefix="pvtol-dask-") as tmp:
        log = open(Path(tmp) / "dask.log", "wb")  # noqa: SIM115 - closed below
        try:
            procs.append(subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                           "--dashboard-address", ":0"], stdout=log, stderr=subprocess.STDOUT,
                                          env=env))
            for node in ("a", "b"):
                procs.append(subprocess.Popen([dask, "worker", address, "--nworkers", str(nworkers), "--nthreads",
                                               "1", "--name", f"node-{node}", "--no-dashboard",
                                               "--local-directory", tmp], stdout=log, stderr=subprocess.STDOUT,
                                              env=env))
            _wait_workers(address, 2 * nworkers)
            yield address
        finally:
            for p in reversed(procs):
                p.terminate()
            for p in procs:
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
            log.close()


def _wait_workers(address: str, n: int, timeout_s: float = 120.0) -> None:
    from distributed import Client

    with Client(address, timeout="60s") as client:
        client.wait_for_workers(n, timeout=timeout_s)


def _measure(label: str, args, **where) -> dict:
    from tools import faults as F
    from tools.campaign import Campaign, run_campaign

    campaign = Campaign(tuple(F.parse_laws(args.controller)), kind="monte_carlo", n=args.draws, seed=args.seed,
                        quick=True)
    times: list[float] = []
    with tempfile.TemporaryDirectory(prefix="pvtol-scaling-") as out:
        t0 = time.perf_counter()
        run = run_campaign(campaign, out_dir=out, progress=False, on_row=lambda r: times.append(time.perf_counter()),
                           **where)
    flights = run.flown
    span = run.wall_s
    ok = sum(r.get("outcome") == "completed" for r in run.rows)
    return {"config": label, "workers": run.workers, "flights": flights, "completed": ok, "wall_s": span,
            "flights_per_s": flights / span if span > 0 else None, "first_row_s": (times[0] - t0) if times else None,
            "steady_flights_per_s": (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else None,
            "flight_wall_s_median": sorted(r.get("wall_s", 0.0) for r in run.rows)[len(run.rows) // 2]}


def run(args) -> dict:
    load0 = os.getloadavg()[0]
    rows = [_measure("LocalCluster, 1 worker", args, workers=1),
            _measure("LocalCluster, 2 workers", args, workers=2)]
    with _two_nodes(args.nworkers) as address:
        rows.append(_measure(f"2 nodes x {args.nworkers} dask-worker processes, one scheduler", args,
                             scheduler=address))
    return {"rows": rows, "cpus": os.cpu_count(), "load_average": [load0, os.getloadavg()[0]]}


def format_table(r: dict) -> str:
    lines = [f"campaign scaling on {r['cpus']} CPUs, load average {r['load_average'][0]:.1f} -> "
             f"{r['load_average'][1]:.1f}", "",
             "| configuration | workers | flights | completed | wall [s] | flights/s | steady flights/s | "
             "median flight wall [s] |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for row in r["rows"]:
        lines.append(f"| {row['config']} | {row['workers']} | {row['flights']} | {row['completed']} | "
                     f"{row['wall_s']:.1f} | {row['flights_per_s']:.3f} | {row['steady_flights_per_s'] or 0:.3f} | "
                     f"{row['flight_wall_s_median']:.1f} |")
    return "\n".join(lines)
