"""Fault campaigns on Dask (``dask.distributed``): each flight a task, each result a row of a resumable file.

A :class:`Campaign` is what ``pvtol faults`` was asked: the laws, the draws (the fault matrix, or ``n`` seeded Monte
Carlo draws, each flown by every law: paired), the mission, the transport, the autopilot flavour and the offboard
configuration (the default ``pvtol fly`` one, ``--paper-exact``, or a ``--config`` file). Its :meth:`Campaign.spec`
names it; the results file (``tools.campaign_results``) is named after it, so a re-run with the same arguments
resumes.

:func:`run_campaign` flies the flights that have no row yet: on a ``LocalCluster`` of ``workers`` processes (one
thread each: a flight is one busy thread), on a running scheduler (``scheduler="tcp://HOST:8786"``, its workers
started with ``dask-worker``), or in this process (``inline``). Rows are written in the order flights end; a progress
bar (tqdm, on stderr) shows the running success rate of each law. Socket flights (``transport="udp"``) take their
ports and Zenoh endpoint from the worker's own ``tools.campaign_ports.PortBlock`` (a worker plugin sets it up), so
flights on different workers never share a port.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import sys
import time
from collections.abc import Callable
from concurrent.futures import CancelledError
from dataclasses import asdict, dataclass, field
from pathlib import Path

from distributed import WorkerPlugin

from tools.campaign_results import ResultsFile, campaign_key

KINDS = ("matrix", "monte_carlo")


@dataclass(frozen=True)
class Campaign:
    """``kind``: ``"matrix"`` (``faults``: names, all if empty) or ``"monte_carlo"`` (``n`` draws from ``seed``);
    ``config``: an offboard TOML file every flight starts from (None: the defaults); ``paper_exact``: the laws as
    published (``[assist] enabled = false``)."""

    laws: tuple[str, ...]
    kind: str = "matrix"
    n: int = 0
    seed: int = 0
    faults: tuple[str, ...] = ()
    quick: bool = False
    transport: str = "memory"
    autopilot: str = "px4"
    paper_exact: bool = False
    config: str | None = None
    config_sha256: str | None = field(default=None)
    mission: object | None = None
    """An ``offboard.missions`` mission instead of the paper's (or ``quick``'s): for tests and tools."""

    def __post_init__(self) -> None:
        from tools.fault_flight import TRANSPORTS

        if self.kind not in KINDS:
            raise ValueError(f"campaign kind must be one of {KINDS}, got {self.kind!r}")
        if self.transport not in TRANSPORTS:
            raise ValueError(f"--transport must be one of {', '.join(TRANSPORTS)}, got {self.transport!r}")
        if self.kind == "monte_carlo" and self.n < 1:
            raise ValueError(f"--monte-carlo must be >= 1, got {self.n}")
        if self.config is not None and self.config_sha256 is None:
            digest = hashlib.sha256(Path(self.config).read_bytes()).hexdigest()
            object.__setattr__(self, "config_sha256", digest)

    def spec(self) -> dict:
        """The arguments that decide the flights (not where or how many at a time they fly)."""
        return asdict(self) | {"laws": list(self.laws), "faults": list(self.faults),
                               "mission": None if self.mission is None else repr(self.mission)}

    def draws(self) -> list:
        """The campaign's faults (``tools.faults.Fault``), in draw order."""
        from tools import faults as F

        if self.kind == "monte_carlo":
            return F.monte_carlo_faults(self.n, self.seed)
        matrix = F.parse_faults(",".join(self.faults)) if self.faults else F.fault_matrix()
        return [F.with_seed(f, self.seed) for f in matrix]

    def tasks(self) -> list[dict]:
        """One task per (draw, law), draw-major (a campaign stopped early still has every law on its draws)."""
        return [{"id": f"{k}:{law}", "draw": k, "law": law, "fault": fault, "seed": self.seed}
                for k, fault in enumerate(self.draws()) for law in self.laws]

    def base_config(self):
        """The ``OffboardConfig`` every flight starts from."""
        from dataclasses import replace

        from offboard.config import OffboardConfig, load_config

        cfg = load_config(self.config) if self.config else OffboardConfig()
        if self.paper_exact:
            cfg = replace(cfg, assist=replace(cfg.assist, enabled=False))
        return cfg

    def default_results(self, out_dir: str | Path) -> Path:
        return Path(out_dir) / f"campaign-{campaign_key(self.spec())}.jsonl"


# ---------------------------------------------------------------------------------------------------- one flight
def fly_task(task: dict, campaign: Campaign, out_dir: str) -> dict:
    """Fly one task (on a worker, or here) and return its results row; a harness failure is an ``error`` row."""
    from tools.fault_flight import fly_faulted

    fault = task["fault"]
    t0 = time.perf_counter()
    ports = _worker_ports() if campaign.transport == "udp" else None
    stem = f"d{task['draw']:05d}-{task['law']}"
    try:
        s = fly_faulted(task["law"], fault, quick=campaign.quick, out_dir=out_dir, autopilot=campaign.autopilot,
                        base=campaign.base_config(), transport=campaign.transport, ports=ports, stem=stem,
                        mission=campaign.mission)
    except Exception as exc:  # noqa: BLE001 - a broken flight is a campaign result, not a campaign crash
        s = {"controller": task["law"], "fault": fault.name, "outcome": "error", "error": repr(exc),
             "failsafes": [], "metrics": None, "wall_s": time.perf_counter() - t0}
    keep = ("controller", "fault", "outcome", "failsafes", "metrics", "log", "wall_s", "end_reason",
            "steady_z_error_m", "transitions", "landing", "mission_time_s", "relay", "error", "vehicle_log_tail")
    row = {k: s[k] for k in keep if k in s}
    row.update(id=task["id"], seed=task["seed"], draw=task["draw"], law=task["law"],
               vehicle=fault.vehicle, relay_fault=fault.relay, worker=_worker_name(),
               ports=None if ports is None else asdict(ports))
    return row


def _worker_name() -> str | None:
    try:
        from distributed import get_worker

        return str(get_worker().name)
    except (ImportError, ValueError):
        return None


def _worker_ports():
    """This worker's next ports (its plugin's block), or free ones outside a Dask worker."""
    from tools.campaign_ports import free_ports

    try:
        from distributed import get_worker

        block = getattr(get_worker(), "pvtol_ports", None)
    except (ImportError, ValueError):
        block = None
    return block.next() if block is not None else free_ports()


class PortsPlugin(WorkerPlugin):
    """A Dask worker plugin: each worker gets its own ``PortBlock`` (LocalCluster workers are named 0, 1, ...;
    other names are hashed onto a slot, and a taken port is skipped anyway)."""

    name = "pvtol-ports"

    def setup(self, worker) -> None:
        from tools.campaign_ports import MAX_SLOTS, PortBlock

        name = worker.name
        slot = name if isinstance(name, int) and 0 <= name < MAX_SLOTS else (
            int(hashlib.sha256(str(name).encode()).hexdigest(), 16) % MAX_SLOTS)
        worker.pvtol_ports = PortBlock(slot)

    def teardown(self, worker) -> None:
        pass


# ---------------------------------------------------------------------------------------------------- the campaign
@dataclass
class CampaignRun:
    """What :func:`run_campaign` returns: every task's row in task order (resumed ones included), the results
    file, how many flights this run flew, its wall time [s] and the workers it had."""

    rows: list[dict]
    results_path: Path
    flown: int
    resumed: int
    wall_s: float
    workers: int


def run_campaign(campaign: Campaign, *, out_dir: str | Path = "out/faults", results_path: str | Path | None = None,
                 workers: int | None = None, scheduler: str | None = None, inline: bool = False,
                 progress: bool = True, on_row: Callable[[dict], None] | None = None) -> CampaignRun:
    """Fly what the results file does not have yet (module docstring) and return all rows."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = Path(results_path) if results_path else campaign.default_results(out)
    tasks = campaign.tasks()
    t0 = time.perf_counter()
    with ResultsFile(path, campaign.spec()) as results:
        pending = [t for t in tasks if t["id"] not in results.rows]
        resumed = len(tasks) - len(pending)
        bar = _Progress(len(tasks), resumed, results.rows.values()) if progress else None

        def done(row: dict) -> None:
            results.append(row)
            if bar is not None:
                bar.update(row)
            if on_row is not None:
                on_row(row)

        try:
            if inline or not pending:
                n_workers = 1
                for task in pending:
                    done(fly_task(task, campaign, str(out)))
            else:
                n_workers = _fly_on_dask(pending, campaign, str(out), workers, scheduler, done)
        finally:
            if bar is not None:
                bar.close()
        rows = [results.rows[t["id"]] for t in tasks if t["id"] in results.rows]
    return CampaignRun(rows, path, len(pending), resumed, time.perf_counter() - t0, n_workers)


DASK_TIMEOUTS = {"distributed.comm.timeouts.tcp": "600s", "distributed.comm.timeouts.connect": "120s"}
"""A campaign runs for hours next to other work, often niced: with distributed's default 30 s TCP timeout a starved
scheduler or worker is declared dead (``[Errno 110] Connection timed out`` on loopback, every running flight
cancelled). Flights are minutes long; a peer that answers within 10 minutes is alive. Set in this process, and in
the LocalCluster's workers through their nannies; a ``--scheduler`` cluster's processes keep their own settings."""


class ClusterLost(ConnectionError):
    """The Dask scheduler or its connection went away mid-campaign: the flights saved so far stay in the results
    file; re-running the same command resumes from them."""


def _fly_on_dask(pending: list[dict], campaign: Campaign, out: str, workers: int | None, scheduler: str | None,
                 done: Callable[[dict], None]) -> int:
    import dask
    from distributed import Client, LocalCluster, as_completed

    with dask.config.set(DASK_TIMEOUTS), contextlib.ExitStack() as stack:
        # its reconnect logs each failure with a traceback; ClusterLost below is the one line that says it
        client_log = logging.getLogger("distributed.client")
        stack.callback(client_log.setLevel, client_log.level)
        client_log.setLevel(logging.CRITICAL)
        if scheduler:
            client = Client(scheduler, timeout="10s")
        else:
            import os

            n = workers or os.cpu_count() or 1
            cluster = stack.enter_context(LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                       dashboard_address=":0", silence_logs=logging.ERROR))
            client = Client(cluster)
        stack.callback(_close_quietly, client)
        client.register_plugin(PortsPlugin())
        n_workers = len(client.scheduler_info()["workers"])
        futures = [client.submit(fly_task, task, campaign, out, key=f"flight-{campaign_key(campaign.spec())}-"
                                 f"{task['id']}", pure=False) for task in pending]
        try:
            for fut in as_completed(futures):
                try:
                    row = fut.result()  # a flight's own failure is an error row (fly_task): this is the cluster's
                except (OSError, CancelledError) as exc:  # CancelledError: "scheduler-connection-lost"
                    raise ClusterLost(f"lost the Dask scheduler ({type(exc).__name__}: {exc}); the flights done so "
                                      "far are saved: run the same command again to resume") from None
                done(row)  # its own OSError (the results file's disk) is not the cluster's
        except BaseException:
            with contextlib.suppress(Exception):
                client.cancel(futures)
            raise
    return n_workers


def _close_quietly(client) -> None:
    """Close the client; after a lost scheduler distributed's own close can fail (e.g. "dictionary changed size
    during iteration" in its reconnect, distributed 2026.11): the results are already saved, so that is not news."""
    with contextlib.suppress(Exception):
        client.close(timeout=30)


# ---------------------------------------------------------------------------------------------------- progress
class _Progress:
    """A tqdm bar over the campaign's flights with the running success rate of each law."""

    def __init__(self, total: int, initial: int, rows) -> None:
        from tqdm import tqdm

        self.ok: dict[str, list[int]] = {}
        for row in rows:
            self._count(row)
        self.bar = tqdm(total=total, initial=initial, file=sys.stderr, unit="flight", dynamic_ncols=True,
                        mininterval=1.0, smoothing=0.05)
        self._show()

    def _count(self, row: dict) -> None:
        k = self.ok.setdefault(row["law"], [0, 0])
        k[0] += row.get("outcome") == "completed"
        k[1] += 1

    def _show(self) -> None:
        self.bar.set_postfix_str(" ".join(f"{law} {k}/{n}" for law, (k, n) in self.ok.items()), refresh=False)

    def update(self, row: dict) -> None:
        self._count(row)
        self._show()
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()
