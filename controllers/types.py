"""Shared types of the control laws: planar state, reference, command, and the law protocol.

Coordinates are the paper's planar ones (DESIGN.md): ``x`` along the flight line [m], ``z`` altitude (= -Down) [m],
``theta`` pitch [rad] (FRD, nose-up positive). With them the model of Eqs. 5-7 holds as printed:
``m xdd = -u1 sin(theta)``, ``m zdd = u1 cos(theta) - m g``, ``J thetadd = u2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

G = 9.81
"""Gravitational acceleration [m/s^2] used by the paper's scenario."""


@dataclass(frozen=True, slots=True)
class PlanarState:
    """PVTOL state ``(x, xdot, z, zdot, theta, thetadot)`` in SI units."""

    x: float
    xdot: float
    z: float
    zdot: float
    theta: float
    thetadot: float

    def as_tuple(self) -> tuple[float, float, float, float, float, float]:
        return (self.x, self.xdot, self.z, self.zdot, self.theta, self.thetadot)

    @classmethod
    def from_sequence(cls, values) -> PlanarState:
        x, xdot, z, zdot, theta, thetadot = (float(v) for v in values)
        return cls(x, xdot, z, zdot, theta, thetadot)

    def is_finite(self) -> bool:
        return all(map(math.isfinite, self.as_tuple()))


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired trajectory at one instant.

    ``x_d`` with derivatives up to the 4th (the nonlinear backstepping law needs them), ``z_d`` up to the 3rd
    (the HSC's thetadot_d needs zd'''). Set-points leave all derivatives at zero.
    """

    x_d: float
    z_d: float
    xdot_d: float = 0.0
    xddot_d: float = 0.0
    x3dot_d: float = 0.0
    x4dot_d: float = 0.0
    zdot_d: float = 0.0
    zddot_d: float = 0.0
    z3dot_d: float = 0.0

    @classmethod
    def setpoint(cls, x_d: float, z_d: float) -> Reference:
        return cls(x_d=float(x_d), z_d=float(z_d))


@dataclass(frozen=True, slots=True)
class Command:
    """Output of a law: collective thrust ``u1`` [N], pitch torque ``u2`` [N m].

    Laws that impose an attitude (the HSC) also give ``theta_d`` [rad] and ``thetadot_d`` [rad/s]; the torque laws
    (LB, NLB, NS) leave them ``None``.
    """

    u1: float
    u2: float
    theta_d: float | None = None
    thetadot_d: float | None = None

    def is_finite(self) -> bool:
        values = [self.u1, self.u2]
        values += [v for v in (self.theta_d, self.thetadot_d) if v is not None]
        return all(map(math.isfinite, values))


@runtime_checkable
class ControlLaw(Protocol):
    """A control law: pure ``(t, state, reference, params) -> Command``.

    ``t`` is the mission time [s] given by the caller (the loop owns time); laws never read a clock.
    """

    name: str
    presets: tuple[str, ...]

    def preset(self, name: str):
        """The frozen parameter dataclass of the named preset (``"sim"``, ``"exp"``, ...)."""
        ...

    def compute(self, t: float, state: PlanarState, ref: Reference, params) -> Command: ...
