"""Plausibility bounds of the plant's airframe and load (sitl_plant/plausibility.py, issue 20 item 3).

Hand-derived edges at airframe.yaml: m = 26.8 kg, g = 9.8, d = 0.74 m (l = 0.5233 m), R = 0.381 m,
K = 120 N per motor (T/W = 480/262.64 = 1.8276), omega_max = 291.33 + 68.74 = 360.07 rad/s (tip
137.2 m/s), T_m = 0.02 s, max_step_s = 0.001 s.
"""
import math

import pytest
from hypothesis import given, settings, strategies as st

from sitl_plant.airframe import load_airframe
from sitl_plant.config_errors import ConfigError, load_yaml
from sitl_plant.scenario import load_scenario, scenario_from_mapping, scenario_names

# key, accepted values, refused values, what the refusal says
EDGES = [
    ("mass_kg", (19.2, 26.8, 38.4), (4.0, 40.0), "thrust-to-weight"),     # T/W 10 at 4.898 kg, 1.25 at 39.18
    ("mass_kg", (), (0.019, 1001.0, 1e12), "must be in [0.02, 1000] kg"),
    ("gravity_m_s2", (9.7, 10.0), (9.69, 10.01, 1.62), "must be in [9.7, 10] m/s^2"),
    ("arm_length_m", (0.6, 2.0), (5.01,), "must be in [0.03, 5] m"),
    ("arm_length_m", (), (0.5,), "rotor_radius_m"),                       # R 0.381 > 0.5/sqrt(2) = 0.354
    ("rotor_radius_m", (0.01, 0.523), (0.0099, 0.524), "must be in [0.01, 0.5233] m"),
    # sqrt(J/26.8) in [0.074, 1.121] m: J in [0.1468, 33.68]; J_i <= J_j + J_k
    ("inertia_kg_m2", ([0.15, 0.15, 0.3], [2.28, 2.28, 3.857], [20.0, 20.0, 33.0]),
     ([0.14, 2.28, 3.857], [34.0, 34.0, 34.0]), "radius of gyration"),
    ("inertia_kg_m2", ([2.28, 2.28, 4.55],), ([2.28, 2.28, 4.6], [6.2, 2.28, 3.857]), "J_i <= J_j + J_k"),
    ("max_thrust_n", (82.1, 656.5), (82.0, 656.7, 1e12), "thrust-to-weight 4 max_thrust_n/(mass_kg gravity_m_s2)"),
    # tip speed (C_R + 68.74) 0.381 <= 308.7 m/s: C_R <= 741.5 rad/s
    ("motor_gain_rad_s", (291.33, 741.0), (742.0,), "tip speed"),
    ("motor_time_constant_s", (0.002, 0.02, 0.12, 1.0), (0.0019, 1.01), "must be in [0.002, 1] s"),
]


def override(key, value):
    return load_airframe(overrides={key: value})


@pytest.mark.parametrize("key, inside, outside, says", EDGES)
def test_each_airframe_bound_accepts_inside_and_refuses_outside_naming_the_key(key, inside, outside, says):
    for v in inside:
        assert getattr(override(key, v), key) == (tuple(v) if isinstance(v, list) else v)
    for v in outside:
        with pytest.raises(ConfigError) as e:
            override(key, v)
        named = e.value.key.startswith(f"airframe.{key}") or key in e.value.problem   # or a bound reading it
        assert named and says in str(e.value), (v, str(e.value))
        assert "must be in " in e.value.problem and "\n" not in str(e.value)


def test_the_motor_lag_must_be_integrable_by_the_rk4_step():
    # 0.005 s steps: T_m >= 0.005/2.785 = 0.001795 s (and the 2 ms floor)
    assert load_airframe(overrides={"max_step_s": 0.005, "motor_time_constant_s": 0.002})
    with pytest.raises(ConfigError) as e:
        load_airframe(overrides={"max_step_s": 0.01, "motor_time_constant_s": 0.003})   # needs 3.59 ms
    assert e.value.key == "airframe.motor_time_constant_s" and "[0.003591, inf] s" in e.value.problem


def test_the_shipped_airframe_and_scenarios_are_plausible():
    load_airframe()
    for name in scenario_names():
        load_scenario(name)


def test_a_liquid_load_the_rotors_cannot_lift_is_refused():
    # 4*120/9.8 - 26.8 = 22.18 kg; with max_thrust_n 150 N: 4*150/9.8 - 26.8 = 34.42 kg
    assert scenario_from_mapping({"payload": {"liquid_kg": 22.1}}).liquid_kg == 22.1
    with pytest.raises(ConfigError) as e:
        scenario_from_mapping({"payload": {"liquid_kg": 22.2}})
    assert e.value.key == "payload.liquid_kg" and "[0, 22.18) kg" in e.value.problem
    sc = scenario_from_mapping({"payload": {"liquid_kg": 30.0}, "airframe": {"max_thrust_n": 150.0}})
    assert sc.liquid_kg == 30.0


def test_the_issues_absurd_airframes_from_a_scenario_name_the_key(tmp_path):
    f = tmp_path / "absurd.yaml"
    f.write_text("name: absurd\nairframe:\n  mass_kg: 1e12\n")        # 1e12: a number (YAML 1.2)
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    assert str(e.value) == ("airframe.mass_kg: must be in [0.02, 1000] kg (a 27 g Crazyflie 2.1 to a "
                            "600 kg passenger multirotor), got 1e+12")
    assert e.value.where is None or e.value.where.startswith(str(f))
    assert load_yaml("a: 1e12\nb: '1e3'\nc: 3\n") == {"a": 1e12, "b": "1e3", "c": 3}


BOUNDED = ["mass_kg", "gravity_m_s2", "arm_length_m", "rotor_radius_m", "max_thrust_n", "motor_gain_rad_s",
           "motor_idle_rad_s", "motor_time_constant_s", "max_step_s"]


@given(st.sampled_from(BOUNDED + ["inertia_kg_m2"]),
       st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.floats(-3, 13).map(lambda e: 10.0 ** e)))
@settings(max_examples=300, deadline=None)
def test_any_airframe_value_is_accepted_inside_or_refused_naming_a_key(key, value):
    v = [value, 2.28, 3.857] if key == "inertia_kg_m2" else value
    try:
        af = override(key, v)
    except ConfigError as e:        # anything else (a traceback) fails the test
        assert e.key.startswith("airframe.") and "\n" not in str(e)
        assert e.key.startswith(f"airframe.{key}") or key in e.problem, str(e)
        return
    assert 1.25 <= af.thrust_to_weight(af.mass_kg) <= 10.0 and 0.02 <= af.mass_kg <= 1000.0
    assert af.omega_max_rad_s * af.rotor_radius_m <= 0.9 * 343.0
    assert math.isfinite(af.motor_time_constant_s)
