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
                                            "bias": bias or {}, "model": "ideal"}})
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


# ------------------------------------------------------------------ the pure parts, by hand
import numpy as np  # noqa: E402

from sitl_plant.config_errors import ConfigError  # noqa: E402
from sitl_plant.dynamics import VehicleState, euler_from_quat, quat_from_euler  # noqa: E402
from sitl_plant.sensors import (CHANNELS, NormalBlocks, SensorConfig, Sensors,  # noqa: E402
                                sensor_config_from_mapping)

ZERO = {c: 0.0 for c in CHANNELS}


def state(quat=None):
    q = quat or quat_from_euler(0.1, -0.2, 0.3)
    return VehicleState(t=1.25, pos_ned=(1.0, 2.0, -3.0), vel_ned=(0.5, -0.5, 0.25), quat=q,
                        rates_frd=(0.01, 0.02, 0.03), omega_motor=(1.0,) * 4, slosh=(0.0,) * 4,
                        accel_frd=(0.1, 0.2, -9.8))


def test_config_from_mapping_fills_missing_channels_and_seed():
    c = sensor_config_from_mapping({"noise": {"gyro_rad_s": 0.01}, "bias": {"pos_m": -1}, "seed": 9})
    assert c.noise == {**ZERO, "gyro_rad_s": 0.01} and c.bias == {**ZERO, "pos_m": -1.0}
    assert c.seed == 9 and not c.ideal
    d = sensor_config_from_mapping(None)
    assert d.noise == ZERO and d.bias == ZERO and d.seed == 0 and d.ideal
    e = sensor_config_from_mapping({"noise": None, "bias": {}})
    assert e.noise == ZERO and e.bias == ZERO and e.seed == 0 and e.ideal
    assert not sensor_config_from_mapping({"bias": {"vel_m_s": 0.1}}).ideal
    assert not sensor_config_from_mapping({"noise": {"accel_m_s2": 0.1}}).ideal
    assert sensor_config_from_mapping({"bias": {"pos_m": -2.5}}).bias["pos_m"] == -2.5   # bias may be < 0


@pytest.mark.parametrize("data, key, problem", [
    ([1], "sensors", "expected a mapping, got list"),
    ({"noise": {"gyro_rad_s": -0.1}}, "sensors.noise.gyro_rad_s", "-0.1 out of range: must be >= 0.0"),
    ({"noise": {"gyro": 0.1}}, "sensors.noise.gyro", None),
    ({"bias": {"pos_m": "1"}}, "sensors.bias.pos_m", "expected a number, got str '1'"),
    ({"bias": [0.1]}, "sensors.bias", "expected a mapping, got list"),
    ({"seed": -1}, "sensors.seed", None),
    ({"seed": 1.5}, "sensors.seed", None),
    ({"sigma": 1}, "sensors.sigma", None),
])
def test_config_from_mapping_names_the_bad_key(data, key, problem):
    with pytest.raises(ConfigError) as e:
        sensor_config_from_mapping(data)
    assert e.value.key == key
    if problem is not None:
        assert e.value.problem == problem
    with pytest.raises(ConfigError) as e:
        sensor_config_from_mapping(data, "scenario.sensors")
    assert e.value.key == "scenario." + key


def test_normal_blocks_pop_a_seeded_block_from_its_end():
    ref = np.random.default_rng(5).standard_normal(NormalBlocks.BLOCK).tolist()
    nb = NormalBlocks(5)
    assert NormalBlocks.BLOCK == 4096
    assert [nb.draw() for _ in range(3)] == ref[::-1][:3]
    for _ in range(NormalBlocks.BLOCK - 3):
        nb.draw()
    nxt = np.random.default_rng(5)
    nxt.standard_normal(NormalBlocks.BLOCK)
    assert nb.draw() == nxt.standard_normal(NormalBlocks.BLOCK).tolist()[-1]   # a fresh block


def test_ideal_measurement_is_the_state_unchanged():
    s = state()
    m = Sensors(SensorConfig()).measure(s)
    assert m.t == 1.25 and m.quat == s.quat
    assert (m.roll, m.pitch, m.yaw) == euler_from_quat(*s.quat)
    assert (m.rates_frd, m.accel_frd, m.pos_ned, m.vel_ned) == (s.rates_frd, s.accel_frd, s.pos_ned, s.vel_ned)
    assert all(isinstance(x, tuple) for x in (m.quat, m.rates_frd, m.accel_frd, m.pos_ned, m.vel_ned))


def test_bias_only_adds_and_draws_no_noise():
    bias = {**ZERO, "gyro_rad_s": 0.5, "pos_m": -1.0, "accel_m_s2": 0.25, "vel_m_s": 2.0}
    sens = Sensors(SensorConfig(noise=dict(ZERO), bias=bias, seed=3))
    m = sens.measure(state())
    assert m.rates_frd == pytest.approx((0.51, 0.52, 0.53))
    assert m.pos_ned == pytest.approx((0.0, 1.0, -4.0))
    assert m.accel_frd == pytest.approx((0.35, 0.45, -9.55))
    assert m.vel_ned == pytest.approx((2.5, 1.5, 2.25))
    # nothing drawn: the next draw is still the seeded block's first
    assert sens.noise.draw() == np.random.default_rng(3).standard_normal(NormalBlocks.BLOCK).tolist()[-1]


def test_noise_is_sigma_times_the_seeded_draws_in_channel_order():
    noise = {**ZERO, "gyro_rad_s": 0.1, "vel_m_s": 2.0}
    bias = {**ZERO, "gyro_rad_s": 1.0}
    m = Sensors(SensorConfig(noise=noise, bias=bias, seed=11)).measure(state())
    d = np.random.default_rng(11).standard_normal(NormalBlocks.BLOCK).tolist()[::-1]
    # channel order: attitude (no noise: no draws), gyro p q r, accel (none), pos (none), vel n e d
    assert m.rates_frd == pytest.approx((0.01 + 1.0 + 0.1 * d[0], 0.02 + 1.0 + 0.1 * d[1],
                                         0.03 + 1.0 + 0.1 * d[2]), rel=1e-12)
    assert m.vel_ned == pytest.approx((0.5 + 2 * d[3], -0.5 + 2 * d[4], 0.25 + 2 * d[5]), rel=1e-12)
    assert m.pos_ned == (1.0, 2.0, -3.0)
    # the seed argument overrides the file's seed
    m2 = Sensors(SensorConfig(noise=noise, bias=bias, seed=11), seed=12).measure(state())
    assert m2.rates_frd != m.rates_frd
    assert Sensors(SensorConfig(noise=noise, bias=bias, seed=4), seed=11).measure(state()) == m


def test_attitude_bias_rebuilds_the_quaternion_from_the_biased_angles():
    bias = {**ZERO, "attitude_rad": 0.05}
    m = Sensors(SensorConfig(noise=dict(ZERO), bias=bias)).measure(state())
    assert (m.roll, m.pitch, m.yaw) == pytest.approx((0.15, -0.15, 0.35), rel=1e-12)
    assert m.quat == pytest.approx(quat_from_euler(0.15, -0.15, 0.35), rel=1e-12)
    noise = {**ZERO, "attitude_rad": 0.01}
    m = Sensors(SensorConfig(noise=noise, bias=dict(ZERO), seed=2)).measure(state())
    d = np.random.default_rng(2).standard_normal(NormalBlocks.BLOCK).tolist()[::-1]
    assert (m.roll, m.pitch, m.yaw) == pytest.approx((0.1 + 0.01 * d[0], -0.2 + 0.01 * d[1],
                                                      0.3 + 0.01 * d[2]), rel=1e-12)
    assert m.quat == pytest.approx(quat_from_euler(m.roll, m.pitch, m.yaw), rel=1e-12)


def test_unit_noise_and_unit_bias_are_applied():
    noise = {**ZERO, "gyro_rad_s": 1.0}
    bias = {**ZERO, "pos_m": 1.0}
    m = Sensors(SensorConfig(noise=noise, bias=bias, seed=5)).measure(state())
    d = np.random.default_rng(5).standard_normal(NormalBlocks.BLOCK).tolist()[::-1]
    assert m.rates_frd == pytest.approx((0.01 + d[0], 0.02 + d[1], 0.03 + d[2]), rel=1e-12)
    assert m.pos_ned == pytest.approx((2.0, 3.0, -2.0))
