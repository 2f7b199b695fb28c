"""companion/control/touchdown.py: the touchdown decision and the landing's descent, against
hand-computed numbers. The vehicle is default.yaml's: 26.8 kg, g 9.8 m/s^2 (hover 262.64 N),
position.thrust_min_n 20 N, so PX4's low-thrust threshold is 20 + 0.3 (262.64 - 20) = 92.792 N."""
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.control.touchdown import (CONFIRM_S, CONTACT_CONFIRM_S, DESCENT_MPS, NEAR_GROUND_M,
                                         RAMP_S, STILL_MPS, ContactRamp, Descent, Touchdown,
                                         contact_thrust_cap, ground_contact, low_thrust_n)

HOVER_N, THRUST_MIN_N = 26.8 * 9.8, 20.0
LOW_N = 92.792


def test_the_low_thrust_threshold_is_px4s_30_percent_of_min_to_hover():
    assert low_thrust_n(HOVER_N, THRUST_MIN_N) == pytest.approx(LOW_N)
    assert low_thrust_n(100.0, 0.0) == pytest.approx(30.0)
    assert Touchdown(HOVER_N, THRUST_MIN_N).low_thrust_n == pytest.approx(LOW_N)


@pytest.mark.parametrize("flag, height, vz, contact", [
    (True, 0.0, 0.0, True),
    (None, 0.0, 0.0, True),            # no land detector: the kinematics decide
    (False, 0.0, 0.0, False),          # the land detector says in the air
    (True, None, 0.0, True),           # ground height unknown (started in the air)
    (True, NEAR_GROUND_M, 0.0, True),  # 0.3 m: still near
    (True, 0.31, 0.0, False),          # hovering 0.31 m above the start
    (True, -1.0, 0.0, True),           # 1 m below the start (a truck bed's take-off)
    (True, 0.0, STILL_MPS, True),
    (True, 0.0, -0.26, False),         # climbing 0.26 m/s
    (True, 0.0, 0.26, False),          # sinking 0.26 m/s
    (True, 0.0, math.nan, False),      # no velocity: no contact
])
def test_ground_contact(flag, height, vz, contact):
    assert ground_contact(flag, height, vz) is contact


def test_down_needs_contact_and_low_thrust_for_the_confirm_time():
    td = Touchdown(HOVER_N, THRUST_MIN_N)
    assert CONFIRM_S == 0.2
    assert td.update(10.000, True, 0.0, 0.0, 92.8) is False    # 0.008 N over the threshold
    assert td.update(10.004, True, 0.0, 0.0, 92.79) is False   # under: the run starts at 10.004
    assert td.update(10.200, True, 0.0, 0.0, 50.0) is False    # 0.196 s
    assert td.update(10.204, True, 0.0, 0.0, 50.0) is True     # 0.2 s: down
    assert td.down is True
    assert td.update(10.208, False, 0.0, 0.0, 50.0) is False   # the land detector disagrees
    assert td.update(10.212, True, 0.0, 0.0, 50.0) is False    # a new run from 10.212
    assert td.update(10.412, True, 0.0, 0.0, 50.0) is True


def test_a_vehicle_hovering_on_the_ground_level_is_not_down():
    # the land detector says landed (legs touching), still, at ground height: the rotors still
    # carry the weight, so it is not down however long that lasts
    td = Touchdown(HOVER_N, THRUST_MIN_N)
    assert not any(td.update(k * 0.004, True, 0.02, 0.0, HOVER_N) for k in range(1000))


@given(st.floats(0.0, 100.0), st.one_of(st.none(), st.booleans()), st.floats(-10.0, 10.0),
       st.floats(-5.0, 5.0), st.floats(0.0, 500.0))
def test_never_down_when_the_land_detector_says_airborne_or_thrust_is_high(t, flag, height, vz, thrust):
    td = Touchdown(HOVER_N, THRUST_MIN_N)
    for k in range(60):
        down = td.update(t + 0.004 * k, flag, height, vz, thrust)
    if down:
        assert flag is not False and thrust <= LOW_N and abs(vz) <= STILL_MPS and height <= NEAR_GROUND_M


def test_the_contact_ramp_goes_from_the_contact_thrust_to_zero_in_ramp_s():
    assert RAMP_S == 1.0
    assert contact_thrust_cap(250.0, 0.0) == 250.0
    assert contact_thrust_cap(250.0, 0.25) == pytest.approx(187.5)
    assert contact_thrust_cap(250.0, 0.7) == pytest.approx(75.0)
    assert contact_thrust_cap(250.0, 1.0) == 0.0 and contact_thrust_cap(250.0, 3.0) == 0.0


def test_the_descent_holds_the_point_and_sinks_at_its_speed_from_where_the_vehicle_is():
    d = Descent((1.5, -2.0, -5.6), 0.3)
    assert DESCENT_MPS == 0.4 and d.speed_mps == 0.4
    r = d.reference((1.4, -2.1, -5.2))
    assert r == ((1.5, -2.0, -5.2), (0.0, 0.0, 0.4), 0.3, "land")
    # below the stored start height it goes on just the same: no height ends it
    assert d.reference((1.5, -2.0, 0.7)).vel_ned == (0.0, 0.0, 0.4)
    assert Descent((0.0, 0.0), 0.0, speed_mps=0.25).reference((0.0, 0.0, -1.0)).vel_ned[2] == 0.25


def test_the_ramp_starts_at_the_land_detectors_contact_and_never_goes_below_thrust_min():
    r = ContactRamp(THRUST_MIN_N)
    assert r.update(5.0, False, 0.5, 0.4, 250.0) == 250.0        # descending in the air: the loop's
    assert r.update(5.004, True, 0.0, 0.0, 250.0) == 250.0       # contact: from 250 N at 5.004 s
    assert r.update(5.254, True, 0.0, 0.0, 260.0) == pytest.approx(187.5)   # 0.25 s: 75 %
    assert r.update(5.304, True, 0.0, 0.0, 150.0) == 150.0       # the loop's own is lower: kept
    assert r.update(5.954, True, 0.0, 0.0, 250.0) == 20.0        # 0.95 s: 12.5 N, thrust_min 20 N
    assert r.update(6.5, True, 0.0, 0.0, 250.0) == 20.0


def test_without_the_land_detector_a_stop_held_half_a_second_starts_the_ramp():
    # PX4 says ON_GROUND only after low thrust: a stopped descent must start the ramp itself
    assert CONTACT_CONFIRM_S == 0.5
    r = ContactRamp(THRUST_MIN_N)
    assert r.update(1.0, False, 0.0, 0.1, 250.0) == 250.0        # stopped since 1.0 s, IN_AIR
    assert r.update(1.496, False, 0.0, 0.0, 250.0) == 250.0      # 0.496 s: not yet
    assert r.update(1.5, False, 0.0, 0.0, 250.0) == 250.0        # 0.5 s: contact, cap from 250 N
    assert r.update(1.75, False, 0.0, 0.0, 250.0) == pytest.approx(187.5)
    assert r.update(1.754, False, 0.0, 0.3, 250.0) == 250.0      # moving again: thrust back
    assert r.update(1.758, False, 0.0, 0.0, 250.0) == 250.0      # and the stop counts anew
    assert r.update(2.254, True, 0.0, 0.0, 240.0) == 240.0       # ON_GROUND: contact at once
    assert r.update(2.754, True, 0.0, 0.0, 240.0) == pytest.approx(120.0)


def test_a_stop_above_the_known_ground_is_no_contact():
    r = ContactRamp(THRUST_MIN_N)
    for k in range(300):                                         # hovering 1 m above the start
        assert r.update(k * 0.004, True, 1.0, 0.0, 250.0) == 250.0
