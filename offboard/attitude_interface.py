"""Law command -> pitch reference: the one named, tested conversion of a torque command to an attitude setpoint.

Why it exists: PX4 and ArduPilot accept attitude, body-rate and thrust setpoints, never a torque. The classical laws
(LB, NLB, NS) output a pitch torque ``u2`` [N m] for the model ``J thetadd = u2``. ``TorqueToAttitude`` turns that
torque into the pitch motion it asks for, by integrating the commanded angular acceleration (semi-implicit Euler)::

    thetadot_ref += (u2 / J) dt
    theta_ref    += thetadot_ref dt

and the loop sends ``theta_ref`` as the attitude setpoint (``thetadot_ref`` is the matching rate, for a body-rate
setpoint or the log). The autopilot's inner attitude loop tracks ``theta_ref``; the law's intent therefore reaches
the plant *through that loop*. With an ideal (infinitely fast) attitude loop the measured pitch equals the
integrated one and the closed loop is the paper's; a real loop has a bandwidth of a few Hz, so the measured pitch
lags the reference and the differences to the ideal law (slightly less damping, more overshoot for aggressive
gains) come from that loop's bandwidth, not from this integration. The law still closes its own loop on the
*measured* theta and thetadot, so tracking errors of the inner loop are fed back, not accumulated.

Re-seeding: on engage (entering TAKEOFF, or switching law) ``reset(theta, thetadot)`` starts the integration from
the measured attitude, so the first setpoint is where the vehicle is (no step).

Anti-windup at the tilt limit: ``theta_ref`` is clamped to ``+-tilt_max`` and the rate component that pushes
further outward is zeroed, so the reference does not keep "charging" while clamped and leaves the limit as soon as
the law asks to come back. Optional rate limit: ``|thetadot_ref| <= rate_max``.

The HSC already produces a desired attitude ``(theta_d, thetadot_d)``: ``step`` passes it through with the same
tilt limit (and keeps the integrator seeded on it, so a switch to a torque law is bumpless).

Pure: ``dt`` is an argument. A non-finite input raises ``ValueError``: check ``Command.is_finite()`` first (the
NaN-command failsafe does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controllers.types import Command
from interfaces.records import one_call_init


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class PitchReference:
    """Output: ``theta_ref`` [rad] and ``thetadot_ref`` [rad/s]; ``limited`` when the tilt or rate limit acted."""

    theta_ref: float
    thetadot_ref: float
    limited: bool = False


def limit_tilt(theta: float, thetadot: float, tilt_max: float) -> tuple[float, float, bool]:
    """Clamp ``theta`` to ``+-tilt_max``; at the limit zero the outward part of ``thetadot``. Returns the clamped
    pair and whether the clamp acted."""
    if theta > tilt_max:
        return tilt_max, min(thetadot, 0.0), True
    if theta < -tilt_max:
        return -tilt_max, max(thetadot, 0.0), True
    return theta, thetadot, False


class TorqueToAttitude:
    """Integrates ``u2 / J`` into ``(theta_ref, thetadot_ref)``; see the module docstring.

    ``J`` [kg m^2]: the inertia the law was designed with (its params' ``J``). ``tilt_max`` [rad] in (0, pi/2).
    ``rate_max`` [rad/s] or ``None`` (no rate limit).
    """

    def __init__(self, J: float, tilt_max: float, rate_max: float | None = None) -> None:
        if not (math.isfinite(J) and J > 0):
            raise ValueError(f"J must be finite and > 0, got {J!r}")
        if not (math.isfinite(tilt_max) and 0 < tilt_max < math.pi / 2):
            raise ValueError(f"tilt_max must be in (0, pi/2) rad, got {tilt_max!r}")
        if rate_max is not None and not (math.isfinite(rate_max) and rate_max > 0):
            raise ValueError(f"rate_max must be None or finite and > 0, got {rate_max!r}")
        self.J = float(J)
        self.tilt_max = float(tilt_max)
        self.rate_max = None if rate_max is None else float(rate_max)
        self.theta_ref = 0.0
        self.thetadot_ref = 0.0
        self.engaged = False
        self.limit_events = 0
        """Steps in which the tilt or rate limit acted."""

    def reset(self, theta: float, thetadot: float) -> None:
        """Re-seed from the measured attitude (on engage). The seed is tilt- and rate-limited too."""
        if not (math.isfinite(theta) and math.isfinite(thetadot)):
            raise ValueError(f"reset needs a finite attitude, got theta={theta!r}, thetadot={thetadot!r}")
        rate = self._rate_limited(float(thetadot))[0]
        self.theta_ref, self.thetadot_ref, _ = limit_tilt(float(theta), rate, self.tilt_max)
        self.engaged = True

    def _rate_limited(self, rate: float) -> tuple[float, bool]:
        if self.rate_max is not None and abs(rate) > self.rate_max:
            return math.copysign(self.rate_max, rate), True
        return rate, False

    def integrate(self, u2: float, dt: float) -> PitchReference:
        """One step with torque ``u2`` [N m] over ``dt`` [s] (``dt <= 0``: no change)."""
        if not (math.isfinite(u2) and math.isfinite(dt)):
            raise ValueError(f"u2 and dt must be finite, got u2={u2!r}, dt={dt!r}")
        if not self.engaged:
            raise RuntimeError("TorqueToAttitude.integrate before reset(theta, thetadot): seed it on engage")
        if dt <= 0.0:
            return PitchReference(self.theta_ref, self.thetadot_ref, False)
        rate, rate_limited = self._rate_limited(self.thetadot_ref + u2 / self.J * dt)
        # Anti-windup: sitting at the limit, the outward rate is dropped before it can move theta_ref.
        at_limit = False
        if (self.theta_ref >= self.tilt_max and rate > 0.0) or (self.theta_ref <= -self.tilt_max and rate < 0.0):
            rate, at_limit = 0.0, True
        theta, rate, tilt_limited = limit_tilt(self.theta_ref + rate * dt, rate, self.tilt_max)
        tilt_limited = tilt_limited or at_limit
        self.theta_ref, self.thetadot_ref = theta, rate
        limited = rate_limited or tilt_limited
        if limited:
            self.limit_events += 1
        return PitchReference(theta, rate, limited)

    def passthrough(self, theta_d: float, thetadot_d: float) -> PitchReference:
        """An attitude law's own ``(theta_d, thetadot_d)``, tilt-limited; keeps the integrator seeded on it."""
        if not (math.isfinite(theta_d) and math.isfinite(thetadot_d)):
            raise ValueError(f"theta_d and thetadot_d must be finite, got {theta_d!r}, {thetadot_d!r}")
        theta, rate, limited = limit_tilt(float(theta_d), float(thetadot_d), self.tilt_max)
        self.theta_ref, self.thetadot_ref, self.engaged = theta, rate, True
        if limited:
            self.limit_events += 1
        return PitchReference(theta, rate, limited)

    def step(self, command: Command, dt: float) -> PitchReference:
        """The conversion for any law: pass through ``theta_d`` when the command has one (HSC), else integrate."""
        if command.theta_d is not None:
            thetadot_d = 0.0 if command.thetadot_d is None else command.thetadot_d
            return self.passthrough(command.theta_d, thetadot_d)
        return self.integrate(command.u2, dt)
