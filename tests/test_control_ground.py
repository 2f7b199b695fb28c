"""Take-off without ground windup: ground contact, the observer/network hold, the horizontal
integrator hold, the vertical take-off from where the vehicle stands (docs/control.md)."""
import math

import pytest

from companion.control import (AttitudeSetpoint, AxisState3, GroundContact, Mission,
                               PositionController, make_attitude_controller)
from companion.control.ground import LIFTOFF_CLIMB_MPS, LIFTOFF_CONFIRM_S, LIFTOFF_HEIGHT_M
from companion.control.eso import discrete_gains
from companion.control.ladrc import bandwidth_tuning
from test_control_params import example_params

T = 0.001


# ----------------------------------------------------------------------------- ground contact
def test_the_land_detector_alone_does_not_release_while_a_position_is_known():
    """It clears on thrust, before the legs leave the ground: the kinematic tests decide."""
    g = GroundContact(start_down_m=0.0)
    assert g.update(True, 0.0, 0.0)
    assert g.update(True, -0.5 * LIFTOFF_HEIGHT_M, 0.0)     # on its legs, light
    assert g.update(False, 0.0, 0.0)                        # "in air" on thrust alone: still held
    assert g.update(False, -0.5 * LIFTOFF_HEIGHT_M, -0.5 * LIFTOFF_CLIMB_MPS)
    assert not g.update(False, -1.1 * LIFTOFF_HEIGHT_M, 0.0)
    g = GroundContact(start_down_m=0.0)
    assert not g.update(False, math.nan, 0.0)               # no position: the detector decides


@pytest.mark.parametrize("landed_flag", [True, None])
def test_kinematic_liftoff_does_not_wait_for_the_land_detector(landed_flag):
    g = GroundContact(start_down_m=-0.3)            # mission started on a 30 cm platform
    assert g.update(landed_flag, -0.3 - 0.9 * LIFTOFF_HEIGHT_M, 0.0)
    assert not g.update(landed_flag, -0.3 - 1.1 * LIFTOFF_HEIGHT_M, 0.0)
    g = GroundContact()
    assert g.update(landed_flag, 0.0, -0.9 * LIFTOFF_CLIMB_MPS)
    assert not g.update(landed_flag, 0.0, -1.1 * LIFTOFF_CLIMB_MPS)


def test_nan_position_keeps_ground_until_the_autopilot_says_otherwise():
    g = GroundContact()
    assert g.update(True, math.nan, math.nan)
    assert not g.update(False, math.nan, math.nan)


def test_no_hold_after_lift_off_whatever_the_land_detector_says():
    """A faulted vehicle light on its legs while landing: the land detector flickers, and a hold
    would throw the fault estimate away mid-landing."""
    g = GroundContact()
    assert not g.update(False, -1.0, 0.0)
    for flag in (True, False, True, None, True):
        assert not g.update(flag, 0.0, 0.0)


def test_liftoff_thresholds_are_strict_and_configurable():
    assert (LIFTOFF_HEIGHT_M, LIFTOFF_CLIMB_MPS) == (0.05, 0.2)
    g = GroundContact(start_down_m=-1.0, liftoff_height_m=0.5, liftoff_climb_mps=1.0)
    assert g.update(None, -1.5, 0.0)             # exactly 0.5 m up: not yet
    assert g.update(None, -1.0, -1.0)            # exactly 1 m/s up: not yet
    assert g.update(None, -1.4, 0.9)             # sinking: ground
    assert g.update(True, -1.0, 0.0)             # landed flag True holds
    assert not g.update(None, -1.0, -1.01)       # faster than 1 m/s up
    g = GroundContact(start_down_m=-1.0, liftoff_height_m=0.5, liftoff_climb_mps=1.0)
    assert not g.update(None, -1.51, 0.0)        # higher than 0.5 m above the start
    assert g.update(None, -1.0, 0.0) is False and g.on_ground is False   # a bool, not just falsy
    g = GroundContact(start_down_m=2)            # start_down_m as given, any number
    assert g.start_down_m == 2.0 and g.on_ground
    assert g.update(None, 1.96, 0.0) and not g.update(None, 1.94, 0.0)


def test_kinematic_liftoff_must_hold_for_the_confirm_time():
    g = GroundContact(start_down_m=0.0, liftoff_confirm_s=0.1)
    up = -1.1 * LIFTOFF_HEIGHT_M
    assert g.update(None, up, 0.0, 10.000)            # first sample past the height test
    assert g.update(None, up, 0.0, 10.099)            # 99 ms: not yet
    assert g.update(None, 0.0, 0.0, 10.100)           # back below: the run starts again
    assert g.update(None, up, 0.0, 10.200)
    assert g.update(None, 0.0, -1.1 * LIFTOFF_CLIMB_MPS, 10.250)   # the climb test keeps the run
    assert not g.update(None, up, 0.0, 10.300)        # 100 ms past one test or the other
    g = GroundContact(liftoff_confirm_s=0.1)
    assert not g.update(False, math.nan, math.nan, 0.0)   # without a position the detector releases at once


def test_position_noise_on_the_legs_does_not_release_the_hold_but_a_climb_does():
    """2 cm 1-sigma position noise and 0.02 m/s velocity noise at 1 kHz (the campaigns' sensor
    noise), 20 s on the legs: no lift-off. The same noise on a 1 m/s climb: lift-off 0.1 s after
    the climb passes 5 cm (at most a few ms more: a noisy sample can restart the run)."""
    import random
    rng = random.Random(3)
    start = rng.gauss(0.0, 0.02)                       # the start point is a noisy sample too
    g = GroundContact(start_down_m=start, liftoff_confirm_s=LIFTOFF_CONFIRM_S)
    for k in range(20000):
        assert g.update(True, rng.gauss(0.0, 0.02), rng.gauss(0.0, 0.02), k * 1e-3), k
    one_sample = GroundContact(start_down_m=start)     # without confirmation it would release
    assert not all(one_sample.update(True, rng.gauss(0.0, 0.02), rng.gauss(0.0, 0.02))
                   for _ in range(20000))
    t0 = 20.0
    for k in range(2000):
        t = t0 + k * 1e-3
        if not g.update(None, -(t - t0) * 1.0 + rng.gauss(0.0, 0.02), -1.0 + rng.gauss(0.0, 0.02), t):
            break
    # vz = -1 m/s passes the 0.2 m/s climb test from the first sample: confirmed 0.1 s later
    assert not g.on_ground and abs((t - t0) - LIFTOFF_CONFIRM_S) < 0.005, t - t0


# ----------------------------------------------------------------------------- attitude hold
def _ground_run(ctl, sp, steps, att, on_ground):
    """The ground holds the vehicle at att (angles rad, rates 0) whatever torque is commanded."""
    cmd = None
    for _ in range(steps):
        cmd = ctl.step(AxisState3(*att, 0.0, 0.0, 0.0), sp, T, on_ground=on_ground)
    return cmd


@pytest.mark.parametrize("name", ["adrc", "nneso-adrc", "frbfnn-adrc"])
def test_without_the_hold_the_law_winds_up_to_full_scale_on_the_ground(name):
    """The defect the hold removes: 2 s on the legs with a 1 deg attitude error."""
    p = example_params()
    ctl = make_attitude_controller(name, p)
    cmd = _ground_run(ctl, AttitudeSetpoint(0.0, 0.0, 0.0), 2000, (math.radians(1.0),) * 3, False)
    assert abs(cmd.torque_nm[0]) == pytest.approx(p.vehicle.torque_max_nm[0])


@pytest.mark.parametrize("name", ["adrc", "nneso-adrc", "frbfnn-adrc"])
def test_on_the_ground_the_law_is_pd_on_the_measured_state(name):
    p = example_params()
    ctl = make_attitude_controller(name, p)
    bias = math.radians(1.0)
    cmd = _ground_run(ctl, AttitudeSetpoint(0.0, 0.0, 0.0), 2000, (bias, bias, bias), True)
    for i in range(3):
        d = cmd.diag[i]
        assert (d.z1, d.z2, d.z3, d.nn, d.f_hat) == (pytest.approx(bias), 0.0, 0.0, 0.0, 0.0)
        tun = bandwidth_tuning(p.attitude.ladrc.settle_time_s[i], p.attitude.ladrc.k_eso)
        # Eq. 30 with x2 = 0 and f = 0: u = K_P (x_d - x1) J
        expected = tun.kp * (0.0 - bias) * p.vehicle.inertia_kgm2[i]
        lim = p.vehicle.torque_max_nm[i]
        assert cmd.torque_nm[i] == pytest.approx(max(-lim, min(lim, expected)), rel=1e-9)
    # roll: K_P = (6/0.5)^2 = 144 1/s^2, J = 2.28 -> 5.73 N m, far from the 125.6 N m limit
    assert cmd.torque_nm[0] == pytest.approx(-144.0 * bias * 2.28, rel=1e-9)


def test_networks_do_not_adapt_on_the_ground():
    ctl = make_attitude_controller("frbfnn-adrc", example_params())
    before = [list(ax.network.weights) + [ax.network.bias] for ax in ctl.axes]
    _ground_run(ctl, AttitudeSetpoint(0.1, -0.1, 0.2), 500, (0.0, 0.0, 0.0), True)
    assert [list(ax.network.weights) + [ax.network.bias] for ax in ctl.axes] == before
    _ground_run(ctl, AttitudeSetpoint(0.1, -0.1, 0.2), 50, (0.0, 0.0, 0.0), False)
    assert [list(ax.network.weights) + [ax.network.bias] for ax in ctl.axes] != before


def test_first_step_in_the_air_starts_from_the_measured_state():
    p = example_params()
    ctl = make_attitude_controller("adrc", p)
    _ground_run(ctl, AttitudeSetpoint(0.0, 0.0, 0.0), 1000, (0.02, -0.01, 0.0), True)
    sp = AttitudeSetpoint(0.0, 0.0, 0.0)
    cmd1 = ctl.step(AxisState3(0.021, -0.011, 0.0, 0.3, -0.2, 0.1), sp, T)
    d = cmd1.diag[0]
    assert (d.z1, d.z2, d.z3) == (0.021, 0.3, 0.0)      # initialised at lift-off
    cmd2 = ctl.step(AxisState3(0.0213, -0.011, 0.0, 0.3, -0.2, 0.1), sp, T)
    # then ordinary predict/correct steps (design notes §5) with the torque of the first one
    tun = bandwidth_tuning(p.attitude.ladrc.settle_time_s[0], p.attitude.ladrc.k_eso)
    l1, l2, l3 = discrete_gains(tun.s_eso, T)
    a = cmd1.torque_nm[0] / p.vehicle.inertia_kgm2[0]
    zb1, zb2 = 0.021 + T * 0.3 + 0.5 * T * T * a, 0.3 + T * a
    e = 0.0213 - zb1
    d = cmd2.diag[0]
    assert (d.z1, d.z2, d.z3) == (pytest.approx(zb1 + l1 * e), pytest.approx(zb2 + l2 * e),
                                  pytest.approx(l3 * e))


# ----------------------------------------------------------------------------- position hold
def test_horizontal_integrators_hold_on_the_ground_vertical_one_lifts_the_payload():
    p = example_params()
    pc = PositionController(p)
    ref = ((1.0, -0.5, -0.2), (0.0, 0.0, 0.0), 0.0, "takeoff")
    for _ in range(1000):
        pc.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, ref, T, on_ground=True)
    ix, iy, iz = pc.diag.integ_ned
    assert (ix, iy) == (0.0, 0.0)
    # vertical: e_z = kp_z * (-0.2) = -0.2 m/s -> iz = ki_z * e_z * t = 1.0 * -0.2 * 1 s
    assert iz == pytest.approx(-0.2 * p.position.ki_vel[1] * p.position.kp_pos[1], rel=1e-6)
    for _ in range(10):
        pc.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, ref, T, on_ground=False)
    assert pc.diag.integ_ned[0] > 0.0 and pc.diag.integ_ned[1] < 0.0


# ----------------------------------------------------------------------------- mission from home
def test_takeoff_is_vertical_from_home_then_flies_to_the_first_waypoint():
    p = example_params()
    base = Mission(p)
    m = base.from_home((1.0, -0.6, 0.0))
    first = p.mission.waypoints_ned[0]
    climb, transit = m.segments[0], m.segments[1]
    assert climb.start == (1.0, -0.6, 0.0) and climb.end == (1.0, -0.6, first[2])
    assert transit.start == climb.end and transit.end == tuple(first)
    assert climb.phase == transit.phase == "takeoff"
    for k in range(1, 100):
        r = m.reference(k / 100 * climb.duration)
        assert r.pos_ned[:2] == (1.0, -0.6) and r.vel_ned[:2] == (0.0, 0.0)
    # the climb takes as long as the nominal take-off; the hold moves after the transit, which
    # adds its own move time
    assert climb.duration == pytest.approx(base.segments[0].duration)
    assert (climb.hold, transit.hold) == (0.0, p.mission.hold_s)
    d = math.hypot(1.0 - first[0], -0.6 - first[1])
    assert m.duration_s == pytest.approx(base.duration_s + 1.875 * d / p.mission.cruise_speed_mps)
    # the landing's crawl ends land_below_home_m below home's height, under the last waypoint
    assert m.segments[-1].end[2] == 0.0 + p.mission.land_below_home_m


def test_start_on_the_first_waypoint_flies_the_nominal_mission():
    p = example_params()
    base = Mission(p)
    first = p.mission.waypoints_ned[0]
    assert Mission(p).from_home((first[0] + 0.005, first[1], 0.0)).segments == base.segments
