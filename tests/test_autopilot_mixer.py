"""Mixer against hand-computed numbers (airframe: F_max 120 N, l = 0.74/sqrt2, k = C_m/c_T, k_y 4 N m)."""
import math

import pytest

from sitl_plant.airframe import load_airframe
from sitl_plant.autopilot.mixer import QuadXMixer

AF = load_airframe()
L = 0.74 / math.sqrt(2.0)
C_T = 120.0 / (291.33 + 68.74) ** 2
K = 4.162e-5 / C_T


@pytest.fixture
def mixer():
    return QuadXMixer(AF)


def test_pure_thrust_splits_evenly(mixer):
    assert mixer.motor_thrusts(0, 0, 0, 0.5) == pytest.approx([60.0] * 4)


def test_pure_roll_two_full_two_off(mixer):
    # roll 1.0 = 2 l F_max; at thrust 0.5: motors 2, 3 (left) full, 1, 4 off
    assert mixer.motor_thrusts(1.0, 0, 0, 0.5) == pytest.approx([0.0, 120.0, 120.0, 0.0])


def test_small_roll_pitch_yaw_hand_numbers(mixer):
    # roll 0.1 -> +-6 N, pitch -0.05 -> -+3 N, yaw 0.1 -> 0.4 N m / (4 k) per motor
    dy = 0.4 / (4 * K)
    f = mixer.motor_thrusts(0.1, -0.05, 0.1, 0.5)
    assert f == pytest.approx([60 - 6 - 3 + dy, 60 + 6 + 3 + dy, 60 + 6 - 3 - dy, 60 - 6 + 3 - dy])


def test_body_wrench_round_trip(mixer):
    f = mixer.motor_thrusts(0.1, 0.2, -0.05, 0.55)
    T, tr, tp, ty = mixer.body_wrench(f)
    assert T == pytest.approx(0.55 * 480)
    assert tr == pytest.approx(0.1 * 2 * L * 120)
    assert tp == pytest.approx(0.2 * 2 * L * 120)
    assert ty == pytest.approx(-0.05 * 4.0)


def test_saturation_keeps_roll_sheds_yaw_then_reduces_collective(mixer):
    f = mixer.motor_thrusts(0.5, 0.0, 1.0, 0.9)
    T, tr, tp, ty = mixer.body_wrench(f)
    assert tr == pytest.approx(0.5 * 2 * L * 120)       # roll kept in full
    assert tp == pytest.approx(0.0, abs=1e-9)
    assert T < 0.9 * 480                                 # collective reduced to fit the top
    assert 0.0 <= ty < 4.0                               # yaw shed
    assert max(f) <= 120.0 + 1e-9 and min(f) >= 0.0


def test_low_thrust_never_raised_roll_scaled(mixer):
    f = mixer.motor_thrusts(0.5, 0.0, 0.0, 0.1)          # +-30 N around 12 N
    T, tr, _, _ = mixer.body_wrench(f)
    assert T == pytest.approx(0.1 * 480)
    assert tr == pytest.approx(12.0 * 2 * L * 2)          # scaled so the low motors sit at 0
    assert min(f) == pytest.approx(0.0, abs=1e-9)


def test_throttle_inverts_motor_curve(mixer):
    assert mixer.throttle(120.0) == pytest.approx(1.0)
    w = 68.74 + 291.33 * 0.6
    assert mixer.throttle(C_T * w * w) == pytest.approx(0.6)
    assert mixer.throttle(0.0) == 0.0
    assert mixer.mix(float("nan"), 0, 0, float("inf")) == pytest.approx([1.0] * 4)


# ------------------------------------------------------------ saturation paths, by hand (issue 12)
class RoundAirframe:
    """Round numbers: F_max 10 N, l 0.5 m, k 0.1 m, yaw 1.0 = 2 N m, c_T 1e-5, C_R 1000, idle 100 rad/s.
    So thrust 1.0 = 40 N (c = 10 T per motor), roll/pitch 1.0 = 10 N m (5 N per motor per unit),
    yaw 1.0 = 2 N m (2 / (4 k) = 5 N per motor per unit)."""
    max_thrust_n = 10.0
    moment_arm_m = 0.5
    yaw_moment_per_thrust_m = 0.1
    thrust_coeff = 1e-5
    motor_gain_rad_s = 1000.0
    motor_idle_rad_s = 100.0
    yaw_torque_limit_nm = 2.0


@pytest.fixture
def rm():
    return QuadXMixer(RoundAirframe())


def test_round_mixer_unsaturated(rm):
    # roll .2, pitch .1: rp = 5 (s_r .2 + s_p .1) = (-.5, .5, 1.5, -1.5); yaw .1 -> (.5, .5, -.5, -.5); c = 5
    assert rm.last_yaw_scale == 1.0 and rm.last_rp_scale == 1.0
    assert rm.motor_thrusts(0.2, 0.1, 0.1, 0.5) == pytest.approx([5.0, 6.0, 6.0, 3.0], abs=1e-12)
    assert rm.last_yaw_scale == 1.0 and rm.last_rp_scale == 1.0


def test_round_mixer_roll_pitch_span_beyond_f_max_is_scaled(rm):
    # roll 1, pitch 1: rp = (0, 0, 10, -10), span 20 > 10 -> scale 0.5 -> (0, 0, 5, -5); c = 5 fits
    assert rm.motor_thrusts(1.0, 1.0, 0.0, 0.5) == pytest.approx([5.0, 5.0, 10.0, 0.0], abs=1e-12)
    assert rm.last_rp_scale == 0.5
    # and then the bottom too: thrust .2, c = 2, 2 - 5 < 0 -> s = 2/5 -> scale 0.5 * 0.4 = 0.2
    assert rm.motor_thrusts(1.0, 1.0, 0.0, 0.2) == pytest.approx([2.0, 2.0, 4.0, 0.0], abs=1e-12)
    assert rm.last_rp_scale == pytest.approx(0.2, abs=1e-15)


def test_round_mixer_top_saturation_reduces_collective_only(rm):
    # roll .4: rp = (-2, 2, 2, -2); thrust .9: c = 9, 9 + 2 > 10 -> c = 8
    assert rm.motor_thrusts(0.4, 0.0, 0.0, 0.9) == pytest.approx([6.0, 10.0, 10.0, 6.0], abs=1e-12)
    assert rm.last_rp_scale == 1.0


def test_round_mixer_bottom_saturation_scales_roll_pitch_never_raises_thrust(rm):
    # roll .4, thrust .1: c = 1, 1 - 2 < 0 -> s = 1/2
    assert rm.motor_thrusts(0.4, 0.0, 0.0, 0.1) == pytest.approx([0.0, 1.0 + 1.0, 2.0, 0.0], abs=1e-12)
    assert rm.last_rp_scale == 0.5
    # with yaw .2 (yi = +-1): motor 4 has f = 0 and yi = -1 -> no yaw fits at all
    assert rm.motor_thrusts(0.4, 0.0, 0.2, 0.1) == pytest.approx([0.0, 2.0, 2.0, 0.0], abs=1e-12)
    assert rm.last_yaw_scale == 0.0


def test_round_mixer_yaw_is_shed_first_top_and_bottom(rm):
    # yaw 1 (yi = (5, 5, -5, -5)), thrust .7: f = 7, 7 + 5 > 10 -> y_scale = 3/5
    assert rm.motor_thrusts(0.0, 0.0, 1.0, 0.7) == pytest.approx([10.0, 10.0, 4.0, 4.0], abs=1e-12)
    assert rm.last_yaw_scale == pytest.approx(0.6, abs=1e-15)
    # thrust .3: f = 3, 3 - 5 < 0 -> y_scale = 3/5
    assert rm.motor_thrusts(0.0, 0.0, 1.0, 0.3) == pytest.approx([6.0, 6.0, 0.0, 0.0], abs=1e-12)
    assert rm.last_yaw_scale == pytest.approx(0.6, abs=1e-15)
    assert rm.motor_thrusts(0.0, 0.0, -1.0, 0.3) == pytest.approx([0.0, 0.0, 6.0, 6.0], abs=1e-12)
    # a small yaw (yi = 1) at thrust .95: f = 9.5, 9.5 + 1 > 10 -> y_scale = 0.5
    assert rm.motor_thrusts(0.0, 0.0, 0.2, 0.95) == pytest.approx([10.0, 10.0, 9.0, 9.0], abs=1e-12)
    assert rm.last_yaw_scale == pytest.approx(0.5, abs=1e-15)


def test_round_mixer_clips_demands_to_their_ranges(rm):
    # roll -1.5, pitch .5 is clipped to roll -1: rp = (7.5, -7.5, -2.5, 2.5), span 15 -> scale 2/3
    assert rm.motor_thrusts(-1.5, 0.5, 0.0, 0.5) == pytest.approx(rm.motor_thrusts(-1.0, 0.5, 0.0, 0.5))
    assert rm.motor_thrusts(-1.0, 0.5, 0.0, 0.5) == pytest.approx([10.0, 0.0, 5 - 5 / 3, 5 + 5 / 3], abs=1e-12)
    assert rm.motor_thrusts(1.5, 0.5, 0.0, 0.5) == pytest.approx(rm.motor_thrusts(1.0, 0.5, 0.0, 0.5))
    assert rm.motor_thrusts(0.5, -1.5, 0.0, 0.5) == pytest.approx(rm.motor_thrusts(0.5, -1.0, 0.0, 0.5))
    assert rm.motor_thrusts(0.5, 1.5, 0.0, 0.5) == pytest.approx(rm.motor_thrusts(0.5, 1.0, 0.0, 0.5))
    # yaw 1.5 -> 1 at thrust .4: f = 4; 4 - 5 < 0 -> y_scale 4/5 (unclipped 1.5 would give 4/7.5)
    for y in (1.5, -1.5):
        rm.motor_thrusts(0.0, 0.0, y, 0.4)
        assert rm.last_yaw_scale == pytest.approx(0.8, abs=1e-15)
    assert rm.motor_thrusts(0.0, 0.0, 0.0, 2.0) == pytest.approx([10.0] * 4)
    assert rm.motor_thrusts(0.0, 0.0, 0.0, -1.0) == [0.0] * 4


def test_round_mixer_throttle_curve_by_hand(rm):
    # sigma = (sqrt(F / 1e-5) - 100) / 1000: 0.5 N -> (223.607 - 100) / 1000 = 0.123607
    assert rm.throttle(0.5) == pytest.approx((math.sqrt(5e4) - 100.0) / 1000.0, rel=1e-12)
    assert rm.throttle(0.5) == pytest.approx(0.123607, abs=1e-6)
    assert rm.throttle(12.1) == pytest.approx(1.0, rel=1e-12)     # omega = 1100 rad/s: full
    assert rm.throttle(20.0) == 1.0 and rm.throttle(0.0) == 0.0 and rm.throttle(-3.0) == 0.0
    assert rm.throttle(float("nan")) == 0.0


def test_clip_nan_goes_to_zero_if_in_range_else_to_lo():
    from sitl_plant.autopilot.mixer import _clip
    nan = float("nan")
    assert _clip(nan, -1.0, 1.0) == 0.0 and _clip(nan, 0.0, 1.0) == 0.0 and _clip(nan, -1.0, 0.0) == 0.0
    assert _clip(nan, 0.5, 1.0) == 0.5 and _clip(nan, -2.0, -1.0) == -2.0 and _clip(nan, -1.0, 0.5) == 0.0
    assert _clip(-3.0, -1.0, 1.0) == -1.0 and _clip(3.0, -1.0, 1.0) == 1.0 and _clip(0.25, -1.0, 1.0) == 0.25
