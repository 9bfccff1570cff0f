"""From the normalized thrust the autopilot is asked for to the force the motors make: each autopilot's thrust
linearisation (its parameters) and the motors' true curve (the airframe's).

Autopilot side (``actuator_from_thrust``), thrust in [0, 1] -> actuator (motor command) in [0, 1]:

- ArduPilot, ``Thrust_Linearization::thrust_to_actuator`` and ``apply_thrust_curve_and_volt_scaling``
  (``libraries/AP_Motors/AP_Motors_Thrust_Linearization.cpp``, called from ``AP_MotorsMulticopter``'s output)::

      ratio    = ((e - 1) + sqrt((1 - e)^2 + 4 e thrust)) / (2 e)      (e = MOT_THST_EXPO, clipped to [-1, 1];
                                                                       e = 0: ratio = thrust)
      actuator = MOT_SPIN_MIN + (MOT_SPIN_MAX - MOT_SPIN_MIN) ratio

  with ``lift_max`` = 1 and no battery-voltage scaling (``MOT_BAT_VOLT_MAX`` = 0, the firmware default; the SITL
  quad's copter.parm sets 12.8 V, part of why its true hover differs from MOT_THST_HOVER) and no air-density gain.
- PX4, ``FunctionMotors::updateValues`` (``src/lib/mixer_module/functions/FunctionMotors.hpp``): with
  ``THR_MDL_FAC`` = f > 0, ``u = -b / (2 f) + sqrt(b^2 / (4 f^2) + thrust / f)``, b = 1 - f; f = 0 (the default):
  ``u = thrust``.

Motor side (``MotorCurve.force``), actuator -> force, the simulators' motors:

- ArduPilot SITL, ``Motor::pwm_to_command`` and ``Motor::calc_thrust`` (``libraries/SITL/SIM_Motor.cpp``; the
  frame's ``propExpo`` 0.65, ``spin_min`` 0.15, ``spin_max`` 0.95 from ``SIM_Frame.h`` ``default_model``)::

      c     = clip((actuator - spin_min) / (spin_max - spin_min), 0, 1)
      force = F_full ((1 - expo) c + expo c^2)          (velocity_out^2, no inflow velocity, full battery)

- PX4 SIH, ``Sih::generate_force_and_torques`` (``src/modules/simulation/simulator_sih/sih.cpp``): ``T = SIH_T_MAX
  u`` per motor: linear (expo 0, spin 0 .. 1).

``F_full`` = m g / ``hover_thrust``: ``hover_thrust`` is the motor-curve value at hover, which is the thrust demand
that hovers when the autopilot's linearisation matches the motors (then force = F_full x thrust exactly). The two
defaults are the real vehicles': PX4 SIH hovers at m g / (4 SIH_T_MAX) = 9.81 / 20 = 0.4905 while MPC_THR_HOVER says
0.5; the ArduPilot SITL quad at ~0.367 (CTUN.ThO, measured; ``docs``) while copter.parm's MOT_THST_HOVER says 0.39.
"""

from __future__ import annotations

import math

__all__ = ["ardupilot_actuator", "ardupilot_thrust", "px4_actuator", "MotorCurve"]


def _clip01(x: float) -> float:
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


def ardupilot_actuator(thrust: float, expo: float, spin_min: float, spin_max: float) -> float:
    """``Thrust_Linearization::thrust_to_actuator(thrust)`` (lift_max 1, battery scale 1)."""
    thrust = _clip01(thrust)
    e = -1.0 if expo < -1.0 else (1.0 if expo > 1.0 else expo)
    if e == 0.0:
        ratio = thrust
    else:
        d = (1.0 - e) * (1.0 - e) + 4.0 * e * thrust
        ratio = _clip01(((e - 1.0) + math.sqrt(d if d > 0.0 else 0.0)) / (2.0 * e))
    return spin_min + (spin_max - spin_min) * ratio


def ardupilot_thrust(actuator: float, expo: float, spin_min: float, spin_max: float) -> float:
    """``Thrust_Linearization::actuator_to_thrust`` (the inverse of :func:`ardupilot_actuator`)."""
    a = (actuator - spin_min) / (spin_max - spin_min)
    e = -1.0 if expo < -1.0 else (1.0 if expo > 1.0 else expo)
    if e == 0.0:
        return _clip01(a)
    t = a * (2.0 * e) - (e - 1.0)
    t = (t * t - (1.0 - e) * (1.0 - e)) / (4.0 * e)
    return _clip01(t)


def px4_actuator(thrust: float, factor: float) -> float:
    """``FunctionMotors::updateValues`` for a non-reversible motor, before the [-1, 1] remap (``THR_MDL_FAC``)."""
    if factor > 1.1920929e-07 and factor <= 1.0 and thrust > 1.1920929e-07:
        b = 1.0 - factor
        return -b / (2.0 * factor) + math.sqrt(b * b / (4.0 * factor * factor) + thrust / factor)
    return thrust


class MotorCurve:
    """The motors' true actuator -> force map (``SIM_Motor::calc_thrust``; linear for SIH)."""

    __slots__ = ("expo", "spin_min", "spin_max", "full_force_n", "linear", "_range")

    def __init__(self, expo: float, spin_min: float, spin_max: float, full_force_n: float) -> None:
        if not (0.0 <= spin_min < spin_max <= 1.0):
            raise ValueError(f"motor spin range must satisfy 0 <= spin_min < spin_max <= 1, got {spin_min}, {spin_max}")
        if not -1.0 <= expo <= 1.0:
            raise ValueError(f"motor thrust expo must be in [-1, 1], got {expo!r}")
        if not (full_force_n > 0.0 and math.isfinite(full_force_n)):
            raise ValueError(f"full_force_n must be > 0, got {full_force_n!r}")
        self.expo = float(expo)
        self.spin_min = float(spin_min)
        self.spin_max = float(spin_max)
        self.full_force_n = float(full_force_n)
        self.linear = self.expo == 0.0 and self.spin_min == 0.0 and self.spin_max == 1.0
        """Force = full_force_n x actuator (PX4 SIH), computed as exactly that product."""
        self._range = self.spin_max - self.spin_min

    def fraction(self, actuator: float) -> float:
        """Force as a fraction of ``full_force_n`` for a motor command in [0, 1]."""
        if self.linear:
            return actuator
        c = (actuator - self.spin_min) / self._range
        c = 0.0 if c < 0.0 else (1.0 if c > 1.0 else c)
        e = self.expo
        return (1.0 - e) * c + e * c * c

    def force(self, actuator: float) -> float:
        if self.linear:
            return actuator * self.full_force_n
        return self.fraction(actuator) * self.full_force_n
