"""The torque the autopilot's mixer applied, rebuilt from its motor outputs, fed to the observer."""
import math

import pytest
from hypothesis import given, strategies as st

from companion.control import AttitudeSetpoint, AxisState3, make_attitude_controller
from companion.control.applied_torque import MotorOutputModel, is_fresh
from companion.control.attitude import AxisController
from companion.control.params import MixerParams
from test_control_params import example_params

F_MAX = 120.0                        # one motor, N (Table 1 K)
C_R, W_B = 291.33, 68.74             # Table 1
R = W_B / (C_R + W_B)
L = 0.74 / math.sqrt(2.0)
K = 4.162e-5 / (F_MAX / (C_R + W_B) ** 2)
MIXER = MixerParams(arm_m=L, yaw_moment_per_thrust_m=K, idle_speed_fraction=R, output_range=(0.0, 1.0))
S_ROLL, S_PITCH, S_YAW = (-1, 1, 1, -1), (1, -1, 1, -1), (1, 1, -1, -1)   # PX4 quad X, Eq. 1


def throttle_for(f_n):
    """The autopilot's inversion of the motor curve: F = c_T (C_R s + w_b)^2 -> s."""
    c_t = F_MAX / (C_R + W_B) ** 2
    return (math.sqrt(f_n / c_t) - W_B) / C_R


def test_hover_outputs_give_no_torque_and_the_weight():
    m = MotorOutputModel(MIXER, F_MAX)
    s = throttle_for(26.8 * 9.8 / 4)
    f = m.thrusts((s,) * 4)
    assert sum(f) == pytest.approx(26.8 * 9.8, rel=1e-12)
    assert m.torque((s,) * 4) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_idle_and_full_throttle_thrusts():
    m = MotorOutputModel(MIXER, F_MAX)
    # throttle 0 spins at w_b: F = c_T w_b^2 = 120 (68.74/360.07)^2 = 4.373 N; throttle 1 is F_max
    assert m.thrusts((0.0, 1.0, 0.0, 1.0)) == pytest.approx((4.3734, 120.0, 4.3734, 120.0), rel=1e-4)


@given(st.floats(-100.0, 100.0), st.floats(-100.0, 100.0), st.floats(-4.0, 4.0),
       st.floats(150.0, 340.0))
def test_rebuilds_any_unsaturated_demand_exactly(roll, pitch, yaw, thrust):
    """Mix a demand as the autopilot does (inverse of Eq. 1, then the motor curve inverted); where
    no motor saturates the rebuilt torque is the demand."""
    f = [thrust / 4 + S_ROLL[i] * roll / (4 * L) + S_PITCH[i] * pitch / (4 * L) + S_YAW[i] * yaw / (4 * K)
         for i in range(4)]
    if not all(W_B ** 2 * F_MAX / (C_R + W_B) ** 2 < fi < F_MAX for fi in f):
        return
    tau = MotorOutputModel(MIXER, F_MAX).torque([throttle_for(fi) for fi in f])
    assert tau == pytest.approx((roll, pitch, yaw), abs=1e-7)


def test_a_saturated_mixer_is_seen_as_it_is():
    """Motors 2 and 3 at full throttle, 1 and 4 at idle: the largest roll torque the airframe has
    (2 l (F_max - F_idle)), whatever the companion asked for, and no yaw."""
    m = MotorOutputModel(MIXER, F_MAX)
    roll, pitch, yaw = m.torque((0.0, 1.0, 1.0, 0.0))
    f_idle = F_MAX * R * R
    assert roll == pytest.approx(2 * L * 2 * (F_MAX - f_idle) / 2, rel=1e-12)
    assert pitch == pytest.approx(0.0, abs=1e-12) and yaw == pytest.approx(0.0, abs=1e-12)


def test_pwm_outputs_map_through_the_output_range():
    pwm = MixerParams(arm_m=L, yaw_moment_per_thrust_m=K, idle_speed_fraction=R, output_range=(1000.0, 2000.0))
    a = MotorOutputModel(pwm, F_MAX).torque((1500.0, 1600.0, 1600.0, 1500.0))
    b = MotorOutputModel(MIXER, F_MAX).torque((0.5, 0.6, 0.6, 0.5))
    assert a == pytest.approx(b, rel=1e-12)


@pytest.mark.parametrize("bad", [(0.5, 0.5, math.nan, 0.5), (0.5, 0.5, 1.2, 0.5), (0.5, -0.1, 0.5, 0.5),
                                 (0.5, 0.5, 0.5), (math.inf,) * 4])
def test_outputs_that_are_not_throttles_give_none(bad):
    assert MotorOutputModel(MIXER, F_MAX).torque(bad) is None


def test_slightly_outside_the_range_is_clipped():
    m = MotorOutputModel(MIXER, F_MAX)
    assert m.torque((1.02, -0.02, 1.0, 0.0)) == m.torque((1.0, 0.0, 1.0, 0.0))


def test_outputs_are_fresh_only_within_half_a_period():
    assert is_fresh(1.000, 1.000, 0.001)
    assert is_fresh(1.0004, 1.000, 0.001)
    assert not is_fresh(0.999, 1.000, 0.001)
    assert not is_fresh(math.nan, 1.000, 0.001)


# ----------------------------------------------------------------------------- into the observer
def test_set_applied_replaces_the_box_saturated_command_in_the_next_predict():
    ctl = make_attitude_controller("adrc", example_params())
    sp = AttitudeSetpoint(0.0, 0.0, 0.0)
    ctl.step(AxisState3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), sp, 0.001)
    ctl.set_applied_torque((12.5, -3.0, 0.7))
    cmd = ctl.step(AxisState3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), sp, 0.001)
    assert tuple(d.u_obs for d in cmd.diag) == (12.5, -3.0, 0.7)
    ctl.set_applied_torque((math.nan, math.nan, math.nan))          # ignored: own command used
    cmd2 = ctl.step(AxisState3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), sp, 0.001)
    assert tuple(d.u_obs for d in cmd2.diag) == cmd.torque_nm


@pytest.mark.parametrize("feed_applied, max_z3_error", [(True, 0.005), (False, None)])
def test_observer_is_unbiased_only_when_fed_the_applied_torque(feed_applied, max_z3_error):
    """Yaw with a mixer that sheds half of the demand once the motors saturate (|u| > 2 N m) and a
    true disturbance of 0.1 rad/s^2. Fed the applied torque the ESO estimates 0.1; fed its own
    command it takes the shed torque for disturbance."""
    J, T, f_true = 3.857, 0.001, 0.1
    ax = AxisController(g0=1.0 / J, settle_time_s=2.0, k_eso=5.0, torque_max_nm=4.0, period_s=T, wrap=True)
    ang = rate = 0.0
    z3 = []
    for k in range(8000):
        u, d = ax.step(ang, rate, 1.0, T)               # a 1 rad yaw step saturates for a while
        applied = u if abs(u) <= 2.0 else math.copysign(2.0 + 0.5 * (abs(u) - 2.0), u)
        if feed_applied:
            ax.set_applied(applied)
        a = applied / J + f_true
        ang += rate * T + 0.5 * a * T * T
        rate += a * T
        if abs(u) > 2.5 and k >= 1000:           # saturated, observer converged (s_ESO = -15 1/s)
            z3.append(d.z3)
    assert len(z3) > 500
    err = max(abs(z - f_true) for z in z3)
    if max_z3_error is not None:
        assert err < max_z3_error
    else:
        assert err > 0.1          # the shed torque, (|u| - 2)/2/J, read as disturbance


# ------------------------------------------------------------------ by hand, round numbers
# arm 0.5 m, k = 0.02 m, r = 0.2, outputs 1000..2000 (PWM-like), F_max = 100 N:
# raw (1000, 1500, 2000, 1250) -> sigma (0, 0.5, 1, 0.25) -> w/w_max = 0.8 sigma + 0.2 =
# (0.2, 0.6, 1.0, 0.4) -> F = 100 (w/w_max)^2 = (4, 36, 100, 16) N
ROUND = MixerParams(arm_m=0.5, yaw_moment_per_thrust_m=0.02, idle_speed_fraction=0.2,
                    output_range=(1000.0, 2000.0))


def test_thrusts_and_torque_by_hand():
    m = MotorOutputModel(ROUND, 100.0)
    assert m.thrusts((1000.0, 1500.0, 2000.0, 1250.0)) == pytest.approx((4.0, 36.0, 100.0, 16.0), rel=1e-12)
    # roll l (F2 + F3 - F1 - F4) = 0.5 * 116, pitch l (F1 + F3 - F2 - F4) = 0.5 * 52,
    # yaw k (F1 + F2 - F3 - F4) = 0.02 * -76
    assert m.torque((1000.0, 1500.0, 2000.0, 1250.0)) == pytest.approx((58.0, 26.0, -1.52), rel=1e-12)
    # F1 and F4 swapped: (16, 36, 100, 4) -> roll 0.5 * 116, pitch 0.5 * 76, yaw 0.02 * -52
    assert m.torque((1250.0, 1500.0, 2000.0, 1000.0)) == pytest.approx((58.0, 38.0, -1.04), rel=1e-12)


def test_a_fifth_output_is_ignored_and_three_are_not_enough():
    m = MotorOutputModel(ROUND, 100.0)
    assert m.thrusts((1000.0, 1500.0, 2000.0, 1250.0, 5000.0)) == m.thrusts((1000.0, 1500.0, 2000.0, 1250.0))
    assert m.thrusts((1000.0, 1500.0, 2000.0)) is None
    assert m.thrusts(()) is None


def test_output_tolerance_edges():
    m = MotorOutputModel(ROUND, 100.0)
    # 5 % of the range either side is clipped to the range, beyond it is not a throttle
    assert m.thrusts((950.0, 2050.0, 1000.0, 2000.0)) == pytest.approx((4.0, 100.0, 4.0, 100.0), rel=1e-12)
    assert m.thrusts((949.0, 1500.0, 1500.0, 1500.0)) is None
    assert m.thrusts((1500.0, 2051.0, 1500.0, 1500.0)) is None
    assert m.thrusts((1500.0, 1500.0, 1500.0, -math.inf)) is None


def test_is_fresh_within_half_a_period():
    assert is_fresh(1.0, 1.0, 0.001)
    assert is_fresh(1.0005, 1.0, 0.001) and is_fresh(0.9995, 1.0, 0.001)     # exactly half
    assert is_fresh(1.0005009, 1.0, 0.001)                                  # + 1 us slack
    assert not is_fresh(1.000502, 1.0, 0.001) and not is_fresh(0.999498, 1.0, 0.001)
    assert is_fresh(1.004, 1.0, 0.01)                                       # 4 ms of a 10 ms period
    assert not is_fresh(math.nan, 1.0, 0.001) and not is_fresh(math.inf, 1.0, 0.001)
    assert not is_fresh(-math.inf, 1.0, 0.001)
