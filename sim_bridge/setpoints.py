"""SET_ATTITUDE_TARGET as the vehicle reads it: validation and the planar part of the setpoint.

Accepted (``type_mask`` bits: 0-2 ignore roll/pitch/yaw body rate, 5 THRUST_BODY_SET, 6 THROTTLE_IGNORE,
7 ATTITUDE_IGNORE):

- attitude + thrust: bit 7 clear (DESIGN.md sends 7). Body rates are ignored whatever bits 0-2 say;
- body rates + thrust: bit 7 set and bits 0-2 clear (DESIGN.md sends 128).

Refused, each with a counted reason: ``throttle_ignore`` (bit 6: a setpoint without thrust is not accepted),
``thrust_body`` (bit 5, not emulated), ``type_mask`` (attitude ignored but some rate ignored too: ill-defined, as
ArduPilot refuses it), ``nonfinite`` (NaN/inf anywhere used), ``quaternion`` (attitude given and
``| |q| - 1 | > 1e-3``, ArduPilot's ``is_unit_length`` tolerance).

``flavour="ardupilot"`` reads the type_mask as ``GCS_MAVLINK_Copter::handle_message_set_attitude_target``
(ArduCopter/GCS_MAVLink_Copter.cpp) does: the rates count only when all three are given (bits 0-2 clear) or all
ignored (all set); any other combination is ``type_mask`` (ill-defined, ``mode_guided.init``), with or without an
attitude. Attitude + all rates: the attitude with the pitch rate as feed-forward (``rate_ff``, ``input_quaternion``);
attitude ignored + all rates ignored: zero rates (the zero quaternion sends ``set_angle`` to
``input_rate_bf_roll_pitch_yaw_rads(0, 0, 0)``); bit 5 is not looked at (ArduPilot reads ``thrust`` only).

The quaternion (w, x, y, z) rotates body FRD into NED. Its ZYX Euler pitch is the PVTOL's ``theta`` setpoint; roll
and yaw are kept in the record (reported in ATTITUDE_TARGET) but do not move the plant, which has no roll or yaw.
With rates, ``body_pitch_rate`` (FRD y) is the pitch-rate setpoint; roll and yaw rates are recorded likewise.
Thrust outside [0, 1] is clipped and the clip counted (PX4 and ArduPilot clip it too).
"""

from __future__ import annotations

import math

__all__ = ["OffboardSetpoint", "decode_attitude_target", "REJECT_REASONS", "QUATERNION_TOLERANCE"]

ATTITUDE_IGNORE = 128
THROTTLE_IGNORE = 64
THRUST_BODY_SET = 32
RATES_BITS = 7

QUATERNION_TOLERANCE = 1e-3
REJECT_REASONS = ("throttle_ignore", "thrust_body", "type_mask", "nonfinite", "quaternion")


class OffboardSetpoint:
    """One accepted SET_ATTITUDE_TARGET (treat as immutable; a plain slotted class: one is built per message)."""

    __slots__ = (
        "kind",
        "theta_sp",
        "pitch_rate_sp",
        "thrust",
        "thrust_clipped",
        "type_mask",
        "q",
        "rates",
        "roll_sp",
        "yaw_sp",
        "time_boot_ms",
        "rate_ff",
    )

    def __init__(
        self, kind, theta_sp, pitch_rate_sp, thrust, thrust_clipped, type_mask, q, rates, roll_sp, yaw_sp, time_boot_ms,
        rate_ff=0.0,
    ) -> None:
        self.kind = kind
        """"attitude" or "rates"."""
        self.theta_sp = theta_sp
        """Pitch setpoint [rad] (attitude kind; 0 for rates)."""
        self.pitch_rate_sp = pitch_rate_sp
        """Pitch rate setpoint [rad/s] (rates kind; 0 for attitude)."""
        self.thrust = thrust
        """Normalized collective thrust, clipped to [0, 1]."""
        self.thrust_clipped = thrust_clipped
        self.type_mask = type_mask
        self.q = q
        """As received, normalised (attitude kind) or identity (rates kind): echoed in ATTITUDE_TARGET."""
        self.rates = rates
        """Body rates as received (rates kind) or zeros."""
        self.roll_sp = roll_sp
        self.yaw_sp = yaw_sp
        self.time_boot_ms = time_boot_ms
        self.rate_ff = rate_ff
        """Pitch-rate feed-forward [rad/s] of an attitude setpoint (ArduPilot: attitude + all body rates)."""

    def __repr__(self) -> str:
        return (
            f"OffboardSetpoint({self.kind}, theta_sp={self.theta_sp:.4f}, rate_sp={self.pitch_rate_sp:.4f}, "
            f"thrust={self.thrust:.3f}, type_mask={self.type_mask})"
        )


def decode_attitude_target(
    time_boot_ms: int,
    type_mask: int,
    q,
    body_roll_rate: float,
    body_pitch_rate: float,
    body_yaw_rate: float,
    thrust: float,
    flavour: str = "px4",
) -> OffboardSetpoint | str:
    """The setpoint, or the reject reason (one of ``REJECT_REASONS``)."""
    ardupilot = flavour == "ardupilot"
    if type_mask & THROTTLE_IGNORE:
        return "throttle_ignore"
    if type_mask & THRUST_BODY_SET and not ardupilot:
        return "thrust_body"
    if not math.isfinite(thrust):
        return "nonfinite"
    clipped = False
    if thrust < 0.0:
        thrust, clipped = 0.0, True
    elif thrust > 1.0:
        thrust, clipped = 1.0, True
    rate_bits = type_mask & RATES_BITS
    if ardupilot and rate_bits not in (0, RATES_BITS):
        return "type_mask"
    if type_mask & ATTITUDE_IGNORE:
        if rate_bits and not (ardupilot and rate_bits == RATES_BITS):
            return "type_mask"
        p, r, y = (float(body_roll_rate), float(body_pitch_rate), float(body_yaw_rate))
        if rate_bits:  # ArduPilot, all rates ignored: the zero quaternion path, rates (0, 0, 0)
            p = r = y = 0.0
        if not (math.isfinite(p) and math.isfinite(r) and math.isfinite(y)):
            return "nonfinite"
        return OffboardSetpoint(
            "rates", 0.0, r, thrust, clipped, type_mask, (1.0, 0.0, 0.0, 0.0), (p, r, y), 0.0, 0.0, time_boot_ms
        )
    w, x, yq, z = q
    w, x, yq, z = float(w), float(x), float(yq), float(z)  # (not a generator: one setpoint per loop tick)
    n2 = w * w + x * x + yq * yq + z * z
    if not math.isfinite(n2):
        return "nonfinite"
    if abs(math.sqrt(n2) - 1.0) > QUATERNION_TOLERANCE:
        return "quaternion"
    rates = (0.0, 0.0, 0.0)
    if ardupilot and rate_bits == 0:
        rates = (float(body_roll_rate), float(body_pitch_rate), float(body_yaw_rate))
        if not all(math.isfinite(v) for v in rates):
            return "nonfinite"
    n = math.sqrt(n2)
    w, x, yq, z = w / n, x / n, yq / n, z / n
    s = 2.0 * (w * yq - z * x)
    pitch = math.asin(-1.0 if s < -1.0 else (1.0 if s > 1.0 else s))
    roll = math.atan2(2.0 * (w * x + yq * z), 1.0 - 2.0 * (x * x + yq * yq))
    yaw = math.atan2(2.0 * (w * z + x * yq), 1.0 - 2.0 * (yq * yq + z * z))
    return OffboardSetpoint(
        "attitude", pitch, 0.0, thrust, clipped, type_mask, (w, x, yq, z), rates, roll, yaw, time_boot_ms, rates[1]
    )
