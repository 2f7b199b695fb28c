"""Rigid-body and motor physics against Eq. 1-3 and hand-computed numbers."""
import math

import pytest

from sitl_plant.airframe import load_airframe, with_changes
from sitl_plant.dynamics import (P, Q, R, QuadrotorModel, W1, euler_from_quat,
                                 initial_state, quat_from_euler)
from sitl_plant.motors import lag_exact, throttle_for_thrust
from sitl_plant.scenario import load_scenario
from sitl_plant.vehicle import Vehicle

AF = load_airframe()
CT = 120.0 / 360.07 ** 2          # c_T by hand
L = 0.74 / math.sqrt(2.0)         # moment arm by hand


def model(liquid=0.0):
    return QuadrotorModel(AF, (0.0, 0.0, 0.15), (0.25, 0.25), 0.05, liquid)


def deriv_at(w, rates=(0.0, 0.0, 0.0), liquid=0.0, euler=(0.0, 0.0, 0.0)):
    m = model(liquid)
    x = initial_state((0.0, 0.0, -10.0))
    x[6:10] = quat_from_euler(*euler)
    x[P], x[Q], x[R] = rates
    x[W1:W1 + 4] = w
    return m.derivative(x, w), m


def test_roll_acceleration_equals_torque_over_inertia():
    d, _ = deriv_at([250.0, 260.0, 260.0, 250.0])          # motors 2, 3 faster -> +roll
    tau = L * CT * 2.0 * (260.0 ** 2 - 250.0 ** 2)          # l(F2+F3-F1-F4)
    assert d[P] == pytest.approx(tau / 2.280, rel=1e-12)
    assert d[P] > 0.0
    assert d[Q] == pytest.approx(0.0, abs=1e-12) and d[R] == pytest.approx(0.0, abs=1e-12)


def test_pitch_acceleration_equals_torque_over_inertia():
    d, _ = deriv_at([260.0, 250.0, 260.0, 250.0])          # front motors 1, 3 faster -> nose up
    tau = L * CT * 2.0 * (260.0 ** 2 - 250.0 ** 2)          # l(F1+F3-F2-F4)
    assert d[Q] == pytest.approx(tau / 2.280, rel=1e-12)
    assert d[Q] > 0.0
    assert d[P] == pytest.approx(0.0, abs=1e-12)


def test_yaw_from_rotor_drag_sign_and_magnitude():
    # CCW rotors 1, 2 faster: their drag turns the body CW seen from above = +yaw in FRD
    d, _ = deriv_at([270.0, 270.0, 250.0, 250.0])
    tau = 4.162e-5 * 2.0 * (270.0 ** 2 - 250.0 ** 2)
    assert d[R] == pytest.approx(tau / 3.857, rel=1e-12)
    assert d[R] > 0.0
    # same as Eq. 1 u4 = k(F1+F2-F3-F4) with k = C_m/c_T
    k = AF.yaw_moment_per_thrust_m
    assert tau == pytest.approx(k * CT * 2.0 * (270.0 ** 2 - 250.0 ** 2), rel=1e-12)


def test_gyroscopic_and_coriolis_terms_match_eq2():
    w = [250.0, 255.0, 270.0, 262.0]
    p, q, r = 0.3, -0.2, 0.5
    d, _ = deriv_at(w, (p, q, r))
    F = [CT * x * x for x in w]
    omega_g = -w[0] - w[1] + w[2] + w[3]
    Jxx, Jyy, Jzz, Jrp = 2.280, 2.280, 3.857, 0.0212
    u2, u3 = F[1] + F[2] - F[0] - F[3], F[0] + F[2] - F[1] - F[3]
    u4 = 4.162e-5 * (w[0] ** 2 + w[1] ** 2 - w[2] ** 2 - w[3] ** 2)
    # Eq. 2 at zero Euler angles (phi' = p, theta' = q, psi' = r), rotor terms as printed.
    # The inertia-coupling terms are Newton-Euler's (J w' = -w x Jw: Jxx p' = (Jyy - Jzz) q r ...);
    # the paper prints them with the opposite sign (Jzz - Jyy), a typo: see docs/plant.md.
    phi_dd = q * r * (Jyy - Jzz) / Jxx - q * omega_g * Jrp / Jxx + L / Jxx * u2
    theta_dd = p * r * (Jzz - Jxx) / Jyy + p * omega_g * Jrp / Jyy + L / Jyy * u3
    psi_dd = p * q * (Jxx - Jyy) / Jzz + u4 / Jzz
    assert d[P] == pytest.approx(phi_dd, rel=1e-12)
    assert d[Q] == pytest.approx(theta_dd, rel=1e-12)
    assert d[R] == pytest.approx(psi_dd, rel=1e-12)
    # the rotor term alone has the sign of Eq. 2
    d0, _ = deriv_at([260.0] * 4, (0.0, q, 0.0))
    d1, _ = deriv_at([250.0, 250.0, 270.0, 270.0], (0.0, q, 0.0))
    assert d1[P] - d0[P] == pytest.approx(-q * 40.0 * Jrp / Jxx, rel=1e-9)


def test_translation_eq3_tilted_thrust():
    roll, pitch, yaw = 0.1, -0.2, 0.7
    w = [280.0] * 4
    d, m = deriv_at(w, euler=(roll, pitch, yaw))
    u1 = 4 * CT * 280.0 ** 2
    mass = 26.8
    ph, th, ps = roll, pitch, yaw
    xdd = u1 * (-math.sin(th) * math.cos(ph) * math.cos(ps) - math.sin(ph) * math.sin(ps)) / mass
    ydd = u1 * (math.sin(ph) * math.cos(ps) - math.sin(th) * math.cos(ph) * math.sin(ps)) / mass
    zdd = -u1 * math.cos(th) * math.cos(ph) / mass + 9.8
    assert d[3] == pytest.approx(xdd, rel=1e-9)
    assert d[4] == pytest.approx(ydd, rel=1e-9)
    assert d[5] == pytest.approx(zdd, rel=1e-9)


def test_motor_step_response_63_percent_at_time_constant():
    v = Vehicle(AF, load_scenario("hover"))
    v.set_armed(True)
    v.advance(0.5)                                   # idle: omega_b after 25 T_m
    assert v.state.omega_motor[0] == pytest.approx(68.74, rel=1e-9)
    v.set_throttle([0.5] * 4)
    v.advance(0.02)                                  # one T_m
    w_ss = 291.33 * 0.5 + 68.74
    expected = 68.74 + (1 - math.exp(-1)) * (w_ss - 68.74)
    assert v.state.omega_motor[0] == pytest.approx(expected, rel=1e-7)   # RK4 at h = T_m/20
    assert v.state.omega_motor[0] == pytest.approx(lag_exact(68.74, w_ss, 0.02, 0.02), rel=1e-7)
    assert (v.state.omega_motor[0] - 68.74) / (w_ss - 68.74) == pytest.approx(0.632, abs=1e-3)


def test_throttle_nan_and_range_clipped():
    v = Vehicle(AF, load_scenario("hover"))
    v.set_armed(True)
    v.set_throttle([float("nan"), -3.0, 7.0, 0.25])
    assert v.throttle == (0.0, 0.0, 1.0, 0.25)
    v.advance(1.0)
    w = v.state.omega_motor
    assert w[0] == pytest.approx(68.74) and w[2] == pytest.approx(360.07)
    assert all(math.isfinite(a) for a in v.state.pos_ned)


def test_throttle_for_thrust_inverts_curve():
    s = throttle_for_thrust(65.66, CT, 291.33, 68.74)
    assert s == pytest.approx(AF.hover_throttle(26.8), rel=1e-4)


def test_differential_throttle_through_facade_gives_expected_rate():
    """Roll rate after 0.1 s of a known speed differential, motors already at speed."""
    v = Vehicle(AF, load_scenario("hover"))
    v._x[2] = -20.0
    v._on_ground = False
    v.set_armed(True)
    s_lo, s_hi = 0.6, 0.62
    w_lo, w_hi = 291.33 * s_lo + 68.74, 291.33 * s_hi + 68.74
    v._x[W1:W1 + 4] = [w_lo, w_hi, w_hi, w_lo]
    v.set_throttle([s_lo, s_hi, s_hi, s_lo])
    v.advance(0.1)
    alpha = L * CT * 2.0 * (w_hi ** 2 - w_lo ** 2) / 2.280
    assert v.state.rates_frd[0] == pytest.approx(alpha * 0.1, rel=1e-6)
    roll = euler_from_quat(*v.state.quat)[0]
    assert roll == pytest.approx(0.5 * alpha * 0.01, rel=1e-4)


def _world_angular_momentum(x, m):
    from sitl_plant.dynamics import QW
    w, qx, qy, qz = x[QW:QW + 4]
    J = m.J
    p, q, r = x[P], x[Q], x[R]
    h = (J[0] * p + J[1] * q + J[2] * r, J[3] * p + J[4] * q + J[5] * r,
         J[6] * p + J[7] * q + J[8] * r)
    Rm = ((1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)),
          (2 * (qx * qy + w * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - w * qx)),
          (2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)))
    return [sum(Rm[i][j] * h[j] for j in range(3)) for i in range(3)]


def test_torque_free_tumble_conserves_world_angular_momentum():
    """Motors equal (no net torque, Omega_g = 0): world-frame J w is constant; catches w x Jw sign."""
    m = model(0.0)
    x = initial_state((0.0, 0.0, -100.0))
    x[P], x[Q], x[R] = 1.0, -0.5, 2.0
    w = [0.0] * 4
    h0 = _world_angular_momentum(x, m)
    for _ in range(1000):
        x = m.rk4_step(x, 0.001, w)
    h1 = _world_angular_momentum(x, m)
    for a, b in zip(h0, h1):
        assert a == pytest.approx(b, abs=1e-9)
    assert abs(x[P] - 1.0) > 1e-3        # the rates did change (precession), so the test is not trivial


# ---------------------------------------------------------------- rotor spin-up reaction torque
TM, JM, JZZ, CM = 0.02, 0.0212, 3.857, 4.162e-5


def _lag(w0, wss, t):
    """Exact first-order motor lag omega(t)."""
    return wss + (w0 - wss) * math.exp(-t / TM)


def _int_sq(w0, wss, t):
    """Integral over [0, t] of omega(t)^2 for the exact lag (hand integration)."""
    d = w0 - wss
    return (wss * wss * t + 2.0 * wss * d * TM * (1.0 - math.exp(-t / TM))
            + d * d * 0.5 * TM * (1.0 - math.exp(-2.0 * t / TM)))


def _yaw_step(af, w0, dw, t_end):
    """Airborne, no liquid, motors at w0; step CCW 1, 2 to w0 + dw and CW 3, 4 to w0 - dw."""
    m = QuadrotorModel(af, (0.0, 0.0, 0.15), (0.25, 0.25), 0.05, 0.0)
    x = initial_state((0.0, 0.0, -50.0))
    x[W1:W1 + 4] = [w0] * 4
    wss = [w0 + dw, w0 + dw, w0 - dw, w0 - dw]
    d0 = m.derivative(x, wss)
    for _ in range(round(t_end / 0.001)):
        x = m.rk4_step(x, 0.001, wss)
    return d0, x


def test_yaw_step_momentum_exchange_alone_is_jm_delta_omega_g_over_jzz():
    """Drag torque isolated (C_m = 0): the body's yaw rate is -J_m dOmega_g / J_zz (angular momentum
    about z is conserved: J_zz r + J_m Omega_g = const). Full yaw command: dOmega_g = -183 rad/s."""
    af = with_changes(AF, drag_torque_coeff=0.0)
    w0, dw, t = 266.35, 183.0 / 4.0, 0.1
    d0, x = _yaw_step(af, w0, dw, t)
    d_omega_g = -4.0 * dw * (1.0 - math.exp(-t / TM))       # -w1-w2+w3+w4 change, exact lag
    assert x[R] == pytest.approx(-JM * d_omega_g / JZZ, rel=1e-6)
    assert x[R] > 0.0                   # CCW rotors speeding up turn the body +yaw, like their drag
    # at the step the reaction is J_m * 183 / T_m = 194 N m (vs the 4 N m yaw torque limit)
    assert d0[R] * JZZ == pytest.approx(JM * 183.0 / TM, rel=1e-12)
    assert d0[R] * JZZ == pytest.approx(194.0, abs=0.1)
    assert x[P] == pytest.approx(0.0, abs=1e-12) and x[Q] == pytest.approx(0.0, abs=1e-12)


def test_yaw_step_with_drag_torque_and_option_off_restores_eq2():
    w0, dw, t = 266.35, 20.0, 0.06
    drag = CM * (2.0 * _int_sq(w0, w0 + dw, t) - 2.0 * _int_sq(w0, w0 - dw, t))   # int of u4 dt
    d_omega_g = -4.0 * dw * (1.0 - math.exp(-t / TM))
    _, x_on = _yaw_step(AF, w0, dw, t)
    assert x_on[R] == pytest.approx((drag - JM * d_omega_g) / JZZ, rel=1e-6)
    off = with_changes(AF, rotor_reaction_torque=False)
    d0, x_off = _yaw_step(off, w0, dw, t)
    assert x_off[R] == pytest.approx(drag / JZZ, rel=1e-6)              # Eq. 2: drag torque only
    assert d0[R] == pytest.approx(0.0, abs=1e-12)                       # no drag change at t = 0
    assert x_on[R] > 3.0 * x_off[R]          # the momentum exchange dominates the first 60 ms
    assert AF.rotor_reaction_torque and not off.rotor_reaction_torque


def test_no_reaction_torque_when_motor_pinned_at_its_clip():
    """omega at omega_max and commanded above: the clip holds it, so no spin-up, no reaction."""
    m = model(0.0)
    x = initial_state((0.0, 0.0, -10.0))
    wmax = 360.07
    x[W1:W1 + 4] = [wmax, wmax, 250.0, 250.0]
    d = m.derivative(x, [wmax + 50.0, wmax + 50.0, 250.0, 250.0])
    assert d[W1] == 0.0 and d[W1 + 1] == 0.0
    assert d[R] == pytest.approx(CM * 2.0 * (wmax ** 2 - 250.0 ** 2) / JZZ, rel=1e-12)


# ------------------------------------------------------------------ by hand on a round airframe (issue 12)
from sitl_plant import dynamics as D  # noqa: E402
from sitl_plant.airframe import airframe_from_mapping  # noqa: E402
from sitl_plant.dynamics import VehicleState, inverse3, rest_on_ground, tank_inertia  # noqa: E402

# m = 20 kg, g = 10, J = (1, 2, 3), l = 1 m, c_T = 0.01 (K = 100 N at omega_max = 100 rad/s),
# C_m = 1e-4, T_m = 0.02 s, J_m = 0.01
ROUND = airframe_from_mapping({
    "mass_kg": 20.0, "gravity_m_s2": 10.0, "inertia_kg_m2": [1.0, 2.0, 3.0], "arm_length_m": math.sqrt(2.0),
    "drag_torque_coeff": 1e-4, "motor_gain_rad_s": 80.0, "motor_idle_rad_s": 20.0, "motor_time_constant_s": 0.02,
    "rotor_inertia_kg_m2": 0.01, "yaw_torque_limit_nm": 4.0, "max_thrust_n": 100.0, "max_step_s": 0.001,
    "rotor_reaction_torque": True,
    # ESC telemetry and ground contact (issue 19)
    "esc_motor_kv_rpm_per_v": 100.0, "esc_winding_resistance_ohm": 0.05, "esc_no_load_current_a": 0.5,
    "battery_voltage_v": 44.4, "battery_resistance_ohm": 0.02, "ground_contact": "spring_damper",
    "landing_gear_half_track_m": 0.35, "landing_gear_height_m": 0.45, "leg_stiffness_n_m": 10000.0,
    "leg_damping_n_s_m": 150.0, "ground_friction_coeff": 0.6, "hard_landing_speed_m_s": 1.5})


def state(w=(50.0,) * 4, rates=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)):
    x = initial_state((1.0, 2.0, -10.0))
    x[D.VX:D.VZ + 1] = vel
    x[D.QW:D.QZ + 1] = quat_from_euler(*euler)
    x[P], x[Q], x[R] = rates
    x[W1:W1 + 4] = w
    return x


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def test_quat_from_euler_is_the_zyx_product():
    r, p, y = 0.3, -0.2, 0.7
    qx = (math.cos(r / 2), math.sin(r / 2), 0.0, 0.0)
    qy = (math.cos(p / 2), 0.0, math.sin(p / 2), 0.0)
    qz = (math.cos(y / 2), 0.0, 0.0, math.sin(y / 2))
    assert quat_from_euler(r, p, y) == pytest.approx(qmul(qz, qmul(qy, qx)), abs=1e-15)
    assert euler_from_quat(*quat_from_euler(r, p, y)) == pytest.approx((r, p, y), abs=1e-12)
    assert euler_from_quat(*quat_from_euler(-2.5, 1.2, -3.0)) == pytest.approx((-2.5, 1.2, -3.0), abs=1e-12)


def test_euler_pitch_clamped_at_the_poles():
    c = math.sqrt(0.5) * (1 + 1e-9)              # |q| slightly above 1: 2 (w y - z x) > 1
    assert euler_from_quat(c, 0.0, c, 0.0)[1] == math.pi / 2
    assert euler_from_quat(c, 0.0, -c, 0.0)[1] == -math.pi / 2
    s = VehicleState(0.0, (0, 0, 0), (0, 0, 0), quat_from_euler(0.1, 0.2, 0.3), (0, 0, 0), (0,) * 4, (0,) * 4, (0, 0, 0))
    assert (s.roll, s.pitch, s.yaw) == pytest.approx((0.1, 0.2, 0.3), abs=1e-12) and s.euler == (s.roll, s.pitch, s.yaw)


def test_initial_state_layout():
    x = initial_state((1, 2, -3), yaw=0.5)
    assert len(x) == D.STATE_SIZE == 21
    assert x[D.PX:D.PZ + 1] == [1.0, 2.0, -3.0] and x[D.QW:D.QZ + 1] == list(quat_from_euler(0, 0, 0.5))
    assert all(v == 0.0 for i, v in enumerate(x) if not (D.PX <= i <= D.PZ or D.QW <= i <= D.QZ))
    assert (D.W1, D.W2, D.W3, D.W4, D.DX, D.DY, D.DVX, D.DVY) == (13, 14, 15, 16, 17, 18, 19, 20)
    assert initial_state() == [0.0] * 6 + [1.0] + [0.0] * 14


def test_tank_inertia_parallel_axis_by_hand():
    J = tank_inertia((1.0, 2.0, 3.0), 2.0, (0.1, 0.2, 0.3))
    assert J == pytest.approx((1.26, -0.04, -0.06, -0.04, 2.2, -0.12, -0.06, -0.12, 3.1))


def test_inverse3_of_a_full_matrix():
    a = (2.0, 1.0, 0.5, -1.0, 3.0, 0.25, 0.3, -0.7, 4.0)
    inv = inverse3(a)
    for i in range(3):
        for j in range(3):
            s = sum(a[3 * i + k] * inv[3 * k + j] for k in range(3))
            assert s == pytest.approx(1.0 if i == j else 0.0, abs=1e-12)
    assert inverse3((2.0, 0, 0, 0, 4.0, 0, 0, 0, 5.0)) == pytest.approx((0.5, 0, 0, 0, 0.25, 0, 0, 0, 0.2))


def test_motor_thrusts_eq14_and_limits_by_hand():
    m = QuadrotorModel(ROUND)
    assert m.motor_thrusts(50.0, 100.0, 0.0, 30.0) == pytest.approx((25.0, 100.0, 0.0, 9.0))
    m.loe_alpha = [0.5, 1.0, 1.0, 1.0]
    m.loe_offset_n = [0.0, 10.0, -20.0, 2.0]
    # (0.5 * 25, 100 + 10 -> 100, 25 - 20, 9 + 2)
    assert m.motor_thrusts(50.0, 100.0, 50.0, 30.0) == pytest.approx((12.5, 100.0, 5.0, 11.0))
    assert m.motor_thrusts(50.0, 100.0, 40.0, 30.0)[2] == 0.0          # 16 - 20 -> 0
    # the derivative uses the same thrusts (its inlined copy, both clipped branches)
    x = state(w=(50.0, 100.0, 40.0, 30.0))
    d = m.derivative(x, (50.0, 100.0, 40.0, 30.0))
    assert d[D.VZ] == pytest.approx(10.0 - (12.5 + 100.0 + 0.0 + 11.0) / 20.0)


def test_derivative_at_rest_level_by_hand():
    m = QuadrotorModel(ROUND)
    x = state(w=(50.0,) * 4, vel=(1.0, -2.0, 0.5))
    d = m.derivative(x, (60.0, 50.0, 40.0, 50.0))
    assert d[:3] == [1.0, -2.0, 0.5]
    assert d[D.VX:D.VZ + 1] == pytest.approx([0.0, 0.0, 10.0 - 100.0 / 20.0])   # 4 x 25 N on 20 kg
    assert d[D.QW:D.QZ + 1] == pytest.approx([0.0, 0.0, 0.0, 0.0])
    assert d[D.W1:D.W4 + 1] == pytest.approx([500.0, 0.0, -500.0, 0.0])     # (wss - w) / 0.02
    # spin-up reaction alone: tz = -J_m (-dw1 - dw2 + dw3 + dw4) = -0.01 * -1000 = 10 N m on J_zz = 3
    assert d[P:R + 1] == pytest.approx([0.0, 0.0, 10.0 / 3.0])
    assert d[D.DX:] == [0.0, 0.0, 0.0, 0.0]
    assert m.last_specific_force == pytest.approx((0.0, 0.0, -5.0))


def test_motor_lag_held_at_the_clip():
    m = QuadrotorModel(ROUND)
    d = m.derivative(state(w=(100.0, 0.0, 100.0, 0.0)), (120.0, -5.0, 90.0, 10.0))
    assert d[D.W1:D.W4 + 1] == pytest.approx([0.0, 0.0, -500.0, 500.0])


def test_euler_equation_terms_by_hand():
    # equal motors: no torque, no gyroscopic H; p, q, r = 1, 2, 3, J = (1, 2, 3):
    # J w = (1, 4, 9), w x J w = (2*9 - 3*4, 3*1 - 1*9, 1*4 - 2*1) = (6, -6, 2) -> w' = (-6, 3, -2/3)
    m = QuadrotorModel(ROUND)
    d = m.derivative(state(rates=(1.0, 2.0, 3.0)), (50.0,) * 4)
    assert d[P:R + 1] == pytest.approx([-6.0, 3.0, -2.0 / 3.0])
    # quaternion kinematics at identity: q' = 0.5 (0, p, q, r)
    assert d[D.QW:D.QZ + 1] == pytest.approx([0.0, 0.5, 1.0, 1.5])


def test_quaternion_kinematics_off_identity():
    q = quat_from_euler(0.4, -0.3, 1.1)
    x = state(rates=(0.2, -0.1, 0.3))
    x[D.QW:D.QZ + 1] = q
    d = QuadrotorModel(ROUND).derivative(x, (50.0,) * 4)
    assert d[D.QW:D.QZ + 1] == pytest.approx([0.5 * c for c in qmul(q, (0.0, 0.2, -0.1, 0.3))], abs=1e-15)


def test_torques_of_eq1_and_the_rotor_terms_by_hand():
    # w = (60, 40, 50, 50): F = (36, 16, 25, 25), tau_x = l (F2 + F3 - F1 - F4) = -20,
    # tau_y = l (F1 + F3 - F2 - F4) = 20, tau_z = C_m (3600 + 1600 - 2500 - 2500) = 0.02
    w = (60.0, 40.0, 50.0, 50.0)
    m = QuadrotorModel(ROUND)
    d = m.derivative(state(w=w), w)                   # at steady speed: no reaction torque
    assert d[P:R + 1] == pytest.approx([-20.0, 10.0, 0.02 / 3.0])
    # spin-up reaction: wss - w = (10, 0, 0, 0) -> dw1 = 500 -> dOmega_g/dt = -500, tz -= J_m * -500 = +5
    d = m.derivative(state(w=w), (70.0, 40.0, 50.0, 50.0))
    assert d[R] == pytest.approx((0.02 + 5.0) / 3.0)
    m_off = QuadrotorModel(with_changes(ROUND, rotor_reaction_torque=False))
    assert m_off.derivative(state(w=w), (70.0, 40.0, 50.0, 50.0))[R] == pytest.approx(0.02 / 3.0)
    # gyroscopic: H = J_m (-w1 - w2 + w3 + w4) = 0.01 * 0 here; w = (60, 40, 60, 60): H = 0.2
    w = (60.0, 40.0, 60.0, 60.0)
    d = m.derivative(state(w=w, rates=(0.5, 0.25, 0.0)), w)
    F = [0.01 * v * v for v in w]
    tx = (F[1] + F[2] - F[0] - F[3]) - 0.25 * 0.2 - (0.25 * 0.0 - 0.0)
    ty = (F[0] + F[2] - F[1] - F[3]) + 0.5 * 0.2
    # w x J w with J w = (0.5, 0.5, 0): (q*0 - 0*0.5, 0*0.5 - p*0, p*0.5 - q*0.5) = (0, 0, 0.125)
    tz = 1e-4 * (3600 + 1600 - 3600 - 3600) - 0.125
    assert d[P:R + 1] == pytest.approx([tx / 1.0, ty / 2.0, tz / 3.0])


@pytest.mark.parametrize("euler, world", [
    ((math.radians(30), 0.0, 0.0), (0.0, 0.5 * 5.0, 10.0 - math.cos(math.radians(30)) * 5.0)),
    ((0.0, math.radians(30), 0.0), (-0.5 * 5.0, 0.0, 10.0 - math.cos(math.radians(30)) * 5.0)),
    ((0.0, math.radians(30), math.pi / 2), (0.0, -0.5 * 5.0, 10.0 - math.cos(math.radians(30)) * 5.0)),
])
def test_specific_force_rotated_to_world_by_hand(euler, world):
    # f = 100 N / 20 kg = 5 m/s^2 up the body z; roll right accelerates east, pitch up north-backwards
    d = QuadrotorModel(ROUND).derivative(state(euler=euler), (50.0,) * 4)
    assert d[D.VX:D.VZ + 1] == pytest.approx(list(world), abs=1e-12)


def test_rk4_step_is_exact_to_fourth_order_on_the_motor_lag_and_constant_acceleration():
    m = QuadrotorModel(ROUND)
    x = state(w=(50.0, 50.0, 50.0, 50.0), vel=(1.0, 0.0, -2.0))
    y = m.rk4_step(list(x), 0.005, (60.0, 50.0, 50.0, 50.0))
    k = 0.005 / 0.02
    assert y[W1] == pytest.approx(50.0 + 10.0 * (k - k ** 2 / 2 + k ** 3 / 6 - k ** 4 / 24), rel=1e-13)
    assert y[D.W2] == 50.0 and y[D.PX] == pytest.approx(1.0 + 0.005, rel=1e-13)
    # thrust changes with w1 during the step: check vz against the same RK4 by hand
    def az(w1):
        return 10.0 - 0.01 * (w1 * w1 + 3 * 2500.0) / 20.0
    w_mid1 = 50.0 + 0.0025 * 500.0
    w_mid2 = 50.0 + 0.0025 * (60.0 - w_mid1) / 0.02
    w_end = 50.0 + 0.005 * (60.0 - w_mid2) / 0.02
    vz = -2.0 + 0.005 / 6 * (az(50.0) + 2 * az(w_mid1) + 2 * az(w_mid2) + az(w_end))
    assert y[D.VZ] == pytest.approx(vz, rel=1e-13)


def test_rk4_step_renormalises_clips_and_zeroes_slosh_without_liquid():
    m = QuadrotorModel(ROUND)
    x = state(w=(100.0, 0.0, 50.0, 50.0), rates=(0.5, 0.0, 0.0))
    x[D.QW:D.QZ + 1] = [1.2, 0.0, 0.0, 0.0]                  # not unit
    x[D.DX:D.DVY + 1] = [0.01, -0.02, 0.1, 0.2]
    y = m.rk4_step(x, 0.001, (150.0, -40.0, 50.0, 50.0))
    assert math.fsum(c * c for c in y[D.QW:D.QZ + 1]) == pytest.approx(1.0, abs=1e-15)
    assert y[W1] == 100.0 and y[D.W2] == 0.0
    assert y[D.DX:D.DVY + 1] == [0.0, 0.0, 0.0, 0.0]


def test_rk4_step_bounds_slosh_at_the_tank_walls():
    m = QuadrotorModel(ROUND, (0.0, 0.0, 0.1), (0.2, 0.4), 0.05, 8.0)
    x = state()
    x[D.DX:D.DVY + 1] = [0.0999, -0.1999, 5.0, -5.0]     # fast, at the walls (limits 0.1 and 0.2 m)
    y = m.rk4_step(x, 0.001, (50.0,) * 4)
    assert y[D.DX] == 0.1 and y[D.DY] == -0.2
    assert y[D.DVX] < 0.0 and y[D.DVY] > 0.0                # bounced back in


def test_vertical_force_by_hand():
    m = QuadrotorModel(ROUND)
    x = state(w=(50.0,) * 4, euler=(math.radians(60), 0.0, 0.0))
    assert m.vertical_force_n(x) == pytest.approx(-100.0 * 0.5 + 200.0)
    m.set_liquid(5.0)
    assert m.mass == 25.0 and m.vertical_force_n(x) == pytest.approx(-50.0 + 250.0)
    m.set_liquid(-1.0)
    assert m.liquid_kg == 0.0 and m.mass == 20.0


def test_rest_on_ground_levels_half_way_keeping_yaw():
    x = state(rates=(1.0, 2.0, 3.0), vel=(1.0, 1.0, 1.0), euler=(0.2, 0.0, 0.5))
    x[D.PZ] = 0.3
    rest_on_ground(x, 0.05)                   # k = h / 0.1 = 0.5: nlerp half-way = slerp half-way
    assert x[D.PZ] == 0.0 and x[D.VX:D.VZ + 1] == [0.0, 0.0, 0.0] and x[P:R + 1] == [0.0, 0.0, 0.0]
    assert euler_from_quat(*x[D.QW:D.QZ + 1]) == pytest.approx((0.1, 0.0, 0.5), abs=1e-12)
    assert x[D.PX:D.PY + 1] == [1.0, 2.0]
    y = state(euler=(0.2, -0.1, 0.5))
    rest_on_ground(y, 1.0)                    # k capped at 1: level
    assert euler_from_quat(*y[D.QW:D.QZ + 1]) == pytest.approx((0.0, 0.0, 0.5), abs=1e-12)
    assert D.GROUND_LEVEL_TIME_S == 0.1


def test_rest_on_ground_takes_the_short_way_from_the_negative_quaternion():
    z = state(euler=(0.2, 0.0, 0.5))
    z[D.QW:D.QZ + 1] = [-c for c in z[D.QW:D.QZ + 1]]           # the same attitude
    before = list(z[D.QW:D.QZ + 1])
    rest_on_ground(z, 0.05)
    assert sum(a * b for a, b in zip(before, z[D.QW:D.QZ + 1])) > 0.99
    assert euler_from_quat(*z[D.QW:D.QZ + 1]) == pytest.approx((0.1, 0.0, 0.5), abs=1e-12)


def test_derivative_thrusts_with_eq14_on_every_motor_in_range_and_one_past_the_top():
    m = QuadrotorModel(ROUND)
    m.loe_alpha = [0.5, 0.6, 0.7, 0.8]
    m.loe_offset_n = [1.0, 2.0, 3.0, 4.0]
    # w = 50: c_T w^2 = 25 -> F = (13.5, 17, 20.5, 24), all inside [0, 100]
    d = m.derivative(state(w=(50.0,) * 4), (50.0,) * 4)
    F = (13.5, 17.0, 20.5, 24.0)
    assert d[D.VZ] == pytest.approx(10.0 - sum(F) / 20.0)
    assert d[P] == pytest.approx(F[1] + F[2] - F[0] - F[3]) and d[Q] == pytest.approx((F[0] + F[2] - F[1] - F[3]) / 2.0)
    m.loe_alpha = [1.0, 1.0, 1.0, 1.0]
    m.loe_offset_n = [0.0, 10.0, 0.0, 0.0]
    d = m.derivative(state(w=(50.0, 100.0, 50.0, 50.0)), (50.0, 100.0, 50.0, 50.0))   # F2 = 110 -> 100
    assert d[D.VZ] == pytest.approx(10.0 - 175.0 / 20.0)
    assert QuadrotorModel(ROUND).motor_thrusts(5.0, 5.0, 5.0, 5.0) == pytest.approx((0.25,) * 4)   # small, kept


def test_rk4_clips_a_speed_overshooting_below_zero():
    y = QuadrotorModel(ROUND).rk4_step(state(w=(1.0, 50.0, 50.0, 50.0)), 0.001, (-1000.0, 50.0, 50.0, 50.0))
    assert y[W1] == 0.0


def test_model_defaults_and_a_load_below_the_slosh_threshold():
    m = QuadrotorModel(ROUND)
    assert (m.tank_offset, m.tank_size, m.damping_ratio, m.liquid_kg) == ((0.0, 0.0, 0.0), (0.25, 0.25), 0.05, 0.0)
    # 0.5 g of liquid (below MIN_LIQUID_KG: no slosh mode) 0.1 m below O: a rigid point mass
    tiny = QuadrotorModel(ROUND, (0.0, 0.0, 0.1), (0.25, 0.25), 0.05, 5e-4)
    assert not tiny.slosh.active
    w = (60.0, 40.0, 50.0, 50.0)
    d = tiny.derivative(state(w=w), w)
    bare = QuadrotorModel(ROUND).derivative(state(w=w), w)
    assert d[P:R + 1] == pytest.approx(bare[P:R + 1], rel=1e-3)
    assert d[D.VZ] == pytest.approx(10.0 - 102.0 / 20.0005, rel=1e-6)     # F = 36 + 16 + 25 + 25 N
    assert d[D.DX:] == [0.0, 0.0, 0.0, 0.0]


def test_a_nearly_stopped_motor_inside_the_inlined_thrust_path():
    # w2 = 0.5 rad/s: F2 = 0.01 * 0.25 = 0.0025 N (every thrust in range: the inlined path is used)
    d = QuadrotorModel(ROUND).derivative(state(w=(50.0, 0.5, 50.0, 50.0)), (50.0, 0.5, 50.0, 50.0))
    assert d[D.VZ] == pytest.approx(10.0 - 75.0025 / 20.0, rel=1e-12)


def test_rest_on_ground_at_exactly_180_deg_yaw():
    x = state()
    x[D.QW:D.QZ + 1] = [0.0, 0.0, 0.0, 1.0]                    # level, yaw pi: w = 0 exactly
    rest_on_ground(x, 0.05)
    assert x[D.QW:D.QZ + 1] == pytest.approx([0.0, 0.0, 0.0, 1.0], abs=1e-15)
