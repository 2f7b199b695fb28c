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
