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
from pathlib import Path

from mcap.records import Message

from controllers.registry import get as get_law
from controllers.types import Reference
from interfaces.pose_wire import PoseSample
from offboard.config import OffboardConfig, config_from_dict
from offboard.estimator import PlanarEstimator
from offboard.flight_log import CONFIG_TOPIC, EVENT_TOPIC, TICK_TOPIC
from offboard.flight_state import FlightState
from offboard.mcap_file import McapRecords
from offboard.missions import Mission
from tools.mocap_log import MocapRecord, body_from_topic
from tools.offline_engine import (
    DEFAULT_HOVER_THRUST,
    CommandComparison,
    FilePoses,
    OfflineController,
    OfflineOutput,
    OfflineResult,
    PoseSource,
    default_out_path,
    offline_event,
    offline_info,
    source_info,
    tick_record,
    with_law,
)
from tools.offline_mocap import replay_mocap

__all__ = ["OfflineResult", "OfflineController", "replay_offline", "default_out_path", "iter_log_messages",
           "DEFAULT_HOVER_THRUST", "PoseSource", "FilePoses"]

_LAW_STATES = (FlightState.TAKEOFF.value, FlightState.MISSION.value, FlightState.LAND.value)
_EXTRA_CONFIG_KEYS = ("mission_repr", "offline")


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
        result = replay_mocap(path, head, state["truncated"], controller or "hsc", params, out_path, write,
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


def _replay_flight(path: Path, messages, state: dict, controller: str | None, params: str | None,
                   out_path: Callable[[str], Path],
                   write: bool, keep_records: bool, poses: PoseSource) -> OfflineResult:
    topic, config, t_config_ns = next(messages)
    if topic != CONFIG_TOPIC:  # the loop logs its config first
        raise ValueError(f"{path}: flight log does not start with its /pvtol/config message")
    logged_cfg = config_from_log(config, path)
    cfg = with_law(logged_cfg, controller or logged_cfg.controller, params)
    result = OfflineResult(path, None, "flight", cfg.controller, cfg.params, logged_cfg.controller,
                           logged_cfg.params)
    out = OfflineOutput(out_path(cfg.controller) if write else None, path)
    ok = False
    try:
        out_cfg = dict(config)
        out_cfg.update(controller=cfg.controller, params=cfg.params)
        out_cfg["offline"] = offline_info(path, logged_cfg.controller, logged_cfg.params, "flight",
                                           **source_info(poses))
        out.config(out_cfg, t_config_ns)
        out.event(offline_event(result), t_config_ns)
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


def _feed_attitude(estimator: PlanarEstimator, msg: Mapping, seen: tuple) -> tuple:
    """Feed a tick's logged ATTITUDE when its ``time_boot_ms`` changed; ``seen``: (last time_boot_ms, (time_boot_ms,
    pitch) of the last one without body rates), returned updated."""
    last_att_ms, prev_att = seen
    inputs = msg.get("inputs") or {}
    logged_est = msg.get("estimate")
    att_ms = inputs.get("attitude_time_boot_ms")
    att = inputs.get("attitude")
    rates = inputs.get("attitude_rates")
    if att is None or att_ms is None or att_ms == last_att_ms or None in att:
        return seen
    roll, pitch, yaw = (float(v) for v in att)
    if rates:  # the raw body rates are logged: feed them as the loop did
        with contextlib.suppress(ValueError):
            estimator.update_attitude(float(msg["t"]), roll, pitch, yaw, *(float(v) for v in rates))
        return att_ms, prev_att
    if logged_est is not None and logged_est.get("thetadot") is not None:
        thetadot = float(logged_est["thetadot"])
    elif prev_att is not None and att_ms > prev_att[0]:
        thetadot = (pitch - prev_att[1]) / ((att_ms - prev_att[0]) * 1e-3)
    else:
        thetadot = 0.0
    with contextlib.suppress(ValueError):  # non-finite: the loop rejected it too (a "reject" event)
        estimator.update_attitude(float(msg["t"]), roll, pitch, yaw, 0.0, thetadot * math.cos(roll),
                                  -thetadot * math.sin(roll))
    return att_ms, (att_ms, pitch)


def _estimate_time(msg: dict, logged_est: dict | None, lockstep: bool) -> float | None:
    """When the loop asked the estimator for its estimate at this tick: the tick's sim time in lockstep, else the
    logged sample time plus its prediction horizon (None: the estimator's own newest sample)."""
    if lockstep:
        return float(msg["t"])
    if logged_est is not None and logged_est.get("t_sample_s") is not None:
        return float(logged_est["t_sample_s"]) + float(logged_est.get("predicted_s") or 0.0)
    return None


def _first_controller(path: Path, cfg: OffboardConfig, hover: float | None, prepared: dict,
                      ground_z: float) -> OfflineController:
    """The controller, made at the first law tick with what the log's events said so far."""
    if hover is None:
        raise ValueError(f"{path}: no hover thrust in the log (no 'prepared' event before the law ran, "
                         "thrust.hover_thrust unset)")
    ctl = OfflineController(cfg, hover, flavour=prepared.get("flavour", "px4"),
                            angle_boost=bool(prepared.get("angle_boost", False)))
    ctl.pipeline.ground_z = ground_z
    return ctl


def _flight_ticks(path: Path, messages, logged_cfg: OffboardConfig, cfg: OffboardConfig, result: OfflineResult,
                  out: OfflineOutput, keep_records: bool, poses: PoseSource) -> None:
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
    cmp = CommandComparison()
    att_seen: tuple = (None, None)  # the last ATTITUDE's time_boot_ms; (time_boot_ms, pitch) for the rate fallback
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
        logged_est = msg.get("estimate")
        att_seen = _feed_attitude(estimator, msg, att_seen)
        st = msg.get("state")
        now = _estimate_time(msg, logged_est, lockstep)
        est = estimator.estimate(now) if estimator.ready else None
        entering = st if prev_state != st else None  # where the loop seeds the integrator
        prev_state = st
        if st not in _LAW_STATES or est is None:
            continue
        if ctl is None:
            ctl = _first_controller(path, cfg, hover, prepared, ground_z)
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
        rec = tick_record(msg, est, ref_d, cmd, sp, clamped, (time.perf_counter() - wall0) * 1e6)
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


