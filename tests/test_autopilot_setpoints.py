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
