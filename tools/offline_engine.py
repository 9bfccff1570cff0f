"""The offline replay's parts that both kinds of log use (``tools.offline_replay``, ``tools.offline_mocap``): the
result, the pose source, the controller (the loop's command pipeline), the output flight log, the tick record and
the comparison with the logged commands."""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

from controllers.registry import get as get_law
from controllers.types import Command, Reference
from interfaces.pose_wire import PoseSample
from offboard.command_pipeline import CommandPipeline
from offboard.config import OffboardConfig
from offboard.estimator import PlanarEstimate
from offboard.flight_log import FlightLogWriter
from offboard.flight_state import FlightState
from offboard.setpoint import AttitudeSetpoint
from tools.mocap_log import MocapRecord

DEFAULT_HOVER_THRUST = 0.5
"""Hover thrust of the thrust map for a mocap-only log when none is given (a log without a vehicle has none)."""

def default_out_path(log_path: str | Path, controller: str) -> Path:
    """``<log stem>-offline-<law>.mcap`` beside the log."""
    p = Path(log_path)
    return p.with_name(f"{p.stem}-offline-{controller}.mcap")


# ---------------------------------------------------------------------------------------------------- result
@dataclass
class OfflineResult:
    """What an offline replay did. ``mode``: ``"flight"`` (a flight log's ticks) or ``"mocap"`` (a mocap-only log).

    ``ticks``: ticks replayed; ``records``: their records as written (dicts, the flight-log tick layout; empty
    with ``keep_records=False``). ``comparison`` (flight
    logs): per field the largest absolute difference to the logged command over ``comparison["ticks"]`` ticks where
    both are finite (``u1`` [N], ``u2`` [N m], ``theta_d`` / ``thetadot_d`` where both laws give one, ``thrust``,
    ``q`` and ``body_rates`` of the setpoint); ``None`` for mocap-only logs. ``law_errors`` / ``nonfinite_commands`` /
    ``thrust_clamps``: as the loop counts them. ``truncated``: the input ended before its footer.
    """

    log_path: Path
    out_path: Path | None
    mode: str
    controller: str
    params: str
    logged_controller: str | None
    logged_params: str | None
    ticks: int = 0
    records: list[dict] = field(default_factory=list)
    comparison: dict | None = None
    poses_used: int = 0
    law_errors: int = 0
    nonfinite_commands: int = 0
    thrust_clamps: int = 0
    truncated: bool = False
    warnings: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def same_law(self) -> bool:
        return (self.controller, self.params) == (self.logged_controller, self.logged_params)

    def summary_line(self) -> str:
        what = (f"{self.logged_controller}/{self.logged_params} flight" if self.mode == "flight"
                else "mocap-only log")
        line = (f"replayed {self.ticks} ticks of a {what} offline through {self.controller}/{self.params} "
                f"({self.poses_used} poses) in {self.wall_s:.2f} s")
        return line + self.outcome_text()

    def outcome_text(self) -> str:
        """The summary line's tail: the output path, the largest differences to the logged commands, NaN counts."""
        text = f" into {self.out_path}" if self.out_path is not None else ""
        c = self.comparison
        if c and c.get("ticks"):
            diffs = ", ".join(f"{k} {c[k]:.3g}" for k in ("u1", "u2", "theta_d") if c.get(k) is not None)
            text += f"; vs logged commands ({c['ticks']} ticks) max |diff|: {diffs}"
        if self.nonfinite_commands:
            text += f"; {self.nonfinite_commands} non-finite commands"
        return text


# ------------------------------------------------------------------------------------------------ pose source
class PoseSource(Protocol):
    """Where the replay's poses come from. The engine calls ``start(body)`` once the body is known, then, in
    file order, ``pose(rec)`` for every pose due (a flight log: every logged pose of the body; a mocap-only log:
    the body's poses up to each tick time) and ``tick()`` at every tick (before its estimate, after its poses).
    Both return the ``(sample, t_receive_ns)`` to feed to the estimator now, in order."""

    info: dict | None
    """Recorded in the output's config (``offline.pose_source``); ``None`` records nothing."""

    def start(self, body: str) -> None: ...

    def pose(self, rec: MocapRecord) -> Iterable[tuple[PoseSample, int]]: ...

    def tick(self) -> Iterable[tuple[PoseSample, int]]: ...


class FilePoses:
    """The default source: each due pose is fed as logged, at once."""

    info = None

    def start(self, body: str) -> None:
        pass

    def pose(self, rec: MocapRecord) -> Iterable[tuple[PoseSample, int]]:
        return ((rec.to_sample(), rec.t_receive_ns),)

    def tick(self) -> Iterable[tuple[PoseSample, int]]:
        return ()


# ------------------------------------------------------------------------------------------------ the pipeline
class OfflineController:
    """The loop's own ``offboard.command_pipeline.CommandPipeline``, counting law errors and non-finite commands
    the way the loop's statistics do."""

    def __init__(self, cfg: OffboardConfig, hover_thrust: float, *, flavour: str = "px4",
                 angle_boost: bool = False) -> None:
        self.pipeline = CommandPipeline(cfg, hover_thrust, flavour=flavour, angle_boost=angle_boost)
        self.law_errors = 0
        self.nonfinite_commands = 0

    def engage(self, est: PlanarEstimate) -> None:
        self.pipeline.engage(est)

    def step(self, t_phase: float, dt: float, est: PlanarEstimate, ref: Reference, *, assist: bool = False
             ) -> tuple[Command, AttitudeSetpoint, bool]:
        """(command, setpoint, thrust clamped) of one tick (``assist``: the take-off controller's tick)."""
        out = self.pipeline.step(t_phase, dt, est, ref, assist=assist)
        self.law_errors += out.law_error is not None
        self.nonfinite_commands += not out.finite
        return out.command, out.setpoint, out.thrust_clamped


def with_law(cfg: OffboardConfig, controller: str, params: str | None) -> OffboardConfig:
    law = get_law(controller)
    if params is None:
        params = cfg.params if cfg.params in law.presets else law.presets[0]
    return replace(cfg, controller=controller, params=params)


class OfflineOutput:
    """The output flight log, written as the replay goes (``FlightLogWriter`` never blocks and drops when its
    queue is full, so this waits while the writer thread is behind). ``None`` path: nothing is written."""

    QUEUE = 65536
    BACKLOG = QUEUE // 4  # = the writer's early-wake threshold

    def __init__(self, path: Path | None, source: Path) -> None:
        self.path = path
        self.writer = None
        if path is not None:
            if path.resolve() == source.resolve():
                raise ValueError(f"the output {str(path)!r} would overwrite the log being replayed")
            self.writer = FlightLogWriter.open(path, queue_size=self.QUEUE)

    def _room(self) -> None:
        w = self.writer
        while w.queued - w.written - w.dropped > self.BACKLOG and w.healthy:
            time.sleep(0.002)

    def config(self, cfg: dict, log_time_ns: int) -> None:
        if self.writer is not None:
            self.writer.log_config(cfg, log_time_ns=log_time_ns)

    def event(self, ev: dict, log_time_ns: int) -> None:
        if self.writer is not None:
            self._room()
            self.writer.log_event(ev, log_time_ns=log_time_ns)

    def tick(self, rec: dict, log_time_ns: int) -> None:
        if self.writer is not None:
            self._room()
            self.writer.log_tick(rec, log_time_ns=log_time_ns)

    def pose(self, body: str, sample: PoseSample, t_receive_ns: int) -> None:
        if self.writer is not None:
            self._room()
            self.writer.log_pose(body, sample, t_receive_ns)

    def close(self, ok: bool) -> Path | None:
        """Finish the file; on failure (``ok`` False) remove it. ``OSError`` if messages were lost."""
        w = self.writer
        if w is None:
            return None
        w.close()
        if not ok:
            self.path.unlink(missing_ok=True)
            return None
        if w.error is not None or w.dropped:
            raise OSError(f"offline replay output {str(self.path)!r}: {w.dropped} messages not written"
                          + (f" ({w.error})" if w.error else ""))
        return self.path


def offline_event(result: OfflineResult) -> dict:
    return {"t": None, "type": "offline_replay", "controller": result.controller, "params": result.params,
            "source": str(result.log_path), "mode": result.mode, "logged_controller": result.logged_controller,
            "logged_params": result.logged_params}


def source_info(poses: PoseSource) -> dict:
    info = getattr(poses, "info", None)
    return {} if info is None else {"pose_source": info}


def offline_info(path: Path, logged_controller, logged_params, mode: str, **extra) -> dict:
    return {"source": str(path), "mode": mode, "logged_controller": logged_controller,
            "logged_params": logged_params, **extra}


def cmd_dict(c: Command) -> dict:
    return {"u1": c.u1, "u2": c.u2, "theta_d": c.theta_d, "thetadot_d": c.thetadot_d}


def tick_record(logged: Mapping, est: PlanarEstimate, ref_d: Mapping, cmd: Command, sp: AttitudeSetpoint,
                 clamped: bool, compute_us: float) -> dict:
    return {
        "t": logged["t"], "index": logged.get("index"), "state": logged["state"], "t_phase": logged["t_phase"],
        "mission": logged["state"] == FlightState.MISSION.value, "assist": bool(logged.get("assist", False)),
        "estimate": est.as_dict(), "reference": dict(ref_d),
        "command": cmd_dict(cmd), "setpoint": sp.as_dict(), "thrust_clamped": clamped,
        "inputs": logged.get("inputs"), "timing": logged.get("timing"), "offline_compute_us": compute_us,
    }


class CommandComparison:
    """Largest |offline - logged| per command field over the ticks where both are finite."""

    FIELDS = ("u1", "u2", "theta_d", "thetadot_d")

    def __init__(self) -> None:
        self.ticks = 0
        self.max: dict[str, float | None] = {k: None for k in (*self.FIELDS, "thrust", "q", "body_rates")}

    def _put(self, key: str, a, b) -> None:
        if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)):
            return
        d = abs(float(a) - float(b))
        cur = self.max[key]
        self.max[key] = d if cur is None else max(cur, d)

    def add(self, logged_cmd, logged_sp, cmd, sp) -> None:
        if not logged_cmd or not cmd:
            return
        if logged_cmd.get("u1") is None or cmd.get("u1") is None or not math.isfinite(cmd["u1"]):
            return
        self.ticks += 1
        for k in self.FIELDS:
            self._put(k, logged_cmd.get(k), cmd.get(k))
        if logged_sp and sp:
            self._put("thrust", logged_sp.get("thrust"), sp.get("thrust"))
            for key, name in (("q", "q_frd_ned"), ("body_rates", "body_rates_frd")):
                for a, b in zip(logged_sp.get(name) or (), sp.get(name) or (), strict=False):
                    self._put(key, a, b)

    def summary(self) -> dict:
        return {"ticks": self.ticks, **self.max}
