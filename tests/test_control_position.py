"""Position loop and mission reference."""
import dataclasses
import math

import pytest

from companion.control import Mission, PositionController
from companion.control.params import MissionParams
from test_control_params import example_params

G = 9.8


def test_hover_thrust_is_weight():
    p = example_params()
    pc = PositionController(p)
    sp, thrust = pc.step((0, 0, -2), (0, 0, 0), 0.0, ((0, 0, -2), (0, 0, 0), 0.0, "path"), 0.004)
    assert thrust == pytest.approx(26.8 * G, rel=1e-12)
    assert sp.roll_d == 0.0 and sp.pitch_d == 0.0


def test_tilt_compensation_and_direction_hand_computed():
    p = example_params()
    pc = PositionController(p)
    # 0.5 m north error, yaw 90 deg (facing east): kp 1 -> v_sp 0.5; kp_vel 2 -> a_x = 1 m/s^2 north
    sp, thrust = pc.step((0, 0, -2), (0, 0, 0), math.pi / 2, ((0.5, 0, -2), (0, 0, 0), math.pi / 2, "path"), 0.004)
    assert thrust == pytest.approx(26.8 * math.hypot(1.0, G), rel=1e-9)
    # facing east, north is to the left: roll left (negative), no pitch
    assert sp.roll_d == pytest.approx(-math.atan2(1.0, G), abs=1e-9)
    assert sp.pitch_d == pytest.approx(0.0, abs=1e-9)


def test_limits_speed_and_tilt():
    p = example_params()
    pc = PositionController(p)
    for _ in range(100):
        sp, thrust = pc.step((0, 0, -2), (0, 0, 0), 0.0, ((100, 50, -2), (0, 0, 0), 0.0, "path"), 0.01)
        assert math.hypot(*pc.diag.vel_sp_ned[:2]) <= 2.0 + 1e-9
        tilt = math.acos(math.cos(sp.roll_d) * math.cos(sp.pitch_d))
        assert tilt <= math.radians(25.0) + 1e-9
    sp, thrust = pc.step((0, 0, 0), (0, 0, 0), 0.0, ((0, 0, -50), (0, 0, 0), 0.0, "takeoff"), 0.01)
    assert pc.diag.vel_sp_ned[2] == -1.0


def test_integrator_absorbs_unknown_payload():
    """Point mass with 8 kg more than the controller assumes: hovers at the reference, integrator ~ m_extra g / m."""
    p = example_params()
    pc = PositionController(p)
    m_true, dt = 26.8 + 8.0, 0.01
    z, vz = -2.0, 0.0
    for _ in range(4000):
        sp, thrust = pc.step((0, 0, z), (0, 0, vz), 0.0, ((0, 0, -2), (0, 0, 0), 0.0, "path"), dt)
        az = G - thrust / m_true
        z += vz * dt
        vz += az * dt
    assert z == pytest.approx(-2.0, abs=1e-3)
    assert -pc.diag.integ_ned[2] == pytest.approx(8.0 * G / 26.8, rel=0.01)


def test_mission_paper_path_shape_and_timing():
    m = Mission(example_params())
    t = m.phase_times()
    assert m.duration_s == pytest.approx(90.0, abs=10.0)
    assert t["path"] < 35.0 < t["land"] and t["path"] < 60.0 < t["land"]
    for tf in (35.0, 60.0):               # the paper's fault times fall while moving along the square
        ref = m.reference(tf)
        assert ref.phase == "path" and math.hypot(*ref.vel_ned[:2]) > 0.1
    assert m.reference(0.0).pos_ned == (0.0, 0.0, 0.0) and m.reference(0.0).phase == "takeoff"
    assert m.reference(t["path"]).pos_ned == pytest.approx((0, 0, -2))
    corners = [(4, 0, -2), (4, 4, -2), (0, 4, -2), (0, 0, -2)]
    for seg, c in zip([s for s in m.segments if s.phase == "path"], corners):
        assert m.reference(seg.t0 + seg.duration + 0.01).pos_ned == pytest.approx(c)
    end = m.reference(m.duration_s + 1.0)
    # the landing crawls on to land_below_home_m under home (docs/landing.md)
    assert end.phase == "done" and end.pos_ned == pytest.approx((0, 0, 0.5))


def test_mission_reference_is_smooth_and_velocity_consistent():
    m = Mission(example_params())
    h = 1e-4
    peak = 0.0
    for k in range(1, 900):
        t = 0.1 * k
        r0, r1 = m.reference(t - h), m.reference(t + h)
        for i in range(3):
            fd = (r1.pos_ned[i] - r0.pos_ned[i]) / (2 * h)
            assert m.reference(t).vel_ned[i] == pytest.approx(fd, abs=1e-5)
        peak = max(peak, math.hypot(*m.reference(t).vel_ned[:2]))
    assert peak == pytest.approx(0.5, rel=0.01)      # peak equals the configured cruise speed


def test_hover_step_is_short():
    m = Mission.hover_step()
    mission_length_s = m.duration_s   # planned mission length, not a timing measurement
    assert 10.0 < mission_length_s < 20.0
    assert m.reference(m.phase_times()["path"] + 0.5).phase == "path"
    assert m.reference(m.phase_times()["land"] - 0.1).pos_ned == pytest.approx((1.0, 0.0, -2.0))


def test_mission_accepts_mission_params():
    mp = dataclasses.replace(example_params().mission, waypoints_ned=((0, 0, -3),))
    m = Mission(mp)
    assert [s.phase for s in m.segments] == ["takeoff", "land", "land"]     # to the crawl height, the crawl
    assert isinstance(mp, MissionParams)


def _accel_from_attitude(roll, pitch, yaw, thrust, m=26.8):
    """NED acceleration that thrust T along -z_body gives, with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cf, sf, ct, st, cp, sp = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    zb = (cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf)    # third column of R
    return (-thrust / m * zb[0], -thrust / m * zb[1], -thrust / m * zb[2] + G)


@pytest.mark.parametrize("yaw_deg", [90.0, 30.0, -135.0])
def test_any_heading_with_a_cross_axis_demand_tilts_toward_the_demand(yaw_deg):
    # Velocity feed-forward (0.3, 0.4) m/s at zero velocity, kp_vel 2 -> a = (0.6, 0.8, 0) m/s^2 NED
    # (|a| = 1, inside the 25 deg tilt and accel limits). In the heading frame (yaw psi):
    # forward = cos psi a_n + sin psi a_e, right = -sin psi a_n + cos psi a_e;
    # pitch = -atan(forward / g) (nose down to go forward), roll = asin(right / sqrt(|a|^2 + g^2)).
    p = example_params()
    pc = PositionController(p)
    yaw = math.radians(yaw_deg)
    sp, thrust = pc.step((0, 0, -2), (0, 0, 0), yaw, ((0, 0, -2), (0.3, 0.4, 0), yaw, "path"), 0.004)
    fwd = math.cos(yaw) * 0.6 + math.sin(yaw) * 0.8
    right = -math.sin(yaw) * 0.6 + math.cos(yaw) * 0.8
    assert thrust == pytest.approx(26.8 * math.hypot(1.0, G), rel=1e-9)
    assert sp.pitch_d == pytest.approx(-math.atan2(fwd, G), abs=1e-9)
    assert sp.roll_d == pytest.approx(math.asin(right / math.hypot(1.0, G)), abs=1e-9)
    # and, independently, that attitude and thrust give back the demanded acceleration
    assert _accel_from_attitude(sp.roll_d, sp.pitch_d, yaw, thrust) == pytest.approx((0.6, 0.8, 0.0), abs=1e-9)


def test_facing_east_an_east_demand_is_pure_pitch():
    p = example_params()
    pc = PositionController(p)
    # 0.5 m east error, kp 1, kp_vel 2 -> a_e = 1 m/s^2; facing east that is straight ahead
    sp, thrust = pc.step((0, 0, -2), (0, 0, 0), math.pi / 2, ((0, 0.5, -2), (0, 0, 0), math.pi / 2, "path"), 0.004)
    assert sp.pitch_d == pytest.approx(-math.atan2(1.0, G), abs=1e-9)   # nose down
    assert sp.roll_d == pytest.approx(0.0, abs=1e-9)


# ------------------------------------------------------- every term of one step, by hand (issue 12)
# example_params: kp_pos (1, 1), kp_vel (2, 3), ki_vel (0.4, 1.0), vel_max 2 / 1 m/s, accel_max 4,
# integ_max 2 / 4, tilt_max 25 deg, thrust 20..480 N, mass 26.8 kg, g 9.8.
def _pc(**vehicle):
    p = example_params()
    if vehicle:
        p = dataclasses.replace(p, vehicle=dataclasses.replace(p.vehicle, **vehicle))
    return PositionController(p)


def test_one_step_every_term_by_hand():
    pc = _pc()
    assert pc.diag == ((0.0, 0.0, 0.0),) * 3
    pos, vel = (1.0, -2.0, -2.0), (0.1, 0.2, 0.05)
    ref = ((1.3, -1.6, -2.2), (0.05, -0.1, 0.02), 0.7, "path")
    sp, thrust = pc.step(pos, vel, 0.0, ref, 0.01)
    # v_sp = v_ref + kp (p_ref - p) = (0.35, 0.3, -0.18); e = v_sp - v = (0.25, 0.1, -0.23)
    # a = (2 * 0.25, 2 * 0.1, 3 * -0.23) = (0.5, 0.2, -0.69); f_z = g - a_z = 10.49
    assert pc.diag.vel_sp_ned == pytest.approx((0.35, 0.3, -0.18), abs=1e-12)
    assert pc.diag.acc_sp_ned == pytest.approx((0.5, 0.2, -0.69), abs=1e-12)
    assert thrust == pytest.approx(26.8 * math.sqrt(0.5 ** 2 + 0.2 ** 2 + 10.49 ** 2), rel=1e-12)
    assert sp.pitch_d == pytest.approx(-math.atan2(0.5, 10.49), abs=1e-12)
    assert sp.roll_d == pytest.approx(math.asin(0.2 / math.sqrt(0.29 + 10.49 ** 2)), abs=1e-12)
    assert sp.yaw_d == 0.7
    # integrators += ki e dt: (0.4 * 0.25, 0.4 * 0.1, 1.0 * -0.23) * 0.01
    assert pc.diag.integ_ned == pytest.approx((0.001, 0.0004, -0.0023), abs=1e-15)
    pc.step(pos, vel, 0.0, ref, 0.01)          # the integrators now add to the acceleration
    assert pc.diag.acc_sp_ned == pytest.approx((0.501, 0.2004, -0.6923), abs=1e-12)
    pc.reset()
    assert pc.diag == ((0.0, 0.0, 0.0),) * 3 and (pc.ix, pc.iy, pc.iz) == (0.0, 0.0, 0.0)


def test_payload_adds_to_the_mass():
    sp, thrust = _pc(payload_kg=2.0).step((0, 0, -2), (0, 0, 0), 0.0, ((0, 0, -2), (0, 0, 0), 0.0, "path"), 0.01)
    assert thrust == pytest.approx(28.8 * G, rel=1e-12)


def test_horizontal_speed_limit_keeps_direction():
    pc = _pc()
    pc.step((0, 0, -2), (0, 0, 0), 0.0, ((3, 4, -2), (0, 0, 0), 0.0, "path"), 0.01)
    assert pc.diag.vel_sp_ned == pytest.approx((1.2, 1.6, 0.0), abs=1e-12)     # |(3, 4)| = 5 -> 2


def test_descent_demand_floors_the_lift_and_tilt_limit_shrinks_with_it():
    # v_z sp = +1 (down, at its limit), v_z = -3 (climbing): e_z = 4, a_z = 12 > g ->
    # f_z floored at 0.1 g = 0.98; accel limit = 0.98 tan 25 deg = 0.45698 < |(0.5, 0.2)|
    pc = _pc()
    sp, thrust = pc.step((0, 0, -2), (0, 0, -3), 0.0, ((0, 0, -2), (0.25, 0.1, 1.0), 0.0, "path"), 0.01)
    amax = 0.98 * math.tan(math.radians(25.0))
    s = amax / math.hypot(0.5, 0.2)
    assert pc.diag.acc_sp_ned[:2] == pytest.approx((0.5 * s, 0.2 * s), abs=1e-12)
    assert thrust == pytest.approx(26.8 * math.sqrt(amax ** 2 + 0.98 ** 2), rel=1e-12)
    # saturated horizontally with the error pushing further: no horizontal integration
    assert (pc.ix, pc.iy) == (0.0, 0.0)
    assert pc.iz == pytest.approx(1.0 * 4.0 * 0.01, abs=1e-15)


def test_saturated_horizontally_but_error_pulls_back_integrates():
    # same floored lift (amax 0.457); ix = 1 and e_x = -0.1: a_x = -0.2 + 1 = 0.8 > amax, but
    # e . a = -0.08 < 0: integrate, ix = 1 + 0.4 * -0.1 * 0.01
    pc = _pc()
    pc.ix = 1.0
    pc.step((0, 0, -2), (0.1, 0, -3), 0.0, ((0, 0, -2), (0.0, 0.0, 1.0), 0.0, "path"), 0.01)
    assert pc.ix == pytest.approx(1.0 - 0.0004, abs=1e-15)


def test_thrust_limits_freeze_the_vertical_integrator():
    # climb: v_z sp = -1, v_z = +3 -> e_z = -4, a_z = -12, f_z = 21.8, 26.8 * 21.8 = 584 N > 480
    pc = _pc()
    sp, thrust = pc.step((0, 0, -2), (0, 0, 3), 0.0, ((0, 0, -2), (0, 0, -1.0), 0.0, "path"), 0.01)
    assert thrust == 480.0 and pc.iz == 0.0
    # light vehicle, descent: f_z floor 0.98 * 10 kg = 9.8 N < 20 N minimum, e_z > 0: frozen too
    pc = _pc(mass_kg=10.0)
    sp, thrust = pc.step((0, 0, -2), (0, 0, -3), 0.0, ((0, 0, -2), (0, 0, 1.0), 0.0, "path"), 0.01)
    assert thrust == 20.0 and pc.iz == 0.0


def test_integrators_clamped_both_signs_and_held_on_ground():
    pc = _pc()
    # a = (0.2 + 1.9999, -0.2 - 1.9999): |a| = 3.11 < 4, not saturated; 1.9999 + 0.4 * 0.1 * 0.01 > 2
    pc.ix, pc.iy = 1.9999, -1.9999
    pc.step((0, 0, -2), (0, 0, 0), 0.0, ((0, 0, -2), (0.1, -0.1, 0), 0.0, "path"), 0.01)
    assert (pc.ix, pc.iy) == (2.0, -2.0)
    pc.iz = 3.9999
    pc.step((0, 0, -2), (0, 0, -0.5), 0.0, ((0, 0, -2), (0, 0, 0.5), 0.0, "path"), 0.01)
    assert pc.iz == 4.0
    pc.step((0, 0, -2), (0, 0, 0), 0.0, ((0, 0, -2), (0.5, -0.5, 0), 0.0, "path"), 0.01, on_ground=True)
    assert (pc.ix, pc.iy) == (0.0, 0.0)


def test_exactly_at_the_accel_limit_is_not_saturated():
    # v_sp = 2 (at the speed limit, not beyond), v = 0: a_x = 2 * 2 = 4 = accel_max exactly
    # (lift g: the tilt limit 9.8 tan 25 = 4.57 is looser): not saturated, so it integrates
    pc = _pc()
    pc.step((0, 0, -2), (0, 0, 0), 0.0, ((0, 0, -2), (2.0, 0, 0), 0.0, "path"), 0.01)
    assert pc.diag.acc_sp_ned[0] == 4.0 and pc.ix == pytest.approx(0.4 * 2.0 * 0.01, abs=1e-15)


def test_lift_between_0_01_and_0_98_is_floored_too():
    # e_z = 1 - (-2.1) = 3.1, a_z = 9.3, f_z = 0.5 < 0.1 g -> 0.98
    sp, thrust = _pc().step((0, 0, -2), (0, 0, -2.1), 0.0, ((0, 0, -2), (0, 0, 1.0), 0.0, "path"), 0.01)
    assert thrust == pytest.approx(26.8 * 0.98, rel=1e-12)


def test_horizontal_anti_windup_uses_the_dot_product_of_error_and_demand():
    # floored lift (amax 0.457); e = (0.1, 0.1); iy = -1: a = (0.2, -0.8) saturated, but
    # e . a = 0.02 - 0.08 < 0: the error pulls back, both integrators move by 0.4 * 0.1 * 0.01
    pc = _pc()
    pc.iy = -1.0
    pc.step((0, 0, -2), (0, 0, -3), 0.0, ((0, 0, -2), (0.1, 0.1, 1.0), 0.0, "path"), 0.01)
    assert (pc.ix, pc.iy) == pytest.approx((0.0004, -1.0 + 0.0004), abs=1e-15)
    # e . a = 0 exactly (e = (0.1, 0), ix = -0.2 -> a_x = 0, iy = 1): not pushing further: integrates
    pc = _pc()
    pc.ix, pc.iy = -0.2, 1.0
    pc.step((0, 0, -2), (0, 0, -3), 0.0, ((0, 0, -2), (0.1, 0.0, 1.0), 0.0, "path"), 0.01)
    assert pc.ix == pytest.approx(-0.2 + 0.0004, abs=1e-15)


def test_vertical_integrator_moves_when_thrust_saturated_but_error_pulls_back():
    # 40 kg, iz = -4: e_z = 0.1, a_z = 0.3 - 4 = -3.7, f_z = 13.5, 540 N > 480 but e_z > 0
    pc = _pc(mass_kg=40.0)
    pc.iz = -4.0
    sp, thrust = pc.step((0, 0, -2), (0, 0, 0), 0.0, ((0, 0, -2), (0, 0, 0.1), 0.0, "path"), 0.01)
    assert thrust == 480.0 and pc.iz == pytest.approx(-4.0 + 0.001, abs=1e-15)
    # 3 kg, iz = +4: e_z = -0.1, a_z = 3.7, f_z = 6.1, 18.3 N < 20 but e_z < 0
    pc = _pc(mass_kg=3.0)
    pc.iz = 4.0
    sp, thrust = pc.step((0, 0, -2), (0, 0, 0), 0.0, ((0, 0, -2), (0, 0, -0.1), 0.0, "path"), 0.01)
    assert thrust == 20.0 and pc.iz == pytest.approx(4.0 - 0.001, abs=1e-15)


@pytest.mark.parametrize("mass, g, vz_ref, iz", [(48.0, 8.5, -0.5, -0.005), (2.0, 11.5, 0.5, 0.005)])
def test_thrust_exactly_at_a_limit_is_not_saturated(mass, g, vz_ref, iz):
    # 48 kg * (8.5 + 3 * 0.5) = 480 N exactly; 2 kg * (11.5 - 3 * 0.5) = 20 N exactly: integrate
    pc = _pc(mass_kg=mass, gravity_mps2=g)
    sp, thrust = pc.step((0, 0, -2), (0, 0, 0), 0.0, ((0, 0, -2), (0, 0, vz_ref), 0.0, "path"), 0.01)
    assert thrust == mass * (g - 3 * vz_ref) and pc.iz == pytest.approx(iz, abs=1e-15)


def test_thrust_at_minimum_with_a_small_descent_error_freezes_the_vertical_integrator():
    # 3 kg, iz = 3: e_z = 0.5 (in (0, 1]), a_z = 1.5 + 3, f_z = 5.3, 15.9 N < 20 N: frozen at 3
    pc = _pc(mass_kg=3.0)
    pc.iz = 3.0
    sp, thrust = pc.step((0, 0, -2), (0, 0, 0), 0.0, ((0, 0, -2), (0, 0, 0.5), 0.0, "path"), 0.01)
    assert thrust == 20.0 and pc.iz == 3.0
