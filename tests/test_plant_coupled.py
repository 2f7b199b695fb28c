"""Airframe + liquid as one system: Newton-Euler about the system, slosh driven with its own reaction.

Bodies: the airframe (m_a, J_a = diag Table 1) at the reference point O (where the IMU and GPS sit),
the rigid liquid m0 = m_L - m1x - m1y at the tank centre r_t, and the two slosh masses m1x at
r_t + dx e_x and m1y at r_t + dy e_y, each on a spring omega_s^2 along its body axis.
Expected values come from hand formulas or from a direct numpy transcription of Newton's laws
for those bodies (reference_derivative), never from the plant's own elimination.
"""
import dataclasses
import math

import numpy as np
import pytest

from paper_model import paper_airframe
from sitl_plant.dynamics import (DVX, DVY, DX, DY, P, Q, QW, R, VX, W1, QuadrotorModel,
                                 initial_state, quat_from_euler)
from sitl_plant.slosh import pendulum_length

AF = paper_airframe()      # the paper's equations (tests/paper_model.py)
G = 9.8
MA = 26.8
JA = np.diag([2.280, 2.280, 3.857])
CT = 120.0 / 360.07 ** 2
L = 0.74 / math.sqrt(2.0)
CM, JM = 4.162e-5, 0.0212


def rot(x):
    w, a, b, c = x[QW:QW + 4]
    return np.array([[1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)],
                     [2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)],
                     [2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)]])


def bodies(m, x):
    """(mass, body position s, body relative velocity u, slosh axis or None) of the point masses."""
    r = np.array(m.tank_offset)
    m1x, m1y = m.slosh.x.mass_kg, m.slosh.y.mass_kg
    ex, ey = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    return [(m.liquid_kg - m1x - m1y, r, np.zeros(3), None),
            (m1x, r + x[DX] * ex, x[DVX] * ex, 0),
            (m1y, r + x[DY] * ey, x[DVY] * ey, 1)]


def reference_derivative(m, x, wss):
    """Solve Newton's laws of every body for (f at O, alpha, ddx, ddy) with numpy (8 x 8)."""
    w = np.array(x[P:P + 3])
    om = x[W1:W1 + 4]
    F = [CT * v * v for v in om]
    tau = np.array([L * (F[1] + F[2] - F[0] - F[3]), L * (F[0] + F[2] - F[1] - F[3]),
                    CM * (om[0] ** 2 + om[1] ** 2 - om[2] ** 2 - om[3] ** 2)])
    h_rotor = np.array([0, 0, JM * (-om[0] - om[1] + om[2] + om[3])])
    dom = [(wss[i] - om[i]) / 0.02 for i in range(4)]
    tau = tau - np.cross(w, h_rotor) - np.array([0, 0, JM * (-dom[0] - dom[1] + dom[2] + dom[3])])
    thrust = np.array([0, 0, -sum(F)])
    bs = bodies(m, x)
    modes = (m.slosh.x, m.slosh.y)
    zeta = m.slosh.damping_ratio
    ax = np.eye(3)

    def residual(z):
        f, al, dd = z[0:3], z[3:6], z[6:8]
        lin = MA * f - thrust
        ang = JA @ al + np.cross(w, JA @ w) - tau
        sl = np.zeros(2)
        for mi, s, u, k in bs:
            a = f + np.cross(al, s) + np.cross(w, np.cross(w, s)) + 2 * np.cross(w, u)
            if k is not None:
                a = a + dd[k] * ax[k]
                mo = modes[k]
                d, v = (x[DX], x[DVX]) if k == 0 else (x[DY], x[DVY])
                sl[k] = a[k] + mo.omega_rad_s ** 2 * d + 2 * zeta * mo.omega_rad_s * v
            lin = lin + mi * a
            ang = ang + mi * np.cross(s, a)
        return np.concatenate([lin, ang, sl])

    r0 = residual(np.zeros(8))
    A = np.column_stack([residual(np.eye(8)[i]) - r0 for i in range(8)])
    return np.linalg.solve(A, -r0)


def centre_of_mass(m, x):
    """World position and velocity of the system's CoM, from the bodies' positions."""
    Rm = rot(x)
    w = np.array(x[P:P + 3])
    po, vo = np.array(x[0:3]), np.array(x[3:6])
    pos, vel = MA * po, MA * vo
    for mi, s, u, _ in bodies(m, x):
        pos = pos + mi * (po + Rm @ s)
        vel = vel + mi * (vo + Rm @ (np.cross(w, s) + u))
    M = MA + m.liquid_kg
    return pos / M, vel / M


def internal_energy(m, x):
    """Kinetic energy relative to the CoM (airframe incl. J_a, all point masses) + spring energy."""
    Rm = rot(x)
    w = np.array(x[P:P + 3])
    _, vc = centre_of_mass(m, x)
    vo = Rm.T @ (np.array(x[3:6]) - vc)
    e = 0.5 * MA * vo @ vo + 0.5 * w @ JA @ w
    for mi, s, u, _ in bodies(m, x):
        v = vo + np.cross(w, s) + u
        e += 0.5 * mi * v @ v
    sx, sy = m.slosh.x, m.slosh.y
    return e + 0.5 * sx.mass_kg * sx.omega_rad_s ** 2 * x[DX] ** 2 + \
        0.5 * sy.mass_kg * sy.omega_rad_s ** 2 * x[DY] ** 2


def state(pos=(0, 0, -50), euler=(0, 0, 0), rates=(0, 0, 0), motors=(0, 0, 0, 0), slosh=(0, 0, 0, 0)):
    x = initial_state(pos)
    x[QW:QW + 4] = quat_from_euler(*euler)
    x[P:P + 3] = rates
    x[W1:W1 + 4] = motors
    x[DX], x[DY], x[DVX], x[DVY] = slosh
    return x


@pytest.mark.parametrize("tank, size, liquid", [
    ((0.0, 0.0, 0.15), (0.25, 0.25), 8.0),
    ((0.04, -0.03, 0.12), (0.30, 0.20), 6.5),      # off-centre, m1x != m1y
    ((-0.02, 0.05, 0.2), (0.25, 0.25), 2.0),       # shallow: m0 = m_L - m1x - m1y < 0
])
def test_derivative_matches_newton_for_every_body(tank, size, liquid):
    m = QuadrotorModel(AF, tank, size, 0.05, liquid)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = state(euler=tuple(rng.uniform(-0.5, 0.5, 3)), rates=tuple(rng.uniform(-2, 2, 3)),
                  motors=tuple(rng.uniform(200, 340, 4)),
                  slosh=(*rng.uniform(-0.06, 0.06, 2), *rng.uniform(-0.5, 0.5, 2)))
        wss = list(rng.uniform(150, 360, 4))
        d = m.derivative(x, wss)
        ref = reference_derivative(m, x, wss)
        assert m.last_specific_force == pytest.approx(tuple(ref[0:3]), rel=1e-9, abs=1e-9)
        assert (d[P], d[Q], d[R]) == pytest.approx(tuple(ref[3:6]), rel=1e-9, abs=1e-9)
        assert (d[DVX], d[DVY]) == pytest.approx(tuple(ref[6:8]), rel=1e-9, abs=1e-9)
        # the state's velocity is the reference point's: v' = R f + g e_z (Eq. 3 form)
        acc = rot(x) @ ref[0:3] + np.array([0, 0, G])
        assert d[VX:VX + 3] == pytest.approx(list(acc), rel=1e-9, abs=1e-9)
    if liquid == 2.0:
        assert m.slosh.x.mass_kg + m.slosh.y.mass_kg > liquid     # the case the docstring names


def test_system_centre_of_mass_does_not_accelerate_without_external_force():
    """Free fall (motors off): gravity is the only external force, so the CoM of airframe + liquid
    falls at exactly g while the vehicle spins (p = 2 rad/s) and the liquid sloshes. Before, the
    model moved the airframe point at g, so the CoM 3.4 cm below it swung at p^2 m_L r_z/M."""
    m = QuadrotorModel(AF, (0.0, 0.0, 0.15), (0.25, 0.25), 0.05, 8.0)
    x = state(rates=(2.0, 0.0, 0.0))
    m.derivative(x, [0.0] * 4)
    assert m.last_specific_force[2] == pytest.approx(4.0 * 8.0 * 0.15 / 34.8, rel=1e-12)
    assert 4.0 * 8.0 * 0.15 / 34.8 == pytest.approx(0.138, abs=5e-4)     # the old CoM error
    x = state(euler=(0.2, -0.1, 0.5), rates=(2.0, -0.7, 1.1), slosh=(0.03, -0.02, 0.2, -0.1))
    c0, v0 = centre_of_mass(m, x)
    t = 0.0
    for _ in range(1000):
        x = m.rk4_step(x, 0.001, [0.0] * 4)
        t += 0.001
        c, _ = centre_of_mass(m, x)
        expect = c0 + v0 * t + np.array([0, 0, 0.5 * G * t * t])
        assert np.abs(c - expect).max() < 1e-6
    assert abs(x[DX]) > 1e-3 and abs(x[P] - 2.0) > 1e-2     # it did slosh and tumble


def test_roll_torque_step_is_torque_over_inertia_about_the_system_cg():
    """8 kg at r_z = 0.15 m below O, hover, motors 2, 3 at +5 rad/s and 1, 4 at -5 rad/s: tau = 5.880 N m.
    Rigid liquid: the body turns about the system CoM, J = 2.280 + (m_a m_L/M) r_z^2 = 2.4186 (not
    2.280 + m_L r_z^2 = 2.46 about O): 2.431 rad/s^2. Free slosh: the y slosh mass m1y does not
    follow at first, so only m_L - m1y counts."""
    wh = AF.hover_speed_rad_s(34.8)
    w = (wh - 5.0, wh + 5.0, wh + 5.0, wh - 5.0)
    tau = L * CT * ((wh + 5.0) ** 2 * 2 - (wh - 5.0) ** 2 * 2)
    assert tau == pytest.approx(5.880, abs=1e-3)
    rigid = QuadrotorModel(AF, (0.0, 0.0, 0.15), (0.25, 0.25), 0.05, 8.0)
    sp = rigid.slosh
    rigid.set_slosh(dataclasses.replace(sp, x=dataclasses.replace(sp.x, mass_kg=0.0),
                                        y=dataclasses.replace(sp.y, mass_kg=0.0)))
    d = rigid.derivative(state(motors=w), list(w))
    j_cg = 2.280 + 26.8 * 8.0 / 34.8 * 0.15 ** 2
    assert j_cg == pytest.approx(2.4186, abs=1e-4)
    assert d[P] == pytest.approx(tau / j_cg, rel=1e-9)
    assert d[P] == pytest.approx(2.431, abs=1e-3)
    assert d[Q] == pytest.approx(0.0, abs=1e-12) and d[R] == pytest.approx(0.0, abs=1e-12)
    slosh = QuadrotorModel(AF, (0.0, 0.0, 0.15), (0.25, 0.25), 0.05, 8.0)
    m_r = 8.0 - slosh.slosh.y.mass_kg
    d = slosh.derivative(state(motors=w), list(w))
    assert d[P] == pytest.approx(tau / (2.280 + 26.8 * m_r / (26.8 + m_r) * 0.15 ** 2), rel=1e-9)
    # the slosh mass stays put in inertial y while the tank swings under it: delta_y'' > 0
    assert d[DVY] > 0.0


def test_energy_is_conserved_with_damping_off():
    """No external force or torque (free fall, thrust cut by Eq. 14 alpha = 0, rotor drag torques
    balanced: w1^2 + w2^2 = w3^2 + w4^2, yet Omega_g = 47 rad/s so the gyroscopic term acts),
    damping 0: kinetic energy of all bodies about the CoM + spring energy stays constant."""
    m = QuadrotorModel(AF, (0.02, -0.01, 0.15), (0.25, 0.25), 0.0, 8.0)
    m.loe_alpha = [0.0] * 4
    w34 = math.sqrt((300.0 ** 2 + 100.0 ** 2) / 2.0)
    w = [300.0, 100.0, w34, w34]
    x = state(euler=(0.1, 0.2, -0.3), rates=(1.5, -0.8, 0.6), motors=w, slosh=(0.03, -0.025, 0.0, 0.1))
    e0 = internal_energy(m, x)
    period = 2 * math.pi / m.slosh.x.omega_rad_s
    lo = hi = e0
    for _ in range(round(5 * period / 0.001)):
        x = m.rk4_step(x, 0.001, w)
        e = internal_energy(m, x)
        lo, hi = min(lo, e), max(hi, e)
    assert (hi - lo) / e0 < 1e-3
    assert abs(x[DX]) < 0.125 and abs(x[DY]) < 0.125          # never touched the wall
    # the energy moved between the bodies: the slosh's own share changed a lot
    assert abs(x[DVX]) > 0.05 or abs(x[DX]) > 0.005


def _zero_crossing_omega(ts, ys):
    cross = []
    for i in range(1, len(ys)):
        if ys[i - 1] > 0.0 >= ys[i] or ys[i - 1] < 0.0 <= ys[i]:
            cross.append(ts[i - 1] + (ts[i] - ts[i - 1]) * ys[i - 1] / (ys[i - 1] - ys[i]))
    half = (cross[-1] - cross[0]) / (len(cross) - 1)
    return math.pi / half, len(cross)


def test_free_two_body_slosh_frequency():
    """Free fall, damping off, liquid released 1 cm forward. Linearised x-z plane equations
    (unknowns f_x, pitch alpha_y, delta''), with S_z = m_L r_z, J_O = 2.280 + m_L r_z^2:
        M f_x + m_L r_z a_y + m1 d'' = 0
        m_L r_z f_x + J_O a_y + m1 r_z d'' = 0
        f_x + r_z a_y + d'' = -w_s^2 d
    Eliminating f_x, a_y: w^2 = w_s^2 m1 / (m1 - b^T A^-1 b), A = [[M, m_L r_z], [m_L r_z, J_O]],
    b = (m1, m1 r_z). Pure translation (r_z = 0) would give w_s sqrt(M/(M - m1)) = 11.28 rad/s,
    a fixed tank w_s = 10.66 rad/s."""
    m = QuadrotorModel(AF, (0.0, 0.0, 0.15), (0.25, 0.25), 0.0, 8.0)
    m1, ws, rz, mL, M = m.slosh.x.mass_kg, m.slosh.x.omega_rad_s, 0.15, 8.0, 34.8
    jo = 2.280 + mL * rz * rz
    det = M * jo - (mL * rz) ** 2
    btab = m1 * m1 * (jo - 2.0 * mL * rz * rz + M * rz * rz) / det
    expect = ws * math.sqrt(m1 / (m1 - btab))
    assert ws * math.sqrt(M / (M - m1)) == pytest.approx(11.28, abs=0.01)
    x = state(slosh=(0.01, 0.0, 0.0, 0.0))
    ts, ys = [], []
    for k in range(3000):
        x = m.rk4_step(x, 0.001, [0.0] * 4)
        ts.append((k + 1) * 0.001)
        ys.append(x[DX])
    omega, n = _zero_crossing_omega(ts, ys)
    assert n >= 8
    assert omega == pytest.approx(expect, rel=5e-4)
    assert abs(omega - ws * math.sqrt(M / (M - m1))) > 0.05 and abs(omega - ws) > 0.5
    assert abs(x[DY]) < 1e-12


def test_static_tilt_tan_a_over_g_in_a_steady_spin():
    """Free fall (thrust would tilt a CoM that is off the thrust line), steady yaw spin r about
    the system CoM, tank on the body x axis at r_x (in O's plane, so no products of inertia),
    level: the slosh mass rests where its spring balances the
    centripetal specific force a = r^2 (r_x + d - c_x), c_x = S_x/M. By hand:
    d = r^2 r_x (m_a/M) / (w_s^2 - r^2 (1 - m1/M)); then tan(theta) = d/L_p = a/g."""
    rx, spin = 0.2, 1.5
    m = QuadrotorModel(AF, (rx, 0.0, 0.0), (0.25, 0.25), 0.05, 8.0)
    m1, ws, M = m.slosh.x.mass_kg, m.slosh.x.omega_rad_s, 34.8
    d = spin ** 2 * rx * (MA / M) / (ws ** 2 - spin ** 2 * (1.0 - m1 / M))
    x = state(rates=(0.0, 0.0, spin), slosh=(d, 0.0, 0.0, 0.0))
    out = m.derivative(x, [0.0] * 4)
    assert out[DVX] == pytest.approx(0.0, abs=1e-12)
    assert (out[P], out[Q], out[R]) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    cx = (8.0 * rx + m1 * d) / M
    a = spin ** 2 * (rx + d - cx)
    assert m.last_specific_force[0] == pytest.approx(spin ** 2 * cx, rel=1e-9)   # O circles the CoM
    assert d / pendulum_length(ws, G) == pytest.approx(a / G, rel=1e-9)
    assert d > 0.0
