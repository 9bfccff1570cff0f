"""The flight log's per-tick record (``/pvtol/tick``): one JSON-ready dict per loop tick with what the loop read,
estimated, commanded and sent, and how long it took (``docs/contracts.md``)."""

from __future__ import annotations

from controllers.types import Command, Reference


def ref_dict(r: Reference) -> dict:
    return {"x_d": r.x_d, "z_d": r.z_d, "xdot_d": r.xdot_d, "xddot_d": r.xddot_d, "x3dot_d": r.x3dot_d,
            "x4dot_d": r.x4dot_d, "zdot_d": r.zdot_d, "zddot_d": r.zddot_d, "z3dot_d": r.z3dot_d}


def cmd_dict(c: Command) -> dict:
    return {"u1": c.u1, "u2": c.u2, "theta_d": c.theta_d, "thetadot_d": c.thetadot_d}


def tick_record(tick, state: str, est, ref: Reference | None, cmd: Command | None, sp, t_phase: float | None,
                compute_us: float, latency_ms: float | None, thrust_clamped: bool, snap, pose, *, mission: bool,
                assist: bool, pipeline) -> dict:
    """The record of one tick: ``tick`` (the ticker's), ``est`` (``PlanarEstimate`` or None), the law's ``ref`` /
    ``cmd``, the setpoint ``sp`` sent, the link snapshot ``snap`` and the newest pose; ``pipeline`` (or None) adds
    its learned hover thrust and disturbance when those run."""
    att = snap.attitude
    return {
        "t": tick.t,
        "index": tick.index,
        "state": state,
        "t_phase": t_phase,
        "mission": mission,
        "assist": assist,
        "estimate": None if est is None else est.as_dict(),
        "reference": None if ref is None else ref_dict(ref),
        "command": None if cmd is None else cmd_dict(cmd),
        "setpoint": None if sp is None else sp.as_dict(),
        "thrust_clamped": thrust_clamped,
        **({"hover_thrust": pipeline.thrust_map.hover_thrust}
           if pipeline is not None and pipeline.hover_estimator is not None else {}),
        **({"disturbance_m_s2": pipeline.disturbance.d}
           if pipeline is not None and pipeline.disturbance is not None else {}),
        **({"attitude_offset": [pipeline.alignment.roll, pipeline.alignment.pitch],
            "pitch_rate_bias": pipeline.alignment.pitch_rate_bias}
           if pipeline is not None and pipeline.alignment is not None else {}),
        **({"disturbance_pitch_rate": pipeline.disturbance.pitch_offset_rate}
           if pipeline is not None and pipeline.disturbance is not None else {}),
        "inputs": {
            "pose_seq": None if pose is None else pose.seq,
            "pose_t_capture_ns": None if pose is None else pose.t_capture_ns,
            "attitude_time_boot_ms": None if att is None else att.time_boot_ms,
            "attitude": None if att is None else [att.roll, att.pitch, att.yaw],
            "attitude_rates": None if att is None else [att.rollspeed, att.pitchspeed, att.yawspeed],
            "armed": snap.armed,
            "mode": snap.mode,
            "in_offboard": snap.in_offboard,
            "landed_state": snap.landed_state,
        },
        "timing": {"dt": tick.dt, "dt_raw": tick.dt_raw, "late_ms": tick.late_s * 1e3,
                   "compute_us": compute_us, "latency_ms": latency_ms},
    }
