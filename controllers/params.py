"""Parameters of the four control laws: frozen dataclasses, range-checked on construction, with named presets.

Every law carries the model constants it uses as named fields: mass ``m`` [kg], pitch inertia ``J`` [kg m^2],
gravity ``g`` [m/s^2] (defaults 1.0, 1.0, 9.81: the paper's analysis uses J = 1 and the scenario is reproducible
with m = 1 kg). The classical laws (LB, NLB, NS) also carry the altitude-loop gains of Eq. 9, ``kz1`` [1/s^2] and
``kz2`` [1/s] (default 4 and 4: a double pole at s = -2), because their ``u1`` comes from that loop.

Presets ``"sim"`` and ``"exp"`` are the two columns of the paper's Table 1, with the readings of ERRATA.md:

- NLB: Table 1's values (labelled k-bar) are read as k1..k4 of the recursive law Eq. 14.
- HSC: Table 1's sigma_1..sigma_4 are read as the two sigma *vectors* of Eq. 49 (``"sim"``, ``"exp"``) or as the
  two bounds of each *axis* (``"sim_axes"``, ``"exp_axes"``); see ``HSC_SIGMA_READINGS``.
- NS: an extra preset ``"nested"`` satisfies the nesting conditions of Eqs. 19-24, which Table 1's bounds violate.

Constructing with a bad value raises ``ValueError`` naming the field; ``dataclasses.replace`` re-runs the checks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Real
from types import MappingProxyType

from controllers.types import G


def _check_positive(obj: object, *names: str) -> None:
    """Coerce each named field to ``float``; raise ``ValueError`` naming it unless it is finite and > 0."""
    cls = type(obj).__name__
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, Real):
            raise ValueError(f"{cls}.{name} must be a real number, got {value!r}")
        value = float(value)
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(f"{cls}.{name} must be finite and > 0, got {value!r}")
        object.__setattr__(obj, name, value)


_MODEL_FIELDS = ("m", "J", "g")
_ALTITUDE_FIELDS = ("kz1", "kz2")


def select_preset(presets: Mapping[str, object], law: str, name: str):
    """``presets[name]``; an unknown name raises ``ValueError`` listing the valid ones."""
    try:
        return presets[name]
    except (KeyError, TypeError):
        valid = ", ".join(repr(k) for k in presets)
        raise ValueError(f"unknown {law} preset {name!r}; valid presets: {valid}") from None


# --------------------------------------------------------------------------------------------------------------------
# Linear backstepping (Sec. 3.3)


@dataclass(frozen=True, slots=True)
class LBParams:
    """Linear backstepping, Eqs. 27-40.

    ``k1..k4`` [1/s]: the closed-loop poles of the x-subsystem are ``-k1..-k4`` (the cascade
    ``zeta_i' = -k_i zeta_i + zeta_{i+1}``); ``kbar()`` gives the state-feedback gains of Eq. 40.
    ``m`` [kg], ``J`` [kg m^2], ``g`` [m/s^2]; ``kz1`` [1/s^2], ``kz2`` [1/s]: altitude loop Eq. 9.
    """

    k1: float
    k2: float
    k3: float
    k4: float
    m: float = 1.0
    J: float = 1.0
    g: float = G
    kz1: float = 4.0
    kz2: float = 4.0

    def __post_init__(self) -> None:
        _check_positive(self, "k1", "k2", "k3", "k4", *_MODEL_FIELDS, *_ALTITUDE_FIELDS)

    def kbar(self) -> tuple[float, float, float, float]:
        """Eq. 40: the coefficients of ``(s+k1)(s+k2)(s+k3)(s+k4)`` (units 1/s^4, 1/s^3, 1/s^2, 1/s)."""
        k1, k2, k3, k4 = self.k1, self.k2, self.k3, self.k4
        kb1 = k1 * k2 * k3 * k4
        kb2 = k1 * k2 * (k3 + k4) + k3 * k4 * (k1 + k2)
        kb3 = k1 * (k2 + k3 + k4) + k2 * (k3 + k4) + k3 * k4
        kb4 = k1 + k2 + k3 + k4
        return kb1, kb2, kb3, kb4


LB_PRESETS: Mapping[str, LBParams] = MappingProxyType(
    {
        "sim": LBParams(k1=1.0, k2=1.2, k3=0.8, k4=0.1),
        "exp": LBParams(k1=1.31, k2=1.0, k3=0.8, k4=0.1),
    }
)


# --------------------------------------------------------------------------------------------------------------------
# Nonlinear backstepping (Sec. 3.1)


@dataclass(frozen=True, slots=True)
class NLBParams:
    """Nonlinear backstepping, Eqs. 13-16.

    ``k1..k4`` [-]: the weights of ``V_T = sum k_i e_i^2 / 2`` in the recursive law Eq. 14 (only their ratios enter
    the law; ``dV_T/dt = -sum k_i e_i^2``). Table 1's values, printed as k-bar, are read as these k_i (ERRATA.md:
    Eq. 16 forces kbar1 = kbar4 >= 6, so they cannot be k-bars). ``kbar()`` gives Eq. 16's k-bars for comparison.
    ``m`` [kg], ``J`` [kg m^2], ``g`` [m/s^2]; ``kz1`` [1/s^2], ``kz2`` [1/s]: altitude loop Eq. 9.
    """

    k1: float
    k2: float
    k3: float
    k4: float
    m: float = 1.0
    J: float = 1.0
    g: float = G
    kz1: float = 4.0
    kz2: float = 4.0

    def __post_init__(self) -> None:
        _check_positive(self, "k1", "k2", "k3", "k4", *_MODEL_FIELDS, *_ALTITUDE_FIELDS)

    def kbar(self) -> tuple[float, float, float, float]:
        """Eq. 16: ``(kbar1, kbar2, kbar3, kbar4)`` of the closed form Eq. 15 (dimensionless)."""
        k1, k2, k3, k4 = self.k1, self.k2, self.k3, self.k4
        k_theta = k1 / k2 + k2 / k3 + k3 / k4
        kb1 = kb4 = k_theta + 6.0
        kb2 = 2.0 * k_theta + 4.0
        kb3 = k_theta + k3 * k1 / (k4 * k2) + 1.0
        return kb1, kb2, kb3, kb4


NLB_PRESETS: Mapping[str, NLBParams] = MappingProxyType(
    {
        "sim": NLBParams(k1=0.04, k2=0.035, k3=0.4, k4=0.1),
        "exp": NLBParams(k1=0.04, k2=0.0025, k3=0.4, k4=0.1),
    }
)


# --------------------------------------------------------------------------------------------------------------------
# Nested saturation (Sec. 3.2)


@dataclass(frozen=True, slots=True)
class NSParams:
    """Nested saturation, Eqs. 17-26 (hard saturations: identity inside the bound).

    ``a`` [rad/s^2]: bound of the angular acceleration, so ``|u2| <= a J`` [N m]. ``b``, ``c``, ``d``: bounds of the
    inner arguments, which mix rad and rad/s at the law's unit time scale (``b`` ~ pitch rate [rad/s], ``c`` ~ pitch
    [rad], ``d`` ~ ``|xdot| / g`` [rad], so the cruise speed is about ``g d``). The proof of Eqs. 19-24 needs
    ``a >= 2b``, ``b >= 2c``, ``c >= 2d`` (``satisfies_nesting``); Table 1's bounds do not (only b >= 2c holds).
    ``m`` [kg], ``J`` [kg m^2], ``g`` [m/s^2]; ``kz1`` [1/s^2], ``kz2`` [1/s]: altitude loop Eq. 9.
    """

    a: float
    b: float
    c: float
    d: float
    m: float = 1.0
    J: float = 1.0
    g: float = G
    kz1: float = 4.0
    kz2: float = 4.0

    def __post_init__(self) -> None:
        _check_positive(self, "a", "b", "c", "d", *_MODEL_FIELDS, *_ALTITUDE_FIELDS)

    @property
    def satisfies_nesting(self) -> bool:
        """The nesting conditions ``a >= 2b``, ``b >= 2c``, ``c >= 2d`` of the proof (Eqs. 19-24)."""
        return self.a >= 2.0 * self.b and self.b >= 2.0 * self.c and self.c >= 2.0 * self.d


NS_PRESETS: Mapping[str, NSParams] = MappingProxyType(
    {
        "sim": NSParams(a=0.15, b=0.22, c=0.1, d=0.3),
        "exp": NSParams(a=0.15, b=0.22, c=0.1, d=0.3),
        # "nested": the nesting conditions with equality, a = 2b = 4c = 8d. d = 0.1 caps the cruise speed at about
        # g d ~ 1 m/s (enough for the 1-4 m set-point steps of Sec. 4 within a 20 s segment); then c = 0.2 rad
        # (~11 deg) limits the pitch once the inner loops are linear, b = 0.4 rad/s the pitch rate, and
        # a = 0.8 rad/s^2 the angular acceleration (0.8 N m at J = 1 kg m^2; enough to stop a 1 rad/s pitch rate
        # within ~0.6 rad, where Table 1's a = 0.15 needs ~3.3 rad).
        "nested": NSParams(a=0.8, b=0.4, c=0.2, d=0.1),
    }
)


# --------------------------------------------------------------------------------------------------------------------
# Hyperbolic saturation controller (Sec. 3.4)

HSC_SIGMA_READINGS = ("vectors", "axes")
"""How Table 1's sigma_1..sigma_4 map onto Eq. 49 (ERRATA.md; the paper does not say), both kept as presets:

- ``"vectors"`` (presets ``"sim"``, ``"exp"``): Table 1's (sigma_1, sigma_2) is the sigma_1 vector of Eq. 49 for the
  (x, z) axes and (sigma_3, sigma_4) the sigma_2 vector: ``sigma1_x, sigma1_z, sigma2_x, sigma2_z = sigma_1,
  sigma_2, sigma_3, sigma_4``. The vertical position term is then bounded by 0.1 m/s^2 (sim column).
- ``"axes"`` (presets ``"sim_axes"``, ``"exp_axes"``): (sigma_1, sigma_2) are the x axis's two bounds and
  (sigma_3, sigma_4) the z axis's, ``(sigma_11, sigma_21, sigma_12, sigma_22)``: ``sigma1_x, sigma2_x, sigma1_z,
  sigma2_z = sigma_1, sigma_2, sigma_3, sigma_4``. The vertical position term is bounded by 0.5 m/s^2.
"""
HSC_SIGMA_READING = HSC_SIGMA_READINGS[0]
"""The reading of the ``"sim"`` and ``"exp"`` presets."""


@dataclass(frozen=True, slots=True)
class HSCParams:
    """Hyperbolic saturation controller, Eqs. 41-49 and 64-65.

    Per axis i in (x, z): ``sigma1_i``, ``sigma2_i`` [m/s^2] are the bounds of the two tanh terms of Eq. 49 (the
    translational control acceleration is bounded by their sum); ``a11``, ``a22`` [1/m] and ``b11``, ``b22`` [s/m]
    are the diagonals of A and B (the tanh arguments ``a_i p1_i + b_i p2_i`` and ``b_i p2_i`` are dimensionless).
    ``k_theta`` [1/s^2], ``k_thetadot`` [1/s]: attitude PD of Eq. 64
    (defaults 16 and 8: omega_n = 4 rad/s, zeta = 1). ``thetadot_d_feedforward``: keep the ``thetadot_d`` term of
    Eq. 64 (default, as printed); ``False`` gives ``-k_theta (theta - theta_d) - k_thetadot thetadot``, which is
    what an autopilot's attitude loop does with an attitude-only setpoint (SET_ATTITUDE_TARGET type_mask 7 carries
    no rate feed-forward), so ``pvtol sim`` can reproduce a flight through such a loop.
    ``m`` [kg], ``J`` [kg m^2], ``g`` [m/s^2].

    ``sigma1_z + sigma2_z < g`` is required, so that ``F2 > 0`` at set-points (thrust points up, theta_d is defined).
    """

    sigma1_x: float
    sigma1_z: float
    sigma2_x: float
    sigma2_z: float
    a11: float
    a22: float
    b11: float
    b22: float
    k_theta: float = 16.0
    k_thetadot: float = 8.0
    thetadot_d_feedforward: bool = True
    m: float = 1.0
    J: float = 1.0
    g: float = G

    def __post_init__(self) -> None:
        if not isinstance(self.thetadot_d_feedforward, bool):
            raise ValueError(f"HSCParams.thetadot_d_feedforward must be a bool, got {self.thetadot_d_feedforward!r}")
        _check_positive(
            self,
            "sigma1_x",
            "sigma1_z",
            "sigma2_x",
            "sigma2_z",
            "a11",
            "a22",
            "b11",
            "b22",
            "k_theta",
            "k_thetadot",
            *_MODEL_FIELDS,
        )
        if self.sigma1_z + self.sigma2_z >= self.g:
            raise ValueError(
                f"HSCParams.sigma2_z: sigma1_z + sigma2_z must be < g = {self.g}, got {self.sigma1_z} + {self.sigma2_z}"
            )

    @classmethod
    def from_table1(
        cls,
        sigma_1: float,
        sigma_2: float,
        sigma_3: float,
        sigma_4: float,
        a11: float,
        a22: float,
        b11: float,
        b22: float,
        reading: str = HSC_SIGMA_READING,
        **model: float,
    ) -> HSCParams:
        """Build from Table 1's sigma_1..sigma_4 with one of the ``HSC_SIGMA_READINGS``."""
        if reading == "vectors":
            return cls(sigma_1, sigma_2, sigma_3, sigma_4, a11, a22, b11, b22, **model)
        if reading == "axes":
            return cls(sigma_1, sigma_3, sigma_2, sigma_4, a11, a22, b11, b22, **model)
        raise ValueError(f"HSCParams.from_table1 reading must be one of {HSC_SIGMA_READINGS}, got {reading!r}")

    @property
    def satisfies_eq58_per_axis(self) -> bool:
        """Per-axis form of Eq. 58 (sufficient for diagonal A, B; ERRATA.md): ``a_i > b_i^2 sigma2_i / 2``."""
        return self.a11 > self.b11**2 * self.sigma2_x / 2.0 and self.a22 > self.b22**2 * self.sigma2_z / 2.0


HSC_PRESETS: Mapping[str, HSCParams] = MappingProxyType(
    {
        "sim": HSCParams.from_table1(0.5, 0.1, 0.5, 0.35, a11=5.0, a22=0.9, b11=3.0, b22=0.55),
        "exp": HSCParams.from_table1(0.5, 0.2, 0.5, 0.4, a11=1.0, a22=1.3, b11=0.3, b22=0.6),
        "sim_axes": HSCParams.from_table1(0.5, 0.1, 0.5, 0.35, a11=5.0, a22=0.9, b11=3.0, b22=0.55, reading="axes"),
        "exp_axes": HSCParams.from_table1(0.5, 0.2, 0.5, 0.4, a11=1.0, a22=1.3, b11=0.3, b22=0.6, reading="axes"),
    }
)
