"""Hover equilibrium and ground contact of the plant facade, against hand-computed numbers."""
import math

import pytest

from sitl_plant.airframe import load_airframe
from sitl_plant.scenario import load_scenario
from sitl_plant.vehicle import Vehicle


@pytest.fixture(scope="module")
def af():
    return load_airframe()


@pytest.fixture(scope="module")
def af_rigid():
    """The rigid ground (stop and level on touchdown); spring legs: test_plant_ground_contact.py"""
    return load_airframe(overrides={"ground_contact": "rigid"})


def hover_vehicle(af, z0=-2.0):
    sc = load_scenario("hover")
    v = Vehicle(af, sc)
    # start in the air with motors already spinning at the hover speed
    v._x[2] = z0
    v._on_ground = False
    w = af.hover_speed_rad_s(af.mass_kg)
    for i in range(13, 17):
        v._x[i] = w
    v.set_armed(True)
    return v


def test_derived_numbers_match_hand_computation(af):
    # c_T = 120 / (291.33 + 68.74)^2
    assert af.thrust_coeff == pytest.approx(120.0 / 360.07 ** 2, rel=1e-12)
    assert af.thrust_coeff == pytest.approx(9.2557e-4, rel=1e-4)
    assert af.yaw_moment_per_thrust_m == pytest.approx(4.162e-5 / (120.0 / 360.07 ** 2))
    assert af.moment_arm_m == pytest.approx(0.74 / math.sqrt(2))
    # hover: 26.8*9.8/4 = 65.66 N per motor -> omega = sqrt(65.66/c_T), sigma = (omega-68.74)/291.33
    w = math.sqrt(65.66 / af.thrust_coeff)
    assert af.hover_throttle(26.8) == pytest.approx((w - 68.74) / 291.33)
    assert af.hover_throttle(26.8) == pytest.approx(0.678, abs=1e-3)
    assert af.hover_throttle(34.8) == pytest.approx(0.806, abs=1e-3)
    assert af.thrust_to_weight(26.8) == pytest.approx(480 / 262.64)


def test_hover_at_computed_throttle_stays_within_mm(af):
    v = hover_vehicle(af)
    v.set_throttle([af.hover_throttle(af.mass_kg)] * 4)
    v.advance(2.0)
    s = v.state
    assert v.t == pytest.approx(2.0)
    for a, b in zip(s.pos_ned, (0.0, 0.0, -2.0)):
        assert abs(a - b) < 1e-3
    assert max(abs(r) for r in s.rates_frd) < 1e-9
    assert s.accel_frd[2] == pytest.approx(-af.gravity_m_s2, abs=1e-6)
    assert not v.landed


def test_starts_landed_and_disarmed_rests_on_ground(af_rigid):
    af = af_rigid
    v = Vehicle(af, load_scenario("hover"))
    assert v.landed and not v.armed
    v.set_throttle([1.0] * 4)          # ignored while disarmed: motors off
    v.advance(1.0)
    assert v.state.pos_ned == (0.0, 0.0, 0.0)
    assert v.state.omega_motor == (0.0, 0.0, 0.0, 0.0)
    assert v.state.accel_frd[2] == pytest.approx(-af.gravity_m_s2)
    assert v.landed


def test_armed_below_weight_never_falls_through_then_takes_off(af_rigid):
    af = af_rigid
    v = Vehicle(af, load_scenario("hover"))
    v.set_armed(True)
    v.set_throttle([0.5] * 4)          # thrust < weight
    v.advance(1.0)
    assert v.state.pos_ned[2] == 0.0 and v.landed
    v.set_throttle([0.9] * 4)          # thrust > weight -> climbs (NED z goes negative)
    v.advance(1.0)
    assert v.state.pos_ned[2] < -0.1
    assert v.state.vel_ned[2] < 0.0
    assert not v.landed


def test_falls_back_and_lands_without_going_below_ground(af_rigid):
    af = af_rigid
    v = hover_vehicle(af, z0=-1.0)
    v.set_throttle([0.3] * 4)
    zmax = -1.0
    for _ in range(300):
        v.advance(0.01)
        zmax = max(zmax, v.state.pos_ned[2])
    assert zmax <= 0.0
    assert v.landed
    assert v.state.vel_ned == (0.0, 0.0, 0.0)
