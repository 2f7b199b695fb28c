"""Rates mode core (companion/control/rate_loop_model.py): the rate-lag observers and law against
hand-computed numbers, their eigenvalues, their torque-mode limit, and disturbance estimation."""
import math

import pytest

from companion.control.attitude import AxisController
from companion.control.eso import discrete_gains, rate_gains
from companion.control.ladrc import bandwidth_tuning
from companion.control.rate_loop_model import (RateLoopEso, RateLoopRateEso, angle_lag_gains,
                                               lag_transition, rate_lag_gains)

TAU, T, S = 0.1, 0.01, -60.0          # round numbers: alpha = e^-0.1, b = e^-0.6


def test_lag_transition_by_hand():
    phi, gam = lag_transition(TAU, T)
    alpha = 0.9048374180359595           # e^-0.1
    beta = 0.0951625819640405            # 1 - e^-0.1
    assert phi[1][1] == pytest.approx(alpha, rel=1e-14)
    assert phi[0][1] == pytest.approx(TAU * beta, rel=1e-13) == pytest.approx(phi[1][2], rel=1e-13)
    # tau (T - tau beta) = 0.1 (0.01 - 0.00951625819640405) = 4.83741803595950e-05
    assert phi[0][2] == pytest.approx(4.83741803595950e-05, rel=1e-9)
    assert gam == pytest.approx((4.83741803595950e-04, beta, 0.0), rel=1e-9)
    assert phi[2] == (0.0, 0.0, 1.0) and phi[1][0] == phi[2][0] == 0.0


def test_rate_observer_gains_by_hand():
    # m1 = 1 - b^2/alpha = 1 - e^-1.2 / e^-0.1 = 1 - e^-1.1 = 0.667128916...
    # m2 = (1 - b)^2 / (tau (1 - alpha)) = (1 - e^-0.6)^2 / (0.1 (1 - e^-0.1)) = 21.3919100...
    m1, m2 = rate_lag_gains(S, T, TAU)
    assert m1 == pytest.approx(1.0 - math.exp(-1.1), rel=1e-12) == pytest.approx(0.6671289163, rel=1e-9)
    assert m2 == pytest.approx(21.39191009, rel=1e-8)


def _eigen_coeffs(m):
    (a, b, c), (d, e, f), (g, h, i) = m
    return (a + e + i, (a * e - b * d) + (a * i - c * g) + (e * i - f * h),
            a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g))


@pytest.mark.parametrize("tau", [0.02, 0.077, 0.43, 2.0])
@pytest.mark.parametrize("period", [0.001, 0.004])
def test_angle_observer_puts_all_three_eigenvalues_at_b(tau, period):
    l = angle_lag_gains(S, period, tau)
    phi, _ = lag_transition(tau, period)
    m = [[phi[i][j] - l[i] * phi[0][j] for j in range(3)] for i in range(3)]   # (I - L C) Phi
    b = math.exp(S * period)
    c1, c2, c3 = _eigen_coeffs(m)
    assert (c1, c2, c3) == pytest.approx((3 * b, 3 * b * b, b ** 3), rel=1e-9, abs=1e-12)


def test_angle_observer_gains_at_the_round_case():
    # solved by hand from det(lambda I - Phi + L r) = (lambda - b)^3 for tau 0.1, T 0.01, s -60
    assert angle_lag_gains(S, T, TAU) == pytest.approx((0.817316476, 41.44447603, 965.1780914), rel=1e-8)


def test_both_observers_reduce_to_the_torque_mode_ones_for_a_slow_rate_loop():
    assert angle_lag_gains(S, T, 1e6) == pytest.approx(discrete_gains(S, T), rel=1e-6)
    assert rate_lag_gains(S, T, 1e6) == pytest.approx(rate_gains(S, T), rel=1e-6)


def test_rate_observer_one_step_by_hand():
    eso = RateLoopRateEso(1.0 / TAU, S, T)
    eso.reset(0.2, 0.5, 1.0)
    eso.update(0.21, 0.8, rate=0.6)
    # zb2 = alpha 0.5 + tau beta 1.0 + beta 0.8 = 0.452418709 + 0.009516258 + 0.076130066
    zb2 = 0.9048374180359595 * 0.5 + 0.00951625819640405 + 0.0951625819640405 * 0.8
    m1, m2 = 1.0 - math.exp(-1.1), 21.391910089311548
    assert eso.z2 == pytest.approx(zb2 + m1 * (0.6 - zb2), rel=1e-12)
    assert eso.z3 == pytest.approx(1.0 + m2 * (0.6 - zb2), rel=1e-12)
    assert eso.z1 == 0.21


def _lag_plant(observer, f: float, u_of_k, steps: int, tau=TAU, period=T):
    """Exact ZOH rate-lag axis with a constant disturbance f; the observer follows it."""
    x1 = x2 = 0.0
    alpha = math.exp(-period / tau)
    for k in range(steps):
        u = u_of_k(k)
        # exact: x2 -> u + tau f with time constant tau; x1 integrates x2
        ss = u + tau * f
        x1 += ss * period + (x2 - ss) * tau * (1.0 - alpha)
        x2 = ss + (x2 - ss) * alpha
        observer.update(x1, u, x2)
    return x1, x2


@pytest.mark.parametrize("cls", [RateLoopEso, RateLoopRateEso])
def test_observers_estimate_the_disturbance_not_the_rate_loop(cls):
    """f = 2 rad/s^2 (a fault) under a varying rate command: z3 -> 2, the lag itself is no
    disturbance (a torque-mode observer would carry -x2/tau in z3)."""
    eso = cls(1.0 / TAU, S, T)
    x1, x2 = _lag_plant(eso, 2.0, lambda k: 0.3 * math.sin(0.05 * k), 300)
    assert eso.z3 == pytest.approx(2.0, abs=1e-6)
    assert eso.z2 == pytest.approx(x2, abs=1e-6) and eso.z1 == pytest.approx(x1, abs=1e-6)


def test_rates_axis_law_is_z2_plus_tau_times_the_ladrc_acceleration():
    """First step from the measured state (z3 = 0): u = z2 + tau (K_P e - K_D z2)."""
    ax = AxisController(g0=999.0, settle_time_s=0.5, k_eso=5.0, torque_max_nm=1.5, period_s=T,
                        rate_loop_tau_s=TAU)
    assert ax.g0 == pytest.approx(1.0 / TAU)
    tun = bandwidth_tuning(0.5, 5.0)                   # s_CL = -12: K_P 144, K_D 24
    u, d = ax.step(angle=0.01, rate=0.05, angle_d=0.02, dt=T)
    assert u == pytest.approx(0.05 + TAU * (tun.kp * 0.01 - tun.kd * 0.05), rel=1e-12)   # 0.074
    assert u == pytest.approx(0.074, rel=1e-12) and d.z3 == 0.0 and d.f_hat == 0.0
    # a big demand saturates at the rate limit (the observer is fed the saturated rate)
    u, _ = ax.step(angle=0.01, rate=0.05, angle_d=1.0, dt=T)
    assert u == 1.5 and ax.u_applied == 1.5


def test_rates_axis_flies_the_lag_plant_to_its_setpoint_with_a_disturbance():
    ax = AxisController(g0=1.0, settle_time_s=0.5, k_eso=5.0, torque_max_nm=1.5, period_s=0.004,
                        rate_loop_tau_s=0.077)
    x1 = x2 = 0.0
    alpha = math.exp(-0.004 / 0.077)
    f = -3.0
    for _ in range(1500):                               # 6 s
        u, d = ax.step(x1, x2, 0.1, 0.004)
        ss = u + 0.077 * f
        x1 += ss * 0.004 + (x2 - ss) * 0.077 * (1.0 - alpha)
        x2 = ss + (x2 - ss) * alpha
    assert x1 == pytest.approx(0.1, abs=1e-4) and d.z3 == pytest.approx(f, abs=1e-3)


def test_bad_rate_loop_arguments_are_refused():
    with pytest.raises(ValueError, match="tau_s > 0"):
        lag_transition(0.0, T)
    with pytest.raises(ValueError, match="s_eso < 0"):
        angle_lag_gains(1.0, T, TAU)
    with pytest.raises(ValueError, match="s_eso < 0"):
        rate_lag_gains(-1.0, 0.0, TAU)
