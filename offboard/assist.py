"""The augmentation that lets the paper's laws fly a real quadcopter (issue 10): explicit, on by default for
``pvtol fly``, off for paper-exact runs (``[assist] enabled = false``, ``pvtol fly --paper-exact``).

What a real autopilot does that the paper's model does not, and what this module does about it:

- **Hover thrust is the autopilot's, and it is wrong.** The force -> thrust map needs the normalized thrust that
  holds the vehicle (``offboard.thrust``). The parameters are stale: ArduCopter SITL's copter.parm says
  MOT_THST_HOVER 0.39 while its quad hovers at ~0.367 (6 %), PX4 SIH's MPC_THR_HOVER says 0.5 while it hovers at
  0.4905 (2 %). The laws as published have no integral action; the HSC's vertical authority is a few percent of
  hover, so 1 % of error keeps it on the ground and 6 % sends it through the fence. So the hover thrust is
  *learned* (``offboard.hover_thrust``, on the mocap's vertical acceleration) from the moment the vehicle is
  airborne, for the whole flight.
- **The pitch that holds the vehicle still is not zero.** The laws assume that a level vehicle does not accelerate;
  a real one has an attitude-estimate bias, a centre of gravity off the thrust axis, wind or drag. NS and LB have no
  integral action and little authority near their set-point: on real ArduCopter SITL NS stalled ~0.1 m short of
  every set-point (0.2 deg of pitch bias, 0.03 m/s^2) and never settled; PX4 SIH adds a linear drag. A
  disturbance observer (``AlongLineDisturbance``) estimates the unmodelled acceleration along the flight line,
  ``d_x = xdd - xdd_model`` with ``xdd_model = -(g + zdd) tan(theta)`` (the planar model, Eqs. 5-7), as a constant
  plus a drag, and the pipeline shifts the pitch by ``theta_off = atan(d_x / g)``: the law sees ``theta -
  theta_off`` and its pitch output goes out as ``theta_law + theta_off``, so the law flies the paper's model,
  disturbance cancelled. The vertical counterpart
  is the hover-thrust estimate.
- **The autopilot's attitude estimate is not the vehicle's attitude.** The autopilot flies its own estimate;
  without the mocap fused into it, that estimate drifts from the truth: on PX4 SIH the EKF's pitch and roll were
  0.5-3.5 deg off the true attitude and its heading up to 9 deg (ArduCopter SITL: ~0.1 deg). The loop already
  commands the heading in the autopilot's frame (``yaw - yaw_mocap``); ``AttitudeAlignment`` does the same for
  roll and pitch: the low-passed difference between the autopilot's and the mocap's roll and pitch is taken off the
  attitude the law sees and put back on the attitude sent, so the law works on the true attitude and the
  autopilot receives it in the frame it flies. What the mocap's own rigid-body definition gets wrong (a degree is
  common) is then a steady disturbance for the observer below.
- **The take-off is not the law's.** The laws are designed for the paper's scenario, which starts at rest at the
  mission start. A small take-off controller (``TakeoffLaw``: a PD position loop on the planar model, level-ish
  attitude + thrust setpoints, with the learned hover thrust) lifts the vehicle to the mission start and holds it
  there until the hover-thrust estimate has converged (``HoverSettle``); only then does the law under test take
  over, at rest at its start point, as in the paper. The same controller flies the descent to the ground after the
  mission (``landing = "assist"``), so what the metrics score (the mission) is the law's alone.

Paper-exact runs (``enabled = false``): the law flies the take-off and landing profiles itself, with the hover
thrust read from the vehicle (or configured) and not learned, exactly as before this module existed.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from controllers.types import Command, PlanarState, Reference
from interfaces.config_schema import check, setting

PHASE_OWNERS = ("assist", "law")


@dataclass(frozen=True, slots=True)
class AssistConfig:
    """``[assist]``: what makes the paper's laws fly a real quad (see the module docstring)."""

    enabled: bool = setting(True)
    """The augmentation of the module docstring (false = paper-exact)."""
    takeoff: str = setting("assist", choices=PHASE_OWNERS)
    """Who flies the takeoff: "assist" (``TakeoffLaw``) or "law" (the law under test)."""
    landing: str = setting("assist", choices=PHASE_OWNERS)
    """Who flies the landing: "assist" or "law"."""
    kp_z_per_s2: float = setting(4.0, gt=0)
    """Take-off controller, vertical P (default omega_n = 2 rad/s, zeta = 1)."""
    kd_z_per_s: float = setting(4.0, gt=0)
    """Take-off controller, vertical D."""
    kp_x_per_s2: float = setting(1.0, gt=0)
    """Take-off controller, along-line P (omega_n = 1 rad/s, zeta = 0.8)."""
    kd_x_per_s: float = setting(1.6, gt=0)
    """Take-off controller, along-line D."""
    tilt_max_deg: float = setting(15.0, gt=0, le=45)
    """Take-off controller tilt limit."""
    settle_min_s: float = setting(3.0, gt=0)
    """Hover settle before the mission: at the start point for at least this long ..."""
    settle_window_s: float = setting(2.0, gt=0)
    """... and the hover-thrust estimate moved by less than ``settle_hover_tolerance`` over this window."""
    settle_hover_tolerance: float = setting(0.005, gt=0)
    """Relative change of the hover-thrust estimate that counts as settled."""
    settle_max_s: float = setting(20.0, gt=0)
    """After this long the mission starts anyway (an event says the estimate had not converged)."""
    disturbance_observer: bool = setting(True)
    """Estimate and cancel the along-line disturbance (``AlongLineDisturbance``)."""
    disturbance_bandwidth_rad_s: float = setting(1.2, gt=0)
    """Bandwidth of the disturbance observer."""
    disturbance_max_m_s2: float = setting(1.0, gt=0)
    """Bound of the disturbance estimate."""
    attitude_alignment: bool = setting(True)
    """Command roll and pitch in the autopilot's attitude frame (``AttitudeAlignment``)."""
    attitude_alignment_tau_s: float = setting(0.2, gt=0)
    """Time constant of the attitude alignment."""
    rate_bias_bandwidth_rad_s: float = setting(5.0, gt=0, le=50)
    """Bandwidth of the autopilot's pitch-rate bias observer against the mocap pitch (``AttitudeAlignment``). Above
    NS's own bandwidth (~1 rad/s) the observer also takes the low-frequency part of the gyro's noise off the rate
    the law sees and puts it back on the rate sent, which the autopilot's rate loop (flying that same noisy gyro)
    otherwise turns into a wandering true pitch (docs/flying/augmentation.md)."""
    rate_observer_hz: float = setting(2.0, ge=0)
    """A torque law's pitch rate is the rate it commanded plus the measured tracking error low-passed at this
    frequency (``CommandedRateObserver``; 0 = the measured rate)."""

    def __post_init__(self) -> None:
        check(self)
        if self.settle_max_s < self.settle_min_s:
            raise ValueError(f"settle_max_s must be >= settle_min_s, got {self.settle_max_s} < {self.settle_min_s}")

    @property
    def assists_takeoff(self) -> bool:
        return self.enabled and self.takeoff == "assist"

    @property
    def assists_landing(self) -> bool:
        return self.enabled and self.landing == "assist"

    @property
    def tilt_max(self) -> float:
        return math.radians(self.tilt_max_deg)


@dataclass(frozen=True, slots=True)
class TakeoffParams:
    """What ``TakeoffLaw.compute`` needs: the assist gains and the planar model (``m`` [kg], ``g`` [m/s^2])."""

    assist: AssistConfig
    m: float
    g: float
    J: float = 1.0


class TakeoffLaw:
    """The take-off and landing controller, shaped like a law of ``controllers`` (``compute(t, state, ref, params)
    -> Command``) so the command pipeline treats it as one: it yields a desired pitch and force, as the HSC does.

    On the planar model ``m xdd = -u1 sin(theta)``, ``m zdd = u1 cos(theta) - m g``: the desired accelerations
    ``a_x = xdd_d + kp_x (x_d - x) + kd_x (xd_d - xd)``, ``a_z = zdd_d + kp_z (z_d - z) + kd_z (zd_d - zd)``
    (``a_z >= -0.7 g``: never ask for free fall) give ``theta_d = atan2(-a_x, g + a_z)`` limited to
    ``+-tilt_max`` and ``u1 = m (g + a_z) / cos(theta_d)`` (the vertical force kept when the pitch is limited).
    The autopilot's attitude loop flies ``theta_d``; ``thetadot_d`` is 0 (no feed-forward).
    """

    name = "takeoff"
    presets = ("assist",)

    def compute(self, t: float, state: PlanarState, ref: Reference, params: TakeoffParams) -> Command:
        a = params.assist
        g = params.g
        a_z = ref.zddot_d + a.kp_z_per_s2 * (ref.z_d - state.z) + a.kd_z_per_s * (ref.zdot_d - state.zdot)
        a_z = max(-0.7 * g, a_z)
        a_x = ref.xddot_d + a.kp_x_per_s2 * (ref.x_d - state.x) + a.kd_x_per_s * (ref.xdot_d - state.xdot)
        theta = math.atan2(-a_x, g + a_z)
        theta = max(-a.tilt_max, min(a.tilt_max, theta))
        u1 = params.m * (g + a_z) / math.cos(theta)
        return Command(u1, 0.0, theta_d=theta, thetadot_d=0.0)


class AlongLineDisturbance:
    """Disturbance observer on the along-line axis (module docstring): the unmodelled acceleration as a constant
    plus a linear drag, ``d(v) = d0 - k v``, estimated with a velocity observer::

        v_hat' = xdd_model + d0 - k v + 2 w (v - v_hat)
        d0'    = w^2 (v - v_hat)                         (only while |v| < V_SPLIT = 0.1 m/s)
        k'     = -w^2 v (v - v_hat) / v_ref^2          (only while |v| >= V_SPLIT; 0 <= k <= K_MAX)

    with ``v`` the estimator's ``xdot`` and ``xdd_model = -(g + zdd) tan(theta)`` (``zdd`` from the vertical
    velocity, smoothed at the same bandwidth). ``d0`` takes what is steady (an attitude-estimate bias: PX4 SIH's
    EKF pitch drifted 0.5-2 deg from the true one in our flights; a centre of gravity off the thrust axis; steady
    wind); ``k`` the rotor and body drag that grows with speed (PX4 SIH applies ``SIH_KDV`` = 1 N/(m/s) to its 1 kg
    quad), which a constant estimate would only follow with a lag and then carry past the set-point. Compensating
    ``d(v)`` at the current speed leaves the law the paper's drag-free model, provided the compensation turns the
    vehicle as ``d`` changes: ``pitch_offset_rate`` (``d' = -k xdd``, ``xdd`` the observer's acceleration) is fed
    forward into the rate setpoint and taken out of the law's pitch rate, so the law never sees the compensation.
    Without it the law had to turn the vehicle through the offset with its own small torque (NS's 0.1 N m), and on
    the simulated PX4 NS settled in 18.4, 15.7, 13.5 s instead of the drag-free 10.2, 8.7, 7.6; with it, 11.1, 9.0,
    7.8 (and NLB 5.6, 4.3, 3.8 instead of 6.1, 5.2, 4.8).

    Learning runs only while airborne and not tilted beyond 30 deg (the ground holds a vehicle that rests on it),
    and only while ``|xdd_model|`` and ``|zdd|`` stay under ``learn_max_accel_m_s2``: the mocap velocity lags the
    autopilot's attitude by the estimator's ~25 ms, so in a hard manoeuvre (NLB pitches 22 deg in half a second) the
    model's acceleration leads the measured one and the difference is timing, not disturbance. ``|d0|`` is bounded
    by ``max_m_s2``; ``pitch_offset(v)`` is ``atan(d(v) / g)``.
    """

    K_MAX = 1.5
    """Largest drag coefficient learned [1/s]."""
    V_REF = 0.25
    """Speed that scales the drag gain [m/s] (typical cruise of the paper's mission)."""
    V_SPLIT = 0.1
    """Below this speed [m/s] the constant ``d0`` learns, above it the drag ``k``."""

    def __init__(self, bandwidth_rad_s: float, g: float, max_m_s2: float,
                 learn_max_accel_m_s2: float = 1.0) -> None:
        self.w = float(bandwidth_rad_s)
        self.g = float(g)
        self.max = float(max_m_s2)
        self.learn_max = float(learn_max_accel_m_s2)
        self.d0 = 0.0
        self.k = 0.0
        self._v: float | None = None
        self._zdot: float | None = None
        self._zdd = 0.0
        self._xdot = 0.0
        self._accel = 0.0
        self.pitch_offset_rate = 0.0
        """Rate of ``pitch_offset`` [rad/s] at the last update: the vehicle must turn at this rate for the
        compensation to follow the disturbance (class docstring)."""

    @property
    def d(self) -> float:
        """The disturbance at the newest speed [m/s^2]."""
        return self.d0 - self.k * self._xdot

    @property
    def pitch_offset(self) -> float:
        return math.atan(self.d / self.g)

    def update(self, dt: float, xdot: float, zdot: float, theta: float, airborne: bool) -> float:
        if not (dt > 0 and math.isfinite(xdot) and math.isfinite(zdot) and math.isfinite(theta)):
            return self.d
        d = self._learn(dt, xdot, zdot, theta, airborne)
        # d/dt atan(d / g) with d' = -k xdd: the observer's acceleration (its model's from the current pitch in a
        # hard manoeuvre), so no lag, no difference, and none at rest (the model's acceleration alone is not zero
        # there: it carries whatever the observer has not yet learned, and that would bias the law's pitch rate)
        accel = self._accel if self._xdot != 0.0 else 0.0
        r = d / self.g
        self.pitch_offset_rate = -self.k * accel / self.g / (1.0 + r * r)
        return d

    def hold(self, xdot: float, theta: float) -> None:
        """No measurement this tick (a coast, ``offboard.coast``): ``d0`` and ``k`` stay, the drag follows the
        predicted speed ``xdot`` and the compensation turns with it (as in ``update``); learning restarts from the
        first measurement after."""
        if not (math.isfinite(xdot) and math.isfinite(theta)):
            return
        self._xdot = xdot
        self._v = None
        self._accel = -(self.g + self._zdd) * math.tan(theta) + self.d
        r = self.d / self.g
        self.pitch_offset_rate = -self.k * self._accel / self.g / (1.0 + r * r)

    def _learn(self, dt: float, xdot: float, zdot: float, theta: float, airborne: bool) -> float:
        self._xdot = xdot if airborne else 0.0
        if self._zdot is not None:
            alpha = dt * self.w / (1.0 + dt * self.w)
            self._zdd += alpha * ((zdot - self._zdot) / dt - self._zdd)
        self._zdot = zdot
        a_model = -(self.g + self._zdd) * math.tan(theta)
        self._accel = a_model + self.d
        if (not airborne or abs(theta) > math.radians(30) or abs(a_model) > self.learn_max
                or abs(self._zdd) > self.learn_max):
            self._v = None  # restart from the measurement when learning resumes
            return self.d
        if self._v is None:
            self._v = xdot
            return self.d
        err = xdot - self._v
        w2 = self.w * self.w
        self._accel = a_model + self.d0 - self.k * xdot + 2.0 * self.w * err
        self._v += self._accel * dt
        # One parameter per regime: near rest only the constant is observable, in motion the drag (with both
        # adapting at once a one-way flight cannot tell them apart, and a wrong constant carries past the set-point).
        if abs(xdot) < self.V_SPLIT:
            self.d0 = max(-self.max, min(self.max, self.d0 + w2 * err * dt))
        else:
            self.k = max(0.0, min(self.K_MAX, self.k - w2 * xdot * err * dt / (self.V_REF * self.V_REF)))
        return self.d


class AttitudeAlignment:
    """``roll``, ``pitch`` [rad]: the autopilot's estimate minus the mocap's, low-passed (module docstring);
    ``pitch_rate_bias`` [rad/s]: the autopilot's pitch rate minus the mocap pitch's rate.

    ``update(dt, roll_ap, pitch_ap, roll_mocap, pitch_mocap, rate)`` with the newest of both and the autopilot's
    pitch rate; it learns only while the vehicle rotates slower than ``max_rate_rad_s`` (the two attitudes arrive
    with different latencies, so in a fast rotation their difference is timing) and keeps each offset within
    ``max_offset_rad``. The rate bias comes from a second-order observer that integrates the autopilot's rate
    against the mocap pitch (bandwidth ``bias_bandwidth_rad_s``, bounded by ``max_bias_rad_s``): PX4 SIH's rates
    carried 1-2 mrad/s of gyro bias after its EKF's own correction, and NS's nested saturations weigh the pitch rate
    as much as the pitch, so that bias held NS 0.07 m short of its set-point, at rest, for the last 6 s of a segment.
    """

    def __init__(self, tau_s: float = 0.2, max_rate_rad_s: float = 0.3,
                 max_offset_rad: float = math.radians(10.0), bias_bandwidth_rad_s: float = 5.0,
                 max_bias_rad_s: float = 0.05) -> None:
        self.tau_s = float(tau_s)
        self.max_rate = float(max_rate_rad_s)
        self.max_offset = float(max_offset_rad)
        self.bias_w = float(bias_bandwidth_rad_s)
        self.max_bias = float(max_bias_rad_s)
        self.roll = 0.0
        self.pitch = 0.0
        self.pitch_rate_bias = 0.0
        self.samples = 0
        self._pitch_hat: float | None = None

    def update(self, dt: float, roll_ap: float, pitch_ap: float, roll_mocap: float, pitch_mocap: float,
               rate: float) -> None:
        values = (dt, roll_ap, pitch_ap, roll_mocap, pitch_mocap, rate)
        if not all(map(math.isfinite, values)) or dt <= 0:
            return
        self._learn_rate_bias(dt, pitch_mocap, rate)
        if abs(rate) > self.max_rate:
            return
        # the first samples set the offset at once; then a first-order low-pass
        k = 1.0 if self.samples == 0 else dt / (self.tau_s + dt)
        lim = self.max_offset
        self.roll = max(-lim, min(lim, self.roll + k * (math.remainder(roll_ap - roll_mocap, math.tau) - self.roll)))
        self.pitch = max(-lim, min(lim, self.pitch + k * (pitch_ap - pitch_mocap - self.pitch)))
        self.samples += 1

    def _learn_rate_bias(self, dt: float, pitch_mocap: float, rate: float) -> None:
        """pitch_hat' = rate - b + 2 w e, b' = -w^2 e, e = pitch_mocap - pitch_hat (b learns only while slow)."""
        if self._pitch_hat is None:
            self._pitch_hat = pitch_mocap
            return
        w = self.bias_w
        e = pitch_mocap - self._pitch_hat
        self._pitch_hat += (rate - self.pitch_rate_bias + 2.0 * w * e) * dt
        if abs(rate) <= self.max_rate:
            lim = self.max_bias
            self.pitch_rate_bias = max(-lim, min(lim, self.pitch_rate_bias - w * w * e * dt))


class CommandedRateObserver:
    """A torque law's pitch rate from what it commanded: ``update(dt, measured, commanded) -> rate``, the rate
    commanded on the previous tick plus the measured tracking error low-passed at ``cutoff_hz``.

    In rate mode the autopilot's rate loop (PX4: ~20 rad/s of bandwidth) makes the vehicle turn at the commanded
    rate; what it misses, the tracking error, is slow. The gyro's noise is not: PX4 SIH's pitch rate carries 0.027
    rad/s of noise after the estimator's 10 Hz filter, and NS's nested saturations turn it into 0.086 N m of torque
    noise against a bound of 0.1, saturated a third of the time; near its set-point NS's small signal was buried
    and it wandered +-0.1 m for the last 10 s of a segment. Filtering only the tracking error keeps the commanded
    rate's dynamics without lag and cuts the noise by sqrt(2 / 10).
    """

    def __init__(self, cutoff_hz: float) -> None:
        self.w = 2.0 * math.pi * float(cutoff_hz)
        self.error = 0.0
        self.primed = False

    def reset(self) -> None:
        self.error = 0.0
        self.primed = False

    def update(self, dt: float, measured: float, commanded: float) -> float:
        if not (dt > 0 and math.isfinite(measured) and math.isfinite(commanded)):
            return measured
        if not self.primed:
            self.error, self.primed = measured - commanded, True
        else:
            self.error += dt * self.w / (1.0 + dt * self.w) * (measured - commanded - self.error)
        return commanded + self.error


class HoverSettle:
    """``update(t, at_start, hover_thrust, disturbance) -> (done, converged)``: the hover before the mission
    (module docstring).

    ``at_start``: the vehicle is at the mission start and at rest (the take-off profile's own settle test);
    leaving it restarts the count. Converged: over the last ``settle_window_s`` the hover-thrust estimate drifted by
    less than ``settle_hover_tolerance`` of itself and the along-line disturbance estimate by less than
    ``DISTURBANCE_TOLERANCE_M_S2`` (drift from one end of the window to the other: the estimates are filtered, their
    tick-to-tick noise is not the question). ``done`` once converged after ``settle_min_s`` at the start, or after
    ``settle_max_s`` at the start regardless (``converged`` False then).
    """

    DISTURBANCE_TOLERANCE_M_S2 = 0.01

    def __init__(self, cfg: AssistConfig) -> None:
        self.cfg = cfg
        self._since: float | None = None
        self._history: deque[tuple[float, float, float]] = deque()

    def update(self, t: float, at_start: bool, hover_thrust: float, disturbance: float = 0.0) -> tuple[bool, bool]:
        c = self.cfg
        self._history.append((t, hover_thrust, disturbance))
        while self._history and self._history[0][0] < t - c.settle_window_s:
            self._history.popleft()
        if not at_start:
            self._since = None
            return False, False
        if self._since is None:
            self._since = t
        held = t - self._since
        t0, h0, d0 = self._history[0]
        window_full = t0 <= t - 0.9 * c.settle_window_s
        converged = (window_full and abs(hover_thrust - h0) <= c.settle_hover_tolerance * hover_thrust
                     and abs(disturbance - d0) <= self.DISTURBANCE_TOLERANCE_M_S2)
        if held >= c.settle_min_s and converged:
            return True, True
        return held >= c.settle_max_s, False
