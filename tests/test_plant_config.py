"""Scenario and airframe loaders: shipped files, clear errors naming the key, hypothesis fuzz."""
import math

import pytest
import yaml
from hypothesis import given, settings, strategies as st

from sitl_plant.airframe import airframe_from_mapping, load_airframe
from sitl_plant.config_errors import ConfigError
from sitl_plant.scenario import (DEFAULTS, load_scenario, scenario_from_mapping, scenario_names)


def test_shipped_scenarios_load():
    names = scenario_names()
    for n in ("hover", "scenario1", "scenario2", "scenario3"):
        assert n in names
    s1, s2, s3 = (load_scenario(n) for n in ("scenario1", "scenario2", "scenario3"))
    assert s1.liquid_kg == 8.0 and not s1.faults and s1.spray_rate_kg_s == 0.0
    assert s2.liquid_kg == 0.0
    assert [(e.t_s, e.motors, e.kind, e.magnitude) for e in s2.faults] == [
        (35.0, (2, 3), "gain", 0.8), (60.0, (2, 3), "bias", 0.10)]
    assert s3.faults == s2.faults and s3.liquid_kg == 8.0 and s3.spray_rate_kg_s == 0.04
    assert s3.liquid_at(35.0) == pytest.approx(6.6)
    h = load_scenario("hover")
    assert h.duration_s == 20.0 and h.liquid_kg == 0.0 and not h.faults and h.sensors.ideal
    for s in (s1, s2, s3):
        assert s.duration_s == pytest.approx(95.0, abs=5.0) and s.sensors.ideal
        assert s.initial_pos_ned == (0.0, 0.0, 0.0)


def test_defaults_landed_at_origin():
    s = scenario_from_mapping({})
    assert s.initial_pos_ned == (0.0, 0.0, 0.0) and s.initial_yaw_deg == 0.0
    assert s.tank.offset_frd_m == (0.0, 0.0, 0.15) and s.tank.lx_m == 0.25
    assert s.tank.damping_ratio == DEFAULTS["payload"]["tank"]["damping_ratio"]


@pytest.mark.parametrize("data, key", [
    ({"duraton_s": 5}, "duraton_s"),
    ({"duration_s": "long"}, "duration_s"),
    ({"duration_s": -1}, "duration_s"),
    ({"initial": {"pos_ned": [0, 0]}}, "initial.pos_ned"),
    ({"initial": {"pos_ned": [0, 0, 1]}}, "initial.pos_ned"),
    ({"initial": {"yaw": 3}}, "initial.yaw"),
    ({"payload": {"liquid_kg": -2}}, "payload.liquid_kg"),
    ({"payload": {"tank": {"lx_m": 0}}}, "payload.tank.lx_m"),
    ({"payload": {"tank": {"offset_frd_m": [0, 0, "x"]}}}, "payload.tank.offset_frd_m[2]"),
    ({"payload": {"tank": {"damping_ratio": 0}}}, "payload.tank.damping_ratio"),
    ({"payload": 5}, "payload"),
    ({"faults": {"t": 1}}, "faults"),
    ({"sensors": {"noise": {"gyro": 0.1}}}, "sensors.noise.gyro"),
    ({"sensors": {"noise": {"gyro_rad_s": -0.1}}}, "sensors.noise.gyro_rad_s"),
    ({"sensors": {"seed": 1.5}}, "sensors.seed"),
    ({"name": 3}, "name"),
])
def test_bad_scenarios_name_the_key(data, key):
    with pytest.raises(ConfigError) as e:
        scenario_from_mapping(data)
    assert e.value.key == key, str(e.value)


def test_bad_file_names_file_and_key(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("payload:\n  liquid_kg: lots\n")
    with pytest.raises(ConfigError, match=r"^payload.liquid_kg: expected a number") as e:
        load_scenario(p)
    assert e.value.where == f"{p}:2:3"                 # FILE:LINE:COL of the bad key
    p.write_text("payload: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML") as e:
        load_scenario(p)
    assert e.value.where == f"{p}:2:1" and "\n" not in str(e.value) and e.value.details
    with pytest.raises(ConfigError, match="no such scenario"):
        load_scenario("nonexistent_scenario")


def test_airframe_loader_errors():
    good = yaml.safe_load(open(load_airframe.__globals__["DEFAULT_AIRFRAME_PATH"]))
    assert airframe_from_mapping(good) == load_airframe()
    bad = dict(good, mass_kg=0)
    with pytest.raises(ConfigError, match=r"^airframe.mass_kg: "):
        airframe_from_mapping(bad)
    missing = {k: v for k, v in good.items() if k != "max_thrust_n"}
    with pytest.raises(ConfigError, match="airframe.max_thrust_n: required"):
        airframe_from_mapping(missing)
    with pytest.raises(ConfigError, match="airframe.wings"):
        load_airframe(overrides={"wings": 2})
    assert load_airframe(overrides={"mass_kg": 30.0}).mass_kg == 30.0


def test_airframe_rotor_reaction_option_is_a_validated_boolean():
    good = yaml.safe_load(open(load_airframe.__globals__["DEFAULT_AIRFRAME_PATH"]))
    assert good["rotor_reaction_torque"] is True and load_airframe().rotor_reaction_torque
    assert load_airframe(overrides={"rotor_reaction_torque": False}).rotor_reaction_torque is False
    for bad in (1, "yes", None):
        with pytest.raises(ConfigError, match=r"^airframe.rotor_reaction_torque: expected true or false"):
            airframe_from_mapping(dict(good, rotor_reaction_torque=bad))
    with pytest.raises(ConfigError, match="airframe.rotor_reaction_torque: required"):
        airframe_from_mapping({k: v for k, v in good.items() if k != "rotor_reaction_torque"})


# Valid scenarios by construction (ranges from sitl_plant/scenario.py), so the success branch is
# reached every time; then one leaf replaced by a bad value (NaN, inf, huge, out of range, wrong
# type), so the error branch is reached every time, naming that leaf.
HYP = settings(derandomize=True, max_examples=150, deadline=None)


def num(lo, hi):
    return st.one_of(st.sampled_from([lo, hi]), st.floats(lo, hi, allow_nan=False, allow_infinity=False))


fault = st.one_of(
    st.fixed_dictionaries({"t": num(0.0, 100.0), "motors": st.lists(st.integers(1, 4), min_size=1, max_size=4,
                                                                      unique=True),
                           "kind": st.just("gain"), "magnitude": num(1e-3, 1.0)}),
    st.fixed_dictionaries({"t": num(0.0, 100.0), "motors": st.integers(1, 4), "kind": st.just("loe"),
                           "magnitude": num(0.0, 1.0), "offset_n": num(-5.0, 5.0)}),
    st.fixed_dictionaries({"t": num(0.0, 100.0), "motors": st.integers(1, 4),
                           "kind": st.sampled_from(["off", "clear"])}),
)
valid_scenario = st.fixed_dictionaries({
    "name": st.text(max_size=8), "description": st.text(max_size=8),
    "duration_s": num(1e-3, 1e6),
    "initial": st.fixed_dictionaries({"pos_ned": st.tuples(num(-1e6, 1e6), num(-1e6, 1e6), num(-1e6, 0.0)).map(list),
                                      "yaw_deg": num(-360.0, 360.0)}),
    "payload": st.fixed_dictionaries({
        "liquid_kg": num(0.0, 1000.0), "spray_rate_kg_s": num(0.0, 100.0), "spray_start_s": num(0.0, 1e6),
        "tank": st.fixed_dictionaries({"lx_m": num(0.01, 5.0), "ly_m": num(0.01, 5.0),
                                       "offset_frd_m": st.lists(num(-2.0, 2.0), min_size=3, max_size=3),
                                       "damping_ratio": num(1e-3, 1.0)})}),
    "faults": st.lists(fault, max_size=3),
})
# (path, bad values) for every numeric leaf: each value is outside that leaf's range or not a number
BAD = {
    ("duration_s",): [0.0, -1.0, 1e6 + 1, math.nan, math.inf],
    ("initial", "yaw_deg"): [360.5, -360.5, math.nan, -math.inf],
    ("payload", "liquid_kg"): [-1e-9, 1000.5, math.nan, math.inf, 1e308],
    ("payload", "spray_rate_kg_s"): [-0.1, 100.5, math.nan],
    ("payload", "spray_start_s"): [-0.1, math.nan, -math.inf],
    ("payload", "tank", "lx_m"): [0.0, 5.5, math.nan],
    ("payload", "tank", "ly_m"): [0.005, 6.0, math.inf],
    ("payload", "tank", "damping_ratio"): [0.0, 1.5, math.nan],
}
bad_leaf = st.sampled_from(sorted(BAD)).flatmap(
    lambda path: st.tuples(st.just(path), st.sampled_from(BAD[path] + [True, "1", None, [1.0]])))


@HYP
@given(valid_scenario)
def test_valid_scenarios_load_with_every_value_in_place(data):
    s = scenario_from_mapping(data)
    pay, tank = data["payload"], data["payload"]["tank"]
    assert s.duration_s == data["duration_s"] and s.initial_yaw_deg == data["initial"]["yaw_deg"]
    assert s.initial_pos_ned == tuple(data["initial"]["pos_ned"])
    assert (s.liquid_kg, s.spray_rate_kg_s, s.spray_start_s) == (pay["liquid_kg"], pay["spray_rate_kg_s"],
                                                                  pay["spray_start_s"])
    assert (s.tank.lx_m, s.tank.ly_m, s.tank.damping_ratio) == (tank["lx_m"], tank["ly_m"], tank["damping_ratio"])
    assert s.tank.offset_frd_m == tuple(tank["offset_frd_m"])
    assert [e.t_s for e in s.faults] == sorted(f["t"] for f in data["faults"])
    assert len(s.faults) == len(data["faults"])


@HYP
@given(valid_scenario, bad_leaf)
def test_one_bad_leaf_is_a_config_error_naming_it(data, bad):
    path, value = bad
    node = data
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    with pytest.raises(ConfigError) as e:
        scenario_from_mapping(data)
    assert e.value.key == ".".join(path) and e.value.problem


@HYP
@given(valid_scenario, st.sampled_from([[0.0, 0.0, 0.1], [0.0, 0.0, 1e-9]]))
def test_a_start_below_the_ground_is_a_config_error(data, pos):
    data["initial"]["pos_ned"] = pos
    with pytest.raises(ConfigError, match="below the ground") as e:
        scenario_from_mapping(data)
    assert e.value.key == "initial.pos_ned"
