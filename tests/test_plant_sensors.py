"""Sensors: ideal by default, bias/noise per channel, reproducible per seed."""
import math
import statistics

import pytest

from sitl_plant.airframe import load_airframe
from sitl_plant.scenario import load_scenario, scenario_from_mapping
from sitl_plant.vehicle import Vehicle

AF = load_airframe()
CH = ("attitude_rad", "gyro_rad_s", "accel_m_s2", "pos_m", "vel_m_s")


def noisy(seed_in_file=3, seed=0, sigma=0.05, bias=None):
    sc = scenario_from_mapping({"sensors": {"seed": seed_in_file, "noise": {c: sigma for c in CH},
                                            "bias": bias or {}}})
    v = Vehicle(AF, sc, seed=seed)
    v.set_armed(True)
    v.set_throttle([0.3] * 4)
    return v


def series(v, n=50):
    out = []
    for _ in range(n):
        v.advance(0.004)
        m = v.measure()
        out.append((m.roll, m.pitch, m.yaw) + m.rates_frd + m.accel_frd + m.pos_ned + m.vel_ned)
    return out


def test_ideal_sensors_equal_true_state():
    v = Vehicle(AF, load_scenario("hover"))
    v.advance(0.1)
    m, s = v.measure(), v.state
    assert m.quat == s.quat and m.rates_frd == s.rates_frd and m.pos_ned == s.pos_ned
    assert m.accel_frd == s.accel_frd and (m.roll, m.pitch, m.yaw) == s.euler


def test_same_seed_same_measurements_different_seed_differs():
    a, b = series(noisy(seed=7)), series(noisy(seed=7))
    assert a == b
    c = series(noisy(seed=8))
    assert a != c
    d = series(noisy(seed_in_file=4, seed=7))
    assert a != d


def test_noise_statistics_and_bias():
    v = noisy(sigma=0.1, bias={"gyro_rad_s": 0.02, "pos_m": -1.0})
    p = [v.measure() for _ in range(4000)]        # vehicle at rest on the ground: truth is 0
    gx = [m.rates_frd[0] for m in p]
    assert statistics.mean(gx) == pytest.approx(0.02, abs=0.01)
    assert statistics.pstdev(gx) == pytest.approx(0.1, rel=0.06)
    assert statistics.mean(m.pos_ned[2] for m in p) == pytest.approx(-1.0, abs=0.01)
    assert statistics.mean(m.accel_frd[2] for m in p) == pytest.approx(-9.8, abs=0.01)
    q = p[0].quat
    assert math.sqrt(sum(c * c for c in q)) == pytest.approx(1.0)
