"""AttitudeSetpoint: the masks, the validation, and that THROTTLE_IGNORE can never be built."""

from __future__ import annotations

import math
from fractions import Fraction

import pytest

from interfaces.frames import euler_from_quat
from offboard.setpoint import (
    TYPE_MASK_ATTITUDE_THRUST,
    TYPE_MASK_RATES_THRUST,
    TYPE_MASK_THROTTLE_IGNORE,
    AttitudeSetpoint,
)


def test_masks_are_the_mavlink_values():
    assert TYPE_MASK_ATTITUDE_THRUST == 7
    assert TYPE_MASK_RATES_THRUST == 128
    assert TYPE_MASK_THROTTLE_IGNORE == 64


def test_attitude_thrust_constructor():
    sp = AttitudeSetpoint.attitude_thrust((2.0, 0.0, 0.0, 0.0), 0.5)  # normalised
    assert sp.q_frd_ned == (1.0, 0.0, 0.0, 0.0)
    assert sp.type_mask == 7 and sp.body_rates_frd is None
    assert sp.ignores_body_rates and not sp.ignores_attitude


def test_body_rates_constructor():
    sp = AttitudeSetpoint.body_rates_thrust((0.1, -0.2, 0.3), 0.4)
    assert sp.type_mask == 128 and sp.body_rates_frd == (0.1, -0.2, 0.3)
    assert sp.ignores_attitude and not sp.ignores_body_rates


def test_from_euler_round_trip():
    sp = AttitudeSetpoint.from_euler(0.1, -0.2, 1.0, 0.6)
    assert euler_from_quat(sp.q_frd_ned) == pytest.approx((0.1, -0.2, 1.0), abs=1e-12)


def test_idle_is_level_zero_thrust():
    sp = AttitudeSetpoint.idle(yaw=0.5)
    roll, pitch, yaw = euler_from_quat(sp.q_frd_ned)
    assert (roll, pitch, sp.thrust, sp.type_mask) == (pytest.approx(0.0), pytest.approx(0.0), 0.0, 7)
    assert yaw == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"q_frd_ned": (0.9, 0.0, 0.0, 0.0)}, "unit quaternion"),
        ({"q_frd_ned": (math.nan, 0.0, 0.0, 0.0)}, "q_frd_ned must be finite"),
        ({"q_frd_ned": (1.0, 0.0, 0.0)}, "4 components"),
        ({"thrust": 1.01}, r"thrust must be finite and in \[0, 1\]"),
        ({"thrust": -0.01}, "thrust"),
        ({"thrust": math.inf}, "thrust"),
        ({"thrust": True}, "thrust must be a number"),
        ({"type_mask": 7 | 64}, "THROTTLE_IGNORE"),
        ({"type_mask": 64}, "THROTTLE_IGNORE"),
        ({"type_mask": 3}, "type_mask must be 7"),
        ({"type_mask": 0}, "body_rates_frd is required with type_mask 0"),
        ({"type_mask": 128}, "body_rates_frd is required"),
        ({"body_rates_frd": (0.0, 0.0, 0.0)}, "must be None with type_mask 7"),
        ({"type_mask": 128, "body_rates_frd": (0.0, math.nan, 0.0)}, "body_rates_frd must be finite"),
    ],
)
def test_validation_rejects(kwargs, match):
    args = {"q_frd_ned": (1.0, 0.0, 0.0, 0.0), "thrust": 0.5, "body_rates_frd": None, "type_mask": 7} | kwargs
    with pytest.raises(ValueError, match=match):
        AttitudeSetpoint(**args)


def test_attitude_with_rate_feed_forward_is_mask_zero():
    """ArduCopter's GUIDED flies attitude + body rates as input_quaternion(q, ang_vel) (mode_guided.cpp)."""
    sp = AttitudeSetpoint.attitude_rates_thrust((1.0, 0.0, 0.0, 0.0), (0.0, 0.2, 0.0), 0.4)
    assert sp.type_mask == 0 and sp.body_rates_frd == (0.0, 0.2, 0.0)
    assert not sp.ignores_attitude and not sp.ignores_body_rates


def test_constructors_reject_nan():
    with pytest.raises(ValueError):
        AttitudeSetpoint.from_euler(math.nan, 0.0, 0.0, 0.5)
    with pytest.raises(ValueError):
        AttitudeSetpoint.attitude_thrust((0.0, 0.0, 0.0, 0.0), 0.5)
    with pytest.raises(ValueError):
        AttitudeSetpoint.body_rates_thrust((0.0, 0.0, math.inf), 0.5)


def test_frozen_and_as_dict():
    sp = AttitudeSetpoint.body_rates_thrust((0.1, 0.2, 0.3), 0.4)
    with pytest.raises(AttributeError):
        sp.thrust = 0.9  # type: ignore[misc]
    assert sp.as_dict() == {"q_frd_ned": [1.0, 0.0, 0.0, 0.0], "thrust": 0.4, "body_rates_frd": [0.1, 0.2, 0.3],
                            "type_mask": 128}


def _outcome(fn, *args):
    try:
        sp = fn(*args)
    except (ValueError, TypeError, OverflowError) as exc:
        return ("error", type(exc), str(exc))
    return ("ok", sp, tuple(type(v) for v in sp.q_frd_ned), type(sp.thrust), vars(sp))


_BUILT_QUATS = [(1.0, 0.0, 0.0, 0.0), (0.99, 0.01, 0.1, 0.0), (2.0, 0.0, 0.0, 0.0), (1, 0, 0, 0), [0.5, 0.5, 0.5, 0.5],
                (0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0), (math.inf, 0.0, 0.0, 0.0), (1e200, 1e200, 0.0, 0.0),
                (1e-200, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0, 0.0), (1.0000001, 0.0, 0.0, 0.0),
                (Fraction(1, 3), 0.5, 0.25, 0.0), (1.0, "0", 0.0, 0.0), None, (True, 0.0, 0.0, 0.0)]
_BUILT_THRUSTS = [0.0, 0.5, 1.0, 1, -0.1, 1.1, math.nan, True]
_BUILT_RATES = [(0.1, -0.2, 0.3), (0, 0, 1), (math.nan, 0.0, 0.0), (0.1, 0.2), [0.1, 0.2, 0.3], (0.1, "x", 0.2),
                (10**400, 0.0, 0.0), None]


@pytest.mark.parametrize("q", _BUILT_QUATS)
@pytest.mark.parametrize("thrust", _BUILT_THRUSTS)
def test_built_constructors_equal_the_validating_ones(q, thrust):
    """The pipeline's fast constructors store exactly what the validating ones do, or raise the same error."""
    assert _outcome(AttitudeSetpoint.built_attitude_thrust, q, thrust) == _outcome(
        AttitudeSetpoint.attitude_thrust, q, thrust)
    for rates in _BUILT_RATES:
        assert _outcome(AttitudeSetpoint.built_body_rates_thrust, rates, thrust, q) == _outcome(
            AttitudeSetpoint.body_rates_thrust, rates, thrust, q)
        assert _outcome(AttitudeSetpoint.built_attitude_rates_thrust, q, rates, thrust) == _outcome(
            AttitudeSetpoint.attitude_rates_thrust, q, rates, thrust)


def test_built_constructor_stores_python_floats_of_numpy_input():
    np = pytest.importorskip("numpy")
    q = tuple(np.float64(v) for v in (0.99, 0.01, 0.1, 0.0))
    assert _outcome(AttitudeSetpoint.built_attitude_thrust, q, 0.5) == _outcome(AttitudeSetpoint.attitude_thrust, q,
                                                                                0.5)
    sp = AttitudeSetpoint.built_attitude_thrust(q, np.float64(0.5))
    assert all(type(v) is float for v in sp.q_frd_ned) and type(sp.thrust) is float
