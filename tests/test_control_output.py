"""Backstepping closed-loop poles (design notes §7) and output normalisation."""
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from companion.control.backstepping import (check_eq60_gains, closed_loop_poles, eq60_law, sound_closed_loop_poles,
                                            sound_law)
from companion.control.output import TorqueOutput, attitude_target, euler_to_quat, normalise_thrust


def _linear_closed_loop(law, g0=0.4):
    """State matrix of (e1, e1') under x'' = f + g0 u with f^ = f = 0, found by probing the law."""
    col = lambda e1, de1: g0 * law(e1, de1)
    return np.array([[0.0, 1.0], [col(1.0, 0.0), col(0.0, 1.0)]])


@pytest.mark.parametrize("k", [(2.0, 1.0, 1.0), (6.0, 0.1, 0.5), (8.0, 8.0, 1.0), (1.0, 3.0, 0.2)])
def test_eq60_poles_match_the_law(k):
    k1, k2, k3 = k
    A = _linear_closed_loop(lambda e1, de1: eq60_law(k1, k2, k3, 0.4, e1, de1, 0.0))
    got = sorted(np.linalg.eigvals(A), key=lambda z: (z.real, z.imag))
    want = sorted(closed_loop_poles(k1, k2, k3), key=lambda z: (z.real, z.imag))
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_eq60_hand_computed():
    # k1=2, k2=1, k3=1: a = 0 - 2 = -2, c = 2 - 8 = -6 -> s^2 + 2 s + 6, poles -1 +- j sqrt(5)
    p = sorted(closed_loop_poles(2.0, 1.0, 1.0), key=lambda z: z.imag)
    assert p[0] == pytest.approx(complex(-1, -math.sqrt(5))) and p[1] == pytest.approx(complex(-1, math.sqrt(5)))
    # e1 = 0.1, e1' = 0.2, f^ = 1, g0 = 0.5: e2 = 0.4; u = 2 ((2 - 4) 0.1 + (1 - 1 - 2) 0.4 - 2) = -6
    assert eq60_law(2.0, 1.0, 1.0, 0.5, 0.1, 0.2, 1.0) == pytest.approx(-6.0)


def test_eq60_unstable_gains_refused_with_poles():
    check_eq60_gains(2.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="unstable.*poles"):
        check_eq60_gains(2.0, 1.0, 5.0)          # k3 > 2 k1 k2
    with pytest.raises(ValueError, match="unstable"):
        check_eq60_gains(0.1, 0.1, 0.5)          # damping ok (a = -5.1) but k3 = 0.5 > 2 k1 k2 = 0.02
    with pytest.raises(ValueError, match="> 0"):
        check_eq60_gains(1.0, 0.0, 1.0)


@given(st.floats(0.01, 50), st.floats(0.01, 50), st.floats(0.01, 50))
def test_eq60_stability_condition(k1, k2, k3):
    stable = max(p.real for p in closed_loop_poles(k1, k2, k3)) < 0
    assert stable == (k1 * k2 > k3 - 1 and k3 < 2 * k1 * k2)


@pytest.mark.parametrize("k1,k2", [(1.0, 1.0), (8.0, 8.0), (0.5, 20.0)])
def test_sound_law_poles_and_always_stable(k1, k2):
    A = _linear_closed_loop(lambda e1, de1: sound_law(k1, k2, 0.4, e1, de1, 0.0))
    got = sorted(np.linalg.eigvals(A), key=lambda z: (z.real, z.imag))
    want = sorted(sound_closed_loop_poles(k1, k2), key=lambda z: (z.real, z.imag))
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert max(p.real for p in want) < 0


def test_sound_law_cancels_disturbance():
    # x'' = f + g0 u with u from the law and f^ = f: x'' independent of f
    for f in (-3.0, 0.0, 7.0):
        g0 = 0.5
        assert f + g0 * sound_law(2.0, 3.0, g0, 0.1, 0.2, f) == pytest.approx(-0.1 - 2 * 0.2 - 3 * (0.2 + 0.2))


def test_torque_saturation_and_normalisation():
    out = TorqueOutput((125.6, 125.6, 4.0))
    assert out.saturate(2, 9.0) == 4.0 and out.saturate(0, -200.0) == -125.6 and out.saturate(1, 10.0) == 10.0
    assert out.saturate(0, float("nan")) == 0.0
    assert out.normalise((62.8, -125.6, 2.0)) == pytest.approx((0.5, -1.0, 0.5))
    assert out.normalise((1e9, 0.0, -1e9)) == (1.0, 0.0, -1.0)


def test_thrust_normalisation():
    assert normalise_thrust(240.0, 480.0) == 0.5
    assert normalise_thrust(-5.0, 480.0) == 0.0 and normalise_thrust(999.0, 480.0) == 1.0


def _rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_euler_to_quat_is_zyx(roll, pitch, yaw):
    q = euler_to_quat(roll, pitch, yaw)
    assert sum(v * v for v in q) == pytest.approx(1.0)
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    np.testing.assert_allclose(_rot(q), Rz @ Ry @ Rx, atol=1e-12)


def test_attitude_target():
    q, thr = attitude_target(0.0, 0.0, math.pi / 2, 240.0, 480.0)
    assert q == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))) and thr == 0.5


def test_normalise_uses_each_axis_own_limit_and_clips_both_ends():
    # distinct limits per axis, so an axis divided by another's limit shows: 50/100, -25/50, 2/4
    out = TorqueOutput((100.0, 50.0, 4.0))
    assert out.normalise((50.0, -25.0, 2.0)) == (0.5, -0.5, 0.5)
    assert out.normalise((-1e9, -1e9, -1e9)) == (-1.0, -1.0, -1.0)
    assert out.normalise((1e9, 1e9, 1e9)) == (1.0, 1.0, 1.0)
    assert out.normalise((-150.0, 75.0, -6.0)) == (-1.0, 1.0, -1.0)      # 1.5x each limit
