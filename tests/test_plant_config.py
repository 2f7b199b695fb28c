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


json_leaf = st.one_of(st.none(), st.booleans(), st.integers(-10, 200), st.floats(allow_nan=True),
                      st.text(max_size=5))
json_val = st.recursive(json_leaf, lambda c: st.one_of(st.lists(c, max_size=4),
                                                      st.dictionaries(st.text(max_size=8), c, max_size=4)),
                        max_leaves=10)
keys = st.sampled_from(["name", "description", "duration_s", "initial", "payload", "faults",
                        "sensors", "bogus"])
sub = st.fixed_dictionaries({}, optional={
    "initial": st.fixed_dictionaries({}, optional={"pos_ned": json_val, "yaw_deg": json_val}),
    "payload": st.fixed_dictionaries({}, optional={
        "liquid_kg": json_val, "spray_rate_kg_s": json_val,
        "tank": st.dictionaries(st.sampled_from(["lx_m", "ly_m", "offset_frd_m", "damping_ratio"]),
                                json_val)}),
    "faults": st.lists(st.dictionaries(st.sampled_from(["t", "motors", "kind", "magnitude", "offset_n"]),
                                       json_val), max_size=3),
    "duration_s": json_val,
})


@settings(max_examples=200, deadline=None)
@given(data=st.one_of(st.dictionaries(keys, json_val, max_size=5), sub))
def test_loader_either_loads_or_raises_config_error(data):
    try:
        s = scenario_from_mapping(data)
    except ConfigError as e:
        assert e.key is not None and e.problem
        return
    length_s = s.duration_s   # scenario length (simulated), not a timing measurement
    assert math.isfinite(length_s) and length_s > 0
    assert s.liquid_kg >= 0.0 and all(0.0 <= e.t_s for e in s.faults)
    assert [e.t_s for e in s.faults] == sorted(e.t_s for e in s.faults)
