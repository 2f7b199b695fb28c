"""Mission reference by hand: minimum-jerk segments, holds, phases, the take-off from home."""
import math

import pytest

from companion.control.mission import PHASES, START_TOLERANCE_M, Mission
from companion.control.params import MissionParams

# take-off 2 m at 1 m/s peak, a 3-4-5 leg at 2.5 m/s, 1 s holds: T = 1.875 d / v: take-off
# 3.75 s (+1 s hold), leg 3.75 s (+1 s); landing: 1 m to the crawl height at 0.5 m/s peak
# (3.75 s), then the crawl at 0.3 m/s from 1 m above home to 0.5 m below it (5 s); 18.25 s in all.
MP = MissionParams(waypoints_ned=((0.0, 0.0, -2.0), (3.0, 4.0, -2.0)), takeoff_speed_mps=1.0,
                   cruise_speed_mps=2.5, land_speed_mps=0.5, hold_s=1.0, yaw_rad=0.3,
                   land_crawl_speed_mps=0.3, land_crawl_height_m=1.0, land_below_home_m=0.5)


def test_duration_and_phase_times_by_hand():
    m = Mission(MP)
    assert m.duration_s == pytest.approx(18.25)
    assert m.phase_times() == pytest.approx({"takeoff": 0.0, "path": 4.75, "land": 9.5, "done": 18.25})
    assert PHASES == ("takeoff", "path", "land", "done")


def test_reference_at_mid_segment_is_half_way_at_peak_speed():
    m = Mission(MP)
    # tau = 1/2: s = 10/8 - 15/16 + 6/32 = 1/2; s' T = 30/4 - 60/8 + 30/16 = 1.875
    r = m.reference(1.875)
    assert r.pos_ned == pytest.approx((0.0, 0.0, -1.0)) and r.vel_ned == pytest.approx((0.0, 0.0, -1.0))
    assert (r.yaw, r.phase) == (0.3, "takeoff")
    # the landing's quintic, n = v_c T / d = 0.3 * 3.75 / 1 = 1.125: a3 = 5.5, a4 = -7.125, a5 = 2.625;
    # tau = 1/2: s = 5.5/8 - 7.125/16 + 2.625/32 = 0.32421875, s' = 16.5/4 - 28.5/8 + 13.125/16 = 1.3828125
    r = m.reference(9.5 + 1.875)
    assert r.pos_ned == pytest.approx((3.0, 4.0, -2.0 + 0.32421875))
    assert r.vel_ned == pytest.approx((0.0, 0.0, 1.3828125 / 3.75)) and r.phase == "land"
    r = m.reference(9.5 + 3.75)                     # the crawl height, arriving at the crawl speed
    assert r.pos_ned == pytest.approx((3.0, 4.0, -1.0)) and r.vel_ned == pytest.approx((0.0, 0.0, 0.3))
    assert m.reference(9.5 + 3.75 - 1e-6).vel_ned == pytest.approx((0.0, 0.0, 0.3), abs=1e-5)
    assert r.phase == "land"


def test_reference_at_a_quarter_of_the_leg():
    # tau = 1/4: s = 10/64 - 15/256 + 6/1024 = 0.103515625; s' T = 30/16 - 60/64 + 30/256 = 1.0546875
    r = Mission(MP).reference(4.75 + 0.9375)
    s, ds = 0.103515625, 1.0546875 / 3.75
    assert r.pos_ned == pytest.approx((3 * s, 4 * s, -2.0), rel=1e-12)
    assert r.vel_ned == pytest.approx((3 * ds, 4 * ds, 0.0), rel=1e-12)
    assert r.phase == "path"


def test_holds_and_ends_of_segments():
    m = Mission(MP)
    for t, pos, phase in [(-1.0, (0, 0, 0), "takeoff"), (0.0, (0, 0, 0), "takeoff"),
                          (3.75, (0, 0, -2), "takeoff"), (4.5, (0, 0, -2), "takeoff"),
                          (4.75, (0, 0, -2), "path"), (9.0, (3, 4, -2), "path"),
                          (13.25, (3, 4, -1), "land"), (18.0, (3, 4, 0.425), "land"),
                          (18.25, (3, 4, 0.5), "done"), (100.0, (3, 4, 0.5), "done")]:
        r = m.reference(t)
        assert r.pos_ned == pytest.approx(pos, abs=1e-6), t
        assert r.phase == phase, t
        assert r.yaw == 0.3
    assert m.reference(4.0).vel_ned == (0.0, 0.0, 0.0)          # holding
    assert m.reference(18.0).vel_ned == pytest.approx((0.0, 0.0, 0.3))   # crawling past home
    assert m.reference(18.25).vel_ned == (0.0, 0.0, 0.0)
    assert m.reference(-1.0) == m.reference(0.0)


def test_takeoff_from_beside_the_first_waypoint_climbs_then_transits():
    # home 1 m north of the first waypoint: climb 2 m (3.75 s, no hold), fly 1 m at 2.5 m/s
    # (0.75 s) and hold 1 s; the leg then starts at 5.5 s
    m = Mission(MP, home_ned=(1.0, 0.0, 0.0))
    assert m.phase_times()["path"] == pytest.approx(5.5)
    assert m.duration_s == pytest.approx(19.0)
    r = m.reference(1.875)
    assert r.pos_ned == pytest.approx((1.0, 0.0, -1.0)) and r.phase == "takeoff"
    r = m.reference(3.75 + 0.375)                    # half-way through the transit
    assert r.pos_ned == pytest.approx((0.5, 0.0, -2.0)) and r.vel_ned == pytest.approx((-2.5, 0.0, 0.0))
    assert r.phase == "takeoff"
    assert m.reference(3.75).pos_ned == pytest.approx((1.0, 0.0, -2.0))
    assert m.reference(19.0 - 0.5 / 0.3).pos_ned == pytest.approx((3.0, 4.0, 0.0))   # home's height, crawling


def test_start_tolerance_edge():
    assert START_TOLERANCE_M == 0.01
    at = Mission(MP, home_ned=(0.01, 0.0, 0.0))          # exactly at the tolerance: straight up
    assert at.reference(0.0).pos_ned == (0.0, 0.0, 0.0)
    assert at.duration_s == pytest.approx(18.25)
    past = Mission(MP, home_ned=(0.0, 0.0101, 0.0))      # just past it: climb from home
    assert past.reference(0.0).pos_ned == (0.0, 0.0101, 0.0)
    mission_length_vehicle_s = past.duration_s     # planned vehicle time, not a wall-clock figure
    assert mission_length_vehicle_s > 18.25        # the climb from home adds to it


def test_home_at_the_waypoint_height_has_a_zero_length_takeoff():
    m = Mission(MP, home_ned=(0.0, 0.0, -2.0))
    # take-off 0 s + 1 s hold, leg 3.75 + 1 s, landing: only the crawl to 0.5 m below home, 5/3 s
    assert m.duration_s == pytest.approx(5.75 + 0.5 / 0.3)
    r = m.reference(0.5)
    assert r.pos_ned == (0.0, 0.0, -2.0) and r.vel_ned == (0.0, 0.0, 0.0) and r.phase == "takeoff"
    assert m.reference(5.75 + 0.5 / 0.3).phase == "done"


def test_from_home_and_the_control_params_form():
    class Cfg:
        mission = MP
    a = Mission(Cfg()).from_home((1.0, 0.0, 0.0))
    b = Mission(MP, (1.0, 0.0, 0.0))
    assert a.duration_s == b.duration_s and a.reference(2.0) == b.reference(2.0)
    assert a.cfg is MP and a.yaw == 0.3


def test_hover_step_by_hand():
    m = Mission.hover_step(altitude_m=2.0, step_ned=(1.0, 0.0, -1.0), hold_s=3.0, speed_mps=1.0, yaw_rad=0.2)
    # take-off 2 m: 3.75 + 3 s; step sqrt(2) m: 1.875 sqrt(2) + 3 s; landing 2 m to the crawl
    # height (3.75 s), crawl 1.5 m at 0.3 m/s (5 s)
    assert m.duration_s == pytest.approx(3.75 + 3 + 1.875 * math.sqrt(2) + 3 + 3.75 + 5)
    assert m.reference(6.75 + 1.875 * math.sqrt(2)).pos_ned == pytest.approx((1.0, 0.0, -3.0))
    assert m.reference(1.0).yaw == 0.2
    d = Mission.hover_step()
    assert d.duration_s == pytest.approx(3.75 + 3 + 1.875 + 3 + 1.875 + 5)
    assert d.reference(3.75).pos_ned == pytest.approx((0.0, 0.0, -2.0))
    assert d.reference(6.75 + 1.875).pos_ned == pytest.approx((1.0, 0.0, -2.0))
    assert d.reference(0.0).yaw == 0.0


def test_a_start_under_the_first_waypoint_climbs_from_its_own_north_and_east():
    mp = MissionParams(waypoints_ned=((1.0, 2.0, -2.0), (3.0, 4.0, -2.0)), takeoff_speed_mps=1.0,
                       cruise_speed_mps=2.5, land_speed_mps=0.5, hold_s=1.0, yaw_rad=0.0,
                       land_crawl_speed_mps=0.3, land_crawl_height_m=1.0, land_below_home_m=0.5)
    m = Mission(mp, home_ned=(1.004, 2.0, 0.0))          # within START_TOLERANCE_M: straight up
    assert m.reference(0.0).pos_ned == (1.0, 2.0, 0.0)
    assert m.reference(1.875).pos_ned == pytest.approx((1.0, 2.0, -1.0))


def test_landing_below_the_crawl_height_and_slow_hover_step():
    low = MissionParams(waypoints_ned=((0.0, 0.0, -0.8),), takeoff_speed_mps=1.0, cruise_speed_mps=1.0,
                        land_speed_mps=0.5, hold_s=0.0, yaw_rad=0.0, land_crawl_speed_mps=0.3,
                        land_crawl_height_m=1.0, land_below_home_m=0.5)
    m = Mission(low)
    # take-off 0.8 m: 1.5 s; landing: 0.4 m (half the height) in 1.875 * 0.4 / 0.5 = 1.5 s, crawl 0.9 m: 3 s
    assert m.duration_s == pytest.approx(1.5 + 1.5 + 3.0)
    assert m.reference(3.0).pos_ned == pytest.approx((0.0, 0.0, -0.4))
    assert m.reference(3.0).vel_ned == pytest.approx((0.0, 0.0, 0.3))
    slow = Mission.hover_step(speed_mps=0.2)             # the crawl never faster than the step's speed
    assert slow.cfg.land_crawl_speed_mps == 0.2


def test_landing_speed_never_exceeds_land_speed_and_never_climbs():
    m = Mission(MP)
    t0, t1 = m.phase_times()["land"], m.duration_s
    vz = [m.reference(t0 + k * (t1 - t0) / 2000).vel_ned[2] for k in range(2000)]
    assert min(vz) >= 0.0 and max(vz) <= 0.5 + 1e-9
    assert vz[-1] == pytest.approx(0.3)
