"""The simulated vehicle's ``[airframe]`` table: the physical vehicle and its motors, with the real simulators'
defaults per autopilot flavour (PX4 SIH, ArduPilot SITL). Loaded as part of ``sim_bridge.config.VehicleConfig``."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from controllers.types import G
from interfaces.config_schema import check, setting
from sim_bridge.flavours import flavour_by_name
from sim_bridge.plant import PlantParams

LAWS_MASS_KG = 1.0
"""The mass the pitch defaults are scaled to: the laws' m (the vehicle's nominal ``mass_kg``). A mass fault does not
rescale them (each fault is exactly one error)."""
SIH_MASS_KG, SIH_IYY_KGM2, SIH_L_PITCH_M = 1.0, 0.025, 0.2
"""PX4 SIH quadcopter (src/modules/simulation/simulator_sih/sih_params.c): SIH_MASS, SIH_IYY, SIH_L_PITCH; its pitch
torque is ``SIH_L_PITCH x (front - rear motor forces)`` (sih.cpp generate_force_and_torques), Eq. 8's ``l``."""
AP_MASS_KG, AP_DIAGONAL_M = 3.0, 0.35
"""ArduPilot SITL quad (libraries/SITL/SIM_Frame.h default_model): mass 3.0 kg, diagonal_size 0.35 m."""
AP_IYY_KGM2 = AP_MASS_KG * 0.25 * (AP_DIAGONAL_M * 0.5) ** 2
"""SIM_Frame.cpp Frame::init, no moment_inertia given: ``mass * 0.25 * sq(diagonal_size * 0.5)`` (half the mass
on a ring of radius diagonal/2): 0.0230 kg m^2."""
AP_L_PITCH_M = AP_DIAGONAL_M * math.sin(math.radians(45.0))
"""SIM_Motor.cpp Motor::setup_params puts each motor at ``diagonal_size`` (not half of it) from the centre, at
45 deg (quad_x_motors), so the pitch arm is ``diagonal_size x sin 45 deg`` = 0.2475 m."""


def scaled_inertia(iyy_kgm2: float, mass_kg: float) -> float:
    """The real airframe's pitch inertia scaled to the laws' mass (``LAWS_MASS_KG``) at the same arm.

    What the autopilot's pitch loop sees is the angular acceleration a motor force difference gives,
    ``arm x dF / J``. Our vehicle's forces scale with its weight (the thrust map goes through the hover thrust,
    ``f_max = m g / (2 hover)``), i.e. with ``m / mass_kg`` of the real one's; keeping the arm, ``J`` scales the same
    way: ``J = iyy x m / mass_kg`` (J per kg x 1 kg), and then authority, torque saturation and the motor split per
    degree per second squared are the real airframe's.
    """
    return iyy_kgm2 * LAWS_MASS_KG / mass_kg


AIRFRAME_DEFAULTS = {
    # PX4 SIH (sih_params.c, sih.cpp generate_force_and_torques): T = SIH_T_MAX (5 N) x u per motor, linear; the
    # hover thrust is m g / (4 x 5 N) (0.4905 for 1 kg), computed from mass_kg and g_m_s2.
    # Linear drag: _Fa_E = -SIH_KDV v_E (1 N/(m/s)), _Ma_B = -SIH_KDW w_B (0.025 N m/(rad/s)).
    "px4": {"hover_thrust": None, "motor_thrust_expo": 0.0, "motor_spin_min": 0.0, "motor_spin_max": 1.0,
            "drag_kdv": 1.0, "drag_kdw": 0.025,
            "inertia_kgm2": scaled_inertia(SIH_IYY_KGM2, SIH_MASS_KG), "arm_m": SIH_L_PITCH_M},
    # ArduPilot SITL quad (SIM_Frame.h default_model: propExpo 0.65, spin_min 0.15, spin_max 0.95;
    # SIM_Motor.cpp calc_thrust): hovers at thrust ~0.367 (CTUN.ThO measured on the real SITL).
    # SIM_Frame.cpp's quadratic and momentum drag are not emulated: no drag.
    "ardupilot": {"hover_thrust": 0.367, "motor_thrust_expo": 0.65, "motor_spin_min": 0.15, "motor_spin_max": 0.95,
                  "drag_kdv": 0.0, "drag_kdw": 0.0,
                  "inertia_kgm2": scaled_inertia(AP_IYY_KGM2, AP_MASS_KG), "arm_m": AP_L_PITCH_M},
}
"""Per-flavour defaults of the ``[airframe]`` keys that are absent (None): the real simulators' airframes."""
SIH_T_MAX_N = 5.0
"""PX4 SIH_T_MAX: thrust of one motor at full command [N] (4 motors)."""


@dataclass(frozen=True, slots=True)
class AirframeConfig:
    """The physical vehicle (the plant's parameters, ``sim_bridge.plant.PlantParams``), its true hover thrust and
    its motors' thrust curve (``sim_bridge.thrust_curve``).

    Defaults: the laws' m = 1 kg with a motor lag of 0.03 s; the pitch inertia and arm are the flavour's real
    airframe scaled to 1 kg (``scaled_inertia``: PX4 SIH 0.025 kg m^2 at 0.2 m, ArduPilot SITL 0.00766 kg m^2 at
    0.2475 m), NOT the paper's J = 1 kg m^2 (the laws keep it in their own model; their torque becomes an attitude
    set-point the autopilot's loop flies, and a 1 kg m^2 airframe at 0.25 m is 30-130x too sluggish for it);
    ``f_max_n`` defaults to ``m g / (2 hover_thrust)`` per motor (pair), so full throttle is both motors at their
    limit. Keys left absent take the flavour's real simulator (``AIRFRAME_DEFAULTS``, ``resolved``): PX4 SIH's linear
    motors with hover thrust m g / 20 N, the ArduPilot SITL quad's expo-0.65 motors hovering at 0.367.
    """

    mass_kg: float = setting(1.0, gt=0)
    """Mass."""
    inertia_kgm2: float | None = setting(None, gt=0)
    """Nominal pitch moment of inertia [kg m^2]; absent = the flavour's real airframe at 1 kg (PX4 SIH 0.025,
    ArduPilot SITL 0.00766). The laws keep the paper's J = 1 in their own model."""
    inertia_scale: float = setting(1.0, gt=0, unit="1")
    """TRUE inertia / nominal (``inertia_kgm2``): an inertia error the emulated autopilot is not tuned for (its
    pitch loop then runs 1 / inertia_scale times as fast as tuned)."""
    tuned_inertia_kgm2: float | None = setting(None, gt=0)
    """The inertia the emulated autopilot's attitude loop is tuned for (its torque = this x the commanded angular
    acceleration); absent = the nominal ``inertia_kgm2`` (with ``inertia_scale`` 1: tuned for the airframe it
    flies, which hides an inertia error from everything but the laws' own model)."""
    arm_m: float | None = setting(None, gt=0)
    """Motor arm [m] (Eq. 8: the torque is l x the front-rear force difference); absent = the flavour's (PX4 SIH
    SIH_L_PITCH 0.2, ArduPilot SITL diagonal_size x sin 45 deg = 0.2475)."""
    eps: float = setting(0.0)
    """The paper's coupling epsilon of the torque into the horizontal force."""
    g_m_s2: float = setting(G, ge=0)
    """Gravity."""
    hover_thrust: float | None = setting(None, ge=0.05, le=0.95)
    """TRUE normalized thrust that holds the vehicle when the autopilot's thrust linearisation matches the motors
    (then thrust -> force is linear through it); absent = the flavour's (PX4: m g / 20 N, ArduPilot 0.367)."""
    motor_thrust_expo: float | None = setting(None, ge=-1, le=1)
    """The motors' true thrust curve exponent (SITL propExpo; 0 = linear); absent = the flavour's (0 / 0.65)."""
    motor_spin_min: float | None = setting(None, ge=0, le=1)
    """Motor command where thrust starts (SITL spin_min); absent = the flavour's (0 / 0.15)."""
    motor_spin_max: float | None = setting(None, ge=0, le=1)
    """Motor command where thrust saturates (SITL spin_max); absent = the flavour's (1 / 0.95)."""
    drag_kdv: float | None = setting(None, ge=0, le=1000, unit="N/(m/s)")
    """Linear drag on the velocity [N/(m/s)] (PX4 SIH_KDV); absent = the flavour's (PX4 1.0, ArduPilot 0); 0 keeps
    the paper's plant exact."""
    drag_kdw: float | None = setting(None, ge=0, le=1000, unit="N m/(rad/s)")
    """Linear angular damping [N m/(rad/s)] (PX4 SIH_KDW); absent = the flavour's (PX4 0.025, ArduPilot 0)."""
    motor_limits: bool = setting(True)
    """Clamp each motor (pair) to its force limit."""
    f_max_n: float | None = setting(None, gt=0)
    """Per-motor (pair) force limit [N]; absent = m g / (2 hover_thrust)."""
    motor_tau_s: float = setting(0.03, ge=0, le=1)
    """Motor lag time constant (first order)."""
    motor_efficiency: tuple[float, float] = (1.0, 1.0)
    """Fraction of its command each motor (pair) delivers, (front, rear) (Eq. 8: motor 1 is the FRONT pair), each
    in (0, 1]: e.g. [1.0, 0.8] for a weak rear motor. Its force limit shrinks with it."""

    def __post_init__(self) -> None:
        check(self)
        eff = self.motor_efficiency
        if not (
            isinstance(eff, tuple)
            and len(eff) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 1 for v in eff)
        ):
            raise ValueError(f"motor_efficiency must be [front, rear], each in (0, 1], got {eff!r}")
        lo, hi = self.motor_spin_min, self.motor_spin_max
        if lo is not None and hi is not None and lo >= hi:
            raise ValueError(f"motor_spin_min must be < motor_spin_max, got {lo!r} >= {hi!r}")

    def resolved(self, autopilot: str = "px4") -> AirframeConfig:
        """A copy with every absent key set to the flavour's default (``AIRFRAME_DEFAULTS``)."""
        flavour_by_name(autopilot)
        changes = {k: v for k, v in AIRFRAME_DEFAULTS[autopilot].items() if getattr(self, k) is None}
        if "hover_thrust" in changes and changes["hover_thrust"] is None:
            hover = self.mass_kg * self.g_m_s2 / (4 * SIH_T_MAX_N)
            if not 0.05 <= hover <= 0.95:
                raise ValueError(f"hover_thrust: PX4 SIH's m g / (4 x {SIH_T_MAX_N:g} N) = {hover:.3f} is out of "
                                 f"[0.05, 0.95] for mass_kg = {self.mass_kg!r}; set airframe.hover_thrust")
            changes["hover_thrust"] = hover
        try:
            return replace(self, **changes) if changes else self
        except ValueError as exc:  # e.g. a spin_min given above the flavour's spin_max
            raise ValueError(f"{exc} (with the {autopilot} defaults)") from None

    def plant_params(self, autopilot: str = "px4") -> PlantParams:
        if any(getattr(self, k) is None for k in AIRFRAME_DEFAULTS[autopilot]):
            return self.resolved(autopilot).plant_params(autopilot)
        f_max = None
        if self.motor_limits:
            f_max = self.f_max_n if self.f_max_n is not None else self.mass_kg * self.g_m_s2 / (2 * self.hover_thrust)
        return PlantParams(
            m=self.mass_kg,
            J=self.inertia_kgm2 * self.inertia_scale,
            l=self.arm_m,
            g=self.g_m_s2,
            eps=self.eps,
            f_max=f_max,
            motor_tau_s=self.motor_tau_s,
            motor_efficiency=(float(self.motor_efficiency[0]), float(self.motor_efficiency[1])),
            drag_kdv=float(self.drag_kdv or 0.0),
            drag_kdw=float(self.drag_kdw or 0.0),
        )

    @property
    def autopilot_inertia_kgm2(self) -> float:
        """The inertia the emulated autopilot's attitude loop scales its torque with (of a ``resolved`` copy)."""
        if self.tuned_inertia_kgm2 is not None:
            return self.tuned_inertia_kgm2
        if self.inertia_kgm2 is None:
            raise ValueError("autopilot_inertia_kgm2 needs a resolved airframe (inertia_kgm2 absent)")
        return self.inertia_kgm2
