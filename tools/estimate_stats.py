"""How wrong an autopilot's attitude estimate is, measured from a flight log against the mocap's (the truth in SITL).

A flight log carries, every tick, the newest ATTITUDE the autopilot sent (``inputs.attitude``, ``.attitude_rates``,
``.attitude_time_boot_ms``) and the mocap's pitch of the same moment (``estimate.pitch_mocap``). Against a SITL whose
mocap is the simulator's ground truth (``pvtol mocap-from-mavlink --source hil_state|simstate``) their difference
is the estimator's error. ``estimate_error_stats`` summarises it as the simulated vehicle's ``[sensors]`` keys
model it (``sim_bridge.sensors``): the wandering pitch error's std and correlation time (``attitude_walk_rad``,
``attitude_walk_tau_s``) and the white noise on the reported pitch rate (``gyro_noise_rad_s``), so a recorded real
flight and a simulated one are compared figure for figure (tests/sim_bridge/test_vehicle_sensors_sih.py).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

__all__ = ["attitude_series", "error_stats", "estimate_error_stats"]


def attitude_series(ticks: Iterable[dict], state: str = "mission") -> np.ndarray:
    """``(t_phase, autopilot pitch, mocap pitch, autopilot pitch rate)`` per distinct ATTITUDE of the ticks in
    ``state``, shape (n, 4); ticks without a mocap pitch are left out."""
    rows, last = [], None
    for t in ticks:
        if t.get("state") != state:
            continue
        inputs, est = t.get("inputs") or {}, t.get("estimate") or {}
        stamp = inputs.get("attitude_time_boot_ms")
        if stamp is None or stamp == last or est.get("pitch_mocap") is None:
            continue
        last = stamp
        rows.append((t["t_phase"], inputs["attitude"][1], est["pitch_mocap"], inputs["attitude_rates"][1]))
    return np.array(rows, dtype=float).reshape(-1, 4)


def _correlation_time(x: np.ndarray, dt: float) -> float:
    """First lag [s] at which the autocorrelation of ``x`` (mean removed) falls below 1/e."""
    x = x - x.mean()
    n = len(x)
    spec = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(spec * np.conj(spec))[:n]
    if ac[0] <= 0:
        return 0.0
    below = np.nonzero(ac / ac[0] < math.exp(-1.0))[0]
    return float(below[0] * dt) if len(below) else float(n * dt)


def error_stats(t: Sequence[float], pitch_est: Sequence[float], pitch_true: Sequence[float],
                rate_est: Sequence[float]) -> dict:
    """The figures of an estimate against the truth, sampled together at times ``t`` [s] (see module docstring):
    ``pitch_error_std_rad``, ``pitch_error_mean_rad``, ``pitch_error_tau_s``, ``pitch_white_rad`` (the error's
    sample-to-sample part), ``rate_white_rad_s`` (the reported rate's sample-to-sample noise), ``rate_hz``, ``n``."""
    t, est, true, rate = (np.asarray(v, dtype=float) for v in (t, pitch_est, pitch_true, rate_est))
    if len(t) < 100:
        raise ValueError(f"need at least 100 attitude samples, got {len(t)}")
    dt = float(np.median(np.diff(t)))
    err = est - true
    return {
        "n": int(len(t)),
        "rate_hz": round(1.0 / dt, 1),
        "pitch_error_mean_rad": float(err.mean()),
        "pitch_error_std_rad": float(err.std()),
        "pitch_error_tau_s": _correlation_time(err, dt),
        # white noise of std s adds s sqrt(2) to each difference of consecutive samples
        "pitch_white_rad": float(np.diff(err).std() / math.sqrt(2.0)),
        "rate_white_rad_s": float(np.diff(rate).std() / math.sqrt(2.0)),
    }


def estimate_error_stats(ticks: Iterable[dict], state: str = "mission") -> dict:
    """``error_stats`` of a flight log's ticks (``offboard.flight_log.read_flight_log(path).ticks``)."""
    a = attitude_series(ticks, state)
    return error_stats(a[:, 0], a[:, 1], a[:, 2], a[:, 3])
