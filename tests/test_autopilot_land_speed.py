"""The plant's AUTO.LAND speed profile (PX4 FlightTaskAuto::_prepareLandSetpoints) and its
hover-thrust estimator (PX4 ZeroOrderHoverThrustEkf), against hand numbers; then AUTO.LAND flown
in-process on the faulted scenario 2 plant, touching down at the crawl speed."""
import math

import pytest

from sitl_plant.autopilot import modes
from sitl_plant.autopilot.hover_thrust import HoverThrustEstimator
from sitl_plant.autopilot.land_speed import distance_to_ground, interpolate, land_speed
from sitl_plant.autopilot.params import AutopilotParams

P = AutopilotParams()    # stock: Z_VEL_MAX_DN 1.5, ALT1 10, ALT2 5, ALT3 1, LAND_SPEED 0.7, CRWL 0.3
G = 9.80665


def test_interpolate_clamps_and_is_linear_between():
    assert interpolate(4.0, 5.0, 10.0, 0.7, 1.5) == 0.7
    assert interpolate(11.0, 5.0, 10.0, 0.7, 1.5) == 1.5
    assert interpolate(7.5, 5.0, 10.0, 0.7, 1.5) == pytest.approx(1.1)


@pytest.mark.parametrize("z, home, rng, want", [
    (-12.0, 0.0, None, 1.5),          # above ALT1: MPC_Z_VEL_MAX_DN
    (-7.5, 0.0, None, 1.1),           # 0.7 + (7.5 - 5)/5 * (1.5 - 0.7)
    (-8.0, -1.0, None, 1.02),         # 7 m above home: 0.7 + 2/5 * 0.8
    (-3.0, 0.0, None, 0.7),           # below ALT2: MPC_LAND_SPEED
    (-0.5, 0.0, None, 0.7),           # no distance sensor: no crawl (PX4: "No effect if LIDAR not available")
    (-0.9, 0.0, 0.8, 0.3),            # sensor at 0.8 m <= ALT3: MPC_LAND_CRWL
    (-1.0, 0.0, 1.0, 0.3),            # at ALT3 exactly: crawl (<=)
    (-1.2, 0.0, 1.2, 0.7),
    (-20.0, 0.0, 7.5, 1.1),           # the sensor wins over the height above home
    (-3.0, 0.0, math.nan, 0.7),       # an invalid reading: back to the height above home
    (-7.5, None, None, 1.1),          # no home: -z
])
def test_land_speed_by_hand(z, home, rng, want):
    assert land_speed(P, z, home, rng) == pytest.approx(want)


def test_distance_to_ground_sources_in_px4_order():
    assert distance_to_ground(-5.0, -1.0, 2.0) == 2.0
    assert distance_to_ground(-5.0, -1.0, None) == 4.0
    assert distance_to_ground(-5.0, None, None) == 5.0


def test_hover_thrust_one_fusion_by_hand():
    e = HoverThrustEstimator(0.5)
    assert e.var == pytest.approx(0.01) and e.acc_var == 5.0
    # T = 0.5 gives +1 m/s^2 up: the hover thrust is below 0.5. P = 0.01 + 0.0036^2 0.01^2,
    # H = -g 0.5 / 0.25 = -19.6133, S = H^2 P + 5 = 8.84682, K = P H / S = -0.0221699, h = 0.5 + K
    h = e.update(0.01, 1.0, 0.5, 0.0)
    assert h == pytest.approx(0.5 - 0.0221699, abs=2e-7)
    assert e.var == pytest.approx((1.0 - (-0.0221699) * (-19.6133)) * (0.01 + 0.0036 ** 2 * 1e-4), rel=1e-4)


def test_hover_thrust_consistent_measurement_changes_nothing():
    e = HoverThrustEstimator(0.5)
    assert e.update(0.01, 0.0, 0.5) == 0.5                  # hovering at 0.5: innovation 0
    assert e.update(0.0005, 5.0, 0.5) == 0.5                # dt outside (0.001, 1) s: not fused
    assert e.update(0.01, math.nan, 0.5) == 0.5


def test_hover_thrust_converges_to_a_changed_plant():
    """Two motors at 80 % gain: the true hover thrust 0.62, the start the nominal 0.547."""
    e, true_h = HoverThrustEstimator(0.547), 0.62
    for k in range(3000):                                   # 30 s at 100 Hz, thrust wandering
        t = 0.62 + 0.05 * math.sin(0.7 * k * 0.01)
        e.update(0.01, G * t / true_h - G, t)
    assert e.hover_thrust == pytest.approx(true_h, abs=0.005)


def test_hover_thrust_is_held_in_0_1_to_0_9():
    e = HoverThrustEstimator(0.95)
    assert e.hover_thrust == 0.9
    e = HoverThrustEstimator(0.5)
    for _ in range(3000):
        e.update(0.01, 30.0, 0.9)
    assert 0.1 <= e.hover_thrust <= 0.9


class _Rig:
    """The plant's autopilot flying the Vehicle in-process with its IMU and distance sensor, as
    sim.py feeds them."""

    def __init__(self, scenario):
        from test_autopilot_flight import Rig
        self.r = Rig(scenario)

    def step(self):
        r = self.r
        m = r.v.measure()
        thr = r.fc.step(r.v.t, 1e-3, m.quat, m.rates_frd, m.pos_ned, m.vel_ned, r.v.landed, r.v.total_mass,
                        accel_frd=m.accel_frd, dist_bottom_m=r.v.height_above_ground_m)
        r.v.set_armed(r.fc.armed)
        r.v.set_throttle(thr)
        r.v.advance(1e-3)


def test_auto_land_on_the_faulted_scenario2_plant_touches_down_at_crawl_speed():
    """Before: the nominal hover thrust (18 % short with motors 2, 3 at 80 % gain) and a slow
    vertical integrator made AUTO.LAND descend at ~1.1 m/s into the ground."""
    rig = _Rig("scenario2")
    r = rig.r
    r.attitude_sp()
    rig.step()
    r.attitude_sp()
    assert r.fc.request_mode(modes.OFFBOARD)[0] == modes.RESULT_ACCEPTED
    assert r.fc.request_arm(True, False, r.v.landed)[0] == modes.RESULT_ACCEPTED
    while r.v.t < 40.0:                                     # hover ~2 m through the 35 s fault
        th = r.fc.hover_thrust(r.v.total_mass) * 1.2 if r.v.state.pos_ned[2] > -2.0 else \
            r.fc.hover_thrust(r.v.total_mass) * 0.9
        r.attitude_sp(thrust=th)
        rig.step()
    assert r.fc.request_mode(modes.AUTO_LAND)[0] == modes.RESULT_ACCEPTED
    vz_last_airborne = None
    while r.fc.armed and r.v.t < 70.0:
        rig.step()
        if not r.v.landed:
            vz_last_airborne = r.v.state.vel_ned[2]
        else:
            break
    assert r.v.landed and vz_last_airborne is not None
    assert vz_last_airborne <= 0.5
    assert r.fc.descent.last_speed_m_s == P.MPC_LAND_CRWL


def test_auto_land_holds_the_position_where_it_began():
    """Entered while moving at ~0.6 m/s: AUTO.LAND brakes and lands near the switch point (a level
    descent would drift on at that speed for the whole landing, ~4 m from 2 m up)."""
    rig = _Rig("hover")
    r = rig.r
    r.take_off_offboard(z_sp=-2.0, t_s=6.0)
    while r.v.state.vel_ned[0] < 0.6 and r.v.t < 12.0:      # pitch forward to gain speed north
        r.attitude_sp(pitch=-0.1, thrust=r.altitude_thrust(-2.0))
        rig.step()
    p0 = r.v.state.pos_ned
    assert r.v.state.vel_ned[0] >= 0.6
    assert r.fc.request_mode(modes.AUTO_LAND)[0] == modes.RESULT_ACCEPTED
    while not r.v.landed and r.v.t < 40.0:
        rig.step()
    p1 = r.v.state.pos_ned
    assert r.v.landed and math.hypot(p1[0] - p0[0], p1[1] - p0[1]) < 1.0
