"""Discrete ESO (design notes §5) and LADRC law (Eq. 30)."""
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from companion.control.eso import (DiscreteEso, RateEso, continuous_gains, discrete_gains,
                                   rate_gains, wrap_pi)
from companion.control.ladrc import bandwidth_tuning, ladrc_law


@pytest.mark.parametrize("s_eso,T", [(-60.0, 0.004), (-30.0, 0.001), (-150.0, 0.01)])
def test_discrete_error_dynamics_eigenvalues_are_beta(s_eso, T):
    l1, l2, l3 = discrete_gains(s_eso, T)
    phi = np.array([[1, T, T * T / 2], [0, 1, T], [0, 0, 1]])
    L = np.array([[l1], [l2], [l3]])
    C = np.array([[1.0, 0.0, 0.0]])
    A_err = (np.eye(3) - L @ C) @ phi
    beta = math.exp(s_eso * T)
    # characteristic polynomial equals (z - beta)^3 (a triple root is numerically ill-conditioned,
    # so compare coefficients, then the roots loosely)
    np.testing.assert_allclose(np.poly(A_err), np.poly([beta] * 3), atol=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(A_err) - beta)) < 1e-4


def test_continuous_gains_place_poles_at_s_eso():
    s = -40.0
    d1, d2, d3 = continuous_gains(s)
    A = np.array([[-d1, 1, 0], [-d2, 0, 1], [-d3, 0, 0]])      # A - D C
    np.testing.assert_allclose(np.poly(A), np.poly([s] * 3), rtol=1e-12)


def test_bandwidth_tuning_hand_numbers():
    t = bandwidth_tuning(0.5, 5.0)
    assert t.s_cl == -12.0 and t.s_eso == -60.0 and t.kp == 144.0 and t.kd == 24.0


def test_ladrc_law_hand_computed():
    # u = (144*(0.1) - 24*0.5 - 3.0) / (1/2.28) = (14.4 - 12 - 3) * 2.28 = -1.368
    assert ladrc_law(144.0, 24.0, 1 / 2.28, 0.1, 0.5, 3.0) == pytest.approx(-1.368, rel=1e-12)


def _simulate_double_integrator(d, g0=1 / 2.28, T=0.002, steps=3000, u_of=lambda k: 0.0, sub=20):
    """Exact double integrator x'' = d + g0 u with u held over each period; ESO sees y = x."""
    eso = DiscreteEso(g0, -60.0, T)
    x, v = 0.0, 0.0
    u = 0.0
    for k in range(steps):
        h = T / sub
        for _ in range(sub):
            a = d(k * T) + g0 * u
            x += v * h + 0.5 * a * h * h
            v += a * h
        eso.update(x, u)
        u = u_of(k)
    return eso, x, v


def test_z3_converges_to_constant_disturbance():
    eso, x, v = _simulate_double_integrator(lambda t: 2.5, u_of=lambda k: math.sin(0.01 * k))
    assert eso.z3 == pytest.approx(2.5, abs=1e-6)
    assert eso.z1 == pytest.approx(x, abs=1e-9)
    assert eso.z2 == pytest.approx(v, abs=1e-6)


def test_z3_tracks_slow_disturbance_with_bounded_lag():
    eso, _, _ = _simulate_double_integrator(lambda t: 3.0 * math.sin(2 * math.pi * 0.2 * t))
    # a triple pole at s_ESO = -60 delays a slow signal by ~3/60 s (the held input adds T/2)
    t_lagged = 3000 * 0.002 - 3 / 60 - 0.001
    assert eso.z3 == pytest.approx(3.0 * math.sin(2 * math.pi * 0.2 * t_lagged), abs=0.01)


def test_wrapped_observer_follows_through_pi():
    eso = DiscreteEso(1 / 3.857, -30.0, 0.004, wrap=True)
    eso.reset(3.0, 0.5, 0.0)
    ang = 3.0
    for _ in range(2000):
        ang += 0.5 * 0.004
        eso.update(wrap_pi(ang), 0.0)
    assert -math.pi <= eso.z1 < math.pi
    assert wrap_pi(eso.z1 - ang) == pytest.approx(0.0, abs=1e-6)
    assert eso.z2 == pytest.approx(0.5, abs=1e-6)


@given(st.floats(-50, 50), st.floats(-1e3, 1e3))
def test_wrap_pi_range(a, _):
    w = wrap_pi(a)
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)


def test_bad_gains_rejected():
    with pytest.raises(ValueError):
        discrete_gains(10.0, 0.004)
    with pytest.raises(ValueError):
        bandwidth_tuning(0.0, 5.0)


@pytest.mark.parametrize("gains", [discrete_gains, rate_gains])
@pytest.mark.parametrize("s_eso, T", [(0.0, 0.004), (0.5, 0.004), (-10.0, 0.0), (-10.0, -0.004)])
def test_observer_gains_need_a_stable_pole_and_a_positive_period(gains, s_eso, T):
    # s_ESO must be < 0 (0 and 0.5 are not), T > 0 (0 is not); the message names both values
    with pytest.raises(ValueError, match=rf"need s_eso < 0 and period_s > 0, got {s_eso}, {T}"):
        gains(s_eso, T)
    gains(-1e-9, 1e-9)                       # barely stable and barely positive: accepted


@pytest.mark.parametrize("settle, k", [(0.0, 5.0), (-1.0, 5.0), (0.5, 0.0), (0.5, -1.0)])
def test_bandwidth_tuning_needs_positive_settle_time_and_k_eso(settle, k):
    with pytest.raises(ValueError, match=rf"need settle_time_s > 0 and k_eso > 0, got {settle}, {k}"):
        bandwidth_tuning(settle, k)
    t = bandwidth_tuning(0.5, 0.5)           # k_eso < 1 is allowed (s_ESO slower than s_CL)
    assert t.s_eso == pytest.approx(0.5 * -12.0)


@pytest.mark.parametrize("cls", [DiscreteEso, RateEso])
def test_reset_defaults_to_zero_state(cls):
    eso = cls(1.0, -10.0, 0.01)
    eso.reset(1.0, 2.0, 3.0)
    assert (eso.z1, eso.z2, eso.z3) == (1.0, 2.0, 3.0)
    eso.reset()
    assert (eso.z1, eso.z2, eso.z3) == (0.0, 0.0, 0.0)


def test_discrete_observer_wraps_innovation_and_angle():
    # z1 = 3.13, y = -3.1 across pi: innovation wrap(-6.23) = -6.23 + 2 pi = 0.05319;
    # z1 = 3.13 + l1 e = 3.1438 > pi, kept in [-pi, pi): 3.1438 - 2 pi = -3.1394.
    b = math.exp(-10.0 * 0.01)
    l1 = 1.0 - b ** 3
    e = -6.23 + 2 * math.pi
    eso = DiscreteEso(1.0, -10.0, 0.01, wrap=True)
    eso.reset(3.13, 0.0, 0.0)
    eso.update(-3.1, 0.0)
    assert eso.z1 == pytest.approx(3.13 + l1 * e - 2 * math.pi, abs=1e-12)
    assert eso.z1 == pytest.approx(-3.1394, abs=1e-4)
    plain = DiscreteEso(1.0, -10.0, 0.01)
    plain.reset(3.13, 0.0, 0.0)
    plain.update(-3.1, 0.0)
    assert plain.z1 == pytest.approx(3.13 + l1 * -6.23, abs=1e-12)      # no wrap: the long way


def test_rate_observer_z1_is_the_measured_angle_wrapped_when_asked():
    eso = RateEso(1.0, -10.0, 0.01, wrap=True)
    eso.update(4.0, 0.0, 0.0)
    assert eso.z1 == pytest.approx(4.0 - 2 * math.pi, abs=1e-12)         # -2.2832
    eso.update(-1.0, 0.0, 0.0)
    assert eso.z1 == pytest.approx(-1.0, abs=1e-12)
    plain = RateEso(1.0, -10.0, 0.01)
    plain.update(4.0, 0.0, 0.0)
    assert plain.z1 == 4.0


def test_rate_observer_rate_defaults_to_zero():
    # update(y, u) without a rate measures 0: e = 0 - zb2 with zb2 = z2 = 1 (z3 = u = 0)
    m1, m2 = rate_gains(-10.0, 0.01)
    eso = RateEso(1.0, -10.0, 0.01)
    eso.reset(0.0, 1.0, 0.0)
    eso.update(0.0, 0.0)
    assert eso.z2 == pytest.approx(1.0 - m1, abs=1e-12)
    assert eso.z3 == pytest.approx(-m2, abs=1e-12)


# ---- gyro-aided option (attitude.ladrc.observer: rate) ------------------------------------
@pytest.mark.parametrize("s_eso,T", [(-60.0, 0.001), (-30.0, 0.004), (-150.0, 0.01)])
def test_rate_observer_error_dynamics_eigenvalues_are_beta(s_eso, T):
    m1, m2 = rate_gains(s_eso, T)
    phi = np.array([[1.0, T], [0.0, 1.0]])            # (x2, f): x2' = f + g0 u
    M = np.array([[m1], [m2]])
    C = np.array([[1.0, 0.0]])
    A_err = (np.eye(2) - M @ C) @ phi
    beta = math.exp(s_eso * T)
    np.testing.assert_allclose(np.poly(A_err), np.poly([beta, beta]), atol=1e-12)


def test_rate_observer_z3_converges_to_constant_disturbance():
    g0, T, d = 1 / 2.28, 0.002, 2.5
    eso = RateEso(g0, -60.0, T)
    x, v, u = 0.0, 0.0, 0.0
    for k in range(3000):
        a = d + g0 * u                         # exact over a period with u held
        x += v * T + 0.5 * a * T * T
        v += a * T
        eso.update(x, u, v)
        u = math.sin(0.01 * k)
    assert eso.z3 == pytest.approx(d, abs=1e-6)
    assert eso.z2 == pytest.approx(v, abs=1e-9)
    assert eso.z1 == x                         # the measured angle, not an estimate


def test_rate_observer_ignores_attitude_noise_in_z3():
    """The reason for the option: angle noise reaches the angle-only ESO's z3 through l3/T^2
    gains, but never the rate observer's (its z3 only sees the rate)."""
    rng = np.random.default_rng(1)
    g0, T = 1 / 2.28, 0.001
    angle_eso, rate_eso = DiscreteEso(g0, -60.0, T), RateEso(g0, -60.0, T)
    z3a, z3r = [], []
    for k in range(4000):
        n = 0.0035 * rng.standard_normal()     # 0.2 deg of attitude noise, vehicle at rest
        angle_eso.update(n, 0.0)
        rate_eso.update(n, 0.0, 0.0)
        if k > 1000:
            z3a.append(angle_eso.z3)
            z3r.append(rate_eso.z3)
    assert np.std(z3a) > 1.0                   # rad/s^2: the chatter seen in the noisy scenario
    assert np.std(z3r) == 0.0


def test_controller_builds_with_the_rate_observer():
    from dataclasses import replace
    from companion.control import make_attitude_controller
    from companion.control.attitude import AttitudeSetpoint, AxisState3
    from test_control_params import example_params
    cfg = example_params()
    cfg = replace(cfg, attitude=replace(cfg.attitude, ladrc=replace(cfg.attitude.ladrc, observer="rate")))
    ctl = make_attitude_controller("adrc", cfg, 0.001)
    assert all(isinstance(ax.eso, RateEso) for ax in ctl.axes)
    cmd = ctl.step(AxisState3(0.1, 0.0, 0.0, 0.0, 0.0, 0.0), AttitudeSetpoint(0.0, 0.0, 0.0), 0.001)
    assert cmd.torque_nm[0] < 0.0              # roll right of the setpoint -> negative roll torque
