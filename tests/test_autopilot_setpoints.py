import math

from hypothesis import given, strategies as st

from sitl_plant.autopilot.setpoints import validate_actuator_controls, validate_attitude_target

anyfloat = st.floats(allow_nan=True, allow_infinity=True, width=32)
RATE_MAX = (1.5, 1.5, 0.8)


@given(st.lists(anyfloat, min_size=4, max_size=8))
def test_actuator_controls_finite_in_range_or_rejected(c):
    sp, _ = validate_actuator_controls(c, 0)
    if not all(math.isfinite(x) for x in c[:4]):
        assert sp is None
        return
    assert -1 <= sp.roll <= 1 and -1 <= sp.pitch <= 1 and -1 <= sp.yaw <= 1 and 0 <= sp.thrust <= 1


@given(st.integers(0, 255), st.lists(anyfloat, min_size=4, max_size=4),
       st.lists(anyfloat, min_size=3, max_size=3), anyfloat)
def test_attitude_target_finite_in_range_or_rejected(mask, q, rates, thrust):
    sp, _ = validate_attitude_target(mask, q, rates, thrust, 0, RATE_MAX)
    if sp is None:
        return
    if sp.q is not None:
        assert all(math.isfinite(v) for v in sp.q)
        assert abs(sum(v * v for v in sp.q) - 1.0) < 1e-6
    if sp.rates is not None:
        for r, m in zip(sp.rates, RATE_MAX):
            assert r is None or (math.isfinite(r) and -m <= r <= m)
    if sp.thrust is not None:
        assert 0.0 <= sp.thrust <= 1.0


def test_nan_in_used_field_rejects_whole_setpoint():
    assert validate_actuator_controls([0.0, float("nan"), 0.0, 0.5], 0)[0] is None
    assert validate_attitude_target(7, [1, 0, 0, 0], [0, 0, 0], float("nan"), 0, RATE_MAX)[0] is None
    # NaN in an ignored field is fine (thrust ignored by bit 64)
    sp, _ = validate_attitude_target(7 | 64, [1, 0, 0, 0], [0, 0, 0], float("nan"), 0, RATE_MAX)
    assert sp is not None and sp.thrust is None


def test_out_of_range_is_clamped_and_reported():
    sp, clamped = validate_actuator_controls([2.0, -3.0, 0.0, 1.5], 5)
    assert clamped and (sp.roll, sp.pitch, sp.thrust, sp.stamp_ms) == (1.0, -1.0, 1.0, 5)


# --------------------------------------------------------------- exact verdicts, by hand (issue 12)
import pytest  # noqa: E402

from sitl_plant.autopilot.setpoints import ActuatorSetpoint, AttitudeSetpoint  # noqa: E402

NAN = math.nan
Q = (1.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("controls, want, clamped", [
    ((0.1, -0.2, 0.3, 0.4), (0.1, -0.2, 0.3, 0.4), False),
    ((-1.0, 1.0, -1.0, 0.0), (-1.0, 1.0, -1.0, 0.0), False),        # on the bounds: not clamped
    ((-1.5, 0.0, 0.0, 0.5), (-1.0, 0.0, 0.0, 0.5), True),
    ((0.0, 1.5, 0.0, 0.5), (0.0, 1.0, 0.0, 0.5), True),
    ((0.0, 0.0, -1.5, 0.5), (0.0, 0.0, -1.0, 0.5), True),
    ((0.0, 0.0, 0.7, 1.5), (0.0, 0.0, 0.7, 1.0), True),
    ((0.0, 0.0, 0.0, -0.5), (0.0, 0.0, 0.0, 0.0), True),
    ((0.1, 0.2, 0.3, 0.4, NAN, NAN), (0.1, 0.2, 0.3, 0.4), False),  # beyond the first 4: not used
])
def test_actuator_controls_exact(controls, want, clamped):
    sp, c = validate_actuator_controls(list(controls), 1234)
    assert sp == ActuatorSetpoint(*want, 1234) and c is clamped


@pytest.mark.parametrize("controls", [None, [0.1, 0.2, 0.3], [0.1, NAN, 0.3, 0.4], ["a", 0, 0, 0]])
def test_actuator_controls_rejected(controls):
    assert validate_actuator_controls(controls, 0) == (None, False)


@pytest.mark.parametrize("mask, q, rates, thrust, want, clamped", [
    # attitude + thrust, rates ignored (1|2|4): a unit q passes as is
    (7, Q, (NAN, NAN, NAN), 0.5, AttitudeSetpoint(Q, None, 0.5, 9), False),
    # q of norm 2: normalised and reported; within 1e-3 of unit: normalised, not reported
    (7, (2.0, 0.0, 0.0, 0.0), (0, 0, 0), 0.5, AttitudeSetpoint(Q, None, 0.5, 9), True),
    (7, (1.0005, 0.0, 0.0, 0.0), (0, 0, 0), 0.5, AttitudeSetpoint(Q, None, 0.5, 9), False),
    # rates only (128 | 64 ignore attitude and throttle); roll beyond 1.5 clamped, yaw ignored (4)
    (128 | 64 | 4, None, (2.0, -0.5, NAN), NAN, AttitudeSetpoint(None, (1.5, -0.5, None), None, 9), True),
    (128 | 64, None, (-2.0, 0.5, -1.0), 0.0, AttitudeSetpoint(None, (-1.5, 0.5, -0.8), None, 9), True),
    (128 | 64 | 1 | 2, None, (NAN, NAN, 0.3), 0.0, AttitudeSetpoint(None, (None, None, 0.3), None, 9), False),
    # thrust only, clamped both ends
    (128 | 7, None, (0, 0, 0), 1.5, AttitudeSetpoint(None, None, 1.0, 9), True),
    (128 | 7, None, (0, 0, 0), -0.5, AttitudeSetpoint(None, None, 0.0, 9), True),
    (128 | 7, None, (0, 0, 0), 1.0, AttitudeSetpoint(None, None, 1.0, 9), False),
    # rate clamp then an in-range thrust: the earlier clamp stays reported
    (128 | 2 | 4, None, (3.0, 0, 0), 0.5, AttitudeSetpoint(None, (1.5, None, None), 0.5, 9), True),
])
def test_attitude_target_exact(mask, q, rates, thrust, want, clamped):
    sp, c = validate_attitude_target(mask, q, rates, thrust, 9, RATE_MAX)
    assert sp == want and c is clamped


@pytest.mark.parametrize("mask, q, rates, thrust", [
    (7, None, (0, 0, 0), 0.5),                    # attitude used, missing
    (7, (1.0, 0.0, 0.0), (0, 0, 0), 0.5),         # 3 components
    (7, (0.0, 0.0, 0.0, 0.0), (0, 0, 0), 0.5),    # zero quaternion
    (7, (NAN, 0.0, 0.0, 1.0), (0, 0, 0), 0.5),
    (128 | 64, None, (0.0, NAN, 0.0), 0.0),       # a used rate NaN
    (128 | 7, None, (0, 0, 0), NAN),              # used thrust NaN
    (128 | 64 | 7, None, (0, 0, 0), 0.0),         # nothing used
])
def test_attitude_target_rejected(mask, q, rates, thrust):
    assert validate_attitude_target(mask, q, rates, thrust, 9, RATE_MAX) == (None, False)


def test_quaternion_of_norm_exactly_1e_6_is_normalised_not_rejected():
    # the rule rejects |q| < 1e-6; |(1e-6, 0, 0, 0)| = 1e-6 exactly is kept, normalised, reported
    sp, clamped = validate_attitude_target(7, (1e-6, 0.0, 0.0, 0.0), (0, 0, 0), 0.5, 9, RATE_MAX)
    assert sp == AttitudeSetpoint(Q, None, 0.5, 9) and clamped is True
