import math

import pytest

from sitl_plant.autopilot.attitude_control import AttitudeController, AttitudeGains, attitude_rate_setpoint
from sitl_plant.autopilot.failsafe import OffboardSignal
from sitl_plant.autopilot.quaternion import from_euler, to_euler

LEVEL = (1.0, 0.0, 0.0, 0.0)


def test_positive_roll_error_gives_positive_roll_torque():
    ctl = AttitudeController()
    out = ctl.step_attitude(LEVEL, (0, 0, 0), from_euler(math.radians(10), 0, 0), 0.001)
    assert out[0] > 0 and abs(out[1]) < 1e-9 and abs(out[2]) < 1e-9


def test_positive_pitch_and_yaw_errors_give_positive_torques():
    ctl = AttitudeController()
    assert ctl.step_attitude(LEVEL, (0, 0, 0), from_euler(0, math.radians(5), 0), 0.001)[1] > 0
    ctl = AttitudeController()
    assert ctl.step_attitude(LEVEL, (0, 0, 0), from_euler(0, 0, math.radians(5)), 0.001)[2] > 0


def test_small_error_rate_setpoint_is_gain_times_angle():
    g = AttitudeGains()
    r = attitude_rate_setpoint(LEVEL, from_euler(0.1, 0, 0), g)
    assert r[0] == pytest.approx(min(g.att_p[0] * 2 * math.sin(0.05), g.rate_max[0]))


def test_integral_anti_windup_stays_within_limit():
    ctl = AttitudeController()
    for _ in range(20000):
        ctl.step_rates((0, 0, 0), (1.5, -1.5, 0.8), 0.001)
    assert all(abs(i) <= lim + 1e-12 for i, lim in zip(ctl.rate.integral, ctl.gains.int_lim))


def test_euler_round_trip():
    assert to_euler(from_euler(0.1, -0.2, 0.3)) == pytest.approx((0.1, -0.2, 0.3))


def test_offboard_signal_present_from_the_first_setpoint_lost_after_com_of_loss_t():
    """PX4 OffboardChecks::checkAndReport: present while now < last + COM_OF_LOSS_T; one
    setpoint is enough, no stream is required first; only losing the signal waits."""
    s = OffboardSignal(1.0)
    assert s.lost(0.0) and not s.present(0.0)          # never received
    s.received(2.0)
    assert s.present(2.0) and not s.lost(2.0)          # the first setpoint, at once
    assert s.present(2.999) and not s.lost(2.999)
    assert s.lost(3.0) and not s.present(3.0)          # now < last + T is false at exactly T
    s.received(10.0)                                   # after a long gap: one setpoint again
    assert s.present(10.0)
    s.received(10.5)
    assert s.present(11.4) and s.lost(11.5)            # the newest one counts, not the first


def test_offboard_signal_follows_com_of_loss_t():
    s = OffboardSignal(0.3)
    s.received(0.0)
    assert s.present(0.29) and s.lost(0.3)


def test_rate_integrators_hold_while_landed_as_px4():
    """PX4 RateControl::update integrates only when not landed: a vehicle standing on its legs
    with a rate error (the ground stops it) must not wind the integrator up."""
    ctl = AttitudeController(AttitudeGains())
    for _ in range(2000):
        ctl.step_rates((0.0, 0.0, 0.0), (0.5, -0.5, 0.2), 0.001, landed=True)
    assert ctl.rate.integral == [0.0, 0.0, 0.0]
    ctl.step_rates((0.0, 0.0, 0.0), (0.5, -0.5, 0.2), 0.001)
    g = ctl.gains
    # one airborne step: integral = rate_i * e * dt (attenuation 1 - (e/400 deg/s)^2)
    f = 1.0 - (0.5 / math.radians(400.0)) ** 2
    assert ctl.rate.integral[0] == pytest.approx(f * g.rate_i[0] * 0.5 * 0.001)


# ------------------------------------------------------------------ rate loop, by hand (issue 12)
def _only(**kw):
    z = (0.0, 0.0, 0.0)
    base = dict(rate_p=z, rate_i=z, rate_d=z, rate_ff=z)
    base.update(kw)
    return AttitudeGains(**base)


def test_rate_d_term_opposes_the_rate_change_through_its_low_pass():
    # u = -K_D * accel_f; accel_f low-passes d(omega)/dt with a = dt / (dt + 1/(2 pi f_c)).
    g = _only(rate_d=(0.004, 0.008, 0.002))
    ctl = AttitudeController(g)
    dt = 0.001
    a = dt / (dt + 1.0 / (2.0 * math.pi * 30.0))              # 0.15860 for 30 Hz at 1 kHz
    assert ctl.step_rates((0, 0, 0), (0, 0, 0), dt) == (0.0, 0.0, 0.0)   # first step: no derivative
    out = ctl.step_rates((0.1, -0.05, 0.2), (0, 0, 0), dt)  # d(omega)/dt = (100, -50, 200) rad/s^2
    assert out == pytest.approx((-0.004 * a * 100, +0.008 * a * 50, -0.002 * a * 200), rel=1e-12)
    assert out[0] == pytest.approx(-0.06344, abs=1e-5)      # hand value: 0.004 * 0.1586 * 100
    out = ctl.step_rates((0.1, -0.05, 0.2), (0, 0, 0), dt)  # rate steady: the filter decays by (1 - a)
    assert out == pytest.approx((-0.004 * a * 100 * (1 - a), 0.008 * a * 50 * (1 - a),
                                 -0.002 * a * 200 * (1 - a)), rel=1e-12)


def test_rate_p_ff_and_integral_terms_by_hand():
    g = _only(rate_p=(0.25, 0.5, 1.2), rate_i=(0.25, 0.5, 0.3), rate_ff=(0.1, 0.0, 0.0))
    ctl = AttitudeController(g)
    dt, e = 0.01, (0.1, -0.2, 0.05)
    out = ctl.step_rates((0, 0, 0), e, dt)
    # first step: P*e + FF*sp (the integral was 0 when u was formed)
    assert out == pytest.approx((0.25 * 0.1 + 0.1 * 0.1, 0.5 * -0.2, 1.2 * 0.05), rel=1e-12)
    # integral += f * K_I * e * dt, f = 1 - (e / 400 deg/s)^2 (PX4's large-error attenuation)
    f = [1.0 - (ei / math.radians(400.0)) ** 2 for ei in e]
    want = [fi * ki * ei * dt for fi, ki, ei in zip(f, g.rate_i, e)]
    assert ctl.rate.integral == pytest.approx(want, rel=1e-12)


def test_rate_integrator_does_not_wind_up_into_saturation():
    # u = 2 * e >= 1 with e > 0 (and u <= -1 with e < 0): the integral must not move at all.
    g = _only(rate_p=(2.0, 2.0, 2.0), rate_i=(0.25, 0.25, 0.3))
    ctl = AttitudeController(g)
    for _ in range(100):
        out = ctl.step_rates((0, 0, 0), (1.0, -1.0, 0.6), 0.01)
    assert out == (1.0, -1.0, 1.0)
    assert ctl.rate.integral == [0.0, 0.0, 0.0]
    # saturated but the error pulls back out of saturation: integration is allowed
    ctl.rate.integral = [0.0, 0.0, 0.0]
    g2 = _only(rate_p=(2.0, 2.0, 2.0), rate_i=(0.25, 0.25, 0.3), rate_ff=(3.0, 0.0, 0.0))
    ctl2 = AttitudeController(g2)
    ctl2.step_rates((1.0, 0.0, 0.0), (0.5, 0.0, 0.0), 0.01)   # u = 2*(-0.5) + 3*0.5 = 0.5, not saturated
    assert ctl2.rate.integral[0] == pytest.approx((1 - (0.5 / math.radians(400)) ** 2) * 0.25 * -0.5 * 0.01)
    ctl3 = AttitudeController(_only(rate_p=(2.0, 0, 0), rate_i=(0.25, 0, 0), rate_ff=(6.0, 0, 0)))
    ctl3.step_rates((1.0, 0.0, 0.0), (0.5, 0.0, 0.0), 0.01)   # u = -1 + 3 = 2 >= 1 but e < 0: integrate
    assert ctl3.rate.integral[0] < 0.0


def test_yaw_rate_feed_forward_adds_to_yaw_only():
    g = AttitudeGains()
    assert attitude_rate_setpoint(LEVEL, LEVEL, g) == (0.0, 0.0, 0.0)          # default: no feed-forward
    assert attitude_rate_setpoint(LEVEL, LEVEL, g, 0.3) == pytest.approx((0.0, 0.0, 0.3), abs=1e-15)
    assert attitude_rate_setpoint(LEVEL, LEVEL, g, -0.3) == pytest.approx((0.0, 0.0, -0.3), abs=1e-15)
    assert attitude_rate_setpoint(LEVEL, LEVEL, g, 2.0)[2] == 0.8                # then limited


def test_yaw_error_is_weighted_by_mc_yaw_weight():
    # pure yaw error psi: q_mix = (cos psi/2, 0, 0, sin psi/2); qd = (cos(w psi/2), 0, 0, sin(w psi/2)),
    # yaw rate = 2 sin(0.4 * 0.5) * 1.5 = 3 sin 0.2 = 0.596 rad/s for psi = 1 rad
    r = attitude_rate_setpoint(LEVEL, from_euler(0, 0, 1.0), AttitudeGains())
    assert r == pytest.approx((0.0, 0.0, 3.0 * math.sin(0.2)), abs=1e-12)


@pytest.mark.parametrize("axis, euler, lim", [(0, (1.0, 0, 0), 1.5), (0, (-1.0, 0, 0), -1.5),
                                              (1, (0, 1.0, 0), 1.5), (1, (0, -1.0, 0), -1.5),
                                              (2, (0, 0, 2.0), 0.8), (2, (0, 0, -2.0), -0.8)])
def test_rate_setpoint_limited_to_rate_max_both_signs(axis, euler, lim):
    # roll 1 rad: 2 sin(0.5) 4.5 = 4.31 > 1.5; yaw 2 rad: 3 sin(0.4) = 1.17 > 0.8
    r = attitude_rate_setpoint(LEVEL, from_euler(*euler), AttitudeGains())
    assert r[axis] == lim
    assert all(abs(v) < 1e-12 for i, v in enumerate(r) if i != axis)


@pytest.mark.parametrize("q_sp, axis", [((0.0, 1.0, 0.0, 0.0), 0), ((0.0, 0.0, 1.0, 0.0), 1)])
def test_180_deg_tilt_error_rotates_about_the_error_axis(q_sp, axis):
    # upside-down setpoint: the reduced attitude is ill-defined, the full q_sp is used:
    # q_e = q_sp, rate = 2 * 1 * 4.5 = 9 -> limited to 1.5 about that axis only
    r = attitude_rate_setpoint(LEVEL, q_sp, AttitudeGains())
    assert r[axis] == 1.5 and all(r[i] == 0.0 for i in range(3) if i != axis)


def test_rate_output_saturates_at_plus_and_minus_one():
    ctl = AttitudeController(_only(rate_p=(1.0, 1.0, 1.0)))
    assert ctl.step_rates((0, 0, 0), (2.0, -2.0, 0.5), 0.001) == (1.0, -1.0, 0.5)
    assert ctl.rate.last_output == (1.0, -1.0, 0.5)


def test_rate_integral_clamped_to_minus_int_lim_too():
    ctl = AttitudeController(_only(rate_i=(10.0, 10.0, 10.0)))
    for _ in range(200):                      # 10 * -0.5 * 0.01 per step: -0.05; clamps at -0.3
        ctl.step_rates((0, 0, 0), (-0.5, -0.5, -0.5), 0.01)
    assert ctl.rate.integral == [-0.3, -0.3, -0.3]


def test_reset_and_zero_dt_take_no_derivative():
    g = _only(rate_d=(0.004, 0.004, 0.004), rate_i=(0.25, 0.25, 0.25))
    ctl = AttitudeController(g)
    assert ctl.last_rate_sp == (0.0, 0.0, 0.0) and ctl.rate.last_output == (0.0, 0.0, 0.0)
    ctl.step_rates((0, 0, 0), (0.1, 0.1, 0.1), 0.001)
    ctl.step_rates((0.1, 0.2, 0.3), (0.1, 0.1, 0.1), 0.001)
    assert ctl.last_rate_sp == (0.1, 0.1, 0.1)
    ctl.reset()
    assert ctl.rate.integral == [0.0, 0.0, 0.0] and ctl.rate._accel_f == [0.0, 0.0, 0.0]
    # first step after reset: no previous rate, so no D term; integral was 0 -> u = 0 (no P here)
    assert ctl.step_rates((0.5, 0.5, 0.5), (0.5, 0.5, 0.5), 0.001) == (0.0, 0.0, 0.0)
    # dt = 0: no derivative either (and no division by zero); the integral does not move
    before = list(ctl.rate.integral)
    assert ctl.step_rates((0.9, 0.9, 0.9), (0.9, 0.9, 0.9), 0.0) == (0.0, 0.0, 0.0)
    assert ctl.rate.integral == before


def test_step_attitude_passes_feed_forward_and_landed_through():
    g = _only(rate_p=(0.25, 0.25, 1.0), rate_i=(0.25, 0.25, 0.3))
    ctl = AttitudeController(dataclasses_replace(g, att_p=(4.5, 4.5, 1.5)))
    out = ctl.step_attitude(LEVEL, (0, 0, 0), LEVEL, 0.01, yaw_rate_ff=0.4)
    assert ctl.last_rate_sp == pytest.approx((0.0, 0.0, 0.4)) and out[2] == pytest.approx(0.4)
    assert ctl.rate.integral[2] > 0.0                              # not landed: integrates
    ctl2 = AttitudeController(dataclasses_replace(g, att_p=(4.5, 4.5, 1.5)))
    ctl2.step_attitude(LEVEL, (0, 0, 0), LEVEL, 0.01, yaw_rate_ff=0.4, landed=True)
    assert ctl2.rate.integral == [0.0, 0.0, 0.0]                  # landed: holds


def dataclasses_replace(g, **kw):
    import dataclasses
    return dataclasses.replace(g, **kw)


def test_rate_loop_second_step_adds_the_integral_and_differentiates_each_axis_own_rate():
    g = _only(rate_p=(0.25, 0.5, 1.2), rate_i=(0.25, 0.5, 0.3), rate_d=(0.004, 0.008, 0.002))
    ctl = AttitudeController(g)
    dt = 0.01
    a = dt / (dt + 1.0 / (2.0 * math.pi * 30.0))
    ctl.step_rates((0.0, 0.0, 0.0), (0.1, -0.2, 0.05), dt)
    i1 = list(ctl.rate.integral)
    out = ctl.step_rates((0.02, -0.03, 0.04), (0.1, -0.2, 0.05), dt)
    e = (0.08, -0.17, 0.01)
    acc = (a * 0.02 / dt, a * -0.03 / dt, a * 0.04 / dt)   # each axis' own rate change
    want = tuple(kp * ei + ii - kd * ai for kp, ei, ii, kd, ai in zip(g.rate_p, e, i1, g.rate_d, acc))
    assert out == pytest.approx(want, rel=1e-12)


def test_rate_controller_step_integrates_by_default():
    from sitl_plant.autopilot.attitude_control import RateController
    rc = RateController(_only(rate_i=(0.25, 0.25, 0.25)))
    rc.step((0, 0, 0), (0.1, 0.1, 0.1), 0.01)                # landed defaults to False
    assert rc.integral[0] > 0.0


@pytest.mark.parametrize("kp, sp, frozen", [(2.0, 0.5, True), (2.0, -0.5, True),    # u = +-1 exactly
                                            (3.0, -0.5, True),                     # u = -1.5
                                            (1.0, 0.5, False), (1.0, -0.5, False)])  # |u| = 0.5
def test_anti_windup_boundary_at_exactly_full_output(kp, sp, frozen):
    ctl = AttitudeController(_only(rate_p=(kp, kp, kp), rate_i=(0.25, 0.25, 0.25)))
    ctl.step_rates((0, 0, 0), (sp, sp, sp), 0.01)
    if frozen:
        assert ctl.rate.integral == [0.0, 0.0, 0.0]
    else:
        assert ctl.rate.integral[0] == pytest.approx((1 - (sp / math.radians(400)) ** 2) * 0.25 * sp * 0.01)


def test_saturated_low_but_error_positive_integrates():
    # u = 2 * 0.5 + 6 * -0.5 = -2 -> -1, e = +0.5 pulls back out of saturation: integrate (up)
    ctl = AttitudeController(_only(rate_p=(2.0, 0, 0), rate_i=(0.25, 0, 0), rate_ff=(6.0, 0, 0)))
    assert ctl.step_rates((-1.0, 0.0, 0.0), (-0.5, 0.0, 0.0), 0.01)[0] == -1.0
    assert ctl.rate.integral[0] == pytest.approx((1 - (0.5 / math.radians(400)) ** 2) * 0.25 * 0.5 * 0.01)


def _qmul(a, b):
    """Hamilton product, written out here so the test does not lean on the code under test."""
    return (a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])


def _qz(a):
    return (math.cos(a / 2), 0.0, 0.0, math.sin(a / 2))


def _qx(a):
    return (math.cos(a / 2), math.sin(a / 2), 0.0, 0.0)


def test_tilt_and_yaw_error_together_by_hand():
    # q = level, q_sp = qz(psi) qx(phi). The reduced (tilt-only) rotation is phi about
    # (cos psi, sin psi, 0) = qz(psi) qx(phi) qz(-psi); what is left is qz(psi), weighted by
    # MC_YAW_WEIGHT 0.4: q_d = qz(psi) qx(phi) qz(-0.6 psi). Rates = 2 K vec(q_d), small K (no limit).
    g = AttitudeGains(att_p=(0.1, 0.2, 0.3))
    psi, phi = 1.0, 0.2
    qd = _qmul(_qmul(_qz(psi), _qx(phi)), _qz(-0.6 * psi))
    r = attitude_rate_setpoint(LEVEL, _qmul(_qz(psi), _qx(phi)), g)
    assert r == pytest.approx((0.2 * qd[1], 0.4 * qd[2], 0.6 * qd[3]), abs=1e-12)


@pytest.mark.parametrize("tilt", [_qx, lambda a: (math.cos(a / 2), 0.0, math.sin(a / 2), 0.0)])
def test_nearly_180_deg_tilt_about_x_or_y_uses_the_full_attitude_error(tilt):
    # q_sp = q_tilt(180 deg - 1e-4) qz(1 rad): the reduced rotation is ~180 deg about body x (or y),
    # where it is ill-defined (the guard: |x| or |y| > 1 - 1e-5); the full error q_e = q_sp is used,
    # not yaw-weighted: rates = 2 K vec(q_sp)
    g = AttitudeGains(att_p=(0.1, 0.1, 0.1))
    q_sp = _qmul(tilt(math.pi - 1e-4), _qz(1.0))
    r = attitude_rate_setpoint(LEVEL, q_sp, g)
    assert r == pytest.approx((0.2 * q_sp[1], 0.2 * q_sp[2], 0.2 * q_sp[3]), abs=1e-9)


# Unit quaternions whose products round to a component of magnitude 1 + 2^-52 (found by a seeded
# search): the clamps before acos/asin must hold them, or math raises ValueError mid-flight.
Q_ROUND_W = (0.1915477816821063, 0.9639581447788564, -0.045674144583953316, 0.17890783930195356)
Q_ROUND_ZP = (0.45291504461527876, -0.7603875919356003, -0.22494099611691906, -0.40752941078828575)
Q_ROUND_ZN = (0.3935215187943604, -0.37485029536865494, 0.551275916412474, 0.6330268037701082)


def test_setpoint_equal_to_attitude_is_zero_rate_even_when_products_round_past_one():
    assert attitude_rate_setpoint(Q_ROUND_W, Q_ROUND_W, AttitudeGains()) == pytest.approx((0, 0, 0), abs=1e-12)


@pytest.mark.parametrize("q, turn, sign", [(Q_ROUND_ZP, (0.0, 0.0, 0.0, 1.0), 1.0),
                                           (Q_ROUND_ZN, (0.0, 0.0, 0.0, -1.0), -1.0)])
def test_180_deg_yaw_error_turns_at_the_yaw_rate_limit(q, turn, sign):
    # yaw error 180 deg: weighted 0.4 -> q_e = qz(0.4 pi) -> 2 sin(0.2 pi) 1.5 = 1.76 rad/s > 0.8
    r = attitude_rate_setpoint(q, _qmul(q, turn), AttitudeGains())
    assert r == pytest.approx((0.0, 0.0, sign * 0.8), abs=1e-9)
