"""Offline controller replay: run the estimator and a law on a recorded log, with no vehicle and no network.

``replay_offline(log_path, controller, params, out_path) -> OfflineResult`` (the body of
``pvtol replay LOG --offline``) writes what the law *would have commanded* to a new file in the flight-log layout
(docs/contracts.md "MCAP layouts"), so a controller change can be compared against a recorded flight, reported with
``pvtol report`` and plotted in Foxglove like any flight.

Two kinds of input:

**Flight log** (``pvtol fly`` / ``pvtol demo``: has ``/pvtol/tick`` messages). The log is walked in *file order*:
the loop logs the poses it consumed in a tick, then that tick, from one thread through one FIFO queue, so the file
order is exactly the order in which the loop fed its estimator. Per logged tick:

1. feed the poses logged since the previous tick to a fresh ``PlanarEstimator`` (the logged config's estimator
   settings), at their capture times, tracked or not, as the loop did;
2. feed the logged ATTITUDE (``inputs.attitude`` = roll, pitch, yaw) when its ``time_boot_ms`` changed. The tick
   does not log the body rates; the Euler pitch rate the estimator derives from them is the logged
   ``estimate.thetadot`` (with the MAVLink attitude source the estimator passes it through), so the rates are
   rebuilt as ``q = thetadot cos(roll)``, ``r = -thetadot sin(roll)`` (then ``q cos(roll) - r sin(roll)`` gives
   ``thetadot`` back, to one rounding);
3. read the estimate at the tick's capture-clock time: the tick time in lockstep, otherwise the logged
   ``t_sample_s + predicted_s`` (only matters with latency compensation on);
4. in the logged TAKEOFF / MISSION / LAND ticks that commanded something, run the law on the *logged* reference and
   mission time (``t_phase``) and turn its command into a setpoint exactly as ``offboard.loop`` does (torque ->
   attitude conversion with the logged ``dt``, lateral/yaw composition, roll-compensated thrust, thrust map with the
   hover thrust of the log's ``prepared`` event, rate or attitude setpoint, the autopilot flavour and angle boost of
   that event). The torque -> attitude integrator is seeded from the estimate on entering TAKEOFF (and MISSION, when
   the take-off controller flew the take-off), as the loop seeds it; ticks the loop's take-off controller flew
   (``assist`` in the tick) run it again, and the hover-thrust estimate, the disturbance observer and the attitude
   alignment (``offboard.assist``) evolve tick by tick as in flight, from the ground altitude of the ``ground`` event.
   A log flown before ``[assist]`` existed (its config has no such section) replays without it.

The output holds the replayed ticks (same keys as the loop's; ``estimate``, ``command``, ``setpoint`` and
``thrust_clamped`` recomputed, ``inputs`` and ``timing`` as logged, plus ``logged: {command, setpoint}`` for
comparison and ``offline_compute_us``, the replay's own compute time), the logged events and the consumed poses,
in the original order and with the original log times (so an offline output can itself be replayed offline).
``OfflineResult.comparison`` holds the largest differences to the logged commands.

Residuals. Replayed through the *same* law and preset, the commands are reproduced bit for bit (measured: 0.0 for
u1, u2, theta_d, thrust, quaternion and body rates, HSC/LB/NLB in lockstep and LB in real time): the estimator, the
law and the conversion are deterministic, JSON round-trips floats exactly, and the one piece of state that outlives a
tick besides the estimator, the torque -> attitude integrator of the torque laws, is seeded at the same tick from
the same estimate and integrates the same ``u2`` over the same logged ``dt``. Differences can only come from:
the rebuilt body rates when the vehicle is rolled (``thetadot`` goes through ``cos^2 + sin^2``: about 1e-16
relative; the simulated vehicle never rolls); a real-time log with latency compensation on (the capture-clock "now"
is rebuilt as ``t_sample_s + predicted_s``, exact up to the float spacing of a CLOCK_REALTIME time in seconds,
~2.4e-7 s, i.e. ~1e-7 m of predicted position); messages the logger dropped (queue full: counted in the log's
``pvtol.flight_log`` metadata); and a change of ``offboard.loop`` that this module does not mirror (the test
catches that). Through a different law the commands differ, and a torque law's integrator then starts from the
logged takeoff attitude, as it would have in flight.

What it cannot show: the vehicle's *response* to the new commands. The inputs are what the vehicle did under the
logged law (open loop): use this to compare commands on the same data, and ``pvtol sim`` / ``pvtol demo`` to see a
closed loop.

**Mocap-only log** (``pvtol record`` / ``pvtol import``: poses only). There are no ticks, phases, attitude or
references: the ticks run at ``rate_hz`` (the config's, 250 Hz) from the first tracked pose, the attitude comes from
the mocap quaternion (estimator ``attitude_source = "mocap"``), and the law flies the reference of ``mission``
(default the paper's) with mission time 0 at ``mission_start_s`` seconds after the first pose; every tick is a
MISSION tick. The hover thrust for the thrust map is ``hover_thrust`` (default 0.5).

**Pose source.** By default the poses come from the file (``FilePoses``). ``poses=`` plugs in another
``PoseSource``: the engine still reads the log for everything else (config, ticks, references, events, the tick
schedule) and tells the source, in file order, which poses are due (``pose``) and where each tick is (``tick``); the
source returns the samples the estimator is fed, with their receive times. ``tools.replay_lockstep`` uses this to
run the same engine on the poses as they arrive over Zenoh (``pvtol replay LOG --lockstep``).

Importable and pure apart from reading ``log_path`` and writing ``out_path``; no clock is read except to time the
run (``offline_compute_us``, ``wall_s``).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

from mcap.records import Message

from controllers.registry import get as get_law
from controllers.types import Command, Reference
from interfaces.pose_wire import PoseSample
from offboard.command_pipeline import CommandPipeline
from offboard.config import OffboardConfig, config_from_dict, config_to_dict
from offboard.estimator import PlanarEstimate, PlanarEstimator
from offboard.flight_log import CONFIG_TOPIC, EVENT_TOPIC, TICK_TOPIC, FlightLogWriter
from offboard.flight_state import FlightState
from offboard.mcap_file import McapRecords
from offboard.missions import Mission, load_mission
from offboard.setpoint import AttitudeSetpoint
from tools.mocap_log import MocapRecord, body_from_topic

__all__ = ["OfflineResult", "OfflineController", "replay_offline", "default_out_path", "iter_log_messages",
           "DEFAULT_HOVER_THRUST", "PoseSource", "FilePoses"]

DEFAULT_HOVER_THRUST = 0.5
"""Hover thrust of the thrust map for a mocap-only log when none is given (a log without a vehicle has none)."""

_LAW_STATES = (FlightState.TAKEOFF.value, FlightState.MISSION.value, FlightState.LAND.value)
_EXTRA_CONFIG_KEYS = ("mission_repr", "offline")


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


def default_out_path(log_path: str | Path, controller: str) -> Path:
    """``<log stem>-offline-<law>.mcap`` beside the log."""
    p = Path(log_path)
    return p.with_name(f"{p.stem}-offline-{controller}.mcap")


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


# ------------------------------------------------------------------------------------------------ reading
def iter_log_messages(path: str | Path, state: dict) -> Iterator[tuple[str, dict, int]]:
    """``(topic, message, log_time_ns)`` of every JSON message of an MCAP file in file order, stopping cleanly at a
    torn end. ``state`` receives ``truncated`` (set once the iteration ends) and ``metadata`` (MCAP metadata records
    by name). ``offboard.flight_log.read_flight_log`` reads everything into lists by topic; this streams, and keeps
    the interleaving (which poses the loop consumed before which tick). ``ValueError`` if it is not MCAP."""
    state["truncated"] = True
    records = McapRecords(path, metadata=state.setdefault("metadata", {}))
    for rec in records:
        if not isinstance(rec, Message):
            continue
        ch = records.channels.get(rec.channel_id)
        if ch is None:
            continue
        try:
            msg = json.loads(rec.data)
        except (ValueError, UnicodeDecodeError):
            continue
        yield ch.topic, msg, rec.log_time
    state["truncated"] = records.truncated


def _drop_none(d):
    if isinstance(d, Mapping):
        return {k: _drop_none(v) for k, v in d.items() if v is not None}
    return d


def config_from_log(config: Mapping | None, log_path: Path) -> OffboardConfig:
    """The ``OffboardConfig`` a flight log was flown with (its ``/pvtol/config`` message)."""
    if config is None:
        raise ValueError(f"{log_path}: flight log has no /pvtol/config message")
    data = {k: v for k, v in config.items() if k not in _EXTRA_CONFIG_KEYS}
    # Flown before these existed: replay as it flew (no augmentation, an unfiltered pitch rate).
    data.setdefault("assist", {"enabled": False})
    est = data.setdefault("estimator", {})
    if isinstance(est, Mapping):
        data["estimator"] = {"thetadot_cutoff_hz": 0.0, **est}
    try:
        return config_from_dict(_drop_none(data))
    except ValueError as exc:
        raise ValueError(f"{log_path}: logged config: {exc}") from None


def _with_law(cfg: OffboardConfig, controller: str, params: str | None) -> OffboardConfig:
    law = get_law(controller)
    if params is None:
        params = cfg.params if cfg.params in law.presets else law.presets[0]
    return replace(cfg, controller=controller, params=params)


# ------------------------------------------------------------------------------------------------ entry point
def replay_offline(log_path: str | Path, controller: str | None = None, params: str | None = None,
                   out_path: str | Path | None = None, *, mission: Mission | str | None = None,
                   mission_start_s: float = 0.0, body: str | None = None, rate_hz: float | None = None,
                   hover_thrust: float | None = None, write: bool = True, keep_records: bool = True,
                   start_s: float | None = None, end_s: float | None = None,
                   poses: PoseSource | None = None,
                   default_out: Callable[[Path, str], Path] = default_out_path) -> OfflineResult:
    """Replay ``log_path`` offline through ``controller`` with preset ``params`` (see the module docstring).

    ``controller``: a ``controllers.registry`` name; ``None`` = the logged one (``"hsc"`` for a mocap-only log).
    ``params``: a preset of it; ``None`` = the logged preset if the law has it, else its first. ``out_path``:
    the output flight log (``None`` = ``default_out(log_path, law)``, by default ``default_out_path``);
    ``write=False`` writes nothing. ``keep_records``:
    keep the replayed ticks in ``OfflineResult.records`` (a few kB each: turn it off for long logs; input and
    output are streamed, so memory then stays flat). Mocap-only logs only: ``mission`` (a ``Mission`` or a
    ``pvtol fly --mission`` spec: ``"paper"``, a ``.csv`` trajectory or a ``.toml`` file; default the paper's),
    ``mission_start_s`` [s after the first pose], ``body`` (required if the log has several), ``rate_hz`` (tick
    rate, default the config's 250 Hz), ``hover_thrust``, ``start_s`` / ``end_s`` (a window of the log, seconds
    from its first sample, inclusive, as for ``pvtol replay``: the window is then replayed as if it were the
    log). ``poses``: the pose source (default ``FilePoses``, see ``PoseSource``). Raises ``ValueError`` naming the
    problem (missing file, not MCAP, no poses, bad law or preset, an option that does not apply to the kind of
    log); a partial output is removed.
    """
    path = Path(log_path)
    if not path.is_file():
        raise ValueError(f"log {str(path)!r} does not exist")
    if controller is not None:  # a bad name or preset fails before anything is read
        law = get_law(controller)
        if params is not None and params not in law.presets:
            raise ValueError(f"params must be a preset of {controller!r} {law.presets}, got {params!r}")
    for name, v in (("start_s", start_s), ("end_s", end_s)):
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be >= 0 s, got {v!r}")
    if start_s is not None and end_s is not None and end_s < start_s:
        raise ValueError(f"end_s ({end_s}) is before start_s ({start_s})")
    poses = FilePoses() if poses is None else poses
    given_out = out_path

    def out_path(law: str) -> Path:
        return Path(given_out) if given_out is not None else default_out(path, law)

    t0 = time.perf_counter()
    state: dict = {}
    messages = iter_log_messages(path, state)
    # Everything before the first tick is buffered (config, early events and poses: the whole file for a
    # mocap-only log, whose poses are kept as compact records); a flight log then streams.
    head: list[tuple[str, object, int]] = []
    first_tick = None
    for item in messages:
        if item[0] == TICK_TOPIC:
            first_tick = item
            break
        head.append(_compact(item))
    if first_tick is not None:
        for name, value in (("mission", mission), ("body", body), ("rate_hz", rate_hz),
                            ("hover_thrust", hover_thrust), ("start_s", start_s), ("end_s", end_s)):
            if value is not None:
                raise ValueError(f"{name} applies to mocap-only logs; a flight log replays its logged ticks, "
                                 "references and hover thrust")
        if mission_start_s:
            raise ValueError("mission_start_s applies to mocap-only logs; a flight log replays its logged phases")
        stream = itertools.chain(head, [first_tick], (_compact(m) for m in messages))
        result = _replay_flight(path, stream, state, controller, params, out_path, write, keep_records, poses)
    else:
        result = _replay_mocap(path, head, state["truncated"], controller or "hsc", params, out_path, write,
                               keep_records, mission, mission_start_s, body, rate_hz, hover_thrust,
                               (start_s, end_s), poses)
    result.wall_s = time.perf_counter() - t0
    return result


def _compact(item: tuple[str, dict, int]) -> tuple[str, object, int]:
    """Poses as ``MocapRecord`` (``None`` if malformed), everything else as decoded."""
    topic, msg, log_time = item
    if body_from_topic(topic) is not None:
        try:
            return topic, MocapRecord.from_json(msg), log_time
        except (ValueError, KeyError, TypeError):
            return topic, None, log_time
    return item


class _Output:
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


def _offline_event(result: OfflineResult) -> dict:
    return {"t": None, "type": "offline_replay", "controller": result.controller, "params": result.params,
            "source": str(result.log_path), "mode": result.mode, "logged_controller": result.logged_controller,
            "logged_params": result.logged_params}


def _replay_flight(path: Path, messages, state: dict, controller: str | None, params: str | None,
                   out_path: Callable[[str], Path],
                   write: bool, keep_records: bool, poses: PoseSource) -> OfflineResult:
    topic, config, t_config_ns = next(messages)
    if topic != CONFIG_TOPIC:  # the loop logs its config first
        raise ValueError(f"{path}: flight log does not start with its /pvtol/config message")
    logged_cfg = config_from_log(config, path)
    cfg = _with_law(logged_cfg, controller or logged_cfg.controller, params)
    result = OfflineResult(path, None, "flight", cfg.controller, cfg.params, logged_cfg.controller,
                           logged_cfg.params)
    out = _Output(out_path(cfg.controller) if write else None, path)
    ok = False
    try:
        out_cfg = dict(config)
        out_cfg.update(controller=cfg.controller, params=cfg.params)
        out_cfg["offline"] = _offline_info(path, logged_cfg.controller, logged_cfg.params, "flight",
                                           **_source_info(poses))
        out.config(out_cfg, t_config_ns)
        out.event(_offline_event(result), t_config_ns)
        poses.start(logged_cfg.body)
        _flight_ticks(path, messages, logged_cfg, cfg, result, out, keep_records, poses)
        ok = True
    finally:
        result.out_path = out.close(ok)
    result.truncated = state["truncated"]
    if result.truncated:
        result.warnings.append("the log is truncated (the run crashed or was killed): replayed what it holds")
    if not result.ticks:
        result.warnings.append("the log has no TAKEOFF/MISSION/LAND tick with a command: nothing to replay")
    return result


def _flight_ticks(path: Path, messages, logged_cfg: OffboardConfig, cfg: OffboardConfig, result: OfflineResult,
                  out: _Output, keep_records: bool, poses: PoseSource) -> None:
    """The replay proper: feed the estimator in file order, run the law in the logged law ticks."""
    pose_topic = f"/mocap/{logged_cfg.body}/pose"

    def feed(fed: Iterable[tuple[PoseSample, int]]) -> None:
        for sample, t_rx in fed:
            estimator.update_mocap(sample.t_capture_ns * 1e-9, sample.position_ned, sample.q_frd_ned, sample.tracked)
            result.poses_used += 1
            out.pose(logged_cfg.body, sample, t_rx)
    hover = logged_cfg.thrust.hover_thrust
    prepared: dict = {}
    ground_z = 0.0
    ctl: OfflineController | None = None
    estimator = PlanarEstimator(cfg.estimator, cfg.psi_line)
    lockstep = logged_cfg.lockstep
    cmp = _Comparison()
    last_att_ms = None
    prev_att: tuple[float, float] | None = None  # (time_boot_ms, pitch) for the rate fallback
    prev_state = None
    for topic, msg, log_time in messages:
        if topic == pose_topic:
            if msg is None:
                continue
            feed(poses.pose(msg))
            continue
        if topic == EVENT_TOPIC:
            if msg.get("type") == "prepared" and msg.get("hover_thrust"):
                hover = float(msg["hover_thrust"])
                prepared = msg
            elif msg.get("type") == "ground" and msg.get("z") is not None:
                ground_z = float(msg["z"])
                if ctl is not None:
                    ctl.pipeline.ground_z = ground_z
            out.event(msg, log_time)
            continue
        if topic != TICK_TOPIC:
            continue
        feed(poses.tick())
        wall0 = time.perf_counter()
        inputs = msg.get("inputs") or {}
        logged_est = msg.get("estimate")
        att_ms = inputs.get("attitude_time_boot_ms")
        att = inputs.get("attitude")
        rates = inputs.get("attitude_rates")
        if att is not None and att_ms is not None and att_ms != last_att_ms and None not in att and rates:
            last_att_ms = att_ms  # the raw body rates are logged: feed them as the loop did
            roll, pitch, yaw = (float(v) for v in att)
            with contextlib.suppress(ValueError):
                estimator.update_attitude(float(msg["t"]), roll, pitch, yaw, *(float(v) for v in rates))
        elif att is not None and att_ms is not None and att_ms != last_att_ms and None not in att:
            last_att_ms = att_ms
            roll, pitch, yaw = (float(v) for v in att)
            if logged_est is not None and logged_est.get("thetadot") is not None:
                thetadot = float(logged_est["thetadot"])
            elif prev_att is not None and att_ms > prev_att[0]:
                thetadot = (pitch - prev_att[1]) / ((att_ms - prev_att[0]) * 1e-3)
            else:
                thetadot = 0.0
            prev_att = (att_ms, pitch)
            with contextlib.suppress(ValueError):  # non-finite: the loop rejected it too (a "reject" event)
                estimator.update_attitude(float(msg["t"]), roll, pitch, yaw, 0.0, thetadot * math.cos(roll),
                                          -thetadot * math.sin(roll))
        st = msg.get("state")
        if lockstep:
            now = float(msg["t"])
        elif logged_est is not None and logged_est.get("t_sample_s") is not None:
            now = float(logged_est["t_sample_s"]) + float(logged_est.get("predicted_s") or 0.0)
        else:
            now = None
        est = estimator.estimate(now) if estimator.ready else None
        entering = st if prev_state != st else None  # where the loop seeds the integrator
        prev_state = st
        if st not in _LAW_STATES or est is None:
            continue
        if ctl is None:
            if hover is None:
                raise ValueError(f"{path}: no hover thrust in the log (no 'prepared' event before the law ran, "
                                 "thrust.hover_thrust unset)")
            ctl = OfflineController(cfg, hover, flavour=prepared.get("flavour", "px4"),
                                    angle_boost=bool(prepared.get("angle_boost", False)))
            ctl.pipeline.ground_z = ground_z
        if entering == FlightState.TAKEOFF.value or (entering == FlightState.MISSION.value
                                                       and logged_cfg.assist.assists_takeoff):
            ctl.engage(est)
        ref_d = msg.get("reference")
        if ref_d is None or msg.get("command") is None:
            continue
        ref = Reference(**{k: float(v) for k, v in ref_d.items()})
        dt = float((msg.get("timing") or {}).get("dt") or cfg.period_s)
        cmd, sp, clamped = ctl.step(float(msg["t_phase"]), dt, est, ref, assist=bool(msg.get("assist", False)))
        result.thrust_clamps += int(clamped)
        rec = _tick_record(msg, est, ref_d, cmd, sp, clamped, (time.perf_counter() - wall0) * 1e6)
        rec["logged"] = {"command": msg.get("command"), "setpoint": msg.get("setpoint")}
        cmp.add(msg.get("command"), msg.get("setpoint"), rec["command"], rec["setpoint"])
        result.ticks += 1
        if keep_records:
            result.records.append(rec)
        out.tick(rec, log_time)
    if result.poses_used == 0:
        raise ValueError(f"{path}: the flight log holds no poses on {pose_topic} (flown with log.log_poses = false?)")
    if ctl is not None:
        result.law_errors, result.nonfinite_commands = ctl.law_errors, ctl.nonfinite_commands
    result.comparison = cmp.summary()


def _source_info(poses: PoseSource) -> dict:
    info = getattr(poses, "info", None)
    return {} if info is None else {"pose_source": info}


def _offline_info(path: Path, logged_controller, logged_params, mode: str, **extra) -> dict:
    return {"source": str(path), "mode": mode, "logged_controller": logged_controller,
            "logged_params": logged_params, **extra}


def _cmd_dict(c: Command) -> dict:
    return {"u1": c.u1, "u2": c.u2, "theta_d": c.theta_d, "thetadot_d": c.thetadot_d}


def _tick_record(logged: Mapping, est: PlanarEstimate, ref_d: Mapping, cmd: Command, sp: AttitudeSetpoint,
                 clamped: bool, compute_us: float) -> dict:
    return {
        "t": logged["t"], "index": logged.get("index"), "state": logged["state"], "t_phase": logged["t_phase"],
        "mission": logged["state"] == FlightState.MISSION.value, "assist": bool(logged.get("assist", False)),
        "estimate": est.as_dict(), "reference": dict(ref_d),
        "command": _cmd_dict(cmd), "setpoint": sp.as_dict(), "thrust_clamped": clamped,
        "inputs": logged.get("inputs"), "timing": logged.get("timing"), "offline_compute_us": compute_us,
    }


class _Comparison:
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


# ------------------------------------------------------------------------------------------------ mocap-only
def _replay_mocap(path: Path, messages: list, truncated: bool, controller: str, params: str | None,
                  out_path: Callable[[str], Path],
                  write: bool, keep_records: bool, mission, mission_start_s: float, body: str | None,
                  rate_hz: float | None, hover_thrust: float | None, window: tuple[float | None, float | None],
                  poses: PoseSource) -> OfflineResult:
    records = [msg for _, msg, _ in messages if isinstance(msg, MocapRecord)]
    if not records:
        raise ValueError(f"{path}: neither a flight log (no /pvtol/tick messages) nor a mocap log with poses")
    records = _in_window(records, *window)
    bodies = list(dict.fromkeys(r.body for r in records))
    if body is None:
        if len(bodies) > 1:
            raise ValueError(f"{path}: the log has several bodies ({', '.join(bodies)}): choose one with --body NAME")
        body = bodies[0]
    elif body not in bodies:
        raise ValueError(f"{path}: no body {body!r} in the log (bodies: {', '.join(bodies)})")
    if not (math.isfinite(mission_start_s) and mission_start_s >= 0):
        raise ValueError(f"mission_start_s must be >= 0, got {mission_start_s!r}")
    mission_obj = load_mission("paper" if mission is None else mission) if mission is None or isinstance(
        mission, str | Path) else mission
    base = OffboardConfig()
    # The law on recorded poses, open loop: nothing to learn a hover thrust or a disturbance from (offboard.assist).
    cfg = _with_law(replace(base, body=body, rate_hz=float(rate_hz) if rate_hz is not None else base.rate_hz,
                            estimator=replace(base.estimator, attitude_source="mocap"),
                            assist=replace(base.assist, enabled=False)), controller, params)
    hover = DEFAULT_HOVER_THRUST if hover_thrust is None else float(hover_thrust)
    cfg = replace(cfg, thrust=replace(cfg.thrust, hover_thrust=hover))
    ctl = OfflineController(cfg, hover)
    estimator = PlanarEstimator(cfg.estimator, cfg.psi_line)
    result = OfflineResult(path, None, "mocap", cfg.controller, cfg.params, None, None, truncated=truncated)
    if truncated:
        result.warnings.append("the log is truncated (the recorder crashed or was killed): replayed what it holds")
    recs = sorted((r for r in records if r.body == body), key=lambda r: r.t_capture_ns)
    tracked = [r for r in recs if r.tracked]
    if not tracked:
        raise ValueError(f"{path}: body {body!r} has no tracked pose")
    t0_ns = recs[0].t_capture_ns
    t_end = (recs[-1].t_capture_ns - t0_ns) * 1e-9
    period = cfg.period_s
    t_first = (tracked[0].t_capture_ns - t0_ns) * 1e-9
    out = _Output(out_path(cfg.controller) if write else None, path)
    ok = False
    try:
        out_cfg = config_to_dict(cfg)
        out_cfg["mission_repr"] = repr(mission_obj)
        out_cfg["offline"] = _offline_info(path, None, None, "mocap", mission_start_s=mission_start_s,
                                           hover_thrust=hover, t0_capture_ns=t0_ns, **_window_info(*window),
                                           **_source_info(poses))
        out.config(out_cfg, t0_ns)
        out.event(_offline_event(result), t0_ns)
        i = k = 0
        last_pose: PoseSample | None = None

        def feed(fed: Iterable[tuple[PoseSample, int]]) -> None:
            nonlocal last_pose
            for smp, t_rx in fed:
                estimator.update_mocap((smp.t_capture_ns - t0_ns) * 1e-9, smp.position_ned, smp.q_frd_ned,
                                       smp.tracked)
                result.poses_used += 1
                out.pose(body, smp, t_rx)
                if smp.tracked:
                    last_pose = smp

        poses.start(body)
        while True:
            t = t_first + k * period  # seconds since the first pose (capture clock)
            t_phase = t - mission_start_s
            # [0, duration): the loop leaves MISSION on the tick where the mission time reaches the duration
            if t > t_end + 1e-12 or t_phase >= mission_obj.duration_s - 1e-12:
                break
            k += 1
            wall0 = time.perf_counter()
            while i < len(recs) and (recs[i].t_capture_ns - t0_ns) * 1e-9 <= t + 1e-12:
                feed(poses.pose(recs[i]))
                i += 1
            feed(poses.tick())
            if t_phase < -1e-12 or not estimator.ready:
                continue
            t_phase = max(0.0, t_phase)
            est = estimator.estimate(t)
            ref = mission_obj.reference(t_phase)
            cmd, sp, clamped = ctl.step(t_phase, period, est, ref)
            result.thrust_clamps += int(clamped)
            ref_d = {"x_d": ref.x_d, "z_d": ref.z_d, "xdot_d": ref.xdot_d, "xddot_d": ref.xddot_d,
                     "x3dot_d": ref.x3dot_d, "x4dot_d": ref.x4dot_d, "zdot_d": ref.zdot_d, "zddot_d": ref.zddot_d,
                     "z3dot_d": ref.z3dot_d}
            latency = None if last_pose is None else t * 1e3 - (last_pose.t_capture_ns - t0_ns) * 1e-6
            tick = {"t": t, "index": k - 1, "state": FlightState.MISSION.value, "t_phase": t_phase, "mission": True,
                    "inputs": {"pose_seq": None if last_pose is None else last_pose.seq,
                               "pose_t_capture_ns": None if last_pose is None else last_pose.t_capture_ns,
                               "attitude_time_boot_ms": None, "attitude": [est.roll, est.state.theta, est.yaw],
                               "armed": None, "mode": None, "in_offboard": None, "landed_state": None},
                    "timing": {"dt": period, "dt_raw": period, "late_ms": None, "compute_us": None,
                               "latency_ms": latency}}
            rec = _tick_record(tick, est, ref_d, cmd, sp, clamped, (time.perf_counter() - wall0) * 1e6)
            result.ticks += 1
            if keep_records:
                result.records.append(rec)
            out.tick(rec, t0_ns + round(t * 1e9))
        ok = True
    finally:
        result.out_path = out.close(ok)
    result.law_errors, result.nonfinite_commands = ctl.law_errors, ctl.nonfinite_commands
    if not result.ticks:
        result.warnings.append(f"no tick in the mission window (mission start {mission_start_s} s, log "
                               f"{t_end:.2f} s long): nothing replayed")
    return result


def _in_window(records: list[MocapRecord], start_s: float | None, end_s: float | None) -> list[MocapRecord]:
    """The records with a capture time in [start_s, end_s] s from the log's first sample (``tools.replay``'s
    window: the first sample of any body)."""
    if start_s is None and end_s is None:
        return records
    t_log0 = min(r.t_capture_ns for r in records)
    lo = t_log0 + (round(start_s * 1e9) if start_s is not None else 0)
    hi = t_log0 + round(end_s * 1e9) if end_s is not None else None
    chosen = [r for r in records if r.t_capture_ns >= lo and (hi is None or r.t_capture_ns <= hi)]
    if not chosen:
        span = (max(r.t_capture_ns for r in records) - t_log0) / 1e9
        raise ValueError(f"window [{start_s}, {end_s}] s holds no samples (the log spans 0 .. {span:.3f} s)")
    return chosen


def _window_info(start_s: float | None, end_s: float | None) -> dict:
    return {} if start_s is None and end_s is None else {"window_s": [start_s, end_s]}
