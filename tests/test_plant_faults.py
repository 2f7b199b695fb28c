"""Actuator faults (Eq. 13, Eq. 14, off, stuck, clear): effect on thrust, schedules, validation."""
import math

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from sitl_plant.airframe import load_airframe
from sitl_plant.config_errors import ConfigError
from sitl_plant.faults import KINDS, parse_schedule, phases
from sitl_plant.scenario import load_scenario, scenario_from_mapping
from sitl_plant.vehicle import Vehicle

AF = load_airframe()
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
    elif kind in ("gain", "loe"):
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
