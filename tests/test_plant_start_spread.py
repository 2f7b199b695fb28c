"""Seeded start spread and the --sensor-noise override (sitl_plant.scenario, `sitl-plant run`)."""
import math

import pytest

from sitl_plant.config_errors import ConfigError
from sitl_plant.scenario import load_scenario, vary_initial, with_sensor_noise


def test_zero_spread_keeps_the_scenario():
    sc = load_scenario("scenario1")
    assert vary_initial(sc, 5, 0.0, 0.0) is sc


def test_spread_is_seeded_bounded_and_keeps_the_height():
    sc = load_scenario("hover")
    starts = [vary_initial(sc, seed, 0.05, 2.0) for seed in range(40)]
    again = [vary_initial(sc, seed, 0.05, 2.0) for seed in range(40)]
    assert [s.initial_pos_ned for s in starts] == [s.initial_pos_ned for s in again]
    offsets = [math.hypot(s.initial_pos_ned[0], s.initial_pos_ned[1]) for s in starts]
    yaws = [s.initial_yaw_deg for s in starts]
    assert max(offsets) <= 0.05 and max(abs(y) for y in yaws) <= 2.0
    assert all(s.initial_pos_ned[2] == sc.initial_pos_ned[2] for s in starts)
    # the seeds really differ, and fill most of the disc and the yaw range
    assert len({s.initial_pos_ned for s in starts}) == 40
    assert max(offsets) > 0.04 and min(yaws) < -1.5 and max(yaws) > 1.5
    # other fields untouched
    assert starts[0].faults == sc.faults and starts[0].liquid_kg == sc.liquid_kg


def test_spread_rejects_negative():
    with pytest.raises(ValueError):
        vary_initial(load_scenario("hover"), 0, -0.1, 0.0)


def test_sensor_noise_replaces_given_channels_keeps_bias_and_seed():
    sc = load_scenario("scenario3_noisy")
    out = with_sensor_noise(sc, {"attitude_rad": 0.01})
    assert out.sensors.noise["attitude_rad"] == 0.01
    assert out.sensors.noise["gyro_rad_s"] == sc.sensors.noise["gyro_rad_s"]
    assert out.sensors.seed == sc.sensors.seed and dict(out.sensors.bias) == dict(sc.sensors.bias)


@pytest.mark.parametrize("noise, key", [({"foo": 1.0}, "foo"), ({"pos_m": -1.0}, "pos_m")])
def test_sensor_noise_bad_channel_or_value_names_it(noise, key):
    with pytest.raises(ConfigError, match=key):
        with_sensor_noise(load_scenario("hover"), noise)
