"""IMU delay, range and low-pass and the complementary attitude estimate (sitl_plant/estimator.py),
against hand-derived numbers; the sensors' estimator model end to end on a Vehicle."""
import math

import pytest

from sitl_plant.dynamics import VehicleState, quat_from_euler
from sitl_plant.estimator import AttitudeEstimator, lowpass_gain, quat_error_vector
from sitl_plant.sensors import sensor_config_from_mapping, Sensors
from sitl_plant.scenario import DEFAULTS

DT = 0.001
G2000 = math.radians(2000.0)          # 34.907 rad/s


def angle(qa, qb):
    e = quat_error_vector(qa, qb)
    return 2.0 * math.asin(min(1.0, 0.5 * math.sqrt(sum(c * c for c in e))))


def roll_quat(phi):
    return quat_from_euler(phi, 0.0, 0.0) if abs(phi) < math.pi / 2 else (
        math.cos(0.5 * phi), math.sin(0.5 * phi), 0.0, 0.0)


def run(est, rate, seconds, bias=0.0):
    """Constant roll rate from level: true attitude phi = rate t about x."""
    out = None
    for k in range(int(round(seconds / DT)) + 1):
        t = k * DT
        q = (math.cos(0.5 * rate * t), math.sin(0.5 * rate * t), 0.0, 0.0)
        out = (t, q, est.step(t, (rate + bias, 0.0, 0.0), (0.0, 0.0, -9.8), q))
    return out


def test_estimate_lags_by_the_imu_delay():
    # ideal gyro: the estimate is the attitude delay_s ago -> error = r d = 2 rad/s * 4 ms = 8 mrad
    # (the first 4 ms see the t = 0 sample, already turning: that start-up lead decays with tau,
    # e^-12 after 6 s)
    est = AttitudeEstimator(0.004, G2000, 160.0, 0.0, 0.0, 0.5)
    t, q, (q_hat, rates, _) = run(est, 2.0, 6.0)
    assert angle(q_hat, q) == pytest.approx(2.0 * 0.004, abs=1e-6)
    assert rates == pytest.approx((2.0, 0.0, 0.0))


def test_gyro_bias_leaves_b_tau():
    # at rest, bias b = 0.05 rad/s, tau = 0.5 s: 2 sin(theta/2) = b tau = 0.025 rad
    est = AttitudeEstimator(0.0, G2000, 160.0, 0.0, 0.0, 0.5)
    t, q, (q_hat, _, _) = run(est, 0.0, 6.0, bias=0.05)
    assert 2.0 * math.sin(0.5 * angle(q_hat, q)) == pytest.approx(0.025, rel=1e-3)


def test_gyro_saturates_at_2000_deg_s_and_the_estimate_falls_behind():
    # r = 40 rad/s > r_max = 34.907: rates read r_max; behind the (delay-free) truth by
    # 2 sin(theta/2) = (r - r_max) tau = 5.093 * 0.05 = 0.2547 rad
    est = AttitudeEstimator(0.0, G2000, 160.0, 0.0, 0.0, 0.05)
    t, q, (q_hat, rates, _) = run(est, 40.0, 1.0)
    assert rates[0] == pytest.approx(G2000, rel=1e-12) and G2000 == pytest.approx(34.907, abs=1e-3)
    assert 2.0 * math.sin(0.5 * angle(q_hat, q)) == pytest.approx((40.0 - G2000) * 0.05, rel=2e-3)


def test_gyro_low_pass_step_response_and_accel_range():
    # a rate step seen after the 4 ms delay, then y = r (1 - exp(-2 pi 40 t')) on the sample grid
    est = AttitudeEstimator(0.004, G2000, 16 * 9.80665, 40.0, 30.0, 0.5)
    est.step(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    out = []
    for k in range(1, 30):
        t = k * DT
        out.append(est.step(t, (1.0, 0.0, 0.0), (0.0, 0.0, -200.0), (1.0, 0.0, 0.0, 0.0)))
    n_after = 29 - 4                     # samples since the step reached the filter (t = 5 ms .. 29 ms)
    assert out[-1][1][0] == pytest.approx(1.0 - (1.0 - lowpass_gain(40.0, DT)) ** n_after, rel=1e-12)
    assert lowpass_gain(40.0, DT) == pytest.approx(1.0 - math.exp(-2 * math.pi * 40.0 * DT))
    assert out[3][1][0] == 0.0           # still inside the delay (t = 4 ms sees t = 0)
    ka = lowpass_gain(30.0, DT)         # +-16 g clip (from -9.8 at t = 0 to -200 clipped), filtered
    want = -16 * 9.80665 + (0.0 + 16 * 9.80665) * (1.0 - ka) ** n_after
    assert out[-1][2][2] == pytest.approx(want, rel=1e-12)


def test_sensors_estimator_model_and_ideal_model():
    st = VehicleState(0.0, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), quat_from_euler(0.1, 0.0, 0.0),
                      (50.0, 0.0, 0.0), (0.0,) * 4, (0.0,) * 4, (0.0, 0.0, -9.8))
    est = Sensors(sensor_config_from_mapping({"model": "estimator"}, "sensors", DEFAULTS["sensors"]))
    ideal = Sensors(sensor_config_from_mapping({"model": "ideal"}, "sensors", DEFAULTS["sensors"]))
    assert est.config.model == "estimator" and est.config.imu.gyro_range_deg_s == 2000.0
    assert est.measure(st).rates_frd[0] == pytest.approx(G2000)      # clipped
    assert ideal.measure(st).rates_frd[0] == 50.0                    # the truth
    assert ideal.measure(st).roll == pytest.approx(0.1)


def test_bad_sensor_keys_are_named():
    from sitl_plant.config_errors import ConfigError
    with pytest.raises(ConfigError) as e:
        sensor_config_from_mapping({"imu": {"delay_ms": 4}}, "sensors", DEFAULTS["sensors"])
    assert e.value.key == "sensors.imu.delay_ms"
    with pytest.raises(ConfigError) as e:
        sensor_config_from_mapping({"model": "ekf3"}, "sensors", DEFAULTS["sensors"])
    assert e.value.key == "sensors.model"
    with pytest.raises(ConfigError) as e:
        sensor_config_from_mapping({"imu": {"gyro_range_deg_s": 0}}, "sensors", DEFAULTS["sensors"])
    assert e.value.key == "sensors.imu.gyro_range_deg_s"
