"""Aerodynamics (airframe aerodynamics: true) against hand-derived numbers: the drag force at
5 m/s, the yaw-rate decay time constant from the rotor drag moment, wind as air-relative velocity
and drag in the liquid-coupled solve (docs/plant.md "Aerodynamics").

Shipped constants: c_H = kappa c_T / R = 1.21 * 9.25566e-4 / 0.381 = 2.93946e-3 N/((rad/s)(m/s)),
c_V (heave) = 0.0103053, C_D A = (0.25, 0.25, 0.40) m^2, rho = 1.225 kg/m^3, l = 0.523259 m, C_m = 4.162e-5, J_zz = 3.857."""
import math

import pytest
from paper_model import paper_airframe

from sitl_plant.dynamics import (
    DVX,
    PZ,
    VX,
    VY,
    VZ,
    W1,
    Q,
    QuadrotorModel,
    R,
    initial_state,
)

AF = paper_airframe(aerodynamics=True)            # the aerodynamics alone (the paper's motor lag)
W_HOVER = 266.34635323412385                       # empty hover speed, rad/s
C_H = 1.21 * (120.0 / 360.07 ** 2) / 0.381
C_V = 0.0103053


def hover_state(vel=(0.0, 0.0, 0.0), yaw=0.0, r=0.0, w=W_HOVER):
    x = initial_state((0.0, 0.0, -50.0), yaw)
    x[VX], x[VY], x[VZ] = vel
    x[R] = r
    for i in range(4):
        x[W1 + i] = w
    return x


def test_rotor_coefficients_are_derived_from_the_rotor():
    assert AF.rotor_drag_coeff == pytest.approx(C_H, rel=1e-12)
    assert C_H == pytest.approx(2.93946e-3, rel=1e-5)
    # heave: A = pi 0.381^2 = 0.456037 m^2, lambda0 = sqrt(c_T/(2 rho A))/R = 0.0755433,
    # c_V = 2 rho A R sigma a lambda0 / (16 lambda0 + sigma a) = 0.0103053 N/((rad/s)(m/s))
    area = math.pi * 0.381 ** 2
    lam = math.sqrt((120.0 / 360.07 ** 2) / (2.0 * 1.225 * area)) / 0.381
    assert (area, lam) == (pytest.approx(0.456037, rel=1e-5), pytest.approx(0.0755433, rel=1e-5))
    assert AF.rotor_heave_coeff == pytest.approx(C_V, rel=1e-5)
    assert C_V == pytest.approx(2.0 * 1.225 * area * 0.381 * 0.57 * lam / (16.0 * lam + 0.57), rel=1e-5)


def test_drag_force_at_5_m_s_by_hand():
    # level hover, flying north at 5 m/s, nose north: rotors -c_H (4 omega_h) 5 = -15.6583 N,
    # body -1/2 rho C_D A 5^2 = -0.5*1.225*0.25*25 = -3.8281 N; total -19.4864 N on 26.8 kg
    # = -0.72711 m/s^2, and the accelerometer reads it (specific force along body x)
    rotors = C_H * 4.0 * W_HOVER * 5.0
    body = 0.5 * 1.225 * 0.25 * 25.0
    assert (rotors, body) == (pytest.approx(15.6583, rel=1e-5), pytest.approx(3.828125, rel=1e-12))
    m = QuadrotorModel(AF)
    d = m.derivative(hover_state((5.0, 0.0, 0.0)), [W_HOVER] * 4)
    assert d[VX] == pytest.approx(-(rotors + body) / 26.8, rel=1e-12)
    assert d[VX] == pytest.approx(-0.727105, rel=1e-5)
    assert m.last_specific_force[0] == pytest.approx(d[VX], rel=1e-12)
    assert d[VY] == pytest.approx(0.0, abs=1e-12) and d[VZ] == pytest.approx(0.0, abs=1e-9)
    # heading east while flying north: the force is still against the motion (body y now)
    d = m.derivative(hover_state((5.0, 0.0, 0.0), yaw=math.pi / 2), [W_HOVER] * 4)
    assert (d[VX], d[VY]) == (pytest.approx(-(rotors + body) / 26.8, rel=1e-12), pytest.approx(0.0, abs=1e-12))
    # sinking at 1 m/s: the rotors' heave damping c_V (4 omega_h) 1 = 10.9791 N (below) and the body's
    # z drag 0.5*1.225*0.40*1 = 0.245 N, both up: -(10.9791 + 0.245)/26.8 = -0.418811 m/s^2
    d = m.derivative(hover_state((0.0, 0.0, 1.0)), [W_HOVER] * 4)
    assert d[VZ] == pytest.approx(-(AF.rotor_heave_coeff * 4.0 * W_HOVER + 0.245) / 26.8, rel=1e-9)
    assert d[VZ] == pytest.approx(-0.418811, rel=1e-5)
    # without aerodynamics nothing of this
    assert QuadrotorModel(paper_airframe()).derivative(hover_state((5.0, 0.0, 0.0)), [W_HOVER] * 4)[VX] == 0.0


def test_wind_is_air_moving_over_a_still_vehicle():
    # at rest in a 5 m/s wind blowing towards the south (air velocity (-5, 0, 0) NED): pushed south
    # as hard as flying north at 5 m/s through still air
    m = QuadrotorModel(AF)
    m.wind_ned = (-5.0, 0.0, 0.0)
    d = m.derivative(hover_state(), [W_HOVER] * 4)
    assert d[VX] == pytest.approx(-0.727105, rel=1e-5)
    m.wind_ned = (5.0, 0.0, 0.0)       # moving with the air: no drag
    assert m.derivative(hover_state((5.0, 0.0, 0.0)), [W_HOVER] * 4)[VX] == pytest.approx(0.0, abs=1e-12)


def test_yaw_rate_decays_with_the_rotor_drag_moment_time_constant():
    # rotor i at (x_i, y_i) moves at r (-y_i, x_i) through the air: H-force moment -c_H omega_i d^2 r
    # (d^2 = 2 l^2 = 0.5476 m^2), plus each rotor's profile torque at omega_i -+ r: -2 C_m omega_i r.
    # D = 4 omega_h (2 C_m + c_H d^2) = 1065.385 (8.324e-5 + 1.60965e-3) = 1.80358 N m s,
    # tau = J_zz / D = 3.857 / 1.80358 = 2.13853 s. RK4 over 2 tau from r = 1 rad/s: r = e^-t/tau,
    # to the first-order error of holding the loads over each step of h: h t / (2 tau^2) = 1.1e-4 at 1 s.
    d2 = 0.74 ** 2
    damping = 4.0 * W_HOVER * (2.0 * 4.162e-5 + C_H * d2)
    tau = 3.857 / damping
    assert (damping, tau) == (pytest.approx(1.80358, rel=1e-5), pytest.approx(2.13853, rel=1e-5))
    m = QuadrotorModel(AF)
    x = hover_state(r=1.0)
    h, n = 0.001, round(2.0 * tau / 0.001)
    for k in range(1, n + 1):
        x = m.rk4_step(x, h, [W_HOVER] * 4)
        if k in (1000, n):
            assert x[R] == pytest.approx(math.exp(-k * h / tau), rel=1.2 * h * k * h / (2.0 * tau ** 2))
    # thrust = weight, so it hovers: only the yaw moved
    assert x[PZ] == pytest.approx(-50.0, abs=1e-6)
    # the paper's plant keeps spinning
    y = hover_state(r=1.0)
    for _ in range(100):
        y = QuadrotorModel(paper_airframe()).rk4_step(y, h, [W_HOVER] * 4)
    assert y[R] == pytest.approx(1.0, abs=1e-12)


def test_yaw_let_go_spin_is_bounded():
    # 9.65 N m unbalanced (issue 19: alpha = 0.1, 0 kg) settles at r = 9.65 / D = 5.35 rad/s
    # (306 deg/s, inside a +-2000 deg/s gyro) with D at hover speeds
    assert 9.65 / (4.0 * W_HOVER * (2.0 * 4.162e-5 + C_H * 0.74 ** 2)) == pytest.approx(5.3505, rel=1e-4)


def test_drag_acts_on_the_whole_system_with_liquid_aboard():
    # 8 kg of liquid, at rest in the tank 0.15 m below O, flying north at 5 m/s level. Linear momentum
    # (docs/plant.md): M a_O + alpha x S + m1x ddx e_x = external force, S = m_L r_t = (0, 0, 1.2) kg m.
    # The difference between moving and still is the aerodynamic force alone, -19.4864 N; applied at O,
    # above the system's CoM, it also pitches the vehicle (alpha_y S_z enters the balance).
    m = QuadrotorModel(AF, (0.0, 0.0, 0.15), (0.25, 0.25), 0.05, 8.0)
    still = m.derivative(hover_state(), [W_HOVER] * 4)
    moving = m.derivative(hover_state((5.0, 0.0, 0.0)), [W_HOVER] * 4)
    diff = [a - b for a, b in zip(moving, still)]
    m1x = m.slosh.x.mass_kg
    momentum_rate = 34.8 * diff[VX] + diff[Q] * 8.0 * 0.15 + m1x * diff[DVX]
    assert momentum_rate == pytest.approx(-(C_H * 4.0 * W_HOVER * 5.0 + 3.828125), rel=1e-9)
    assert diff[Q] > 0.0        # drag above the CoM, against +x: nose up (positive pitch acceleration)
