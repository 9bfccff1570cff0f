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


# Faster __init__s for the three records above, built every loop tick (the estimate's state, the mission's reference,
# the law's command). The __init__ a frozen dataclass writes stores each field with object.__setattr__, which looks
# the slot up by name on every call; these call the slots' own setters (what that lookup finds) directly: the same
# instance, ~2x cheaper (~7 -> ~4 us for a PlanarState on the loaded 2-core VM). Same signatures and defaults
# (tests/controllers/test_controllers_types.py checks them against the dataclass's own).
def _slot_setters(cls) -> tuple:
    return tuple(cls.__dict__[name].__set__ for name in cls.__slots__)


_PS = _slot_setters(PlanarState)
_REF = _slot_setters(Reference)
_CMD = _slot_setters(Command)


def _planar_state_init(self, x: float, xdot: float, z: float, zdot: float, theta: float, thetadot: float) -> None:
    _PS[0](self, x)
    _PS[1](self, xdot)
    _PS[2](self, z)
    _PS[3](self, zdot)
    _PS[4](self, theta)
    _PS[5](self, thetadot)


def _reference_init(self, x_d: float, z_d: float, xdot_d: float = 0.0, xddot_d: float = 0.0, x3dot_d: float = 0.0,
                    x4dot_d: float = 0.0, zdot_d: float = 0.0, zddot_d: float = 0.0, z3dot_d: float = 0.0) -> None:
    _REF[0](self, x_d)
    _REF[1](self, z_d)
    _REF[2](self, xdot_d)
    _REF[3](self, xddot_d)
    _REF[4](self, x3dot_d)
    _REF[5](self, x4dot_d)
    _REF[6](self, zdot_d)
    _REF[7](self, zddot_d)
    _REF[8](self, z3dot_d)


def _command_init(self, u1: float, u2: float, theta_d: float | None = None, thetadot_d: float | None = None) -> None:
    _CMD[0](self, u1)
    _CMD[1](self, u2)
    _CMD[2](self, theta_d)
    _CMD[3](self, thetadot_d)


for _cls, _init in ((PlanarState, _planar_state_init), (Reference, _reference_init), (Command, _command_init)):
    _init.__qualname__ = f"{_cls.__qualname__}.__init__"
    _cls.__init__ = _init
del _cls, _init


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
