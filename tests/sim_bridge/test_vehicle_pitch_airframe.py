"""The simulated vehicle's pitch airframe per flavour: the real simulators' inertia and arm scaled to the laws' 1 kg
(``sim_bridge/airframe_config.py``), the inertia error of the faults, and eps's meaning at J != 1."""

from __future__ import annotations

import math

import pytest

from sim_bridge.airframe_config import AirframeConfig
from sim_bridge.config import VehicleConfig
from sim_bridge.plant import PlantParams
from sim_bridge.pvtol_dynamics import accelerations, coefficients


def _authority(iyy_kgm2: float, arm_m: float, mass_kg: float) -> float:
    """Pitch acceleration per unit of weight moved from the rear motors to the front ones [rad/s^2]."""
    return arm_m * mass_kg * 9.81 / iyy_kgm2


def test_px4_default_is_the_sih_quad():
    """PX4 SIH (src/modules/simulation/simulator_sih/sih_params.c): SIH_MASS 1.0 kg, SIH_IYY 0.025 kg m^2,
    SIH_L_PITCH 0.2 m; sih.cpp's pitch torque is SIH_L_PITCH x (front - rear forces), Eq. 8's l. Already 1 kg."""
    frame = VehicleConfig().true_airframe
    assert frame.inertia_kgm2 == pytest.approx(0.025) and frame.arm_m == pytest.approx(0.2)
    assert frame.autopilot_inertia_kgm2 == frame.inertia_kgm2  # tuned for the airframe it flies
    p = frame.plant_params()
    assert (p.J, p.l) == (frame.inertia_kgm2, frame.arm_m)
    # SIH_KDW 0.025 N m/(rad/s) over SIH_IYY: 1/s of angular damping, as on SIH (it was 0.025/s at J = 1)
    assert p.drag_kdw / p.J == pytest.approx(1.0)


def test_ardupilot_default_is_the_sitl_quad_scaled_to_1_kg():
    """ArduPilot SITL quad (libraries/SITL/SIM_Frame.h default_model: mass 3.0 kg, diagonal_size 0.35 m;
    SIM_Frame.cpp, no moment_inertia: mass x 0.25 x (diagonal_size / 2)^2; SIM_Motor.cpp setup_params: each motor at
    diagonal_size from the centre at 45 deg): J 0.0230 kg m^2 at 3 kg, pitch arm 0.35 sin 45 deg."""
    frame = VehicleConfig(autopilot="ardupilot").true_airframe
    real_j, real_arm = 3.0 * 0.25 * 0.175**2, 0.35 * math.sin(math.radians(45.0))
    assert frame.arm_m == pytest.approx(real_arm) and frame.arm_m == pytest.approx(0.2475, abs=1e-4)
    assert frame.inertia_kgm2 == pytest.approx(real_j / 3.0)  # J per kg x the laws' 1 kg
    # what the autopilot's loop sees: the same pitch acceleration per fraction of the weight moved fore-aft
    assert _authority(frame.inertia_kgm2, frame.arm_m, 1.0) == pytest.approx(_authority(real_j, real_arm, 3.0))


def test_explicit_pitch_airframe_wins_and_a_mass_fault_keeps_it():
    frame = VehicleConfig(autopilot="ardupilot").with_overrides(
        airframe={"inertia_kgm2": 1.0, "arm_m": 0.25}).true_airframe
    assert (frame.inertia_kgm2, frame.arm_m, frame.plant_params().J) == (1.0, 0.25, 1.0)
    heavy = VehicleConfig().with_overrides(airframe={"mass_kg": 1.2}).true_airframe
    assert heavy.inertia_kgm2 == pytest.approx(0.025)  # one error at a time: the mass only


def test_inertia_scale_is_an_error_the_autopilot_is_not_tuned_for():
    for autopilot in ("px4", "ardupilot"):
        nominal = VehicleConfig(autopilot=autopilot).true_airframe
        frame = VehicleConfig(autopilot=autopilot).with_overrides(airframe={"inertia_scale": 1.5}).true_airframe
        assert pytest.approx(1.5 * nominal.inertia_kgm2) == frame.plant_params().J
        assert frame.autopilot_inertia_kgm2 == nominal.inertia_kgm2
    tuned = AirframeConfig(inertia_kgm2=0.03, inertia_scale=1.5, tuned_inertia_kgm2=0.045)
    assert tuned.autopilot_inertia_kgm2 == 0.045
    with pytest.raises(ValueError, match="resolved"):
        _ = AirframeConfig().autopilot_inertia_kgm2


def test_eps_is_the_papers_coupling_per_angular_acceleration_at_any_inertia():
    """Eqs. 2-3's eps u2 is defined at the paper's J = 1 (u2 = thetadd): the same angular acceleration gives the
    same lateral force on a 0.025 kg m^2 airframe; at J = 1 the coefficient is exactly eps (the scenario's plant)."""
    paper, small = PlantParams(eps=0.05), PlantParams(eps=0.05, J=0.025)
    assert coefficients(paper).eps == 0.05
    xdd_paper, _, thdd_paper = accelerations(coefficients(paper), 9.81, 2.0, 0.0, 0.0, 0.0, 0.0)
    xdd_small, _, thdd_small = accelerations(coefficients(small), 9.81, 2.0 * 0.025, 0.0, 0.0, 0.0, 0.0)
    assert thdd_small == pytest.approx(thdd_paper) and xdd_small == pytest.approx(xdd_paper) == 0.1
