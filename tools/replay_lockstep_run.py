"""One in-process lockstep run (``pvtol replay LOG --lockstep``): the replay of a log (``LockstepPublisher``) in a
thread and the offline replay engine as its consumer (``LockstepPoses``), over two Zenoh sessions; the protocol is
``tools.replay_lockstep``'s."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import zenoh

from interfaces.zenoh_session import make_config, open_session
from offboard.missions import Mission
from tools.offline_replay import OfflineResult, replay_offline
from tools.replay_lockstep import (
    DEFAULT_NAME,
    ConsumerStats,
    LockstepPoses,
    LockstepPublisher,
    LockstepStopped,
    LockstepTimeout,
    PublisherStats,
    default_out_path,
    sync_key,
)

__all__ = ["LockstepConfig", "LockstepResult", "run_lockstep"]


@dataclass(frozen=True)
class LockstepConfig:
    """One in-process lockstep run: the replay of ``log`` and the offline replay engine as its consumer.

    The engine options are ``tools.offline_replay.replay_offline``'s (``out`` None = ``default_out_path``).
    Endpoints: the replay session takes ``listen`` / ``connect`` / ``zenoh_config`` as ``pvtol replay`` does; the
    consumer session connects to the replay's listen endpoints, or to the same ``connect`` endpoints (with
    ``zenoh_config`` too, its listen list cleared). ``timeout_s``: the wall-clock bound of each wait for the
    other side; ``hello_timeout_s``: of the start (both sides read the log first).
    """

    log: Path
    controller: str | None = None
    params: str | None = None
    out: Path | None = None
    write: bool = True
    keep_records: bool = False
    mission: Mission | str | None = None
    mission_start_s: float = 0.0
    body: str | None = None
    rate_hz: float | None = None
    hover_thrust: float | None = None
    start_s: float | None = None
    end_s: float | None = None
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    zenoh_config: Path | None = None
    name: str = DEFAULT_NAME
    timeout_s: float = 5.0
    hello_timeout_s: float = 30.0
    progress_interval_s: float = 0.25

    def __post_init__(self) -> None:
        object.__setattr__(self, "log", Path(self.log))
        if not (self.listen or self.connect or self.zenoh_config):
            raise ValueError("lockstep replay needs a Zenoh endpoint (listen or connect) or a config file")
        sync_key(self.name)
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0
                and math.isfinite(self.hello_timeout_s) and self.hello_timeout_s > 0):
            raise ValueError("lockstep timeout_s and hello_timeout_s must be > 0 s")


@dataclass
class LockstepResult:
    offline: OfflineResult
    """The engine's result: ticks, records, comparison with the logged commands, output path."""
    replay: PublisherStats
    consumer: ConsumerStats

    def summary_line(self) -> str:
        o, r, c = self.offline, self.replay, self.consumer
        what = f"{o.logged_controller}/{o.logged_params} flight" if o.mode == "flight" else "mocap-only log"
        line = (f"replayed {o.ticks} ticks of a {what} in lockstep through {o.controller}/{o.params}: "
                f"{r.sync_points} sync points, {r.published} poses published, {c.received} received, "
                f"{c.rejected} rejected, {r.wall_s:.2f} s wall ({r.sync_rate_hz:.0f} sync points/s, "
                f"{r.realtime_factor:.1f}x real time)")
        return line + o.outcome_text()


def _open(listen, connect, config_file, *, consumer: bool) -> zenoh.Session:
    try:
        if not consumer:
            return open_session(listen, connect, config_file)
        conf = make_config((), connect or listen, config_file)
        conf.insert_json5("listen/endpoints", "[]")
        return zenoh.open(conf)
    except ValueError:
        raise
    except Exception as exc:  # zenoh.ZError: address in use, bad config file, ...
        raise ValueError(f"cannot open the Zenoh session: {exc}") from None


def run_lockstep(cfg: LockstepConfig, *, stop_event: threading.Event | None = None,
                 progress: Callable[[PublisherStats], None] | None = None) -> LockstepResult:
    """Run the replay (in a thread) and the consumer (here) in lockstep; see the module docstring.

    Raises ``ValueError`` (bad options, as ``replay_offline`` names them), ``LockstepTimeout`` (a side stopped
    answering: the message names what was not acknowledged), ``LockstepStopped`` (``stop_event`` set). A partial
    output is removed.
    """
    stop = stop_event if stop_event is not None else threading.Event()
    consumer_failed, publisher_failed = threading.Event(), threading.Event()
    pub_error: list[BaseException] = []
    pub_session = _open(cfg.listen, cfg.connect, cfg.zenoh_config, consumer=False)
    with pub_session:
        con_session = _open(cfg.listen, cfg.connect, cfg.zenoh_config, consumer=True)
        with con_session:
            publisher = LockstepPublisher(
                pub_session, cfg.log, name=cfg.name, start_s=cfg.start_s, end_s=cfg.end_s, timeout_s=cfg.timeout_s,
                hello_timeout_s=cfg.hello_timeout_s, halt=lambda: stop.is_set() or consumer_failed.is_set(),
                progress=progress, progress_interval_s=cfg.progress_interval_s)

            def replay_side() -> None:
                try:
                    publisher.run()
                except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
                    pub_error.append(exc)
                    publisher_failed.set()

            thread = threading.Thread(target=replay_side, name="pvtol-lockstep-replay", daemon=True)
            thread.start()
            poses = LockstepPoses(con_session, name=cfg.name, timeout_s=cfg.timeout_s,
                                  hello_timeout_s=cfg.hello_timeout_s,
                                  halt=lambda: stop.is_set() or publisher_failed.is_set())
            try:
                offline = replay_offline(
                    cfg.log, cfg.controller, cfg.params, cfg.out, mission=cfg.mission,
                    mission_start_s=cfg.mission_start_s, body=cfg.body, rate_hz=cfg.rate_hz,
                    hover_thrust=cfg.hover_thrust, write=cfg.write, keep_records=cfg.keep_records,
                    start_s=cfg.start_s, end_s=cfg.end_s, poses=poses, default_out=default_out_path)
                poses.finish()
            except BaseException as exc:
                consumer_failed.set()
                thread.join(cfg.timeout_s + 1.0)
                if pub_error and isinstance(exc, LockstepStopped | LockstepTimeout) \
                        and not isinstance(pub_error[0], LockstepStopped):
                    raise pub_error[0] from None
                raise
            finally:
                poses.close()
            thread.join(cfg.timeout_s + 1.0)
    if pub_error:
        raise pub_error[0]
    if thread.is_alive():
        raise LockstepTimeout("lockstep replay: the replay thread did not end after the consumer's done")
    return LockstepResult(offline, publisher.stats, poses.stats)
