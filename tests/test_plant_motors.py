"""Motor-model functions (sitl_plant/motors.py) against hand-computed numbers."""
import math

import pytest

from sitl_plant.motors import (clean_throttle, lag_exact, lag_rate, rotor_drag_torque, rotor_thrust,
                               steady_speed, throttle_for_speed, throttle_for_thrust)


def test_clean_throttle_clips_and_maps_garbage_to_zero():
    assert clean_throttle(0.25) == 0.25 and clean_throttle(0.0) == 0.0 and clean_throttle(1.0) == 1.0
    assert clean_throttle(-0.1) == 0.0 and clean_throttle(1.5) == 1.0 and clean_throttle(1.000001) == 1.0
    assert clean_throttle(float("nan")) == 0.0
    assert clean_throttle(float("inf")) == 1.0 and clean_throttle(float("-inf")) == 0.0
    assert clean_throttle(None) == 0.0 and clean_throttle("x") == 0.0 and clean_throttle([0.5]) == 0.0


def test_motor_curve_and_its_inverse():
    # omega_ss = C_R sigma + omega_b: C_R 800, omega_b 100 -> sigma .25 gives 300 rad/s
    assert steady_speed(0.25, 800.0, 100.0) == 300.0
    assert steady_speed(0.0, 800.0, 100.0) == 100.0
    assert throttle_for_speed(300.0, 800.0, 100.0) == 0.25
    assert throttle_for_speed(50.0, 800.0, 100.0) == -0.0625        # unclipped below idle


def test_throttle_for_thrust_by_hand():
    # F = c_T omega^2: c_T 1e-5, F 0.9 N -> omega 300 -> sigma (300 - 100)/800 = 0.25
    assert throttle_for_thrust(0.9, 1e-5, 800.0, 100.0) == pytest.approx(0.25, rel=1e-12)
    # F 0.5 N -> omega 223.6 -> 0.1545; a floor of 1 N would give omega 316.2 -> 0.2703
    assert throttle_for_thrust(0.5, 1e-5, 800.0, 100.0) == pytest.approx((math.sqrt(5e4) - 100) / 800, rel=1e-12)
    assert throttle_for_thrust(-2.0, 1e-5, 800.0, 100.0) == 0.0     # negative thrust: omega 0, below idle
    assert throttle_for_thrust(100.0, 1e-5, 800.0, 100.0) == 1.0    # omega 3162: beyond full


def test_lag_rate_and_exact_solution():
    # d(omega)/dt = (omega_ss - omega) / T_m: (300 - 200) / 0.05 = 2000 rad/s^2
    assert lag_rate(200.0, 300.0, 0.05) == pytest.approx(2000.0, rel=1e-12)
    assert lag_rate(300.0, 200.0, 0.05) == pytest.approx(-2000.0, rel=1e-12)
    # one time constant: 63.2 % of the step
    assert lag_exact(200.0, 300.0, 0.05, 0.05) == pytest.approx(300.0 - 100.0 * math.exp(-1.0), rel=1e-12)


def test_rotor_thrust_and_drag_are_quadratic_in_speed():
    assert rotor_thrust(300.0, 1e-5) == pytest.approx(0.9, rel=1e-12)
    assert rotor_thrust(600.0, 1e-5) == pytest.approx(3.6, rel=1e-12)
    assert rotor_drag_torque(300.0, 2e-7) == pytest.approx(0.018, rel=1e-12)
    assert rotor_drag_torque(-300.0, 2e-7) == pytest.approx(0.018, rel=1e-12)   # magnitude
