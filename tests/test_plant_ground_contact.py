"""Spring-damper legs (sitl_plant/ground_contact.py) against hand-derived numbers: static sink,
vertical natural frequency and damping ratio, touchdown speed, hard landing, tip-over."""
import math

import pytest

from sitl_plant.airframe import load_airframe
from sitl_plant.dynamics import quat_from_euler
from sitl_plant.scenario import default_scenario
from sitl_plant.vehicle import Vehicle

AF = load_airframe()
M, G, K, C = AF.mass_kg, AF.gravity_m_s2, AF.leg_stiffness_n_m, AF.leg_damping_n_s_m


def test_static_sink_is_weight_over_four_springs():
    # e = m g/(4 k) = 26.8*9.8/40000 = 6.566 mm; the split step (impulse, then RK4 over
    # h = 1 ms) lets the damper see gravity's half-step velocity g h/2, so it rests 2 c g h/(4 k)
    # = 0.0735 mm shallower. The ground sits that rest sink up: resting means z = 0
    assert M * G / (4 * K) == pytest.approx(0.006566, abs=1e-6)
    h = AF.max_step_s
    v = Vehicle(AF, default_scenario())
    assert v.contact.ground_z == pytest.approx(AF.landing_gear_height_m - (M * G - 2 * C * G * h) / (4 * K))
    v.advance(1.0)
    assert v.state.pos_ned[2] == pytest.approx(0.0, abs=1e-9)
    assert v.state.accel_frd[2] == pytest.approx(-G, rel=1e-3)
    assert v.landed and v.ground_events == []


def test_vertical_mode_natural_frequency_and_damping_ratio():
    # omega_n = sqrt(4k/m) = sqrt(40000/26.8) = 38.633 rad/s, zeta = 4c/(2 sqrt(4 k m)) = 0.2898
    wn, zeta = math.sqrt(4 * K / M), 4 * C / (2 * math.sqrt(4 * K * M))
    assert (wn, zeta) == pytest.approx((38.633, 0.2898), abs=1e-3)
    v = Vehicle(AF, default_scenario())
    z, dt = [], 1e-4
    for _ in range(10000):              # settle at this step's rest point (it moves with h, O(h))
        v.advance(dt)
    z0 = v.state.pos_ned[2]
    v._x[5] = 0.2                       # a 0.2 m/s push down into the springs
    for _ in range(4000):
        v.advance(dt)
        z.append(v.state.pos_ned[2] - z0)
    peaks = [(i, z[i]) for i in range(1, len(z) - 1) if z[i - 1] < z[i] >= z[i + 1] and z[i] > 1e-5]
    (i1, a1), (i2, a2) = peaks[0], peaks[1]
    wd = 2 * math.pi / ((i2 - i1) * dt)
    delta = math.log(a1 / a2)
    assert wd == pytest.approx(wn * math.sqrt(1 - zeta ** 2), rel=0.01)
    assert delta / math.sqrt(4 * math.pi ** 2 + delta ** 2) == pytest.approx(zeta, rel=0.02)


def dropped(height_m, roll_deg=0.0):
    v = Vehicle(AF, default_scenario())
    v._x[2] = -height_m
    v._x[6:10] = quat_from_euler(math.radians(roll_deg), 0.0, 0.0)
    v.advance(0.0005)
    for _ in range(3000):
        v.advance(0.001)
    return v


def test_touchdown_speed_decides_a_hard_landing():
    soft, hard = dropped(0.03), dropped(0.30)   # legs touch at z = -e_0 (6.6 mm up): a fall of H - e_0
    e0 = (M * G - 2 * C * G * AF.max_step_s) / (4 * K)
    (t, kind, sink, tilt), = soft.ground_events[:1]
    assert kind == "touchdown" and sink == pytest.approx(math.sqrt(2 * G * (0.03 - e0)), rel=0.01)   # 0.68 m/s
    t, kind, sink, tilt = hard.ground_events[0]
    assert kind == "hard landing" and sink == pytest.approx(math.sqrt(2 * G * (0.30 - e0)), rel=0.01)   # 2.40 m/s
    assert not soft.tipped_over and not hard.tipped_over
    assert soft.landed and hard.landed


def test_tilt_at_contact_matters_and_past_the_tip_angle_it_tips_over():
    # tip angle atan(a/h) = atan(0.35/0.45) = 37.87 deg
    assert math.degrees(math.atan2(AF.landing_gear_half_track_m, AF.landing_gear_height_m)) == pytest.approx(37.87, abs=0.01)
    rights = dropped(0.05, roll_deg=15.0)      # lands on two legs, falls back onto four
    assert not rights.tipped_over
    assert abs(rights.state.roll) < math.radians(2.0) and rights.landed
    tips = dropped(0.05, roll_deg=45.0)
    assert tips.tipped_over
    assert [e[1] for e in tips.ground_events].count("tip-over") == 1


def test_rigid_ground_is_the_old_stop():
    v = Vehicle(load_airframe(overrides={"ground_contact": "rigid"}), default_scenario())
    v.advance(0.5)
    assert v.state.pos_ned == (0.0, 0.0, 0.0) and v.contact is None


def test_end_report_line():
    from sitl_plant.cli import ground_summary
    assert ground_summary([]) == "no touchdown"
    ev = [(1.0, "touchdown", 0.4, 2.0), (5.0, "hard landing", 2.1, 3.0), (5.1, "tip-over", 0.3, 40.0)]
    assert ground_summary(ev) == "2 touchdowns, 1 hard landings, fastest 2.10 m/s at 5.00 s, TIPPED OVER"


def test_sim_loop_says_hard_landings_and_tip_over_not_plain_touchdowns():
    from types import SimpleNamespace
    from sitl_plant.sim import SimLoop
    said = []
    ep = SimpleNamespace(conn=None, statustext=lambda sev, text: said.append((sev, text)))
    v = Vehicle(AF, default_scenario())
    loop = SimLoop(v, None, ep)
    v.ground_events += [(1.0, "touchdown", 0.4, 2.0), (3.1, "hard landing", 2.42, 0.4),
                        (3.2, "tip-over", 0.3, 41.0)]
    loop._announce_ground()
    loop._announce_ground()                     # each said once
    assert said == [(4, "SIM: hard landing 2.42 m/s tilt 0 deg at 3.10 s"),
                    (2, "SIM: tip-over 0.30 m/s tilt 41 deg at 3.20 s")]
