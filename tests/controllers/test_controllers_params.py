"""Parameters: range checks naming the field, presets (Table 1 readings), registry and protocol."""

from __future__ import annotations

import dataclasses
import math

import pytest

from controllers import registry
from controllers.params import (
    HSC_SIGMA_READING,
    HSCParams,
    LBParams,
    NLBParams,
    NSParams,
)
from controllers.types import ControlLaw, G, PlanarState, Reference

LAW_NAMES = ("lb", "nlb", "ns", "hsc")


def _all_presets():
    return [(n, pn) for n in LAW_NAMES for pn in registry.get(n).presets]


def test_registry_has_the_four_laws():
    assert tuple(registry.LAWS) == LAW_NAMES
    for name in LAW_NAMES:
        law = registry.get(name)
        assert law.name == name
        assert isinstance(law, ControlLaw)
        assert {"sim", "exp"} <= set(law.presets)


def test_registry_rejects_unknown_law_naming_the_valid_ones():
    with pytest.raises(ValueError, match="'lb', 'nlb', 'ns', 'hsc'"):
        registry.get("pid")


@pytest.mark.parametrize("name", LAW_NAMES)
def test_unknown_preset_lists_the_valid_ones(name):
    law = registry.get(name)
    with pytest.raises(ValueError) as err:
        law.preset("paper")
    for valid in law.presets:
        assert repr(valid) in str(err.value)


@pytest.mark.parametrize(("name", "preset"), _all_presets())
def test_presets_carry_the_model_constants(name, preset):
    p = registry.get(name).preset(preset)
    assert isinstance(p, registry.get(name).params_type)
    assert (p.m, p.J, p.g) == (1.0, 1.0, G)
    if name != "hsc":
        assert (p.kz1, p.kz2) == (4.0, 4.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.m = 2.0


def test_table1_values():
    lb = registry.get("lb")
    assert (lb.preset("sim").k1, lb.preset("sim").k2, lb.preset("sim").k3, lb.preset("sim").k4) == (1, 1.2, 0.8, 0.1)
    assert (lb.preset("exp").k1, lb.preset("exp").k2) == (1.31, 1.0)
    nlb = registry.get("nlb")
    s, e = nlb.preset("sim"), nlb.preset("exp")
    assert (s.k1, s.k2, s.k3, s.k4) == (0.04, 0.035, 0.4, 0.1)
    assert (e.k1, e.k2, e.k3, e.k4) == (0.04, 0.0025, 0.4, 0.1)
    for preset in ("sim", "exp"):
        ns = registry.get("ns").preset(preset)
        assert (ns.a, ns.b, ns.c, ns.d) == (0.15, 0.22, 0.1, 0.3)
        assert not ns.satisfies_nesting  # as ERRATA.md says
    hsc_sim, hsc_exp = registry.get("hsc").preset("sim"), registry.get("hsc").preset("exp")
    assert (hsc_sim.sigma1_x, hsc_sim.sigma1_z, hsc_sim.sigma2_x, hsc_sim.sigma2_z) == (0.5, 0.1, 0.5, 0.35)
    assert (hsc_sim.a11, hsc_sim.a22, hsc_sim.b11, hsc_sim.b22) == (5, 0.9, 3, 0.55)
    assert (hsc_exp.sigma1_x, hsc_exp.sigma1_z, hsc_exp.sigma2_x, hsc_exp.sigma2_z) == (0.5, 0.2, 0.5, 0.4)
    assert (hsc_exp.a11, hsc_exp.a22, hsc_exp.b11, hsc_exp.b22) == (1, 1.3, 0.3, 0.6)
    assert (hsc_sim.k_theta, hsc_sim.k_thetadot) == (16.0, 8.0)
    assert HSC_SIGMA_READING == "vectors"


def test_hsc_axes_reading_gives_each_axis_its_two_table1_bounds():
    """ERRATA.md's open question, both readings kept: "axes" reads (sigma_1..sigma_4) as (sigma_11, sigma_21,
    sigma_12, sigma_22), so the vertical position term gets 0.5 m/s^2 instead of 0.1 (sim column)."""
    sim, exp = registry.get("hsc").preset("sim_axes"), registry.get("hsc").preset("exp_axes")
    assert (sim.sigma1_x, sim.sigma2_x, sim.sigma1_z, sim.sigma2_z) == (0.5, 0.1, 0.5, 0.35)
    assert (exp.sigma1_x, exp.sigma2_x, exp.sigma1_z, exp.sigma2_z) == (0.5, 0.2, 0.5, 0.4)
    assert (sim.a11, sim.a22, sim.b11, sim.b22) == (5, 0.9, 3, 0.55)
    assert sim.satisfies_eq58_per_axis and exp.satisfies_eq58_per_axis
    vectors = registry.get("hsc").preset("sim")
    assert sim.sigma1_z / vectors.sigma1_z == pytest.approx(5.0)  # the vertical authority the choice is about
    with pytest.raises(ValueError, match="reading must be one of"):
        HSCParams.from_table1(0.5, 0.1, 0.5, 0.35, a11=5, a22=0.9, b11=3, b22=0.55, reading="rows")


def test_nested_preset_satisfies_the_nesting_conditions():
    p = registry.get("ns").preset("nested")
    assert p.satisfies_nesting
    assert p.a >= 2 * p.b and p.b >= 2 * p.c and p.c >= 2 * p.d


def test_hsc_presets_satisfy_eq58_per_axis():
    for preset in ("sim", "exp"):
        assert registry.get("hsc").preset(preset).satisfies_eq58_per_axis


def test_nlb_kbar_of_eq16_cannot_be_table1():
    # ERRATA.md: Eq. 16 forces kbar1 = kbar4 = k_theta + 6 >= 6, so Table 1's 0.04 cannot be a k-bar.
    kb1, _, _, kb4 = registry.get("nlb").preset("sim").kbar()
    assert kb1 == kb4 >= 6.0


def test_lb_kbar_are_the_coefficients_of_the_pole_polynomial():
    p = LBParams(k1=1.0, k2=2.0, k3=3.0, k4=4.0)
    # (s+1)(s+2)(s+3)(s+4) = s^4 + 10 s^3 + 35 s^2 + 50 s + 24
    assert p.kbar() == (24.0, 50.0, 35.0, 10.0)


_VALID = {
    LBParams: dict(k1=1.0, k2=1.0, k3=1.0, k4=1.0),
    NLBParams: dict(k1=1.0, k2=1.0, k3=1.0, k4=1.0),
    NSParams: dict(a=0.8, b=0.4, c=0.2, d=0.1),
    HSCParams: dict(sigma1_x=0.5, sigma1_z=0.1, sigma2_x=0.5, sigma2_z=0.35, a11=5, a22=0.9, b11=3, b22=0.55),
}


def _field_cases():
    for cls in _VALID:
        for f in dataclasses.fields(cls):
            # Switches take exactly True/False; numbers must be positive, finite real numbers.
            bads = (0.0, 1, "true", None) if f.type in (bool, "bool") else (0.0, -1.0, math.nan, math.inf, "1.0", True)
            for bad in bads:
                yield cls, f.name, bad


@pytest.mark.parametrize(("cls", "field", "bad"), list(_field_cases()))
def test_range_check_names_the_field(cls, field, bad):
    kwargs = dict(_VALID[cls])
    kwargs[field] = bad
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.{field}\b"):
        cls(**kwargs)


@pytest.mark.parametrize("cls", list(_VALID))
def test_valid_values_are_coerced_to_float(cls):
    kwargs = {k: int(v) if float(v).is_integer() else v for k, v in _VALID[cls].items()}
    p = cls(**kwargs)
    numeric = [f for f in dataclasses.fields(cls) if f.type not in (bool, "bool")]
    assert all(type(getattr(p, f.name)) is float for f in numeric)


def test_replace_rechecks():
    p = registry.get("lb").preset("sim")
    assert dataclasses.replace(p, k4=0.5).k4 == 0.5
    with pytest.raises(ValueError, match="LBParams.k4"):
        dataclasses.replace(p, k4=-0.5)


def test_hsc_rejects_vertical_bounds_reaching_g():
    kwargs = dict(_VALID[HSCParams], sigma1_z=5.0, sigma2_z=5.0)
    with pytest.raises(ValueError, match="sigma2_z"):
        HSCParams(**kwargs)


def test_hsc_from_table1_applies_the_reading():
    p = HSCParams.from_table1(0.5, 0.1, 0.5, 0.35, a11=5, a22=0.9, b11=3, b22=0.55)
    assert (p.sigma1_x, p.sigma1_z, p.sigma2_x, p.sigma2_z) == (0.5, 0.1, 0.5, 0.35)


@pytest.mark.parametrize(("name", "preset"), _all_presets())
def test_compute_is_deterministic_and_returns_command(name, preset):
    law = registry.get(name)
    p = law.preset(preset)
    state = PlanarState(-2.0, 0.1, 0.9, -0.05, 0.02, 0.01)
    ref = Reference.setpoint(2.0, 1.0)
    a = law.compute(0.0, state, ref, p)
    b = law.compute(123.0, state, ref, p)
    assert a == b  # t is the caller's; the laws hold no state
    assert a.is_finite()
    assert (a.theta_d is None) == (name != "hsc")
