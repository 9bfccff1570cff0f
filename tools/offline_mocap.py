"""The offline replay of a mocap-only log (``pvtol record`` / ``pvtol import``: poses only): ticks at the config's
rate from the first tracked pose, the attitude from the mocap quaternion, the reference of a mission
(``tools.offline_replay`` has the whole story)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path

from interfaces.pose_wire import PoseSample
from offboard.config import OffboardConfig, config_to_dict
from offboard.estimator import PlanarEstimator
from offboard.flight_state import FlightState
from offboard.missions import load_mission
from tools.mocap_log import MocapRecord
from tools.offline_engine import (
    DEFAULT_HOVER_THRUST,
    OfflineController,
    OfflineOutput,
    OfflineResult,
    PoseSource,
    offline_event,
    offline_info,
    source_info,
    tick_record,
    with_law,
)


def _window_and_body(path: Path, messages: list, window: tuple[float | None, float | None],
                     body: str | None) -> tuple[list[MocapRecord], str]:
    """The log's pose records in the time window, and the body to fly (``body``, or the log's only one)."""
    records = [msg for _, msg, _ in messages if isinstance(msg, MocapRecord)]
    if not records:
        raise ValueError(f"{path}: neither a flight log (no /pvtol/tick messages) nor a mocap log with poses")
    records = _in_window(records, *window)
    return records, _choose_body(path, records, body)


def _body_records(path: Path, records: list[MocapRecord], body: str) -> tuple[list[MocapRecord], list[MocapRecord]]:
    """``body``'s records in capture order, and the tracked ones among them (at least one)."""
    recs = sorted((r for r in records if r.body == body), key=lambda r: r.t_capture_ns)
    tracked = [r for r in recs if r.tracked]
    if not tracked:
        raise ValueError(f"{path}: body {body!r} has no tracked pose")
    return recs, tracked


def replay_mocap(path: Path, messages: list, truncated: bool, controller: str, params: str | None,
                  out_path: Callable[[str], Path],
                  write: bool, keep_records: bool, mission, mission_start_s: float, body: str | None,
                  rate_hz: float | None, hover_thrust: float | None, window: tuple[float | None, float | None],
                  poses: PoseSource) -> OfflineResult:
    records, body = _window_and_body(path, messages, window, body)
    if not (math.isfinite(mission_start_s) and mission_start_s >= 0):
        raise ValueError(f"mission_start_s must be >= 0, got {mission_start_s!r}")
    mission_obj = load_mission("paper" if mission is None else mission) if mission is None or isinstance(
        mission, str | Path) else mission  # a name, a file or a Mission
    hover = DEFAULT_HOVER_THRUST if hover_thrust is None else float(hover_thrust)
    cfg = _mocap_config(body, rate_hz, hover, controller, params)
    ctl = OfflineController(cfg, hover)
    estimator = PlanarEstimator(cfg.estimator, cfg.psi_line)
    result = OfflineResult(path, None, "mocap", cfg.controller, cfg.params, None, None, truncated=truncated)
    if truncated:
        result.warnings.append("the log is truncated (the recorder crashed or was killed): replayed what it holds")
    recs, tracked = _body_records(path, records, body)
    t0_ns = recs[0].t_capture_ns
    t_end = (recs[-1].t_capture_ns - t0_ns) * 1e-9
    period = cfg.period_s
    t_first = (tracked[0].t_capture_ns - t0_ns) * 1e-9
    out = OfflineOutput(out_path(cfg.controller) if write else None, path)
    ok = False
    try:
        out_cfg = config_to_dict(cfg)
        out_cfg["mission_repr"] = repr(mission_obj)
        out_cfg["offline"] = offline_info(path, None, None, "mocap", mission_start_s=mission_start_s,
                                           hover_thrust=hover, t0_capture_ns=t0_ns, **_window_info(*window),
                                           **source_info(poses))
        out.config(out_cfg, t0_ns)
        out.event(offline_event(result), t0_ns)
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
            ref_d, tick = _mocap_tick(t, k - 1, t_phase, est, ref, last_pose, t0_ns, period)
            rec = tick_record(tick, est, ref_d, cmd, sp, clamped, (time.perf_counter() - wall0) * 1e6)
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


def _mocap_config(body: str, rate_hz: float | None, hover: float, controller: str, params: str | None
                  ) -> OffboardConfig:
    """The default config flying ``body`` at ``rate_hz`` with the attitude from the mocap quaternion."""
    base = OffboardConfig()
    # The law on recorded poses, open loop: nothing to learn a hover thrust or a disturbance from (offboard.assist).
    cfg = with_law(replace(base, body=body, rate_hz=float(rate_hz) if rate_hz is not None else base.rate_hz,
                           estimator=replace(base.estimator, attitude_source="mocap"),
                           assist=replace(base.assist, enabled=False)), controller, params)
    return replace(cfg, thrust=replace(cfg.thrust, hover_thrust=hover))


def _mocap_tick(t: float, index: int, t_phase: float, est, ref, last_pose: PoseSample | None, t0_ns: int,
                period: float) -> tuple[dict, dict]:
    """(reference dict, the tick as the loop would log it) of one mocap-only tick: a MISSION tick."""
    ref_d = {"x_d": ref.x_d, "z_d": ref.z_d, "xdot_d": ref.xdot_d, "xddot_d": ref.xddot_d,
             "x3dot_d": ref.x3dot_d, "x4dot_d": ref.x4dot_d, "zdot_d": ref.zdot_d, "zddot_d": ref.zddot_d,
             "z3dot_d": ref.z3dot_d}
    latency = None if last_pose is None else t * 1e3 - (last_pose.t_capture_ns - t0_ns) * 1e-6
    tick = {"t": t, "index": index, "state": FlightState.MISSION.value, "t_phase": t_phase, "mission": True,
            "inputs": {"pose_seq": None if last_pose is None else last_pose.seq,
                       "pose_t_capture_ns": None if last_pose is None else last_pose.t_capture_ns,
                       "attitude_time_boot_ms": None, "attitude": [est.roll, est.state.theta, est.yaw],
                       "armed": None, "mode": None, "in_offboard": None, "landed_state": None},
            "timing": {"dt": period, "dt_raw": period, "late_ms": None, "compute_us": None,
                       "latency_ms": latency}}
    return ref_d, tick


def _choose_body(path: Path, records: list[MocapRecord], body: str | None) -> str:
    bodies = list(dict.fromkeys(r.body for r in records))
    if body is None:
        if len(bodies) > 1:
            raise ValueError(f"{path}: the log has several bodies ({', '.join(bodies)}): choose one with --body NAME")
        return bodies[0]
    if body not in bodies:
        raise ValueError(f"{path}: no body {body!r} in the log (bodies: {', '.join(bodies)})")
    return body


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
