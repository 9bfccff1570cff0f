"""Sensor realism of the emulated autopilot: attitude estimate errors and telemetry latency; a simple battery.

- ``AttitudeEstimator``: the autopilot's attitude estimate is the true attitude plus a constant pitch bias
  (``attitude_bias_rad``) and white noise on roll, pitch and yaw (``attitude_noise_rad``), the rate estimate the true
  rate plus white noise (``gyro_noise_rad_s``); LOCAL_POSITION_NED gets white position noise (``position_noise_m``).
  A slowly wandering pitch error, first-order Gauss-Markov (std ``attitude_walk_rad``, correlation time
  ``attitude_walk_tau_s``), is what a real EKF's tilt estimate does: PX4 SIH's EKF2 pitch wandered 0.75-0.93 deg
  (std) from the true one with 2.9-7.8 s correlation time in our SITL flights (tests/sim_bridge/data/sih-estimate.json).
  The autopilot *controls on this estimate* (a biased estimate makes the vehicle fly with a true tilt of ``-bias``
  while reporting the setpoint, as a real one does), and telemetry reports it. Seeded, so lockstep runs repeat.
- ``DelayLine``: telemetry latency. The content of attitude/position telemetry is the estimate from
  ``telemetry_latency_s`` ago (a ring of per-step samples); the message timestamps are those of emission, as a
  receiver of a late packet sees them. The control loop inside the autopilot is not delayed.
- ``Battery``: an n-cell pack with a linear voltage curve, internal resistance and a current that grows with thrust
  (``I = idle + hover_current * (u1 / m g)^1.5`` when armed); ``remaining`` drives SYS_STATUS and the
  battery-critical arming check.
"""

from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass

from interfaces.config_schema import check, setting

__all__ = ["SensorParams", "AttitudeEstimator", "DelayLine", "BatteryParams", "Battery"]


@dataclass(frozen=True, slots=True)
class SensorParams:
    attitude_noise_rad: float = setting(0.0, ge=0)
    """Std of white noise on the roll/pitch/yaw estimate [rad]."""
    attitude_bias_rad: float = setting(0.0, ge=-0.5, le=0.5)
    """Constant pitch estimate bias [rad] (any sign)."""
    gyro_noise_rad_s: float = setting(0.0, ge=0)
    """Std of white noise on the body rate estimate [rad/s]."""
    position_noise_m: float = setting(0.0, ge=0)
    """Std of white noise on LOCAL_POSITION_NED position [m]."""
    telemetry_latency_s: float = setting(0.0, ge=0, le=1)
    """Age of the attitude/position telemetry content [s]."""
    attitude_walk_rad: float = setting(0.0, ge=0, le=0.2)
    """Std of the wandering pitch estimate error (first-order Gauss-Markov) [rad]; 0 = none."""
    attitude_walk_tau_s: float = setting(5.0, ge=0.01, le=1000)
    """Correlation time of that error [s]."""
    seed: int = setting(0)
    """Seeds the sensor noise."""

    def __post_init__(self) -> None:
        check(self)


class AttitudeEstimator:
    """Per-step estimate ``(roll, pitch, yaw_offset, pitch_rate)`` and the position noise draw.

    ``dt``: the step between ``estimate`` calls [s] (the physics step), for the wandering error's discretisation
    ``w <- a w + s n``, ``a = exp(-dt / tau)``, ``s = std sqrt(1 - a^2)`` (exact for any step; stationary from the
    first step, which draws ``w`` from the stationary distribution)."""

    __slots__ = ("_rng", "_gauss", "_bias", "_att", "_gyro", "_pos", "noisy", "_walk", "_walk_a", "_walk_s", "_w")

    def __init__(self, params: SensorParams | None = None, dt: float = 0.001) -> None:
        p = params if params is not None else SensorParams()
        self._rng = random.Random(p.seed)
        self._gauss = self._rng.gauss
        self._bias = p.attitude_bias_rad
        self._att = p.attitude_noise_rad
        self._gyro = p.gyro_noise_rad_s
        self._pos = p.position_noise_m
        self._walk_a = math.exp(-dt / p.attitude_walk_tau_s)
        self._walk_s = p.attitude_walk_rad * math.sqrt(1.0 - self._walk_a * self._walk_a)
        # its own stream, so switching the walk on leaves the white-noise draws as they were
        self._walk = None if p.attitude_walk_rad <= 0.0 else random.Random(p.seed + 0x57A1C)
        self._w = 0.0 if self._walk is None else self._walk.gauss(0.0, p.attitude_walk_rad)
        self.noisy = self._att > 0.0 or self._gyro > 0.0 or self._walk is not None

    @property
    def pitch_error(self) -> float:
        """The pitch estimate's current error without the white noise [rad]: the bias plus the wandering part."""
        return self._bias + self._w

    def estimate(self, theta: float, thetadot: float) -> tuple[float, float, float, float]:
        if not self.noisy:
            return 0.0, theta + self._bias, 0.0, thetadot
        if self._walk is not None:
            self._w = self._walk_a * self._w + self._walk_s * self._walk.gauss(0.0, 1.0)
        g = self._gauss
        a = self._att
        bias = self._bias + self._w  # + 0.0 without the walk: the same float
        if a > 0.0:
            roll, pitch, yaw = g(0.0, a), theta + bias + g(0.0, a), g(0.0, a)
        else:
            roll, pitch, yaw = 0.0, theta + bias, 0.0
        rate = thetadot + g(0.0, self._gyro) if self._gyro > 0.0 else thetadot
        return roll, pitch, yaw, rate

    def position_noise(self) -> tuple[float, float, float]:
        s = self._pos
        if s <= 0.0:
            return 0.0, 0.0, 0.0
        g = self._gauss
        return g(0.0, s), g(0.0, s), g(0.0, s)


class DelayLine:
    """Fixed delay of ``n`` pushes: ``push(x)`` returns the value pushed ``n`` pushes ago (the oldest until full)."""

    __slots__ = ("_q", "_n")

    def __init__(self, n: int) -> None:
        if n < 0:
            raise ValueError(f"delay must be >= 0 steps, got {n}")
        self._n = n
        self._q: deque = deque(maxlen=n + 1)

    def push(self, value):
        self._q.append(value)
        return self._q[0]


@dataclass(frozen=True, slots=True)
class BatteryParams:
    cells: int = setting(4, ge=1, le=14)
    """Cells in series."""
    capacity_mah: float = setting(5000.0, gt=0)
    """Pack capacity."""
    cell_full_v: float = setting(4.2, ge=0)
    """Open-circuit voltage of a full cell."""
    cell_empty_v: float = setting(3.5, ge=0)
    """Open-circuit voltage of an empty cell (below ``cell_full_v``)."""
    internal_resistance_ohm: float = setting(0.02, ge=0)
    """Internal resistance of the pack (the voltage sags by it times the current)."""
    idle_current_a: float = setting(0.5, ge=0)
    """Current drawn disarmed and at zero thrust [A]."""
    hover_current_a: float = setting(10.0, ge=0)
    """Extra current at hover thrust [A]."""
    critical_pct: float = setting(10.0, ge=0, le=100)
    """Below this remaining charge [%] arming is refused and SYS_STATUS reports critical."""
    initial_pct: float = setting(100.0, ge=0, le=100)
    """Charge at start."""
    thrust_follows_voltage: bool = setting(False)
    """Motor thrust at a given command scales with (V / V_ref)^2 (a brushless motor's speed goes with the voltage,
    its thrust with the speed squared), V_ref = the full pack at hover current, so a full pack hovers as before and
    an empty one gives (cell_empty_v / cell_full_v)^2 of it. Off by default: every flight metric stays as it was."""

    def __post_init__(self) -> None:
        check(self)
        if self.cell_empty_v >= self.cell_full_v:
            raise ValueError("cell_empty_v must be < cell_full_v")


class Battery:
    __slots__ = ("_p", "_cap_c", "charge_c", "current_a", "voltage_v")

    def __init__(self, params: BatteryParams | None = None) -> None:
        self._p = params if params is not None else BatteryParams()
        self._cap_c = self._p.capacity_mah * 3.6
        self.charge_c = self._cap_c * self._p.initial_pct / 100.0
        self.current_a = self._p.idle_current_a
        self.voltage_v = self._voltage()

    @property
    def remaining(self) -> float:
        """Remaining charge, 0..1."""
        return self.charge_c / self._cap_c

    @property
    def consumed_mah(self) -> float:
        return (self._cap_c * self._p.initial_pct / 100.0 - self.charge_c) / 3.6

    @property
    def critical(self) -> bool:
        return self.charge_c / self._cap_c * 100.0 < self._p.critical_pct  # remaining, inline: read every step

    def _voltage(self) -> float:
        p = self._p
        ocv = p.cells * (p.cell_empty_v + (p.cell_full_v - p.cell_empty_v) * self.remaining)
        return ocv - self.current_a * p.internal_resistance_ohm

    def thrust_scale(self) -> float:
        """Thrust per motor command relative to a full pack at hover (1.0 unless ``thrust_follows_voltage``)."""
        p = self._p
        if not p.thrust_follows_voltage:
            return 1.0
        ref = p.cells * p.cell_full_v - (p.idle_current_a + p.hover_current_a) * p.internal_resistance_ohm
        return (self.voltage_v / ref) ** 2 if ref > 0 else 1.0

    def update(self, dt: float, thrust_ratio: float, armed: bool) -> None:
        """Advance ``dt`` [s] at ``thrust_ratio`` = u1 / (m g)."""
        p = self._p
        i = p.idle_current_a
        if armed and thrust_ratio > 0.0:
            i += p.hover_current_a * thrust_ratio**1.5
        self.current_a = i
        c = self.charge_c - i * dt
        self.charge_c = c if c > 0.0 else 0.0
        self.voltage_v = self._voltage()
