"""PX4 >= 1.14 control allocation (sitl_plant/autopilot/allocation.py) against PX4's own unit tests
and hand-derived numbers for this airframe; the motor failure detector; the <= 1.13 mixer option
bit-identical to the mixer it replaced as default.

PX4 cases: src/modules/control_allocator/ActuatorEffectiveness/ActuatorEffectivenessRotorsTest.cpp
(AllZeroCase) and src/modules/control_allocator/ControlAllocation/ControlAllocationSequentialDesaturationTest.cpp
(quad X at (+-1, +-1) m, CT 1, KM +-0.05, scale left at 1, MC_AIRMODE 0, tolerance 1e-4 as there).
"""
import hashlib
import math
import struct

import pytest
from hypothesis import given, settings, strategies as st

from sitl_plant.airframe import load_airframe
from sitl_plant.autopilot import modes
from sitl_plant.autopilot.allocation import (ControlAllocator, RotorAllocation, airframe_rotors, desaturate,
                                             desaturation_gain, rotor_effectiveness)
from sitl_plant.autopilot.failure_detector import MotorFailureDetector
from sitl_plant.autopilot.flight_controller import FlightController
from sitl_plant.autopilot.params import params_from_mapping
from sitl_plant.autopilot.quaternion import from_euler
from sitl_plant.autopilot.setpoints import ActuatorSetpoint, AttitudeSetpoint

AF = load_airframe()
TOL = 1e-4   # EXPECT_NEAR_TOL in ControlAllocationSequentialDesaturationTest.cpp
PX4_QUAD_X = [((1.0, 1.0, 0.0), (0.0, 0.0, -1.0), 1.0, 0.05), ((-1.0, -1.0, 0.0), (0.0, 0.0, -1.0), 1.0, 0.05),
              ((1.0, -1.0, 0.0), (0.0, 0.0, -1.0), 1.0, -0.05), ((-1.0, 1.0, 0.0), (0.0, 0.0, -1.0), 1.0, -0.05)]


@pytest.fixture
def px4_test_allocator():
    return ControlAllocator(PX4_QUAD_X, method=1, airmode=0, module=False)


# ---------------------------------------------------------------- effectiveness (ActuatorEffectivenessRotorsTest)
def test_effectiveness_matrix_of_px4s_quad_x_test_geometry():
    assert rotor_effectiveness(PX4_QUAD_X) == [
        [-1.0, 1.0, 1.0, -1.0], [1.0, -1.0, 1.0, -1.0], [0.05, 0.05, -0.05, -0.05],
        [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [-1.0, -1.0, -1.0, -1.0]]


def test_effectiveness_of_this_airframe_is_eq1_in_newtons_per_unit_actuator():
    # l = 0.74/sqrt2, CT = F_max = 120 N, KM = k = C_m/c_T: roll row l F_max s_r, yaw k F_max s_y, z -F_max
    l, k, f = AF.moment_arm_m, AF.yaw_moment_per_thrust_m, AF.max_thrust_n
    b = rotor_effectiveness(airframe_rotors(AF))
    assert b[0] == pytest.approx([-l * f, l * f, l * f, -l * f], rel=1e-15)
    assert b[1] == pytest.approx([l * f, -l * f, l * f, -l * f], rel=1e-15)
    assert b[2] == pytest.approx([k * f, k * f, -k * f, -k * f], rel=1e-15)
    assert b[5] == [-f] * 4 and b[3] == b[4] == [0.0] * 4
    assert l * f == pytest.approx(62.79, abs=0.01) and k * f == pytest.approx(5.396, abs=0.001)


# ---------------------------------------------------------------- desaturation (SequentialDesaturationTest)
def test_airmode_disabled_only_yaw_gives_zero(px4_test_allocator):
    assert px4_test_allocator.allocate(0.0, 0.0, 1.0, 0.0) == [0.0] * 4


def test_airmode_disabled_thrust_z(px4_test_allocator):
    assert px4_test_allocator.allocate(0.0, 0.0, 0.0, -0.75) == pytest.approx([0.1875] * 4, abs=TOL)


def test_airmode_disabled_thrust_and_yaw(px4_test_allocator):
    # yaw 0.02 * YAW_EFFECTIVENESS_FACTOR 5 = 0.1 per motor
    assert px4_test_allocator.allocate(0.0, 0.0, 0.02, -0.75) == pytest.approx([0.2875, 0.2875, 0.0875, 0.0875],
                                                                              abs=TOL)


def test_airmode_disabled_thrust_and_saturated_yaw(px4_test_allocator):
    # two motors carry all the thrust: 0.75 / 2
    assert px4_test_allocator.allocate(0.0, 0.0, 0.25, -0.75) == pytest.approx([0.375, 0.375, 0.0, 0.0], abs=TOL)


def test_airmode_disabled_thrust_and_pitch(px4_test_allocator):
    assert px4_test_allocator.allocate(0.0, 0.1, 0.0, -0.75) == pytest.approx([0.2125, 0.1625, 0.2125, 0.1625],
                                                                             abs=TOL)


def test_airmode_disabled_reduced_thrust_and_yaw(px4_test_allocator):
    # 0.8 per motor asked, yaw 1: yaw uses the 0.15 margin above the top, then thrust comes down by it:
    # diff = 1 + 0.15 - 0.8 = 0.35; high = 0.8 + 0.35 - 0.15 = 1.0, low = 0.8 - 0.35 - 0.15 = 0.3
    assert px4_test_allocator.allocate(0.0, 0.0, 1.0, -3.2) == pytest.approx([1.0, 1.0, 0.3, 0.3], abs=TOL)


def test_airmode_disabled_reduced_thrust_and_pitch(px4_test_allocator):
    # overage = 0.75 + 2/4 - 1 = 0.25 taken off every motor: high 1.0, low 0.0
    assert px4_test_allocator.allocate(0.0, 2.0, 0.0, -3.0) == pytest.approx([1.0, 0.0, 1.0, 0.0], abs=TOL)


def test_desaturation_gain_by_hand():
    # one motor 0.3 over the top along v = -1: k = (1 - 1.3)/-1 = 0.3; weak entries (< 0.2) are not used
    assert desaturation_gain([-1.0, -1.0], [1.3, 0.5], [0.0, 0.0], [1.0, 1.0]) == pytest.approx(0.3)
    assert desaturation_gain([-0.1, -1.0], [1.3, 0.5], [0.0, 0.0], [1.0, 1.0]) == 0.0
    # both ends saturated: k_min + k_max
    assert desaturation_gain([1.0, 1.0], [-0.2, 1.5], [0.0, 0.0], [1.0, 1.0]) == pytest.approx(0.2 - 0.5)


def test_the_second_half_step_of_desaturate_by_hand():
    # v = (1, 0.5), sp = (1.5, -0.3): k = -0.5 (top) and +0.6 (bottom) -> 0.1: (1.6, -0.25); then
    # k = -0.6 and +0.5 -> -0.1, half of it: (1.55, -0.275), total gain 0.05
    sp = [1.5, -0.3]
    assert desaturate(sp, [1.0, 0.5], [0.0, 0.0], [1.0, 1.0]) == pytest.approx(0.05, abs=1e-12)
    assert sp == pytest.approx([1.55, -0.275], abs=1e-12)


def test_airmode_1_raises_thrust_for_pitch_where_airmode_0_gives_pitch_up():
    # PX4 test geometry, pitch 0.1 at zero thrust: (+-0.025) per motor, two below 0. Airmode 1
    # (mixAirmodeRP) raises thrust by 0.025: (0.05, 0, 0.05, 0). Airmode 0 may only reduce thrust, so
    # the pitch step takes pitch out: all 0.
    rp1 = ControlAllocator(PX4_QUAD_X, 1, 1, module=False).allocate(0.0, 0.1, 0.0, 0.0)
    rp0 = ControlAllocator(PX4_QUAD_X, 1, 0, module=False).allocate(0.0, 0.1, 0.0, 0.0)
    assert rp1 == pytest.approx([0.05, 0.0, 0.05, 0.0], abs=TOL) and rp0 == pytest.approx([0.0] * 4, abs=TOL)


def test_airmode_2_raises_thrust_for_yaw_where_airmode_0_sheds_it():
    # thrust 0.05 (6 N a motor) and yaw 1.0 = 4 N m = +-22.24 N a motor: 28.24, 28.24, -16.24, -16.24.
    # Airmode 2 raises thrust by 16.24 N: 44.48, 44.48, 0, 0 (yaw whole); airmode 0 cuts yaw to what
    # fits: 12, 12, 0, 0 (yaw 1.08 N m).
    y = AF.yaw_torque_limit_nm / (4.0 * AF.yaw_moment_per_thrust_m)
    assert RotorAllocation(AF, 1, 2).motor_thrusts(0.0, 0.0, 1.0, 0.05) == pytest.approx(
        [2 * y, 2 * y, 0.0, 0.0], abs=1e-9)
    assert RotorAllocation(AF, 1, 0).motor_thrusts(0.0, 0.0, 1.0, 0.05) == pytest.approx([12.0, 12.0, 0.0, 0.0],
                                                                                      abs=1e-9)


# ---------------------------------------------------------------- normalisation (ControlAllocationPseudoInverse)
def test_px4_normalisation_of_this_quad_x():
    # pinv columns +-1/(4 l F), +-1/(4 k F), -1/(4 F); roll/pitch scale sqrt(|col|^2/(n/2)) = 1/(2 sqrt2 l F),
    # yaw scale max = 1/(4 k F), thrust scale mean row norm = 1/(4 F): normalised entries +-1/sqrt2, +-1, -1
    a = ControlAllocator(airframe_rotors(AF))
    l, k, f = AF.moment_arm_m, AF.yaw_moment_per_thrust_m, AF.max_thrust_n
    assert a.scale[0] == pytest.approx(1.0 / (2.0 * math.sqrt(2.0) * l * f), rel=1e-12)
    assert a.scale[2] == pytest.approx(1.0 / (4.0 * k * f), rel=1e-12)
    assert a.scale[5] == pytest.approx(1.0 / (4.0 * f), rel=1e-12)
    assert [abs(r[0]) for r in a.mix] == pytest.approx([1 / math.sqrt(2)] * 4, rel=1e-12)
    assert [r[2] for r in a.mix] == pytest.approx([1.0, 1.0, -1.0, -1.0], rel=1e-12)
    # what 1.0 means: roll 2 sqrt2 l F_max = 177.6 N m, yaw 4 k F_max = 21.58 N m, thrust 4 F_max = 480 N
    assert a.unit_control(0) == pytest.approx(2.0 * math.sqrt(2.0) * l * f, rel=1e-12)
    assert a.unit_control(2) == pytest.approx(4.0 * k * f, rel=1e-12) == pytest.approx(21.58, abs=0.01)
    assert a.unit_control(5) == pytest.approx(4.0 * f, rel=1e-12)


def test_contract_units_mean_the_same_torques_as_the_old_mixer_when_nothing_saturates():
    new, old = RotorAllocation(AF), FlightController(AF, params_from_mapping({"SYS_CTRL_ALLOC": 0})).mixer
    for c in [(0.0, 0.0, 0.0, 0.5), (1.0, 0.0, 0.0, 0.5), (0.0, 0.0, 1.0, 0.5), (0.2, -0.1, 0.3, 0.4)]:
        assert new.motor_thrusts(*c) == pytest.approx(old.motor_thrusts(*c), abs=1e-9)


def test_px4_keeps_yaw_and_reduces_thrust_where_the_old_mixer_shed_yaw():
    # thrust 0.95 (114 N/motor), yaw 1.0 = k_y = 4 N m: per-motor split 4/(4 k) = 22.24 N fits the 15 %
    # margin, so yaw stays whole and thrust comes down: 120 N on 1, 2 and 120 - 2*22.24 on 3, 4.
    old = FlightController(AF, params_from_mapping({"SYS_CTRL_ALLOC": 0})).mixer
    new = RotorAllocation(AF)
    split = AF.yaw_torque_limit_nm / (4.0 * AF.yaw_moment_per_thrust_m)
    f = new.motor_thrusts(0.0, 0.0, 1.0, 0.95)
    assert f == pytest.approx([120.0, 120.0, 120.0 - 2 * split, 120.0 - 2 * split], abs=1e-9)
    assert AF.yaw_moment_per_thrust_m * (f[0] + f[1] - f[2] - f[3]) == pytest.approx(4.0, abs=1e-9)
    assert old.motor_thrusts(0.0, 0.0, 1.0, 0.95) == pytest.approx([120.0, 120.0, 108.0, 108.0], abs=1e-9)


def test_px4_torque_units_take_the_wire_as_px4s_normalised_torque():
    a = RotorAllocation(AF, torque_units="px4")
    f = a.motor_thrusts(0.0, 0.0, 0.2, 0.5)        # yaw 0.2 of 4 k F_max = 4.317 N m
    assert AF.yaw_moment_per_thrust_m * (f[0] + f[1] - f[2] - f[3]) == pytest.approx(0.2 * 4 * 5.396, abs=1e-3)


# ---------------------------------------------------------------- CA_FAILURE_MODE: a removed motor
def test_removed_motor_gets_zero_and_the_normalisation_is_kept():
    ra = RotorAllocation(AF)
    scale = list(ra.alloc.scale)
    ra.alloc.remove_motors(0b0001)
    f = ra.motor_thrusts(0.0, 0.0, 0.0, 0.5)
    assert f[0] == 0.0 and ra.alloc.scale == scale
    # Least squares over rotors 2, 3, 4 (columns F(a, -a, k, -1), F(a, a, -k, -1), F(-a, -a, -k, -1) in
    # roll, pitch, yaw, z; a = l, k = C_m/c_T) for z = -T: by symmetry F3 = F4; the normal equations
    #   (2a^2 + k^2 + 1) x + 2 (1 - k^2) y = T,   (1 - k^2) x + (2 + 2 k^2) y = T
    # give x = 4 k^2 T/det, y = (2 a^2 + 2 k^2) T/det, det = (2a^2 + k^2 + 1)(2 + 2k^2) - 2 (1 - k^2)^2:
    # the diagonal partner (motor 2) all but stops, 3 and 4 carry the weight and yaw is given up.
    a, k, T = AF.moment_arm_m, AF.yaw_moment_per_thrust_m, 0.5 * 480.0
    det = (2 * a * a + k * k + 1) * (2 + 2 * k * k) - 2 * (1 - k * k) ** 2
    assert f[1:] == pytest.approx([4 * k * k * T / det] + [(2 * a * a + 2 * k * k) * T / det] * 2, rel=1e-9)
    assert f[1] == pytest.approx(1.74, abs=0.01) and f[2] == pytest.approx(118.89, abs=0.01)
    ra.alloc.remove_motors(0)
    assert ra.motor_thrusts(0.0, 0.0, 0.0, 0.5) == pytest.approx([60.0] * 4, abs=1e-9)


def test_failure_detector_undercurrent_after_the_timeout_and_only_above_the_throttle_threshold():
    d = MotorFailureDetector(4, throttle_threshold=0.2, current_per_throttle_a=2.0, time_threshold_s=0.1)
    ok = (0.102, 10.0)
    for i in range(101):                             # motor 2: command 0.5, current 0.5 A < 0.5 * 2 A
        t = i * 0.001
        m = d.update(t, True, [0.5, 0.5, 0.5, 0.1], [(t, 10.0), (t, 0.5), (t, 10.0), (t, 0.0)])
    assert m == 0                                    # 100 ms exactly: not yet (> FD_ACT_MOT_TOUT)
    m = d.update(0.102, True, [0.5, 0.5, 0.5, 0.1], [ok, (0.102, 0.5), ok, (0.102, 0.0)])
    assert m == 0b0010                               # motor 4 below FD_ACT_MOT_THR: never checked
    assert d.update(0.2, False, [0.0] * 4, [None] * 4) == 0


def test_failure_detector_telemetry_timeout_is_flagged_while_it_lasts():
    d = MotorFailureDetector()
    d.update(0.0, True, [0.5] * 4, [(0.0, 5.0)] * 4)
    assert d.update(0.2, True, [0.5] * 4, [(0.2, 5.0), (0.2, 5.0), (0.05, 5.0), (0.2, 5.0)]) == 0b0100
    assert d.update(0.3, True, [0.5] * 4, [(0.3, 5.0)] * 4) == 0


def test_flight_controller_removes_the_first_flagged_motor_with_ca_failure_mode_1():
    fc = _armed_offboard(FlightController(AF, params_from_mapping({"CA_FAILURE_MODE": 1})))
    good = lambda t: [(t, 50.0)] * 4
    for i in range(300):
        t = i * 0.001
        reps = good(t) if i < 50 else [(t, 50.0), (t, 50.0), (t, 0.0), (t, 50.0)]   # motor 3 draws nothing
        thr = fc.step(t, 0.001, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -5.0), (0.0, 0.0, 0.0),
                      False, AF.mass_kg, esc_reports=reps)
    # motor 3 removed; its diagonal partner 4 drops below idle thrust (sigma 0), 1 and 2 carry 240 N
    assert fc.handled_motor_failure_mask == 0b0100 and thr[2] == 0.0 and thr[3] == 0.0
    assert thr[0] == pytest.approx(thr[1], abs=1e-12) and thr[0] > 0.99
    assert any("Motor 3" in text for _, text in fc.events)
    off = _armed_offboard(FlightController(AF))      # CA_FAILURE_MODE 0 (PX4's default): ignored
    for i in range(300):
        t = i * 0.001
        off.step(t, 0.001, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), False,
                 AF.mass_kg, esc_reports=[(t, 50.0), (t, 50.0), (t, 0.0), (t, 50.0)])
    assert off.handled_motor_failure_mask == 0 and off.failure_detector.motor_failure_mask == 0b0100


def _armed_offboard(fc):
    fc.on_actuator_setpoint(0.0, ActuatorSetpoint(0.0, 0.0, 0.0, 0.5, 0))
    fc.request_mode(modes.OFFBOARD)
    fc.request_arm(True, True, False)
    assert fc.armed
    return fc


# ---------------------------------------------------------------- the <= 1.13 mixer, bit for bit
def output_sequence_digest(fc) -> str:
    """sha256 of every throttle (float.hex) over a fixed sequence: actuator setpoints sweeping every
    saturation branch, then attitude and rate setpoints through the built-in controller. The same
    function run on main's code (PYTHONPATH=main, FlightController(AF)) gave EXPECTED_LEGACY_DIGEST."""
    h = hashlib.sha256()
    fc.on_actuator_setpoint(0.0, ActuatorSetpoint(0.0, 0.0, 0.0, 0.3, 0))
    fc.request_mode(modes.OFFBOARD)
    fc.request_arm(True, True, False)
    t, q, w = 0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for i in range(400):
        t = i * 0.001
        a = math.sin(0.37 * i)
        sp = ActuatorSetpoint(max(-1.0, min(1.0, 1.3 * a)), max(-1.0, min(1.0, math.cos(0.21 * i))),
                              max(-1.0, min(1.0, math.sin(0.11 * i + 1.0) * 1.2)), 0.5 + 0.5 * math.sin(0.05 * i),
                              int(t * 1000))
        fc.on_actuator_setpoint(t, sp)
        thr = fc.step(t, 0.001, q, w, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), False, AF.mass_kg + 8.0)
        h.update(struct.pack("4d", *thr))
    for i in range(400, 800):
        t = i * 0.001
        q = from_euler(0.1 * math.sin(0.01 * i), -0.05, 0.2)
        w = (0.3 * math.cos(0.02 * i), 0.1, -0.2)
        rates = (0.5, None, -0.3) if i >= 600 else None
        fc.on_attitude_setpoint(t, AttitudeSetpoint(from_euler(0.0, 0.1, 0.0) if i < 600 else None, rates,
                                                    0.55 + 0.3 * math.sin(0.03 * i), int(t * 1000)))
        thr = fc.step(t, 0.001, q, w, (0.0, 0.0, -5.0), (0.0, 0.0, 0.1), False, AF.mass_kg + 8.0)
        h.update(struct.pack("4d", *thr))
    return h.hexdigest()


EXPECTED_LEGACY_DIGEST = "d4326f64a55b07118bc977cc34ab0465fe7af02312f14e628a3adaaf4b853fc5"


def test_sys_ctrl_alloc_0_is_main_s_mixer_bit_for_bit():
    assert output_sequence_digest(FlightController(AF, params_from_mapping({"SYS_CTRL_ALLOC": 0}))) == \
        EXPECTED_LEGACY_DIGEST


# ---------------------------------------------------------------- properties over the whole input box


unit = st.floats(-1.0, 1.0, allow_nan=False)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(unit, unit, unit, st.floats(0.0, 1.0, allow_nan=False), st.sampled_from([(1, 0), (1, 1), (1, 2), (0, 0)]))
def test_thrusts_stay_in_range_and_an_unsaturated_demand_is_met_exactly(r, p, y, t, method_airmode):
    ra = RotorAllocation(AF, *method_airmode)
    f = ra.motor_thrusts(r, p, y, t)
    assert all(0.0 <= v <= AF.max_thrust_n for v in f)
    old = FlightController(AF, params_from_mapping({"SYS_CTRL_ALLOC": 0})).mixer
    exact = [t * 480.0 + v for v in _split(r, p, y)]   # inverse of Eq. 1 in N, per motor times 4
    if all(0.0 <= v / 4.0 <= AF.max_thrust_n for v in exact) and \
            all(0.0 <= (t * 480.0 + v) / 4.0 <= AF.max_thrust_n for v in _split(r, p, 0.0)):
        assert f == pytest.approx(old.motor_thrusts(r, p, y, t), abs=1e-9)
        want = old.body_wrench(old.motor_thrusts(r, p, y, t))
        assert old.body_wrench(f) == pytest.approx(want, abs=1e-9)


def _split(r, p, y):
    """4 x (s_r tau_r/(4l) + s_p tau_p/(4l) + s_y tau_y/(4k)) with the contract's units."""
    rp = AF.roll_pitch_torque_max_nm / AF.moment_arm_m
    yw = AF.yaw_torque_limit_nm / AF.yaw_moment_per_thrust_m
    s_r, s_p, s_y = (-1, 1, 1, -1), (1, -1, 1, -1), (1, 1, -1, -1)
    return [s_r[i] * r * rp + s_p[i] * p * rp + s_y[i] * y * yw for i in range(4)]
