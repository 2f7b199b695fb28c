"""Wind (sitl_plant/wind.py, scenario ``wind:``): MIL-F-8785C low-altitude Dryden intensities and
scales by hand, the statistics of the seeded stream, and the vehicle drifting with the air."""
import math
import statistics

import pytest

from sitl_plant.airframe import load_airframe
from sitl_plant.config_errors import ConfigError
from sitl_plant.scenario import scenario_from_mapping
from sitl_plant.vehicle import Vehicle
from sitl_plant.wind import Wind, WindConfig, dryden_low_altitude


def test_dryden_low_altitude_by_hand():
    # W20 = 15 kt = 7.72 m/s ("light"), h = 5 m = 16.404 ft: k = 0.177 + 0.000823*16.404 = 0.190501
    # sigma_w = 0.772 m/s, sigma_u = 0.772 / k^0.4 = 0.772 / 0.515179 = 1.49851 m/s,
    # L_u = 16.404 ft / k^1.2 = 119.97 ft = 36.567 m, L_w = h = 5 m
    sh, sv, lh, lv = dryden_low_altitude(7.72, 5.0)
    assert (sh, sv, lh, lv) == (pytest.approx(1.49851, rel=1e-5), pytest.approx(0.772, rel=1e-12),
                                pytest.approx(36.5674, rel=1e-5), pytest.approx(5.0, rel=1e-12))
    # below 10 ft the model is held at 10 ft: L_w = 3.048 m
    assert dryden_low_altitude(7.72, 1.0)[3] == pytest.approx(3.048, rel=1e-12)
    assert dryden_low_altitude(0.0, 5.0)[:2] == (0.0, 0.0)


def _stream(seed, n=200_000, h=0.05):
    w = Wind(WindConfig((5.0, 0.0, 0.0), 7.72, 5.0, 0), seed=seed)
    return w, [w.step(h) for _ in range(n)]


def test_wind_statistics_for_a_seed():
    # mean wind 5 m/s north advects the gusts: correlation times L/V = 7.31 s (horizontal), 1.0 s
    # (vertical). 10 000 s of it: ~680 independent horizontal samples, so the sample sigma is within
    # ~3 % and the lag-(L/V) autocorrelation close to e^-1 = 0.368.
    h = 0.05
    w, xs = _stream(7)
    for axis, mean in enumerate((5.0, 0.0, 0.0)):
        s = [x[axis] for x in xs]
        m, sd = statistics.fmean(s), statistics.pstdev(s)
        assert m == pytest.approx(mean, abs=0.2)
        assert sd == pytest.approx(w.sigma[axis], rel=0.05)
        lag = round(w.length_m[axis] / 5.0 / h)
        c = sum((s[i] - m) * (s[i + lag] - m) for i in range(len(s) - lag)) / (len(s) - lag) / sd ** 2
        assert c == pytest.approx(math.exp(-1.0), abs=0.04)


def test_a_seed_reproduces_the_stream_and_another_does_not():
    a = Wind(WindConfig((0.0, 0.0, 0.0), 7.72, 5.0, 0), seed=3)
    b = Wind(WindConfig((0.0, 0.0, 0.0), 7.72, 5.0, 0), seed=3)
    c = Wind(WindConfig((0.0, 0.0, 0.0), 7.72, 5.0, 0), seed=4)
    sa = [a.step(0.001) for _ in range(100)]
    assert sa == [b.step(0.001) for _ in range(100)]
    assert sa != [c.step(0.001) for _ in range(100)]
    # calm air: no draws, always the mean
    calm = Wind(WindConfig((1.0, -2.0, 0.5), 0.0, 5.0, 0), seed=3)
    assert [calm.step(0.001) for _ in range(3)] == [(1.0, -2.0, 0.5)] * 3


def test_scenario_wind_keys_are_validated():
    sc = scenario_from_mapping({"wind": {"mean_ned_m_s": [3, 0, 0], "turbulence_w20_m_s": 7.72}})
    assert sc.wind == WindConfig((3.0, 0.0, 0.0), 7.72, 5.0, 0) and sc.wind.active
    assert not scenario_from_mapping({}).wind.active
    with pytest.raises(ConfigError, match=r"^wind.gusts: unknown key"):
        scenario_from_mapping({"wind": {"gusts": 1}})
    with pytest.raises(ConfigError, match=r"^wind.turbulence_w20_m_s: -1.0 out of range"):
        scenario_from_mapping({"wind": {"turbulence_w20_m_s": -1.0}})
    with pytest.raises(ConfigError, match=r"^wind.mean_ned_m_s: expected 3 numbers"):
        scenario_from_mapping({"wind": {"mean_ned_m_s": [1, 2]}})


def test_vehicle_drifts_with_a_steady_wind():
    # hovering at fixed throttle in a 5 m/s wind towards the south: the air drags it south (its
    # accelerometer reads the drag at the air-relative speed) and it picks up the wind's speed
    af = load_airframe()
    v = Vehicle(af, scenario_from_mapping({"initial": {"pos_ned": [0, 0, -1000]},
                                           "wind": {"mean_ned_m_s": [-5.0, 0.0, 0.0]}}))
    v.set_armed(True)
    v.set_throttle([af.hover_throttle(v.total_mass)] * 4)
    v.advance(1.5)                    # the motors reach hover speed (torque-limited: ~0.8 s)
    st = v.state
    u = st.vel_ned[0] + 5.0           # air-relative speed, m/s north
    drag = af.rotor_drag_coeff * sum(st.omega_motor) * u + 0.5 * 1.225 * 0.25 * abs(u) * u
    assert u > 4.0 and st.accel_frd[0] == pytest.approx(-drag / af.mass_kg, rel=1e-3)
    for _ in range(200):              # 20 s, 2.3 time constants m / (c_H sum omega) = 8.6 s
        v.advance(0.1)
    assert not v.landed and -5.0 < v.state.vel_ned[0] < -4.0 and v.model.wind_ned == (-5.0, 0.0, 0.0)


def test_vehicle_turbulence_follows_both_seeds():
    sc = scenario_from_mapping({"initial": {"pos_ned": [0, 0, -30]},
                                "wind": {"turbulence_w20_m_s": 7.72, "seed": 2}})
    runs = []
    for seed in (0, 0, 1):
        v = Vehicle(load_airframe(), sc, seed=seed)
        v.advance(0.05)
        runs.append(v.model.wind_ned)
    assert runs[0] == runs[1] and runs[0] != runs[2]
