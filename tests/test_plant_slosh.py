"""Liquid load: slosh mode numbers, static tilt tan = a/g, coupling, bounds, spraying."""
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from paper_model import paper_airframe
from sitl_plant.dynamics import DVX, DVY, DX, DY, P, VX, W1, QuadrotorModel, initial_state
from sitl_plant.scenario import scenario_from_mapping
from sitl_plant.slosh import (clamp_bounce, fill_height, pendulum_length, slosh_accel,
                              slosh_params, static_displacement, surface_tilt)
from sitl_plant.vehicle import Vehicle

AF = paper_airframe()      # the paper's equations (tests/paper_model.py)
G = 9.8


def test_mode_numbers_for_8kg_in_25cm_tank():
    h = 8.0 / (1000.0 * 0.25 * 0.25)
    assert fill_height(8.0, 0.25, 0.25) == pytest.approx(0.128)
    th = math.tanh(math.pi * h / 0.25)
    sp = slosh_params(8.0, 0.25, 0.25, G, 0.05)
    assert sp.x.omega_rad_s == pytest.approx(math.sqrt(math.pi * G / 0.25 * th))
    assert sp.x.omega_rad_s == pytest.approx(10.66, abs=0.01)
    assert sp.x.mass_kg == pytest.approx(8.0 * 8.0 * 0.25 / (math.pi ** 3 * h) * th)
    assert sp.x.mass_kg == pytest.approx(3.72, abs=0.01)
    assert sp.x.limit_m == 0.125
    assert sp.y == sp.x


@given(a=st.floats(-6.0, 6.0), kg=st.floats(0.5, 20.0))
def test_static_displacement_gives_tilt_tan_a_over_g(a, kg):
    sp = slosh_params(kg, 0.25, 0.25, G, 0.05)
    w = sp.x.omega_rad_s
    d = static_displacement(a, w)
    assert abs(d) / pendulum_length(w, G) == pytest.approx(abs(a) / G, rel=1e-9, abs=1e-12)
    assert math.tan(surface_tilt(d, w, G)) == pytest.approx(abs(a) / G, rel=1e-9, abs=1e-12)
    assert slosh_accel(d, 0.0, w, 0.05, a) == pytest.approx(0.0, abs=1e-9)


def test_damped_slosh_settles_at_static_displacement():
    sp = slosh_params(8.0, 0.25, 0.25, G, 0.05)
    w, a = sp.x.omega_rad_s, 0.8          # steady specific force 0.8 m/s^2 along +x
    d, v, h = 0.0, 0.0, 1e-3
    for _ in range(30000):                # 30 s >> 1/(zeta w) = 1.9 s
        f = lambda d_, v_: (v_, slosh_accel(d_, v_, w, 0.05, a))
        k1 = f(d, v); k2 = f(d + h / 2 * k1[0], v + h / 2 * k1[1])
        k3 = f(d + h / 2 * k2[0], v + h / 2 * k2[1]); k4 = f(d + h * k3[0], v + h * k3[1])
        d += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    assert d == pytest.approx(-a / w ** 2, rel=1e-4)
    assert math.tan(surface_tilt(d, w, G)) == pytest.approx(a / G, rel=1e-4)


def test_empty_tank_has_no_slosh():
    sp = slosh_params(0.0, 0.25, 0.25, G, 0.05)
    assert not sp.active and sp.x.mass_kg == 0.0


def test_clamp_bounce():
    assert clamp_bounce(0.2, 1.0, 0.125) == (0.125, -0.3)
    assert clamp_bounce(-0.2, -1.0, 0.125) == (-0.125, 0.3)
    assert clamp_bounce(0.2, -1.0, 0.125) == (0.125, -1.0)   # already moving back in
    assert clamp_bounce(0.05, 1.0, 0.125) == (0.05, 1.0)
    assert clamp_bounce(float("nan"), 1.0, 0.125) == (0.0, 0.0)


def loaded_airborne(liquid=8.0, spray=0.0):
    sc = scenario_from_mapping({"payload": {"liquid_kg": liquid, "spray_rate_kg_s": spray}})
    v = Vehicle(AF, sc)
    v._x[2] = -10.0
    v._on_ground = False
    w = AF.hover_speed_rad_s(v.total_mass)
    v._x[W1:W1 + 4] = [w] * 4
    v.set_armed(True)
    v.set_throttle([AF.hover_throttle(v.total_mass)] * 4)
    return v


def test_loaded_hover_at_loaded_throttle_stays_within_mm():
    v = loaded_airborne()
    assert v.total_mass == pytest.approx(34.8)
    v.advance(2.0)
    s = v.state
    assert abs(s.pos_ned[2] + 10.0) < 1e-3 and abs(s.pos_ned[0]) < 1e-9
    assert s.slosh == (0.0, 0.0, 0.0, 0.0)


def test_inertia_includes_liquid_as_point_mass_at_tank():
    m = QuadrotorModel(AF, (0.0, 0.0, 0.15), (0.25, 0.25), 0.05, 8.0)
    assert m.J[0] == pytest.approx(2.280 + 8.0 * 0.15 ** 2)
    assert m.J[4] == pytest.approx(2.280 + 8.0 * 0.15 ** 2)
    assert m.J[8] == pytest.approx(3.857)
    assert m.mass == pytest.approx(34.8)


def _momentum_x(v):
    """World-x momentum of airframe + liquid: M v_O + R (w x S + U), S = m_L r_t + (m1x dx, m1y dy, 0)."""
    x, m = v._x, v.model
    m1x, m1y = m.slosh.x.mass_kg, m.slosh.y.mass_kg
    rx, ry, rz = m.tank_offset
    S = (m.liquid_kg * rx + m1x * x[DX], m.liquid_kg * ry + m1y * x[DY], m.liquid_kg * rz)
    p, q, r = x[P], x[P + 1], x[P + 2]
    b = (q * S[2] - r * S[1] + m1x * x[DVX], r * S[0] - p * S[2] + m1y * x[DVY], p * S[1] - q * S[0])
    w, qx, qy, qz = x[6:10]
    row = (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy))
    return v.total_mass * x[VX] + sum(a * c for a, c in zip(row, b)), row[2] * -sum(v.thrusts_n)


def test_slosh_reaction_conserves_horizontal_momentum():
    """Liquid released off-centre in hover: the sloshing mass pushes the airframe back, and the
    system's world-x momentum changes only by the impulse of the (slightly tilting) thrust."""
    v = loaded_airborne()
    v._x[DX] = 0.05
    p0, f0 = _momentum_x(v)
    impulse = 0.0
    for _ in range(100):
        v.advance(0.001)
        p1, f1 = _momentum_x(v)
        impulse += 0.5 * (f0 + f1) * 0.001
        f0 = f1
    m1 = v.model.slosh.x.mass_kg
    s = v.state
    assert abs(s.slosh[2]) > 0.2                       # the liquid is moving
    assert v.total_mass * s.vel_ned[0] == pytest.approx(-m1 * s.slosh[2], rel=0.05)   # pushed back
    assert p1 - p0 == pytest.approx(impulse, abs=1e-4 * m1 * abs(s.slosh[2]))


def test_displaced_liquid_at_release_solves_the_coupled_pitch_plane():
    """Hover, level, at rest, liquid displaced forward by delta in a tank r_z below O. Unknowns
    f_x, f_z (specific force at O), pitch alpha and delta''; S = (m1 delta, 0, m_L r_z):
        M f_x + m_L r_z a + m1 d''                             = 0        (x momentum)
        M f_z - m1 delta a                                     = -T       (z momentum)
        m_L r_z f_x - m1 delta f_z + (J_O + m1 delta^2) a + m1 r_z d'' = 0  (pitch about O)
        f_x + r_z a + d''                                       = -w^2 delta  (slosh mass)
    J_O = 2.280 + m_L r_z^2. The displaced weight pitches the nose up (pivot below O)."""
    m = QuadrotorModel(AF, (0.0, 0.0, 0.15), (0.25, 0.25), 0.05, 8.0)
    x = initial_state((0.0, 0.0, -10.0))
    wh = AF.hover_speed_rad_s(34.8)
    x[W1:W1 + 4] = [wh] * 4
    delta = 0.05
    x[DX] = delta
    d = m.derivative(x, [wh] * 4)
    m1, w, rz, mL, M = m.slosh.x.mass_kg, m.slosh.x.omega_rad_s, 0.15, 8.0, 34.8
    T = 34.8 * G
    jo = 2.280 + mL * rz * rz
    A = np.array([[M, 0.0, mL * rz, m1],
                  [0.0, M, -m1 * delta, 0.0],
                  [mL * rz, -m1 * delta, jo + m1 * delta ** 2, m1 * rz],
                  [1.0, 0.0, rz, 1.0]])
    fx, fz, alpha, dd = np.linalg.solve(A, [0.0, -T, 0.0, -w * w * delta])
    assert d[DVX] == pytest.approx(dd, rel=1e-9)
    assert d[P + 1] == pytest.approx(alpha, rel=1e-9)
    assert d[VX] == pytest.approx(fx, rel=1e-9)
    assert d[VX + 2] == pytest.approx(fz + G, rel=1e-9, abs=1e-12)
    assert alpha > 0.0       # forward liquid below O pitches the nose UP
    assert fx > 0.0          # the spring pulls the liquid back, the tank (and O) forward


def test_roll_acceleration_sloshes_liquid_to_the_right_in_a_tank_below_cg():
    v = loaded_airborne()
    s = AF.hover_throttle(v.total_mass)
    v.set_throttle([s - 0.02, s + 0.02, s + 0.02, s - 0.02])   # +roll torque
    v.advance(0.05)
    assert v.state.rates_frd[0] > 0.0
    assert v.state.slosh[1] > 0.0          # tank swings left under the CG, liquid lags (+y)


def test_violent_manoeuvre_keeps_slosh_bounded_and_finite():
    v = loaded_airborne()
    for k in range(400):
        a = 1.0 if (k // 25) % 2 else 0.0
        v.set_throttle([a, 1 - a, 1 - a, a])
        v.advance(0.005)
        sl = v.state.slosh
        assert abs(sl[0]) <= 0.125 and abs(sl[1]) <= 0.125
        assert all(math.isfinite(c) for c in v.state.pos_ned + v.state.quat + sl)


def test_spray_drains_mass_to_zero():
    v = loaded_airborne(liquid=8.0, spray=0.5)
    v.advance(4.0)
    assert v.liquid_mass == pytest.approx(6.0, abs=0.5 * 0.011)   # recomputed at 100 Hz
    assert v.total_mass == pytest.approx(26.8 + v.liquid_mass)
    w4 = v.model.slosh.x.omega_rad_s
    assert w4 < slosh_params(8.0, 0.25, 0.25, G, 0.05).x.omega_rad_s   # shallower: slower mode
    v.advance(14.0)
    assert v.liquid_mass == 0.0
    assert v.total_mass == pytest.approx(26.8)
    assert not v.model.slosh.active


# ------------------------------------------------------------------ pure functions, by hand
from sitl_plant.slosh import MIN_LIQUID_KG, mode  # noqa: E402


def test_fill_height_uses_density_and_both_lengths():
    assert fill_height(6.0, 0.2, 0.3) == pytest.approx(0.1)             # 6 / (1000 * 0.06)
    assert fill_height(6.0, 0.2, 0.3, density_kg_m3=500.0) == pytest.approx(0.2)


def test_mode_per_axis_uses_its_own_length_by_hand():
    # l_x = 0.2, l_y = 0.4, h = 0.1, g = 9.8: x: pi h / l = pi/2, y: pi/4
    sp = slosh_params(8.0, 0.2, 0.4, G, 0.07)
    assert sp.fill_height_m == pytest.approx(0.1) and sp.liquid_kg == 8.0 and sp.damping_ratio == 0.07
    tx, ty = math.tanh(math.pi / 2), math.tanh(math.pi / 4)
    assert sp.x.omega_rad_s == pytest.approx(math.sqrt(math.pi * G / 0.2 * tx), rel=1e-12)
    assert sp.y.omega_rad_s == pytest.approx(math.sqrt(math.pi * G / 0.4 * ty), rel=1e-12)
    assert sp.x.mass_kg == pytest.approx(8.0 * 8 * 0.2 / (math.pi ** 3 * 0.1) * tx, rel=1e-12)
    assert sp.y.mass_kg == pytest.approx(8.0 * 8 * 0.4 / (math.pi ** 3 * 0.1) * ty, rel=1e-12)
    assert (sp.x.limit_m, sp.y.limit_m) == (0.1, 0.2)
    # the numbers: omega_x = sqrt(153.94 * 0.9172) = 11.88 rad/s, m1_x / m_L = 1.6 / 3.1006 * 0.9172 = 0.473, m1_x = 3.79 kg
    assert sp.x.omega_rad_s == pytest.approx(11.882, abs=1e-3)
    assert sp.x.mass_kg == pytest.approx(3.786, abs=1e-3)


def test_mode_g_scales_omega_squared():
    a, b = mode(8.0, 0.25, 0.1, 9.8), mode(8.0, 0.25, 0.1, 2 * 9.8)
    assert b.omega_rad_s ** 2 == pytest.approx(2 * a.omega_rad_s ** 2, rel=1e-12)
    assert b.mass_kg == a.mass_kg


def test_mode_empty_below_min_liquid_or_zero_height():
    assert mode(0.0, 0.3, 0.1, G) == mode(MIN_LIQUID_KG / 2, 0.3, 0.1, G)
    assert mode(0.0, 0.3, 0.1, G).omega_rad_s == 0.0 and mode(0.0, 0.3, 0.1, G).limit_m == 0.15
    empty = mode(5.0, 0.3, 0.0, G)
    assert (empty.omega_rad_s, empty.mass_kg, empty.limit_m) == (0.0, 0.0, 0.15)
    assert mode(5.0, 0.3, -0.1, G).mass_kg == 0.0
    at_min = mode(MIN_LIQUID_KG, 0.3, 0.1, G)           # exactly the threshold: a (tiny) load
    assert at_min.omega_rad_s > 0.0 and at_min.mass_kg > 0.0


def test_active_threshold_and_negative_liquid():
    assert slosh_params(MIN_LIQUID_KG, 0.25, 0.25, G, 0.05).active
    assert not slosh_params(MIN_LIQUID_KG * 0.999, 0.25, 0.25, G, 0.05).active
    neg = slosh_params(-2.0, 0.25, 0.25, G, 0.05)
    assert neg.liquid_kg == 0.0 and neg.fill_height_m == 0.0 and not neg.active
    assert neg.x.mass_kg == 0.0 and neg.x.limit_m == 0.125


def test_slosh_accel_by_hand():
    # -2 * 0.1 * 5 * 2 - 25 * 0.03 - 1.5 = -2 - 0.75 - 1.5
    assert slosh_accel(0.03, 2.0, 5.0, 0.1, 1.5) == pytest.approx(-4.25)
    assert slosh_accel(-0.02, -1.0, 4.0, 0.2, -0.5) == pytest.approx(1.6 + 0.32 + 0.5)


def test_static_displacement_pendulum_and_tilt_by_hand():
    assert static_displacement(2.0, 4.0) == pytest.approx(-0.125)
    assert static_displacement(-2.0, 4.0) == pytest.approx(0.125)
    assert pendulum_length(7.0, 9.8) == pytest.approx(0.2)
    # tilt = atan(|delta| / L_p), L_p = 0.2 m
    assert surface_tilt(0.2, 7.0, 9.8) == pytest.approx(math.pi / 4)
    assert surface_tilt(-0.2, 7.0, 9.8) == pytest.approx(math.pi / 4)
    assert surface_tilt(0.1, 7.0, 9.8) == pytest.approx(math.atan(0.5))


def test_clamp_bounce_each_wall_and_non_finite():
    assert clamp_bounce(0.125, 1.0, 0.125) == (0.125, 1.0)            # exactly at the wall: kept
    assert clamp_bounce(-0.125, -1.0, 0.125) == (-0.125, -1.0)
    assert clamp_bounce(0.2, 0.0, 0.125) == (0.125, 0.0)
    assert clamp_bounce(-0.2, 0.0, 0.125) == (-0.125, 0.0)
    assert clamp_bounce(-0.2, 2.0, 0.125) == (-0.125, 2.0)            # already moving back in
    assert clamp_bounce(0.2, 2.0, 0.125) == (0.125, pytest.approx(-0.6))
    assert clamp_bounce(0.0, float("inf"), 0.125) == (0.0, 0.0)
    assert clamp_bounce(float("-inf"), 0.0, 0.125) == (0.0, 0.0)


def test_wall_bounce_magnitudes_and_the_density_reaching_the_modes():
    assert clamp_bounce(-0.2, -2.0, 0.125) == (-0.125, pytest.approx(0.6))     # 0.3 of the speed, reversed
    assert clamp_bounce(0.2, 4.0, 0.125) == (0.125, pytest.approx(-1.2))
    assert clamp_bounce(-0.2, 0.5, 0.125) == (-0.125, 0.5)                      # slow, already moving in
    light = slosh_params(6.0, 0.2, 0.3, G, 0.05, density_kg_m3=500.0)
    assert light.fill_height_m == pytest.approx(0.2)                             # 6 / (500 * 0.06)
    assert light.x == mode(6.0, 0.2, 0.2, G)
