"""Coast mode: keep flying the law through a short mocap dropout on a physically driven prediction.

Why: a lab's markers are occluded for a second routinely (a body turning, a person walking through a camera's
view), and before this mode the loop's 0.2 s ``[failsafe] mocap_timeout_s`` turned every such loss into a
``mocap_stale`` failsafe LAND: 5 % of the Monte Carlo's draws (a 0.5 or 1 s untracked dropout) failed every law
(docs/reliability/monte-carlo.md). Real autopilots dead-reckon through short losses of position aiding: PX4's EKF2
declares inertial dead reckoning 1 s after the last position or velocity fusion (``no_aid_timeout_max`` in
``src/modules/ekf2/EKF/common.h``, ``Ekf::updateHorizontalDeadReckoningstatus`` in ``ekf_helper.cpp``) and keeps
its horizontal solution valid for ``EKF2_NOAID_TOUT`` (default 5 s, 0.5-10 s, ``src/modules/ekf2/module.yaml``);
ArduPilot's EKF3 declares dead reckoning after ``deadReckonDeclare_ms`` = 1000 and keeps a position for
``posRetryTimeNoVel_ms`` = 7000 (``libraries/AP_NavEKF3/AP_NavEKF3.h``). Both integrate an IMU's specific force.
The offboard side has no IMU stream, so it integrates the next best thing, the PVTOL model (the paper's Eqs. 5-6,
Eqs. 2-3 with ``eps = 0``; DESIGN.md "Frames and units") driven by what it knows for sure: the thrust it commanded
and the attitude the autopilot reports (ATTITUDE keeps arriving over MAVLink when the markers are lost)::

    f   = g T / T_h                          (T: thrust sent, after the clamp; T_h: the (learned) hover thrust)
    xdd = -f (cos psi sin theta cos phi + sin psi sin phi) + d_x
    ydd = -f (sin psi sin theta cos phi - cos psi sin phi)
    zdd =  f cos theta cos phi - g

(``theta``, ``phi``: the autopilot's pitch and roll less its learned offset from the mocap, ``psi``: the heading
from the flight line, ``d_x``: the along-line disturbance the observer has learned, ``offboard.assist``; with
``phi = psi = d_x = 0`` it is the paper's ``m xdd = -u1 sin theta``, ``m zdd = u1 cos theta - m g``.) A prediction
at constant velocity would not do: the law's feedback would act on a state that never answers its commands, and
it would keep pushing until the dropout ends. Driven by the command, the law's loop closes around the model and the
vehicle follows the same commands, so the prediction error is only the model's: a lift error of ``e`` gives ``e g
t^2 / 2`` (1 % -> 0.11 m at 1.5 s; the hover-thrust estimate keeps ``e`` well under 1 %), an attitude offset of
``a`` rad ``a g t^2 / 2`` along the line (tests/offboard/test_coast.py measures it against the model's truth).
That is why the window is short, ``[failsafe] mocap_coast_s`` = 1.5 s by default, against the 5-7 s of an IMU:
the autopilots' 1 s before they even call it dead reckoning, plus the Monte Carlo's 1 s dropout with room for a
sample period and the latency.

``Coast`` is the loop's side: whether this tick may coast (MISSION or LAND, above ``AIRBORNE_M`` over the ground,
the attitude from MAVLink, a window configured), whether it does (no tracked pose for longer than
``mocap_timeout_s`` but not longer than ``mocap_coast_s``), and the events when a coast starts and ends. Where a
coast may happen the estimate is dead-reckoned as soon as the newest tracked pose is overdue (``OVERDUE_S``), to the
time the mocap would have captured the pose it would now hand over (the newest capture time plus the pose's age),
so the estimate moves on from the last pose without a jump and keeps the mocap's usual delay. No coast
before the first tracked pose, on the ground or before the take-off is complete: there the ``mocap_stale`` failsafe
acts as before, and after the window it does too (``offboard.failsafe``). While coasting, the command pipeline's
learners that need the mocap (hover thrust, disturbance, attitude alignment) hold their values.
"""

from __future__ import annotations

import math

from offboard.crash_check import AIRBORNE_M
from offboard.estimator import PlanarEstimate, PlanarEstimator
from offboard.failsafe import FailsafeConfig
from offboard.flight_state import FlightState

COAST_STATES = frozenset({FlightState.MISSION, FlightState.LAND})
"""Where a coast may happen: after the take-off (the law at its start point, airborne)."""
OVERDUE_S = 0.05
"""A tracked pose this old [s] is overdue: from then on (where a coast may happen) the estimate is dead-reckoned,
not held at the last pose. Above the largest gap between poses of a healthy stream (33 ms at 30 Hz, plus jitter),
so flights that never lose a pose are unchanged, and far below the 0.2 s at which the coast itself begins: the
prediction is in place, without a jump, when the ``mocap_stale`` timeout would have landed the vehicle."""


def thrust_acceleration(specific_force: float, roll: float, pitch: float, yaw_rel: float, g: float,
                        d_x: float = 0.0) -> tuple[float, float, float]:
    """Planar acceleration (x along the line, y_lat to its right, z up) [m/s^2] of the module docstring's model:
    collective thrust per unit mass ``specific_force`` [m/s^2] along the body's -z axis at ZYX Euler ``roll``,
    ``pitch`` [rad] and heading ``yaw_rel`` [rad] from the flight line, gravity ``g``, plus ``d_x`` along the line."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw_rel), math.sin(yaw_rel)
    f = specific_force
    return (-f * (cy * sp * cr + sy * sr) + d_x, -f * (sy * sp * cr - cy * sr), f * cp * cr - g)


class Coast:
    """The loop's coast bookkeeping (module docstring). Per tick: ``begin`` before the estimate (returns whether
    this tick coasts), ``end`` after it (events, and whether the next tick may coast)."""

    def __init__(self, failsafe: FailsafeConfig, *, attitude_source: str = "mavlink") -> None:
        self.window_s = failsafe.mocap_coast_s
        self.timeout_s = failsafe.mocap_timeout_s
        self.enabled = self.window_s > 0 and attitude_source == "mavlink"
        self.allowed = False
        """This tick may coast: the loop drives the estimator (``PlanarEstimator.drive``) and the failsafe holds
        ``mocap_stale`` within the window."""
        self.coasting = False
        self.predicting = False
        """The estimate is a prediction this tick (a pose overdue, ``OVERDUE_S``): the learners hold."""
        self.now_capture_s = 0.0
        self.count = 0
        self._airborne = False
        self._age: float | None = None
        self._t_start = 0.0

    def estimate(self, t: float, state: FlightState, t_mocap: float | None, now_capture_s: float,
                 estimator: PlanarEstimator, ground_z: float, event) -> PlanarEstimate | None:
        """This tick's estimate (``None`` until the estimator is ready): ``begin``, the estimate, ``end``."""
        self.begin(t, state, t_mocap, now_capture_s)
        est = None
        if estimator.ready:
            if self.predicting:
                est = estimator.estimate(estimator.t_tracked_s + self._age, coast=True)
            else:
                est = estimator.estimate(now_capture_s)
        self.end(t, est, ground_z, estimator, event)
        return est

    def begin(self, t: float, state: FlightState, t_mocap: float | None, now_capture_s: float) -> bool:
        """``t_mocap``: loop-clock time of the newest tracked pose (None: none yet)."""
        self.now_capture_s = now_capture_s
        self.allowed = self.enabled and self._airborne and state in COAST_STATES
        self._age = None if t_mocap is None else t - t_mocap
        live = self.allowed and self._age is not None and self._age <= self.window_s
        self.predicting = live and self._age > OVERDUE_S
        self.coasting = live and self._age > self.timeout_s
        return self.coasting

    def end(self, t: float, est: PlanarEstimate | None, ground_z: float, estimator: PlanarEstimator,
            event) -> None:
        """After the estimate: the start / end events (``event(t, dict)``) and the height for the next tick."""
        if self.coasting and not self._active:
            self._active, self._t_start = True, t
            self.count += 1
            event(t, {"type": "coast", "phase": "start", "mocap_age_s": self._age,
                      **({} if est is None else {"x": est.state.x, "z": est.state.z})})
        elif self._active and not self.coasting:
            self._active = False
            ev = {"type": "coast", "phase": "end", "duration_s": t - self._t_start, "mocap_age_s": self._age}
            if self._age is not None and self._age <= self.timeout_s:
                ev["reason"] = "tracking back"
                c = estimator.dead_reckoning_correction
                if c is not None:
                    ev["correction_m"] = list(c)
            elif self._age is not None and self._age > self.window_s:
                ev["reason"] = f"no tracked pose for {self._age:.3f} s (> mocap_coast_s = {self.window_s} s)"
            else:
                ev["reason"] = "coasting not allowed here (state or height)"
            event(t, ev)
        self._airborne = est is not None and est.state.z - ground_z > AIRBORNE_M

    _active = False
