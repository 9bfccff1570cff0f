"""The one setpoint type between the offboard loop and the vehicle link: ``AttitudeSetpoint``.

It mirrors MAVLink ``SET_ATTITUDE_TARGET`` (DESIGN.md "MAVLink"): a quaternion ``q_frd_ned`` (w, x, y, z) rotating
body FRD into NED, a normalized collective thrust in [0, 1], body rates (p, q, r) [rad/s] in FRD, and the
``type_mask`` that says which of them the autopilot must ignore. Only three masks are produced:

- ``TYPE_MASK_ATTITUDE_THRUST`` = 7 (bits 0-2: ignore roll, pitch and yaw body rate): fly the attitude, thrust;
- ``TYPE_MASK_RATES_THRUST`` = 128 (bit 7: ignore attitude): fly the body rates, thrust;
- ``TYPE_MASK_ATTITUDE_RATES_THRUST`` = 0 (nothing ignored): fly the attitude with the body rates as angular-velocity
  feed-forward, thrust. ArduCopter's GUIDED does exactly that (``GCS_MAVLINK_Copter::
  handle_message_set_attitude_target`` -> ``ModeGuided::angle_control_run`` -> ``input_quaternion(q, ang_vel)``);
  PX4 would publish an attitude and a rate setpoint side by side, so the loop never sends it to PX4.

``THROTTLE_IGNORE`` (bit 6) is never set: an attitude setpoint without thrust would leave the altitude to whatever
the autopilot last had. Only the MAVLink link encodes this type, and the simulated vehicle decodes it from the same
wire message (STYLE.md point 3). Construction validates everything (finite values, unit quaternion, thrust range,
mask consistency) and raises ``ValueError`` naming the field, so an invalid setpoint never reaches the wire.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.frames import quat_from_euler, quat_normalize
from interfaces.records import from_fields, one_call_init

TYPE_MASK_BODY_ROLL_RATE_IGNORE = 1
TYPE_MASK_BODY_PITCH_RATE_IGNORE = 2
TYPE_MASK_BODY_YAW_RATE_IGNORE = 4
TYPE_MASK_THROTTLE_IGNORE = 64
TYPE_MASK_ATTITUDE_IGNORE = 128

TYPE_MASK_ATTITUDE_THRUST = (
    TYPE_MASK_BODY_ROLL_RATE_IGNORE | TYPE_MASK_BODY_PITCH_RATE_IGNORE | TYPE_MASK_BODY_YAW_RATE_IGNORE
)  # 7
TYPE_MASK_RATES_THRUST = TYPE_MASK_ATTITUDE_IGNORE  # 128
TYPE_MASK_ATTITUDE_RATES_THRUST = 0
VALID_TYPE_MASKS = (TYPE_MASK_ATTITUDE_THRUST, TYPE_MASK_RATES_THRUST, TYPE_MASK_ATTITUDE_RATES_THRUST)

UNIT_QUATERNION_TOLERANCE = 1e-6
"""Allowed | |q| - 1 |. The constructors normalise; the tolerance only admits round-off."""

IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)

Quat = tuple[float, float, float, float]
Rates = tuple[float, float, float]


def _finite_tuple(name: str, values, n: int) -> tuple[float, ...]:
    try:
        out = tuple(map(float, values))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of {n} numbers, got {values!r}") from None
    if len(out) != n:
        raise ValueError(f"{name} must have {n} components, got {len(out)}")
    if not all(map(math.isfinite, out)):
        raise ValueError(f"{name} must be finite, got {out!r}")
    return out


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class AttitudeSetpoint:
    """One SET_ATTITUDE_TARGET worth of setpoint; see the module docstring.

    ``q_frd_ned``: (w, x, y, z), unit, body FRD -> NED. ``thrust``: normalized collective thrust in [0, 1].
    ``body_rates_frd``: (p, q, r) [rad/s], required with mask 128 and ``None`` with mask 7 (the autopilot ignores
    them then, so carrying values would only mislead the log). ``type_mask``: 7 or 128.
    """

    q_frd_ned: Quat
    thrust: float
    body_rates_frd: Rates | None
    type_mask: int

    def __post_init__(self) -> None:
        q = _finite_tuple("q_frd_ned", self.q_frd_ned, 4)
        w, x, y, z = q
        norm = math.sqrt(w * w + x * x + y * y + z * z)  # the sum() of the squares, in the same order
        if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
            raise ValueError(f"q_frd_ned must be a unit quaternion, got |q| = {norm!r}")
        object.__setattr__(self, "q_frd_ned", q)
        if isinstance(self.thrust, bool):
            raise ValueError(f"thrust must be a number, got {self.thrust!r}")
        thrust = float(self.thrust)
        if not math.isfinite(thrust) or not 0.0 <= thrust <= 1.0:
            raise ValueError(f"thrust must be finite and in [0, 1], got {thrust!r}")
        object.__setattr__(self, "thrust", thrust)
        if isinstance(self.type_mask, bool) or not isinstance(self.type_mask, int):
            raise ValueError(f"type_mask must be an int, got {self.type_mask!r}")
        if self.type_mask & TYPE_MASK_THROTTLE_IGNORE:
            raise ValueError("type_mask must never set THROTTLE_IGNORE (64)")
        if self.type_mask not in VALID_TYPE_MASKS:
            raise ValueError(
                f"type_mask must be 7 (attitude + thrust), 128 (body rates + thrust) or 0 (attitude + body rates + "
                f"thrust), got {self.type_mask}"
            )
        if self.type_mask in (TYPE_MASK_RATES_THRUST, TYPE_MASK_ATTITUDE_RATES_THRUST):
            if self.body_rates_frd is None:
                raise ValueError(f"body_rates_frd is required with type_mask {self.type_mask}")
            object.__setattr__(self, "body_rates_frd", _finite_tuple("body_rates_frd", self.body_rates_frd, 3))
        elif self.body_rates_frd is not None:
            raise ValueError("body_rates_frd must be None with type_mask 7 (the autopilot ignores body rates)")

    @classmethod
    def attitude_thrust(cls, q_frd_ned: Quat, thrust: float) -> AttitudeSetpoint:
        """Attitude + thrust (type_mask 7). ``q_frd_ned`` is normalised first (it must be finite and non-zero)."""
        return cls(_normalized(q_frd_ned), thrust, None, TYPE_MASK_ATTITUDE_THRUST)

    @classmethod
    def from_euler(cls, roll: float, pitch: float, yaw: float, thrust: float) -> AttitudeSetpoint:
        """Attitude + thrust from ZYX Euler angles [rad] (``interfaces.frames.quat_from_euler``)."""
        for name, v in (("roll", roll), ("pitch", pitch), ("yaw", yaw)):
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")
        return cls.attitude_thrust(quat_from_euler(roll, pitch, yaw), thrust)

    @classmethod
    def body_rates_thrust(
        cls, body_rates_frd: Rates, thrust: float, q_frd_ned: Quat = IDENTITY_Q
    ) -> AttitudeSetpoint:
        """Body rates + thrust (type_mask 128). The quaternion is ignored by the autopilot; it is sent as given
        (identity by default) because the wire message always carries one."""
        return cls(_normalized(q_frd_ned), thrust, tuple(body_rates_frd), TYPE_MASK_RATES_THRUST)

    @classmethod
    def attitude_rates_thrust(cls, q_frd_ned: Quat, body_rates_frd: Rates, thrust: float) -> AttitudeSetpoint:
        """Attitude + body-rate feed-forward + thrust (type_mask 0; ArduPilot only, module docstring)."""
        return cls(_normalized(q_frd_ned), thrust, tuple(body_rates_frd), TYPE_MASK_ATTITUDE_RATES_THRUST)

    @classmethod
    def idle(cls, yaw: float = 0.0) -> AttitudeSetpoint:
        """Level attitude at heading ``yaw``, thrust 0: what is streamed before arming and on the ground."""
        return cls.from_euler(0.0, 0.0, yaw, 0.0)

    @classmethod
    def built_attitude_thrust(cls, q_frd_ned: Quat, thrust: float) -> AttitudeSetpoint:
        """``attitude_thrust`` for values the command pipeline computed (a 4-tuple of floats, a float thrust): the
        same setpoint, or the same ``ValueError``, without the checks such values pass by construction (see
        ``_built``). Input from outside the loop goes through the validating constructors."""
        return cls._built(q_frd_ned, thrust, None, TYPE_MASK_ATTITUDE_THRUST)

    @classmethod
    def built_body_rates_thrust(cls, body_rates_frd: Rates, thrust: float, q_frd_ned: Quat) -> AttitudeSetpoint:
        """``body_rates_thrust`` for values the command pipeline computed (``built_attitude_thrust``)."""
        return cls._built(q_frd_ned, thrust, body_rates_frd, TYPE_MASK_RATES_THRUST)

    @classmethod
    def built_attitude_rates_thrust(cls, q_frd_ned: Quat, body_rates_frd: Rates, thrust: float) -> AttitudeSetpoint:
        """``attitude_rates_thrust`` for values the command pipeline computed (``built_attitude_thrust``)."""
        return cls._built(q_frd_ned, thrust, body_rates_frd, TYPE_MASK_ATTITUDE_RATES_THRUST)

    @classmethod
    def _built(cls, q: Quat, thrust: float, rates: Rates | None, mask: int) -> AttitudeSetpoint:
        """The pipeline's setpoint every tick. The validating path converts and checks every value twice (once to
        normalise, once in ``__post_init__``): ~50 us a tick on the loaded 2-core VM, a tenth of a tick's compute.
        Here the values are stored as they are when a few cheap tests prove that the validating path would store
        exactly them (a tuple of four Python floats, finite and not all zero, whose normalised norm is within
        tolerance; a float thrust in range; rates: None with mask 7, else a tuple of three finite floats); anything
        else takes that path, so the result (or the error) is always the same."""
        no_rates = mask == TYPE_MASK_ATTITUDE_THRUST
        if (type(q) is tuple and len(q) == 4 and type(thrust) is float and 0.0 <= thrust <= 1.0
                and (rates is None if no_rates else type(rates) is tuple and len(rates) == 3
                     and _finite_floats(rates))):
            w, x, y, z = q
            if type(w) is float and type(x) is float and type(y) is float and type(z) is float:
                n2 = sum((w * w, x * x, y * y, z * z))  # quat_normalize's sum of squares, the same way: same bits
                if 0.0 < n2 < math.inf:  # else zero, NaN or inf: the validating path's error
                    n = math.sqrt(n2)
                    qn = (w / n, x / n, y / n, z / n)  # = quat_normalize(q)
                    w, x, y, z = qn
                    if abs(math.sqrt(w * w + x * x + y * y + z * z) - 1.0) <= UNIT_QUATERNION_TOLERANCE:
                        return from_fields(cls, {"q_frd_ned": qn, "thrust": thrust, "body_rates_frd": rates,
                                                 "type_mask": mask})
        return cls(_normalized(q), thrust, None if no_rates else tuple(rates), mask)

    @property
    def ignores_attitude(self) -> bool:
        return bool(self.type_mask & TYPE_MASK_ATTITUDE_IGNORE)

    @property
    def ignores_body_rates(self) -> bool:
        return self.type_mask == TYPE_MASK_ATTITUDE_THRUST

    def as_dict(self) -> dict:
        """JSON-ready form for the flight log."""
        return {
            "q_frd_ned": list(self.q_frd_ned),
            "thrust": self.thrust,
            "body_rates_frd": None if self.body_rates_frd is None else list(self.body_rates_frd),
            "type_mask": self.type_mask,
        }


def _finite_floats(values) -> bool:
    """All Python floats and finite (what ``_finite_tuple`` keeps as they are)."""
    return all(type(v) is float and math.isfinite(v) for v in values)


def _normalized(q: Quat) -> Quat:
    q = _finite_tuple("q_frd_ned", q, 4)
    return quat_normalize(q)  # raises ValueError for the zero quaternion
