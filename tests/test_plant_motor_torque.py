"""The torque-limited motor speed loop (airframe motor_model: torque_limited) against hand-derived
numbers: shaft-torque-limited spin-up and spin-down times, the small-step lag, and the yaw reaction
from the physical shaft torque (docs/plant.md "Motors").

Shipped airframe: J_m = 0.0212 kg m^2, C_m = 4.162e-5 N m/(rad/s)^2, T_m = 0.02 s,
omega_max = 360.07 rad/s, empty hover omega_h = 266.346 rad/s; shipped Q_max = Q_brake = 10.8 N m
(2 x C_m omega_max^2), the hand numbers use 8 N m."""
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from paper_model import paper_airframe

from sitl_plant.config_errors import ConfigError
from sitl_plant.dynamics import W1, QuadrotorModel, R, initial_state
from sitl_plant.motors import lag_rate, shaft_torque, torque_limited_rate

# aerodynamics off (the motor alone), and round limits of 8 N m for the hand numbers below
AF = paper_airframe(motor_model="torque_limited", motor_torque_limit_nm=8.0, motor_brake_torque_nm=8.0)
J, C, QMAX, QBRAKE = 0.0212, 4.162e-5, 8.0, 8.0
W_HOVER = 266.34635323412385                         # sqrt(m g / (4 c_T)), empty
W_MAX = 360.07


def test_shipped_numbers_are_the_ones_derived_here():
    from sitl_plant.airframe import load_airframe
    shipped = load_airframe()
    assert (shipped.motor_model, shipped.motor_torque_limit_nm, shipped.motor_brake_torque_nm) == (
        "first_order", 10.8, 10.8)
    assert shipped.motor_torque_limit_nm == pytest.approx(2.0 * shipped.max_drag_torque_nm, rel=1e-3)
    assert (AF.rotor_inertia_kg_m2, AF.drag_torque_coeff, AF.motor_torque_limit_nm,
            AF.motor_brake_torque_nm, AF.motor_time_constant_s) == (J, C, QMAX, QBRAKE, 0.02)
    assert AF.hover_speed_rad_s(AF.mass_kg) == pytest.approx(W_HOVER, rel=1e-12)
    # the drag torque at full speed the limit must exceed: C_m omega_max^2 = 5.396 N m
    assert AF.max_drag_torque_nm == pytest.approx(5.39605, rel=1e-5)


def test_rate_by_hand_saturated_and_free():
    # hover -> full throttle: the lag asks (360.07 - 266.35)/0.02 = 4686 rad/s^2, i.e. a shaft
    # torque of 0.0212*4686 + 2.9525 = 102.3 N m; held at 8 N m: (8 - 2.9525)/0.0212 = 238.1 rad/s^2
    drag = C * W_HOVER ** 2
    assert drag == pytest.approx(2.95254, rel=1e-5)
    assert shaft_torque(W_HOVER, lag_rate(W_HOVER, W_MAX, 0.02), J, C) == pytest.approx(102.29, rel=1e-4)
    assert torque_limited_rate(W_HOVER, W_MAX, 0.02, J, C, QMAX, QBRAKE) == pytest.approx(238.087, rel=1e-5)
    # spin-down to idle 68.74: braking -8 N m plus the drag: -(8 + 2.9525)/0.0212 = -516.6 rad/s^2
    assert torque_limited_rate(W_HOVER, 68.74, 0.02, J, C, QMAX, QBRAKE) == pytest.approx(-516.63, rel=1e-4)
    # a coasting ESC (Q_brake = 0): the drag alone, -2.9525/0.0212 = -139.3 rad/s^2
    assert torque_limited_rate(W_HOVER, 68.74, 0.02, J, C, QMAX, 0.0) == pytest.approx(-139.27, rel=1e-4)
    # a 2 rad/s step needs 0.0212*100 + 2.95 = 5.07 N m < 8: the plain lag, 100 rad/s^2
    assert torque_limited_rate(W_HOVER, W_HOVER + 2.0, 0.02, J, C, QMAX, QBRAKE) == pytest.approx(100.0, rel=1e-12)


@given(st.floats(0.0, W_MAX), st.floats(0.0, W_MAX), st.floats(0.005, 0.2), st.floats(5.5, 50.0),
       st.floats(0.0, 50.0))
def test_shaft_torque_stays_inside_its_limits_and_is_the_lag_inside_them(w, wss, tm, qmax, qbrake):
    dw = torque_limited_rate(w, wss, tm, J, C, qmax, qbrake)
    q = shaft_torque(w, dw, J, C)
    assert -qbrake - 1e-9 <= q <= qmax + 1e-9
    free = lag_rate(w, wss, tm)
    if -qbrake <= shaft_torque(w, free, J, C) <= qmax:
        assert dw == pytest.approx(free, rel=1e-9, abs=1e-9)
    else:                   # held at the limit it crossed
        limit = qmax if shaft_torque(w, free, J, C) > qmax else -qbrake
        assert q == pytest.approx(limit, rel=1e-9, abs=1e-9)


def _one_motor_crossing(af, w0, wss1, target, t_max=2.0, h=0.001):
    """Time (s) for motor 1 to cross `target` rad/s from w0 towards wss1 (others held at w0),
    RK4 of the plant's own derivative, the crossing interpolated linearly within the step."""
    m = QuadrotorModel(af)
    x = initial_state((0.0, 0.0, -50.0))
    for i in range(4):
        x[W1 + i] = w0
    wss = [wss1, w0, w0, w0]
    t = 0.0
    while t < t_max:
        y = m.rk4_step(x, h, wss)
        a, b = x[W1] - target, y[W1] - target
        if a == 0.0 or (a < 0.0) != (b < 0.0):
            return t + h * a / (a - b)
        x, t = y, t + h
    raise AssertionError("no crossing")


def test_spin_up_time_is_the_torque_limited_one():
    # saturated: J dw/dt = Q - C w^2, so t = J/sqrt(QC) [artanh(w sqrt(C/Q))] between the speeds;
    # J/sqrt(QC) = 1.16182 s, sqrt(C/Q) = 2.28090e-3 s/rad. Hover -> full throttle, to 350 rad/s:
    # 1.16182 (artanh 0.79832 - artanh 0.60751) = 0.45193 s (first-order lag: 0.0446 s). The loop is
    # saturated up to ~357.5 rad/s, where 0.0212 (360.07 - w)/0.02 = 8 - C w^2.
    k, a = math.sqrt(C / QMAX), J / math.sqrt(QMAX * C)
    want = a * (math.atanh(350.0 * k) - math.atanh(W_HOVER * k))
    assert want == pytest.approx(0.45193, abs=2e-5)
    assert _one_motor_crossing(AF, W_HOVER, W_MAX, 350.0) == pytest.approx(want, abs=2e-4)
    lag = _one_motor_crossing(paper_airframe(), W_HOVER, W_MAX, 350.0)
    assert lag == pytest.approx(0.02 * math.log((W_MAX - W_HOVER) / (W_MAX - 350.0)), abs=2e-4)  # 0.0446 s


def test_spin_down_is_faster_than_spin_up_over_the_same_span():
    # braking: J dw/dt = -Qb - C w^2, t = J/sqrt(Qb C) [atan(w sqrt(C/Qb))] from the end to the start:
    # 266.35 -> 100 rad/s in 1.16182 (atan 0.60751 - atan 0.22809) = 0.3737 s; the drag helps.
    # Up 100 -> 266.35 (saturated from 100, target full throttle): 1.16182 (artanh .60751 - artanh .22809)
    # = 0.5493 s, the drag opposes.
    k, a = math.sqrt(C / QBRAKE), J / math.sqrt(QBRAKE * C)
    down = a * (math.atan(W_HOVER * k) - math.atan(100.0 * k))
    up = a * (math.atanh(W_HOVER * k) - math.atanh(100.0 * k))
    assert (down, up) == (pytest.approx(0.37373, abs=2e-5), pytest.approx(0.54931, abs=2e-5))
    assert _one_motor_crossing(AF, W_HOVER, 68.74, 100.0) == pytest.approx(down, abs=2e-4)
    assert _one_motor_crossing(AF, 100.0, W_MAX, W_HOVER) == pytest.approx(up, abs=2e-4)
    # an ESC that only coasts (Q_brake = 0): J dw/dt = -C w^2, t = J/C (1/100 - 1/266.35) = 3.1813 s
    coast = J / C * (1.0 / 100.0 - 1.0 / W_HOVER)
    assert coast == pytest.approx(3.1813, abs=1e-4)
    coasting = paper_airframe(motor_model="torque_limited", motor_brake_torque_nm=0.0)
    assert _one_motor_crossing(coasting, W_HOVER, 68.74, 100.0, t_max=5.0) == pytest.approx(coast, abs=2e-4)


def test_small_steps_follow_the_time_constant():
    # a 2 rad/s step stays inside the limit all along: 63.2 % at T_m, as the paper's lag
    t63 = _one_motor_crossing(AF, W_HOVER, W_HOVER + 2.0, W_HOVER + 2.0 * (1.0 - math.exp(-1.0)))
    assert t63 == pytest.approx(0.02, abs=1e-5)


def test_yaw_reaction_is_the_physical_shaft_torque():
    # hover, motor 1 (CCW, +yaw) commanded to full: its shaft torque is held at 8 N m, motor 2 (CCW)
    # gives +C w^2, motors 3, 4 (CW) -C w^2 each: J_zz r' = 8 - 2.9525 = 5.0475 N m -> 1.3087 rad/s^2.
    # The paper's lag (unbounded) gives 0.0212*4686 + 2.9525 - 2.9525 = 99.35 N m -> 25.76 rad/s^2.
    x = initial_state((0.0, 0.0, -50.0))
    for i in range(4):
        x[W1 + i] = W_HOVER
    wss = [W_MAX, W_HOVER, W_HOVER, W_HOVER]
    jzz = AF.inertia_kg_m2[2]
    assert QuadrotorModel(AF).derivative(x, wss)[R] == pytest.approx((QMAX - C * W_HOVER ** 2) / jzz, rel=1e-12)
    assert QuadrotorModel(AF).derivative(x, wss)[R] == pytest.approx(1.30865, rel=1e-5)
    assert QuadrotorModel(paper_airframe()).derivative(x, wss)[R] == pytest.approx(25.758, rel=1e-4)
    # and the motor's own acceleration is the limited one
    assert QuadrotorModel(AF).derivative(x, wss)[W1] == pytest.approx(238.087, rel=1e-5)


def test_limits_must_let_the_motor_hold_full_speed():
    with pytest.raises(ConfigError, match=r"^airframe.motor_torque_limit_nm: 5.0 N m cannot hold full speed"):
        paper_airframe(motor_model="torque_limited", motor_torque_limit_nm=5.0)
    with pytest.raises(ConfigError, match=r"^airframe.rotor_inertia_kg_m2: must be > 0 with motor_model"):
        paper_airframe(motor_model="torque_limited", rotor_inertia_kg_m2=0.0)
    # the paper's lag needs neither
    assert paper_airframe(motor_torque_limit_nm=5.0, rotor_inertia_kg_m2=0.0).motor_model == "first_order"


@pytest.mark.parametrize("tm", [0.02, 0.06, 0.12])
def test_a_scenario_sweeps_the_motor_lag_and_torque_limit(tm):
    # issue 19 item 8: the scenario's airframe: section sets T_m and Q_max; a small step then has its
    # 63 % point at T_m, and a hover -> full step is bounded by Q_max whatever T_m (here 10 N m:
    # (10 - 2.9525)/0.0212 = 332.42 rad/s^2)
    from sitl_plant.scenario import scenario_from_mapping
    sc = scenario_from_mapping({"airframe": {"motor_model": "torque_limited", "motor_time_constant_s": tm,
                                             "motor_torque_limit_nm": 10.0, "aerodynamics": False}})
    af = sc.airframe_model()
    assert (af.motor_time_constant_s, af.motor_torque_limit_nm, af.motor_model) == (tm, 10.0, "torque_limited")
    step = 0.5          # rad/s: 0.0212*0.5/0.12 .. /0.02 = 0.09 .. 0.53 N m of the 7 N m headroom
    t63 = _one_motor_crossing(af, W_HOVER, W_HOVER + step, W_HOVER + step * (1.0 - math.exp(-1.0)))
    assert t63 == pytest.approx(tm, abs=1e-5)
    x = initial_state((0.0, 0.0, -50.0))
    for i in range(4):
        x[W1 + i] = W_HOVER
    assert QuadrotorModel(af).derivative(x, [W_MAX] + [W_HOVER] * 3)[W1] == pytest.approx(332.42, rel=1e-4)
