"""Planar state estimate ``(x, xdot, z, zdot, theta, thetadot)`` from mocap poses and the autopilot's attitude.

Position: the mocap NED position is projected on the flight line (``interfaces.frames.planar_from_ned``) into
``x`` (along the line), ``y_lat`` (lateral offset, positive to the right of the line) and ``z`` (altitude = -Down).

Velocity filter: a constant-velocity Kalman filter per axis ("white-noise acceleration" model), run at the mocap
sample capture times. Why this one:

- A raw finite difference amplifies mocap noise: with 1 mm noise at 120 Hz, ``sqrt(2) * 1 mm * 120 Hz`` = 0.17 m/s
  RMS, which the laws' derivative terms would turn into thrust and torque noise.
- A Kalman filter takes the actual ``dt`` of every sample, so irregular intervals, dropped frames, gaps and
  occlusions are handled by the model instead of by special cases: a late sample after a gap just sees a grown
  covariance and a larger gain.
- With the constant-velocity model a ramp (constant velocity) is tracked with zero steady-state velocity error; the
  lag only appears under acceleration (25 ms, below). A constant-acceleration model would remove that lag too, but
  it has one more state to excite with noise and passes more of it into the velocity at a comparable bandwidth; a
  25 ms lag is small next to the attitude loop the setpoints go through, so the simpler, quieter model wins.

Model, per axis, state ``(p, v)``, with the exact discretisation for a sample interval ``dt``::

    p' = p + v dt,   v' = v
    Q  = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]      (q = accel_noise_psd [m^2/s^3])
    R  = sigma^2                                   (sigma = position_noise_m [m])

The three axes share one covariance (same model, same noise, same sample times), so the update costs a few float
operations per axis. In steady state at sample period ``T`` the filter is close to the continuous second-order
observer with natural frequency and damping

    omega_n = (q / (sigma^2 T))^(1/4),   zeta = sqrt(2)/2

Defaults (sigma = 1 mm, q = 0.05 m^2/s^3): omega_n = 49 rad/s (7.9 Hz) at 120 Hz, 47 at 100 Hz, 59 at 240 Hz.
Lag (measured in ``tests/offboard/test_estimator.py``, 120 Hz): zero steady-state velocity error on a ramp; under a
constant acceleration ``a`` the velocity lags by ``a * 25 ms`` (continuous theory ``2 zeta / omega_n`` = 29 ms);
the velocity of a 0.5-2 Hz sine is delayed by 25 ms (9 degrees at 1 Hz) with unit gain. The measurement-noise part
of the velocity noise is about ``sigma * sqrt(T omega_n^3 / (4 zeta))``: 0.018 m/s RMS for 1 mm noise at 120 Hz
(a raw finite difference: 0.17 m/s). The lag is small against the autopilot's attitude loop (a few Hz of bandwidth,
i.e. tens of ms) and the laws' time constants (0.25 s and slower); raise ``accel_noise_psd`` for less lag and more
noise (lag ~ q^(-1/4), noise ~ q^(3/8)).

Attitude: ``theta`` (FRD pitch, nose-up positive) and ``thetadot`` come by default from MAVLink ATTITUDE (the
autopilot's IMU-rate estimate): ``thetadot = q cos(phi) - r sin(phi)`` (the ZYX Euler pitch rate from the body
rates). As an option (``attitude_source = "mocap"``) they come from the mocap quaternion's Euler pitch, with
``thetadot`` from the same constant-velocity Kalman filter (its own noise settings).

Pitch rate filter: ``thetadot`` from ATTITUDE goes through a first-order low-pass at ``thetadot_cutoff_hz`` (10 Hz;
0 = off), stepped with the samples' own intervals. Why: PX4 SIH's gyro is noisy (0.044 rad/s standard deviation of
the pitch rate at hover, against ArduCopter SITL's 0.008) and NS feeds ``thetadot`` with gain 1 into saturations
bounded at 0.15: unfiltered, its torque sat at +-0.15 for 41 % of the mission and it never settled. 10 Hz costs
16 ms of lag, far inside the laws' time constants.

Samples: the first sample (and the first tracked one after ``reset_gap_s`` without a tracked sample) resets the
filter (position = measurement, velocity 0 with a large variance, so two samples later it is close to the finite
difference and then settles). A sample whose capture time is not newer than the last one (duplicate or
out-of-order) is ignored and counted. An untracked sample only predicts forward.

Dead reckoning (``drive``; the loop's coast mode, ``offboard.coast``): while the loop flies with a coast window
(``[failsafe] mocap_coast_s`` > 0, airborne after take-off) it hands the estimator, every tick, the acceleration the
PVTOL model gives for the thrust it commanded and the autopilot's attitude (``offboard.coast.thrust_acceleration``).
Every prediction without a tracked measurement is then driven by it instead of the constant-velocity model: an
untracked sample, the first tracked sample after untracked ones or after a coast, and ``estimate(now_s,
coast=True)``, which predicts (without committing) from the newest sample to ``now_s``, so the law flies on where
the thrust it commanded has taken the vehicle. The covariance grows as before, so the first tracked sample after a
coast corrects position and velocity with the gains of the grown covariance (a correction of the size of the
prediction error, ``dead_reckoning_correction``), and it is an update, not a reset: ``reset_gap_s`` only applies to
a gap that was not dead-reckoned. An input older than ``MAX_INPUT_AGE_S`` is never extrapolated. Between tracked
samples the filter stays the constant-velocity one above, so flights that never lose tracking are unchanged.

Latency compensation (optional): ``estimate(now_s)`` predicts the position (and a mocap theta) forward from the
newest sample's capture time to ``now_s`` with the estimated velocity, at most ``max_latency_compensation_s``.
``now_s`` must be on the capture clock (CLOCK_REALTIME in real runs, sim time in lockstep; docs/contracts.md).

Pure: every time is an argument; nothing reads a clock.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from controllers.types import PlanarState
from interfaces.config_schema import check, setting
from interfaces.frames import euler_from_quat, planar_from_ned
from interfaces.records import one_call_init

ATTITUDE_SOURCES = ("mavlink", "mocap")
MAX_INPUT_AGE_S = 0.1
"""A dead-reckoning input (``PlanarEstimator.drive``) is held for at most this long past its time [s]: the loop
gives one per tick (4 ms), so an older one means the loop stopped driving and must not be extrapolated."""


@dataclass(frozen=True, slots=True)
class EstimatorConfig:
    """Estimator options; see the module docstring for what the noise settings mean for the lag."""

    attitude_source: str = setting("mavlink", choices=ATTITUDE_SOURCES)
    """"mavlink" (ATTITUDE pitch, pitchspeed) or "mocap" (quaternion pitch, filtered)."""
    position_noise_m: float = setting(1e-3, gt=0)
    """Position filter: measurement sigma (R = sigma^2)."""
    accel_noise_psd: float = setting(0.05, gt=0, unit="m²/s³")
    """Position filter: acceleration noise spectral density q."""
    angle_noise_rad: float = setting(2e-3, gt=0)
    """Mocap-theta filter: measurement sigma."""
    angle_accel_noise_psd: float = setting(2.0, gt=0, unit="rad²/s³")
    """Mocap-theta filter: q (the defaults give omega_n ~ 88 rad/s at 120 Hz: attitude moves faster than position)."""
    initial_velocity_std_mps: float = setting(1.0, gt=0)
    """Velocity uncertainty after a reset."""
    reset_gap_s: float = setting(0.5, gt=0)
    """A tracked sample after this long without one resets the filter."""
    latency_compensation: bool = setting(False)
    """Predict forward to the tick's time in ``estimate``."""
    max_latency_compensation_s: float = setting(0.05, gt=0)
    """The longest such prediction."""
    thetadot_cutoff_hz: float = setting(10.0, ge=0, le=1000)
    """Low-pass of the MAVLink pitch rate (module docstring; 0 = off)."""

    def __post_init__(self) -> None:
        check(self)


class ConstantVelocityKalman:
    """Constant-velocity Kalman filter for ``n`` axes sharing one 2x2 covariance (see the module docstring).

    ``q``: acceleration noise spectral density; ``r``: measurement variance; ``v0_var``: velocity variance after
    ``reset``. Times are in seconds on any clock; only differences are used.
    """

    __slots__ = ("q", "r", "v0_var", "pos", "vel", "p00", "p01", "p11", "t", "initialized")

    def __init__(self, n: int, q: float, r: float, v0_var: float) -> None:
        self.q, self.r, self.v0_var = float(q), float(r), float(v0_var)
        self.pos = [0.0] * n
        self.vel = [0.0] * n
        self.p00 = self.p01 = self.p11 = 0.0
        self.t = 0.0
        self.initialized = False

    def reset(self, t: float, z) -> None:
        self.pos = [float(v) for v in z]
        self.vel = [0.0] * len(self.pos)
        self.p00, self.p01, self.p11 = self.r, 0.0, self.v0_var
        self.t = float(t)
        self.initialized = True

    def predict_to(self, t: float) -> None:
        """Advance state and covariance to time ``t`` (no-op unless ``t`` is later)."""
        dt = t - self.t
        if dt <= 0.0:
            return
        q = self.q
        p00, p01, p11 = self.p00, self.p01, self.p11
        self.p00 = p00 + dt * (2.0 * p01 + dt * p11) + q * dt * dt * dt / 3.0
        self.p01 = p01 + dt * p11 + q * dt * dt / 2.0
        self.p11 = p11 + q * dt
        self.pos = [p + v * dt for p, v in zip(self.pos, self.vel, strict=True)]
        self.t = t

    def update(self, z) -> None:
        """Fuse a position measurement taken at the filter's current time."""
        s = self.p00 + self.r
        k0, k1 = self.p00 / s, self.p01 / s
        innov = [float(m) - p for m, p in zip(z, self.pos, strict=True)]
        self.pos = [p + k0 * e for p, e in zip(self.pos, innov, strict=True)]
        self.vel = [v + k1 * e for v, e in zip(self.vel, innov, strict=True)]
        p00, p01, p11 = self.p00, self.p01, self.p11
        self.p00 = (1.0 - k0) * p00
        self.p01 = (1.0 - k0) * p01
        self.p11 = p11 - k1 * p01

    def extrapolated(self, dt: float) -> list[float]:
        """Positions predicted ``dt`` ahead with the current velocities (the state is unchanged)."""
        return [p + v * dt for p, v in zip(self.pos, self.vel, strict=True)]


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class PlanarEstimate:
    """One estimate. ``state`` is the controllers' ``PlanarState``; the rest feeds the lateral/yaw regulators,
    the failsafes and the log.

    ``y_lat`` [m], ``y_lat_dot`` [m/s]: offset to the right of the flight line and its rate. ``roll``, ``yaw``
    [rad]: from the attitude source. ``yaw_mocap`` [rad]: the newest tracked mocap quaternion's yaw (``None`` if
    none was given); ``yaw - yaw_mocap`` is the autopilot's heading offset from the mocap frame (the
    ``yaw_offset`` of ``longitudinal.compose_attitude`` when the autopilot does not fuse mocap). ``roll_mocap``,
    ``pitch_mocap`` [rad]: the same quaternion's roll and pitch (``offboard.assist.AttitudeAlignment``).
    ``t_sample_s``: capture time the filter is at (newest sample, tracked or not); ``t_tracked_s``: newest tracked
    sample; ``predicted_s``: latency compensation applied [s].
    """

    state: PlanarState
    y_lat: float
    y_lat_dot: float
    roll: float
    yaw: float
    t_sample_s: float
    t_tracked_s: float
    predicted_s: float
    yaw_mocap: float | None = None
    roll_mocap: float | None = None
    pitch_mocap: float | None = None

    def is_finite(self) -> bool:
        return self.state.is_finite() and all(map(math.isfinite, (self.y_lat, self.y_lat_dot, self.roll, self.yaw)))

    def as_dict(self) -> dict:
        s = self.state
        return {
            "x": s.x, "xdot": s.xdot, "z": s.z, "zdot": s.zdot, "theta": s.theta, "thetadot": s.thetadot,
            "y_lat": self.y_lat, "y_lat_dot": self.y_lat_dot, "roll": self.roll, "yaw": self.yaw,
            "t_sample_s": self.t_sample_s, "t_tracked_s": self.t_tracked_s, "predicted_s": self.predicted_s,
            "yaw_mocap": self.yaw_mocap, "roll_mocap": self.roll_mocap, "pitch_mocap": self.pitch_mocap,
        }


class PlanarEstimator:
    """Planar state from mocap + attitude. See the module docstring.

    Feed it with ``update_mocap`` (every received pose, in arrival order) and ``update_attitude`` (every MAVLink
    ATTITUDE); read ``estimate(now_s)`` once per tick. Counters: ``accepted``, ``duplicates``, ``untracked``,
    ``resets``.
    """

    def __init__(self, config: EstimatorConfig | None = None, psi_line: float = 0.0) -> None:
        self.config = config if config is not None else EstimatorConfig()
        if not math.isfinite(psi_line):
            raise ValueError(f"psi_line must be finite, got {psi_line!r}")
        self.psi_line = float(psi_line)
        c = self.config
        self._pos = ConstantVelocityKalman(3, c.accel_noise_psd, c.position_noise_m**2, c.initial_velocity_std_mps**2)
        self._theta = ConstantVelocityKalman(1, c.angle_accel_noise_psd, c.angle_noise_rad**2, 1.0)
        self._t_tracked: float | None = None
        self._mocap_roll = 0.0
        self._mocap_pitch: float | None = None
        self._mocap_yaw: float | None = None
        self._att: tuple[float, float, float, float, float] | None = None  # roll, pitch, yaw, thetadot, t
        self._inputs: deque[tuple[float, float, float, float]] = deque()
        """Dead-reckoning inputs (t_from [s], ax, ay_lat, az [m/s^2]) from ``drive``, oldest first."""
        self._reckoned = False
        """The filter was predicted through the inputs since the newest tracked sample."""
        self.dead_reckoning_correction: tuple[float, float, float] | None = None
        """(x, y_lat, z) [m] that the newest tracked sample after dead reckoning moved the prediction by."""
        self.accepted = 0
        self.duplicates = 0
        self.untracked = 0
        self.resets = 0

    # ---------------------------------------------------------------------------------------------------- inputs
    def reset(self) -> None:
        """Forget everything; the next tracked sample re-initialises the filters."""
        self._pos.initialized = False
        self._theta.initialized = False
        self._t_tracked = None
        self._att = None
        self._inputs.clear()
        self._reckoned = False

    def update_mocap(self, t_capture_s: float, position_ned, q_frd_ned=None, tracked: bool = True) -> str:
        """Fuse one mocap sample (capture time [s], NED position [m], FRD->NED quaternion).

        Returns what happened: ``"reset"``, ``"accepted"``, ``"duplicate"`` (not newer than the last sample,
        ignored), ``"untracked"`` (predicted forward only) or ``"ignored"`` (untracked before any tracked sample).
        """
        t = float(t_capture_s)
        if not math.isfinite(t):
            raise ValueError(f"t_capture_s must be finite, got {t_capture_s!r}")
        f = self._pos
        if f.initialized and t <= f.t:
            self.duplicates += 1
            return "duplicate"
        if not tracked:
            self.untracked += 1
            if not f.initialized:
                return "ignored"
            if self._driven(t):
                self._reckon_commit(t)
            else:
                f.predict_to(t)
            if self._theta.initialized:
                self._theta.predict_to(t)
            return "untracked"
        xyz = planar_from_ned(tuple(map(float, position_ned)), self.psi_line)
        if not all(map(math.isfinite, xyz)):
            raise ValueError(f"position_ned must be finite, got {position_ned!r}")
        theta = None
        if q_frd_ned is not None:
            self._mocap_roll, pitch, self._mocap_yaw = euler_from_quat(tuple(map(float, q_frd_ned)))
            self._mocap_pitch = pitch
            if self.config.attitude_source == "mocap":
                theta = pitch
        elif self.config.attitude_source == "mocap":
            raise ValueError("q_frd_ned is required with attitude_source = 'mocap'")
        driven = self._reckoned and self._driven(t)
        gap = self._t_tracked is None or t - self._t_tracked > self.config.reset_gap_s
        if not f.initialized or (gap and not driven):
            f.reset(t, xyz)
            if theta is not None:
                self._theta.reset(t, (theta,))
            self._t_tracked = t
            self._reckoned = False
            self.resets += 1
            return "reset"
        if driven:
            self._reckon_commit(t)
            self.dead_reckoning_correction = tuple(m - p for m, p in zip(xyz, f.pos, strict=True))
            self._reckoned = False
        else:
            f.predict_to(t)
        f.update(xyz)
        if theta is not None:
            th = self._theta
            if th.initialized:
                th.predict_to(t)
                th.update((theta,))
            else:
                th.reset(t, (theta,))
        self._t_tracked = t
        self.accepted += 1
        return "accepted"

    def update_attitude(self, t_s: float, roll: float, pitch: float, yaw: float, rollspeed: float,
                        pitchspeed: float, yawspeed: float) -> None:
        """Store one MAVLink ATTITUDE (angles [rad], body rates p, q, r [rad/s]).

        ``thetadot = q cos(roll) - r sin(roll)`` is the Euler pitch rate. ``rollspeed`` is unused but taken so
        the call mirrors the message.
        """
        del rollspeed
        values = (t_s, roll, pitch, yaw, pitchspeed, yawspeed)
        if not all(map(math.isfinite, values)):
            raise ValueError(f"ATTITUDE values must be finite, got {values!r}")
        thetadot = pitchspeed * math.cos(roll) - yawspeed * math.sin(roll)
        cutoff = self.config.thetadot_cutoff_hz
        if cutoff > 0 and self._att is not None and t_s > self._att[4]:
            dt = t_s - self._att[4]
            k = dt / (dt + 1.0 / (2.0 * math.pi * cutoff))
            thetadot = self._att[3] + k * (thetadot - self._att[3])
        elif cutoff > 0 and self._att is not None and t_s <= self._att[4]:
            thetadot = self._att[3]  # a repeated or older sample moves nothing
        self._att = (float(roll), float(pitch), float(yaw), thetadot, float(t_s))

    def drive(self, t_s: float, accel: tuple[float, float, float] | None) -> None:
        """Dead-reckoning input (module docstring): the planar acceleration (x, y_lat, z) [m/s^2] from ``t_s``
        (capture clock) on, or ``None`` (not airborne, or coasting off): forget the inputs, predict as before."""
        inp = self._inputs
        if accel is None:
            inp.clear()
            return
        if inp and t_s <= inp[-1][0]:
            inp[-1] = (inp[-1][0], *accel)  # same tick again: the newest command wins
        else:
            inp.append((float(t_s), *accel))
        t_filter = self._pos.t
        while len(inp) > 1 and inp[1][0] <= t_filter:  # keep the input active at the filter's time, and later ones
            inp.popleft()

    def _driven(self, t: float) -> bool:
        """Whether the prediction to ``t`` goes through the inputs (they exist and the newest is recent)."""
        inp = self._inputs
        if inp and t - inp[-1][0] > MAX_INPUT_AGE_S:
            inp.clear()
        return bool(inp)

    def _reckon(self, t_to: float) -> tuple[list[float], list[float]]:
        """Position and velocity predicted from the filter's time to ``t_to`` through the inputs (each held until the
        next; the first one also before its time), exactly for piecewise-constant accelerations."""
        f = self._pos
        pos, vel = list(f.pos), list(f.vel)
        t = f.t
        inp = self._inputs
        n = len(inp)
        for i in range(n):
            t_next = inp[i + 1][0] if i + 1 < n else t_to
            dt = min(t_next, t_to) - t
            if dt <= 0.0:
                continue
            acc = inp[i]
            for k in range(3):
                a = acc[k + 1]
                pos[k] += (vel[k] + 0.5 * a * dt) * dt
                vel[k] += a * dt
            t += dt
        return pos, vel

    def _reckon_commit(self, t: float) -> None:
        """Predict the filter to ``t`` through the inputs: the covariance as the constant-velocity model's."""
        pos, vel = self._reckon(t)
        self._pos.predict_to(t)
        self._pos.pos, self._pos.vel = pos, vel
        self._reckoned = True

    # --------------------------------------------------------------------------------------------------- output
    @property
    def t_tracked_s(self) -> float | None:
        """Capture time [s] of the newest tracked sample (None before the first)."""
        return self._t_tracked

    @property
    def ready(self) -> bool:
        """True once a tracked pose (and, with the MAVLink source, an ATTITUDE) has arrived."""
        if not self._pos.initialized:
            return False
        return self._att is not None if self.config.attitude_source == "mavlink" else self._theta.initialized

    def estimate(self, now_s: float | None = None, coast: bool = False) -> PlanarEstimate | None:
        """The current estimate, or ``None`` until ``ready``.

        With ``latency_compensation`` and ``now_s`` (capture clock) the position (and a mocap theta) is predicted
        from the newest sample to ``now_s``, clamped to [0, ``max_latency_compensation_s``]. With ``coast`` (the
        loop coasts through a mocap dropout) position and velocity are dead-reckoned to ``now_s`` through the
        ``drive`` inputs, unclamped (module docstring); the filter itself stays at its newest sample.
        """
        if not self.ready:
            return None
        f = self._pos
        dt = 0.0
        if coast and now_s is not None and now_s > f.t and self._driven(now_s):
            dt = now_s - f.t
            (x, y, z), (xd, yd, zd) = self._reckon(now_s)
            self._reckoned = True
        else:
            if self.config.latency_compensation and now_s is not None:
                dt = min(max(now_s - f.t, 0.0), self.config.max_latency_compensation_s)
            x, y, z = f.extrapolated(dt) if dt > 0.0 else f.pos
            xd, yd, zd = f.vel
        if self.config.attitude_source == "mavlink":
            roll, theta, yaw, thetadot, _ = self._att  # type: ignore[misc]
        else:
            th = self._theta
            theta = th.pos[0] + th.vel[0] * dt
            thetadot = th.vel[0]
            roll, yaw = self._mocap_roll, self._mocap_yaw if self._mocap_yaw is not None else 0.0
        assert self._t_tracked is not None
        return PlanarEstimate(
            state=PlanarState(x, xd, z, zd, theta, thetadot),
            y_lat=y,
            y_lat_dot=yd,
            roll=roll,
            yaw=yaw,
            t_sample_s=f.t,
            t_tracked_s=self._t_tracked,
            predicted_s=dt,
            yaw_mocap=self._mocap_yaw,
            roll_mocap=None if self._mocap_pitch is None else self._mocap_roll,
            pitch_mocap=self._mocap_pitch,
        )


def steady_state_bandwidth(config: EstimatorConfig, rate_hz: float) -> float:
    """``omega_n`` [rad/s] of the position filter at sample rate ``rate_hz`` (continuous approximation)."""
    return (config.accel_noise_psd / (config.position_noise_m**2 / rate_hz)) ** 0.25
