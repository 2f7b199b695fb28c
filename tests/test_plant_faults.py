"""Actuator faults (Eq. 13, Eq. 14, off, stuck, clear): effect on thrust, schedules, validation."""
import math

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from paper_model import paper_airframe
from sitl_plant.config_errors import ConfigError
from sitl_plant.faults import KINDS, parse_schedule, phases
from sitl_plant.scenario import load_scenario, scenario_from_mapping
from sitl_plant.vehicle import Vehicle

AF = paper_airframe()      # the paper's equations (tests/paper_model.py)
CT = 120.0 / 360.07 ** 2
CR, WB, WMAX = 291.33, 68.74, 360.07


def settled(v, t=0.5):
    v.advance(t)       # 25 T_m: the lag has settled to 1e-11
    return v.thrusts_n


def armed(sigma=0.5):
    v = Vehicle(AF, load_scenario("hover"))
    v.set_armed(True)
    v.set_throttle([sigma] * 4)
    settled(v)
    return v


def F(w):
    return CT * w * w


def test_gain_fault_eq13():
    v = armed(0.5)
    v.inject_fault(2, "gain", 0.8)
    f = settled(v)
    assert f[1] == pytest.approx(F(0.8 * CR * 0.5 + WB), rel=1e-9)
    assert f[0] == pytest.approx(F(CR * 0.5 + WB), rel=1e-9)


def test_bias_fault_is_fraction_of_CR_with_sign():
    v = armed(0.5)
    v.inject_fault(3, "bias", 0.10)
    v.inject_fault(4, "bias", -0.10)
    f = settled(v)
    assert f[2] == pytest.approx(F(CR * 0.5 + WB + 0.1 * CR), rel=1e-9)
    assert f[3] == pytest.approx(F(CR * 0.5 + WB - 0.1 * CR), rel=1e-9)


def test_gain_and_bias_compose():
    v = armed(0.5)
    v.inject_fault(2, "gain", 0.8)
    v.inject_fault(2, "bias", 0.10)
    assert settled(v)[1] == pytest.approx(F(0.8 * CR * 0.5 + WB + 0.1 * CR), rel=1e-9)


def test_positive_bias_cannot_exceed_omega_max():
    v = armed(1.0)
    v.inject_fault(1, "bias", 0.5)
    settled(v)
    assert v.state.omega_motor[0] == pytest.approx(WMAX)
    assert v.thrusts_n[0] == pytest.approx(120.0)


def test_loe_eq14_on_thrust():
    v = armed(0.5)
    v.inject_fault(1, "loe", 0.6, offset_n=-3.0)
    f = settled(v)
    assert f[0] == pytest.approx(0.6 * F(CR * 0.5 + WB) - 3.0, rel=1e-9)
    # the speed itself is unchanged by Eq. 14
    assert v.state.omega_motor[0] == pytest.approx(v.state.omega_motor[1])


def test_off_stops_motor():
    v = armed(0.7)
    v.inject_fault(4, "off")
    f = settled(v, 1.0)
    assert f[3] < 1e-12 * 120
    assert v.state.omega_motor[3] == pytest.approx(0.0, abs=1e-9)


def test_stuck_freezes_current_speed_and_given_throttle():
    v = armed(0.5)
    v.inject_fault(1, "stuck")
    v.inject_fault(2, "stuck", 0.2)
    v.set_throttle([0.9] * 4)
    f = settled(v)
    assert f[0] == pytest.approx(F(CR * 0.5 + WB), rel=1e-9)
    assert f[1] == pytest.approx(F(CR * 0.2 + WB), rel=1e-9)
    assert f[2] == pytest.approx(F(CR * 0.9 + WB), rel=1e-9)


def test_clear_restores_healthy_motor():
    v = armed(0.5)
    v.inject_fault(3, "gain", 0.5)
    v.inject_fault(3, "off")
    v.inject_fault(3, "clear")
    assert v.faults[3].healthy
    assert settled(v)[2] == pytest.approx(F(CR * 0.5 + WB), rel=1e-9)


def test_schedule_applies_at_its_time():
    v = Vehicle(AF, load_scenario("scenario2"))
    v.set_armed(True)
    v.set_throttle([0.5] * 4)
    v.advance(34.9)
    assert v.faults[2].healthy
    v.advance(0.2)
    assert v.faults[2].gain == 0.8 and v.faults[3].gain == 0.8 and v.faults[1].healthy
    v.advance(25.0)
    assert v.faults[2].bias_rad_s == pytest.approx(0.1 * CR)
    assert [h[2] for h in v.faults.history] == ["gain", "gain", "bias", "bias"]
    assert v.faults.history[0][0] == pytest.approx(35.0, abs=AF.max_step_s + 1e-9)


@pytest.mark.parametrize("entry, key", [
    ({"t": 1, "motors": [5], "kind": "gain", "magnitude": 0.8}, "faults[0].motors[0]"),
    ({"t": -1, "motors": [1], "kind": "gain", "magnitude": 0.8}, "faults[0].t"),
    ({"t": 1, "motors": [1], "kind": "gain", "magnitude": 0.0}, "faults[0].magnitude"),
    ({"t": 1, "motors": [1], "kind": "gain", "magnitude": 1.2}, "faults[0].magnitude"),
    ({"t": 1, "motors": [1], "kind": "bias", "magnitude": 1.5}, "faults[0].magnitude"),
    ({"t": 1, "motors": [1], "kind": "gain"}, "faults[0].magnitude"),
    ({"t": 1, "motors": [1], "kind": "off", "magnitude": 0.5}, "faults[0].magnitude"),
    ({"t": 1, "motors": [1], "kind": "melt", "magnitude": 0.5}, "faults[0].kind"),
    ({"t": 1, "motors": [1, 1], "kind": "off"}, "faults[0].motors"),
    ({"t": 1, "motors": [], "kind": "off"}, "faults[0].motors"),
    ({"t": 1, "motors": [1], "kind": "gain", "magnitude": 0.5, "extra": 1}, "faults[0].extra"),
    ({"t": 1, "motors": [1], "kind": "gain", "magnitude": 0.5, "offset_n": 2}, "faults[0].offset_n"),
    ({"t": "soon", "motors": [1], "kind": "off"}, "faults[0].t"),
])
def test_bad_schedule_entries_name_the_key(entry, key):
    with pytest.raises(ConfigError) as e:
        parse_schedule([entry])
    assert e.value.key == key
    assert str(e.value).startswith(key + ": ")


def test_schedule_sorted_and_phases():
    ev = parse_schedule([{"t": 60, "motors": [2], "kind": "bias", "magnitude": 0.1},
                         {"t": 35, "motors": 2, "kind": "gain", "magnitude": 0.8}])
    assert [e.t_s for e in ev] == [35.0, 60.0]
    ph = phases(ev, 95.0)
    assert [(a, b, len(c)) for a, b, c in ph] == [(0.0, 35.0, 0), (35.0, 60.0, 1), (60.0, 95.0, 2)]


def test_inject_fault_rejects_bad_input():
    v = armed()
    with pytest.raises(ValueError):
        v.inject_fault(0, "gain", 0.5)
    with pytest.raises(ValueError):
        v.inject_fault(1, "explode", 0.5)
    with pytest.raises(ConfigError):
        v.inject_fault(1, "gain", 1.5)


@st.composite
def fault_entry(draw):
    kind = draw(st.sampled_from(KINDS))
    e = {"t": draw(st.floats(0.0, 0.6)),
         "motors": draw(st.lists(st.integers(1, 4), min_size=1, max_size=4, unique=True)),
         "kind": kind}
    if kind == "bias":
        e["magnitude"] = draw(st.floats(-1.0, 1.0))
    elif kind in ("gain", "loe", "propeller"):
        e["magnitude"] = draw(st.floats(0.05, 1.0))
    elif kind == "stuck" and draw(st.booleans()):
        e["magnitude"] = draw(st.floats(0.0, 1.0))
    if kind == "loe":
        e["offset_n"] = draw(st.floats(-50.0, 50.0))
    return e


throttle = st.one_of(st.floats(-0.5, 1.5), st.just(float("nan")))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(entries=st.lists(fault_entry(), max_size=6),
       throttles=st.lists(throttle, min_size=4, max_size=4))
def test_random_schedules_never_nan_and_thrust_within_faulty_limits(entries, throttles):
    sc = scenario_from_mapping({"duration_s": 1.0, "initial": {"pos_ned": [0, 0, -5]},
                                "payload": {"liquid_kg": 4.0}, "faults": entries})
    v = Vehicle(AF, sc)
    v.set_armed(True)
    v.set_throttle(throttles)
    for _ in range(20):
        v.advance(0.05)
        s = v.state
        vals = s.pos_ned + s.vel_ned + s.quat + s.rates_frd + s.omega_motor + s.slosh + s.accel_frd
        assert all(math.isfinite(a) for a in vals)
        assert all(0.0 <= f <= 120.0 for f in v.thrusts_n)
        assert 0.0 <= min(s.omega_motor) and max(s.omega_motor) <= WMAX
        if v.t > 0.6 + 20 * 0.02:       # all faults in and the motor lag settled (e^-20)
            for i, f in enumerate(v.thrusts_n):
                fm = v.faults[i + 1].max_thrust(CR, WB, WMAX, CT, 120.0)
                assert f <= fm + 1e-6


# ------------------------------------------------------------------ the pure functions, by hand
# Round numbers: C_R = 100 rad/s per unit throttle, omega_b = 10 rad/s, omega_max = 200 rad/s,
# c_T = 0.001 N s^2, F_max = 30 N.
from sitl_plant.faults import FaultEvent, FaultSet, MotorFault, apply_fault, validate_event  # noqa: E402


def test_steady_speed_eq13_by_hand():
    assert MotorFault().steady_speed(0.5, 100.0, 10.0, 200.0) == 60.0        # 100*0.5 + 10
    f = MotorFault(gain=0.5, bias_rad_s=5.0)
    assert f.steady_speed(0.5, 100.0, 10.0, 200.0) == 40.0                    # 0.5*100*0.5 + 10 + 5
    assert f.steady_speed(0.0, 100.0, 10.0, 200.0) == 15.0                    # idle + bias at sigma 0
    assert MotorFault(bias_rad_s=-30.0).steady_speed(0.1, 100.0, 10.0, 200.0) == 0.0   # -10 -> 0
    assert MotorFault(bias_rad_s=-10.0).steady_speed(0.0, 100.0, 10.0, 200.0) == 0.0   # exactly 0
    assert MotorFault(bias_rad_s=50.0).steady_speed(1.0, 100.0, 10.0, 150.0) == 150.0  # 160 -> 150
    assert MotorFault().steady_speed(1.0, 100.0, 10.0, 110.0) == 110.0        # exactly omega_max
    assert MotorFault(bias_rad_s=-9.5).steady_speed(0.0, 100.0, 10.0, 200.0) == 0.5   # slow, not stopped


def test_steady_speed_off_and_stuck_ignore_the_throttle():
    assert MotorFault(off=True).steady_speed(0.9, 100.0, 10.0, 200.0) == 0.0
    assert MotorFault(off=True, stuck_rad_s=77.0).steady_speed(0.9, 100.0, 10.0, 200.0) == 0.0
    stuck = MotorFault(stuck_rad_s=77.0, gain=0.5, bias_rad_s=5.0)
    assert stuck.steady_speed(0.9, 100.0, 10.0, 200.0) == 77.0
    assert stuck.steady_speed(0.0, 100.0, 10.0, 200.0) == 77.0
    assert MotorFault(stuck_rad_s=0.0).steady_speed(0.9, 100.0, 10.0, 200.0) == 0.0   # stuck at 0 is not "no stuck"
    assert MotorFault(stuck_rad_s=250.0).steady_speed(0.9, 100.0, 10.0, 200.0) == 200.0
    assert MotorFault(stuck_rad_s=-5.0).steady_speed(0.9, 100.0, 10.0, 200.0) == 0.0


def test_thrust_eq14_by_hand_and_its_limits():
    assert MotorFault().thrust(20.0, 30.0) == 20.0
    assert MotorFault(loe_alpha=0.6, loe_offset_n=-3.0).thrust(20.0, 30.0) == pytest.approx(9.0)
    assert MotorFault(loe_alpha=0.6, loe_offset_n=2.0).thrust(20.0, 30.0) == pytest.approx(14.0)
    assert MotorFault(loe_alpha=0.5, loe_offset_n=-12.0).thrust(20.0, 30.0) == 0.0    # -2 -> 0
    assert MotorFault(loe_offset_n=15.0).thrust(20.0, 30.0) == 30.0                   # 35 -> 30
    assert MotorFault(loe_offset_n=10.0).thrust(20.0, 30.0) == 30.0                   # exactly F_max
    assert MotorFault(loe_offset_n=-20.0).thrust(20.0, 30.0) == 0.0                   # exactly 0
    assert MotorFault(loe_alpha=0.5, loe_offset_n=-9.75).thrust(20.0, 30.0) == 0.25   # small, not cut


def test_max_thrust_is_eq14_of_eq13_at_full_throttle():
    # w = 0.5*100*1 + 10 + 10 = 70 rad/s -> c_T w^2 = 4.9 N -> 0.5*4.9 + 1 = 3.45 N
    f = MotorFault(gain=0.5, bias_rad_s=10.0, loe_alpha=0.5, loe_offset_n=1.0)
    assert f.max_thrust(100.0, 10.0, 200.0, 0.001, 30.0) == pytest.approx(3.45)
    # speed limited first (110 -> 100 rad/s: 10 N), thrust limited second (10 -> 8 N)
    assert MotorFault().max_thrust(100.0, 10.0, 100.0, 0.001, 8.0) == pytest.approx(8.0)
    assert MotorFault().max_thrust(100.0, 10.0, 100.0, 0.001, 30.0) == pytest.approx(10.0)
    assert MotorFault(off=True).max_thrust(100.0, 10.0, 200.0, 0.001, 30.0) == 0.0


@pytest.mark.parametrize("field, value", [("gain", 0.9), ("bias_rad_s", -1.0), ("loe_alpha", 0.9),
                                          ("loe_offset_n", 0.5), ("off", True), ("stuck_rad_s", 0.0)])
def test_any_one_fault_field_makes_the_motor_unhealthy(field, value):
    assert MotorFault().healthy
    assert not MotorFault(**{field: value}).healthy


@pytest.mark.parametrize("kind, mag, off_n", [
    ("gain", 1.0, 0.0), ("gain", 1e-9, 0.0), ("bias", -1.0, 0.0), ("bias", 1.0, 0.0),
    ("loe", 0.0, 0.0), ("loe", 1.0, -30.0), ("loe", 0.5, 30.0), ("stuck", None, 0.0),
    ("stuck", 0.0, 0.0), ("stuck", 1.0, 0.0), ("off", None, 0.0), ("clear", None, 0.0)])
def test_validate_event_accepts_each_kind_at_its_range_ends(kind, mag, off_n):
    validate_event(kind, mag, off_n, "f", max_thrust_n=30.0)


@pytest.mark.parametrize("kind, mag, off_n, key, problem", [
    ("gain", None, 0.0, "f.magnitude", "required for kind 'gain'"),
    ("bias", None, 0.0, "f.magnitude", "required for kind 'bias'"),
    ("loe", None, 0.0, "f.magnitude", "required for kind 'loe'"),
    ("gain", 0.0, 0.0, "f.magnitude", "0.0 out of range: must be > 0.0"),
    ("gain", 1.5, 0.0, "f.magnitude", "1.5 out of range: must be <= 1.0"),
    ("bias", -1.5, 0.0, "f.magnitude", "-1.5 out of range: must be >= -1.0"),
    ("bias", 1.5, 0.0, "f.magnitude", "1.5 out of range: must be <= 1.0"),
    ("loe", -0.1, 0.0, "f.magnitude", "-0.1 out of range: must be >= 0.0"),
    ("loe", 1.1, 0.0, "f.magnitude", "1.1 out of range: must be <= 1.0"),
    ("loe", 0.5, 31.0, "f.offset_n", "31.0 out of range: must be <= 30.0"),
    ("loe", 0.5, -31.0, "f.offset_n", "-31.0 out of range: must be >= -30.0"),
    ("stuck", -0.1, 0.0, "f.magnitude", "-0.1 out of range: must be >= 0.0"),
    ("stuck", 1.1, 0.0, "f.magnitude", "1.1 out of range: must be <= 1.0"),
    ("off", 0.5, 0.0, "f.magnitude", "kind 'off' takes no magnitude"),
    ("clear", 0.0, 0.0, "f.magnitude", "kind 'clear' takes no magnitude"),
    ("off", None, 1.0, "f.offset_n", "only kind 'loe' takes offset_n"),
    ("gain", 0.5, -1.0, "f.offset_n", "only kind 'loe' takes offset_n"),
    ("stuck", None, 1.0, "f.offset_n", "only kind 'loe' takes offset_n"),
])
def test_validate_event_rejects_with_key_and_reason(kind, mag, off_n, key, problem):
    with pytest.raises(ConfigError) as e:
        validate_event(kind, mag, off_n, "f", max_thrust_n=30.0)
    assert (e.value.key, e.value.problem) == (key, problem)


def test_validate_event_default_offset_bound_is_huge():
    validate_event("loe", 0.5, 1e8, "f")
    with pytest.raises(ConfigError):
        validate_event("loe", 0.5, 2e9, "f")


def test_parse_schedule_builds_events_field_by_field():
    assert parse_schedule(None) == []
    ev = parse_schedule([{"t": 2, "motors": [3, 1], "kind": "loe", "magnitude": 1, "offset_n": -2},
                         {"t": 1, "motors": 4, "kind": "stuck"}])
    assert ev == [FaultEvent(1.0, (4,), "stuck", None, 0.0), FaultEvent(2.0, (3, 1), "loe", 1.0, -2.0)]
    assert isinstance(ev[1].magnitude, float) and isinstance(ev[0].t_s, float)


def test_parse_schedule_keeps_file_order_at_equal_times():
    ev = parse_schedule([{"t": 5, "motors": [1], "kind": "off"},
                         {"t": 5, "motors": [1], "kind": "clear"},
                         {"t": 0, "motors": [2], "kind": "off"}])
    assert [(e.t_s, e.kind) for e in ev] == [(0.0, "off"), (5.0, "off"), (5.0, "clear")]


@pytest.mark.parametrize("entries, key, problem", [
    ({"t": 1}, "faults", "expected a list of fault entries, got dict"),
    ([{"t": 1, "motors": True, "kind": "off"}], "faults[0].motors",
     "expected a non-empty list of motor numbers 1..4"),
    ([{"t": 1, "motors": "1", "kind": "off"}], "faults[0].motors",
     "expected a non-empty list of motor numbers 1..4"),
    ([{"t": 1, "motors": [1, 2, 1], "kind": "off"}], "faults[0].motors", "duplicate motor in [1, 2, 1]"),
    ([{"t": 1, "motors": [0], "kind": "off"}], "faults[0].motors[0]", "0 out of range [1, 4]"),
    ([{"t": 1, "motors": [4, 2, 9], "kind": "off"}], "faults[0].motors[2]", "9 out of range [1, 4]"),
    ([{"t": 1, "motors": [1], "kind": "gain", "magnitude": "half"}], "faults[0].magnitude",
     "expected a number, got str 'half'"),
    ([{"t": 1, "motors": [1], "kind": "loe", "magnitude": 0.5, "offset_n": None}], "faults[0].offset_n",
     "expected a number, got NoneType None"),
    ([{"motors": [1], "kind": "off"}], "faults[0].t", "required key is missing"),
    ([{"t": 1, "kind": "off"}], "faults[0].motors", "required key is missing"),
    ([{"t": 1, "motors": [1]}], "faults[0].kind", "required key is missing"),
    ([{"t": 1, "motors": [1], "kind": "off"}, 3], "faults[1]", "expected a mapping, got int"),
])
def test_parse_schedule_rejects_with_key_and_reason(entries, key, problem):
    with pytest.raises(ConfigError) as e:
        parse_schedule(entries)
    assert (e.value.key, e.value.problem) == (key, problem)


def test_parse_schedule_names_keys_under_its_path():
    with pytest.raises(ConfigError) as e:
        parse_schedule([{"t": 1, "motors": [7], "kind": "off"}], "scenario.faults")
    assert e.value.key == "scenario.faults[0].motors[0]"
    with pytest.raises(ConfigError) as e:
        parse_schedule("x", "scenario.faults")
    assert e.value.key == "scenario.faults"


def test_apply_fault_sets_each_kind_by_hand():
    f = MotorFault()
    apply_fault(f, "gain", 0.8, 0.0, 100.0, 10.0, 55.0)
    apply_fault(f, "bias", -0.25, 0.0, 100.0, 10.0, 55.0)
    apply_fault(f, "loe", 0.7, -2.0, 100.0, 10.0, 55.0)
    assert (f.gain, f.bias_rad_s, f.loe_alpha, f.loe_offset_n) == (0.8, -25.0, 0.7, -2.0)
    assert not f.off and f.stuck_rad_s is None
    apply_fault(f, "gain", 0.6, 0.0, 100.0, 10.0, 55.0)          # a later gain replaces
    assert f.gain == 0.6 and f.bias_rad_s == -25.0
    apply_fault(f, "stuck", None, 0.0, 100.0, 10.0, 55.0)
    assert f.stuck_rad_s == 55.0
    apply_fault(f, "stuck", 0.3, 0.0, 100.0, 10.0, 55.0)
    assert f.stuck_rad_s == pytest.approx(40.0)                    # 100*0.3 + 10
    apply_fault(f, "off", None, 0.0, 100.0, 10.0, 55.0)
    assert f.off
    apply_fault(f, "clear", None, 0.0, 100.0, 10.0, 55.0)
    assert f == MotorFault()
    with pytest.raises(ValueError, match="unknown fault kind 'melt'; kinds: gain, bias, loe, propeller, off, stuck, clear"):
        apply_fault(f, "melt", 0.5, 0.0, 100.0, 10.0, 55.0)


def test_fault_set_returns_due_events_once_in_time_order():
    a, b, c = (FaultEvent(2.0, (1,), "off"), FaultEvent(1.0, (2,), "off"), FaultEvent(3.0, (3,), "off"))
    fs = FaultSet([a, b, c])
    assert fs.schedule == [b, a, c] and fs.history == []
    assert fs.next_event_time == 1.0
    assert fs.due(0.999) == []
    assert fs.due(1.0) == [b]                  # t_s <= t: due at its own time
    assert fs.due(1.5) == []                   # returned once
    assert fs.next_event_time == 2.0
    assert fs.due(10.0) == [a, c]
    assert fs.due(11.0) == [] and fs.next_event_time == math.inf
    assert FaultSet().next_event_time == math.inf and FaultSet().due(1e9) == []


def test_fault_set_motors_are_numbered_from_one():
    fs = FaultSet()
    assert len(fs.motors) == 4 and all(m == MotorFault() for m in fs.motors)
    fs.motors[0].off = True
    fs.motors[3].gain = 0.5
    assert fs[1].off and not fs[2].off and fs[4].gain == 0.5


def test_phases_by_hand():
    e1, e2, e3 = FaultEvent(10.0, (1,), "off"), FaultEvent(10.0, (2,), "off"), FaultEvent(20.0, (3,), "off")
    assert phases([], 5.0) == [(0.0, 5.0, [])]
    assert phases([e1, e2, e3], 30.0) == [(0.0, 10.0, []), (10.0, 20.0, [e1, e2]), (20.0, 30.0, [e1, e2, e3])]
    # an event at or after the end makes no phase
    assert phases([e1, e3], 20.0) == [(0.0, 10.0, []), (10.0, 20.0, [e1])]
    e0 = FaultEvent(0.0, (4,), "off")
    assert phases([e0, e1], 15.0) == [(0.0, 10.0, [e0]), (10.0, 15.0, [e0, e1])]
