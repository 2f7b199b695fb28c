"""Scenario and airframe loaders: shipped files, clear errors naming the key, hypothesis fuzz."""
import math

import pytest
import yaml
from hypothesis import given, settings, strategies as st

from sitl_plant.airframe import DEFAULT_AIRFRAME_PATH, airframe_from_mapping, load_airframe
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
    good = yaml.safe_load(DEFAULT_AIRFRAME_PATH.read_text())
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
    good = yaml.safe_load(DEFAULT_AIRFRAME_PATH.read_text())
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
        "liquid_kg": num(0.0, 22.0),   # what airframe.yaml lifts: 4*120/9.8 - 26.8 = 22.18 kg
        "spray_rate_kg_s": num(0.0, 100.0), "spray_start_s": num(0.0, 1e6),
        "tank": st.fixed_dictionaries({"lx_m": num(0.01, 5.0), "ly_m": num(0.01, 5.0),
                                       "offset_frd_m": st.lists(num(-2.0, 2.0), min_size=3, max_size=3),
                                       "damping_ratio": num(1e-3, 1.0)})}),
    "faults": st.lists(fault, max_size=3),
})
# (path, bad values) for every numeric leaf: each value is outside that leaf's range or not a number
BAD = {
    ("duration_s",): [0.0, -1.0, 1e6 + 1, math.nan, math.inf],
    ("initial", "yaw_deg"): [360.5, -360.5, math.nan, -math.inf],
    ("payload", "liquid_kg"): [-1e-9, 22.2, 1000.5, math.nan, math.inf, 1e308],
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


# ------------------------------------------------------------------ by hand (issue 12)
import dataclasses  # noqa: E402

from sitl_plant import config_errors as ce  # noqa: E402
from sitl_plant.airframe import MOTOR_LAYOUT, with_changes  # noqa: E402
from paper_model import PAPER_EXTRA_KEYS  # noqa: E402

ROUND_AF = {"mass_kg": 20.0, "gravity_m_s2": 10.0, "inertia_kg_m2": [1.0, 2.0, 3.0], "arm_length_m": math.sqrt(2.0),
            "drag_torque_coeff": 1e-4, "motor_gain_rad_s": 80.0, "motor_idle_rad_s": 20.0,
            "motor_time_constant_s": 0.02, "rotor_inertia_kg_m2": 0.01, "yaw_torque_limit_nm": 4.0,
            "max_thrust_n": 100.0, "max_step_s": 0.001, "rotor_reaction_torque": False, **PAPER_EXTRA_KEYS}


def test_airframe_derived_numbers_by_hand():
    af = airframe_from_mapping(ROUND_AF)
    assert af.inertia_kg_m2 == (1.0, 2.0, 3.0) and af.rotor_reaction_torque is False
    assert af.omega_max_rad_s == 100.0                       # C_R + omega_b
    assert af.thrust_coeff == pytest.approx(0.01)            # K / 100^2
    assert af.yaw_moment_per_thrust_m == pytest.approx(0.01)  # C_m / c_T
    assert af.moment_arm_m == pytest.approx(1.0)             # d / sqrt(2)
    assert af.idle_thrust_n == pytest.approx(4.0)            # 0.01 * 20^2
    assert af.roll_pitch_torque_max_nm == pytest.approx(200.0)
    assert af.yaw_torque_physical_max_nm == pytest.approx(2.0)
    assert af.hover_speed_rad_s(40.0) == pytest.approx(100.0)   # sqrt(40 * 10 / 4 / 0.01)
    assert af.hover_throttle(40.0) == pytest.approx(1.0)         # (100 - 20) / 80
    assert af.hover_throttle(10.0) == pytest.approx((50.0 - 20.0) / 80.0)
    assert af.thrust_to_weight(20.0) == pytest.approx(2.0)      # 400 / 200
    for i, want in zip((1, 2, 3, 4), [(1.0, 1.0, 0.0), (-1.0, -1.0, 0.0), (1.0, -1.0, 0.0), (-1.0, 1.0, 0.0)]):
        assert af.motor_position_frd(i) == pytest.approx(want)
    assert MOTOR_LAYOUT == ((1, 1, 1), (-1, -1, 1), (1, -1, -1), (-1, 1, -1))   # PX4 quad X, Eq. 1
    assert with_changes(af, mass_kg=30.0).mass_kg == 30.0 and af.mass_kg == 20.0


# key, the smallest accepted value, a refused value and its problem
AF_EDGES = [
    ("mass_kg", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("gravity_m_s2", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("arm_length_m", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("drag_torque_coeff", 0.0, -1e-9, "-1e-09 out of range: must be >= 0.0"),
    ("motor_gain_rad_s", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("motor_idle_rad_s", 0.0, -1e-9, "-1e-09 out of range: must be >= 0.0"),
    ("motor_time_constant_s", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("rotor_inertia_kg_m2", 0.0, -1e-9, "-1e-09 out of range: must be >= 0.0"),
    ("yaw_torque_limit_nm", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("max_thrust_n", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("max_step_s", 0.01, 0.0101, "0.0101 out of range: must be <= 0.01"),
    ("max_step_s", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("inertia_kg_m2", [1e-9, 1.0, 1.0], [1.0, 1e-10, 1.0], "1e-10 out of range: must be >= 1e-09"),
    ("rotor_reaction_torque", True, 1, "expected true or false, got int 1"),
    ("motor_torque_limit_nm", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("motor_brake_torque_nm", 0.0, -1e-9, "-1e-09 out of range: must be >= 0.0"),
    ("rotor_h_force_ratio", 0.0, -1e-9, "-1e-09 out of range: must be >= 0.0"),
    ("rotor_radius_m", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("rotor_solidity_lift_slope", 0.0, -1e-9, "-1e-09 out of range: must be >= 0.0"),
    ("air_density_kg_m3", 1e-9, 0.0, "0.0 out of range: must be > 0.0"),
    ("body_drag_area_m2", [0.0, 0.0, 0.0], [0.0, -1e-9, 0.0], "-1e-09 out of range: must be >= 0.0"),
    ("aerodynamics", True, 0, "expected true or false, got int 0"),
    ("motor_model", "torque_limited", "lag", "'lag' is not one of torque_limited, first_order"),
]


@pytest.mark.parametrize("key, ok, bad, problem", AF_EDGES)
def test_airframe_range_edges(key, ok, bad, problem):
    assert getattr(airframe_from_mapping({**ROUND_AF, key: ok}), key) == (tuple(ok) if isinstance(ok, list) else ok)
    with pytest.raises(ConfigError) as e:
        airframe_from_mapping({**ROUND_AF, key: bad}, "af")
    want_key = f"af.{key}[1]" if key in ("inertia_kg_m2", "body_drag_area_m2") else f"af.{key}"
    assert (e.value.key, e.value.problem) == (want_key, problem)


def test_airframe_mapping_and_file_errors(tmp_path):
    short = dict(ROUND_AF)
    del short["max_step_s"]
    with pytest.raises(ConfigError) as e:
        airframe_from_mapping(short)
    assert (e.value.key, e.value.problem) == ("airframe.max_step_s", "required key is missing")
    with pytest.raises(ConfigError) as e:
        airframe_from_mapping([1])
    assert e.value.key == "airframe"
    f = tmp_path / "af.yaml"
    f.write_text(yaml.safe_dump(ROUND_AF))
    assert load_airframe(f) == airframe_from_mapping(ROUND_AF)
    assert load_airframe(str(f), {"mass_kg": 25.0}).mass_kg == 25.0
    with pytest.raises(ConfigError) as e:
        load_airframe(f, {"mass": 25.0})
    assert (e.value.key, e.value.problem) == ("airframe.mass", "unknown key")
    with pytest.raises(ConfigError) as e:
        load_airframe(f, {"mass_kg": -1.0})
    assert e.value.key == "airframe.mass_kg"
    f.write_text("mass_kg: [1\n")
    with pytest.raises(ConfigError) as e:
        load_airframe(f)
    assert e.value.key == str(f) and e.value.problem.startswith("not valid YAML: ")
    f.write_text("- 1\n")
    with pytest.raises(ConfigError) as e:
        load_airframe(f)
    assert (e.value.key, e.value.problem) == (str(f), "expected a mapping, got list")
    assert load_airframe(None) == load_airframe()


def test_scenario_defaults_field_by_field():
    s = scenario_from_mapping(None)
    assert (s.name, s.description, s.duration_s, s.initial_pos_ned, s.initial_yaw_deg) == (
        "unnamed", "", 20.0, (0.0, 0.0, 0.0), 0.0)
    assert (s.liquid_kg, s.spray_rate_kg_s, s.spray_start_s, s.faults, s.source) == (0.0, 0.0, 0.0, [], "")
    assert s.tank == dataclasses.replace(s.tank, lx_m=0.25, ly_m=0.25, offset_frd_m=(0.0, 0.0, 0.15),
                                         damping_ratio=0.05)
    assert s.sensors.ideal and s.sensors.seed == 0


def test_liquid_at_by_hand():
    s = scenario_from_mapping({"payload": {"liquid_kg": 10.0, "spray_rate_kg_s": 0.5, "spray_start_s": 4.0}})
    assert [s.liquid_at(t) for t in (0.0, 4.0, 6.0, 24.0, 30.0)] == [10.0, 10.0, 9.0, 0.0, 0.0]


def test_scenario_merge_keeps_defaults_beside_a_partial_section():
    s = scenario_from_mapping({"payload": {"tank": {"lx_m": 0.5}}, "initial": None, "name": "x"})
    assert (s.tank.lx_m, s.tank.ly_m, s.tank.damping_ratio, s.name) == (0.5, 0.25, 0.05, "x")
    assert s.initial_pos_ned == (0.0, 0.0, 0.0)
    s = scenario_from_mapping({"sensors": {"seed": 4}})        # sensors is passed whole, not merged
    assert s.sensors.seed == 4
    with pytest.raises(ConfigError) as e:
        scenario_from_mapping({"payload": {"tank": {"lz_m": 0.5}}})
    assert e.value.key == "payload.tank.lz_m"
    assert DEFAULTS["payload"]["tank"]["lx_m"] == 0.25           # the defaults are not changed by a load


SC_EDGES = [
    ({"duration_s": 1e6}, {"duration_s": 0.0}, "duration_s", "0.0 out of range: must be > 0.0"),
    ({"duration_s": 1e-9}, {"duration_s": 1.1e6}, "duration_s", "1100000.0 out of range: must be <= 1000000.0"),
    ({"initial": {"pos_ned": [-1e6, 1e6, 0.0]}}, {"initial": {"pos_ned": [0, 0, 1e-9]}}, "initial.pos_ned",
     "z = 1e-09 is below the ground (NED, ground z = 0)"),
    ({"initial": {"pos_ned": [0, 0, -1e6]}}, {"initial": {"pos_ned": [1.1e6, 0, 0]}}, "initial.pos_ned[0]",
     "1100000.0 out of range: must be <= 1000000.0"),
    ({"initial": {"yaw_deg": -360}}, {"initial": {"yaw_deg": 360.5}}, "initial.yaw_deg",
     "360.5 out of range: must be <= 360.0"),
    ({"initial": {"yaw_deg": 360}}, {"initial": {"yaw_deg": -361}}, "initial.yaw_deg",
     "-361.0 out of range: must be >= -360.0"),
    ({"payload": {"tank": {"lx_m": 0.01}}}, {"payload": {"tank": {"lx_m": 0.009}}}, "payload.tank.lx_m",
     "0.009 out of range: must be >= 0.01"),
    ({"payload": {"tank": {"ly_m": 5.0}}}, {"payload": {"tank": {"ly_m": 5.1}}}, "payload.tank.ly_m",
     "5.1 out of range: must be <= 5.0"),
    ({"payload": {"tank": {"offset_frd_m": [-2, 2, 0]}}}, {"payload": {"tank": {"offset_frd_m": [0, 0, 2.1]}}},
     "payload.tank.offset_frd_m[2]", "2.1 out of range: must be <= 2.0"),
    ({"payload": {"tank": {"damping_ratio": 1.0}}}, {"payload": {"tank": {"damping_ratio": 0.0}}},
     "payload.tank.damping_ratio", "0.0 out of range: must be > 0.0"),
    ({"payload": {"liquid_kg": 22.0}}, {"payload": {"liquid_kg": 1001}}, "payload.liquid_kg",
     "1001.0 out of range: must be <= 1000.0"),
    ({"payload": {"liquid_kg": 22.17}}, {"payload": {"liquid_kg": 22.2}}, "payload.liquid_kg",   # 4*120/9.8 - 26.8
     "must be in [0, 22.18) kg (below what the rotors lift: 4 airframe.max_thrust_n/airframe.gravity_m_s2 - "
     "airframe.mass_kg), got 22.2"),
    ({"payload": {"liquid_kg": 0}}, {"payload": {"liquid_kg": -1}}, "payload.liquid_kg",
     "-1.0 out of range: must be >= 0.0"),
    ({"payload": {"spray_rate_kg_s": 100}}, {"payload": {"spray_rate_kg_s": 101}}, "payload.spray_rate_kg_s",
     "101.0 out of range: must be <= 100.0"),
    ({"payload": {"spray_start_s": 0}}, {"payload": {"spray_start_s": -1}}, "payload.spray_start_s",
     "-1.0 out of range: must be >= 0.0"),
    ({"name": "n"}, {"name": 3}, "name", "expected a string, got int"),
    ({"description": "d"}, {"description": None}, "description", "expected a string, got NoneType"),
    ({"faults": None}, {"faults": [{"t": 1, "motors": [5], "kind": "off"}]}, "faults[0].motors[0]",
     "5 out of range [1, 4]"),
    ({"sensors": None}, {"sensors": {"noise": {"pos_m": -1}}}, "sensors.noise.pos_m",
     "-1.0 out of range: must be >= 0.0"),
]


@pytest.mark.parametrize("ok, bad, key, problem", SC_EDGES)
def test_scenario_range_edges(ok, bad, key, problem):
    scenario_from_mapping(ok)
    with pytest.raises(ConfigError) as e:
        scenario_from_mapping(bad)
    assert (e.value.key, e.value.problem) == (key, problem)


def test_load_scenario_by_name_path_and_its_errors(tmp_path):
    assert load_scenario("hover").source.endswith("scenarios/hover.yaml")
    with pytest.raises(ConfigError) as e:
        load_scenario("nosuch")
    assert e.value.key == "nosuch" and e.value.problem == f"no such scenario file (shipped: {', '.join(scenario_names())})"
    assert "hover" in scenario_names() and scenario_names() == sorted(scenario_names())
    f = tmp_path / "s.yaml"
    f.write_text("name: mine\nduration_s: 5\n")
    s = load_scenario(f)
    assert (s.name, s.duration_s, s.source) == ("mine", 5.0, str(f))
    f.write_text("name: mine\npayload:\n  liquid_kg: -3\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(str(f))
    assert (e.value.key, e.value.where) == ("payload.liquid_kg", f"{f}:3:3")
    f.write_text("name: mine\n  duration_s: [5\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    assert e.value.key == "" and e.value.problem.startswith("not valid YAML: ") and e.value.where.startswith(f"{f}:2:")
    assert e.value.details and "line 2" in e.value.details
    f.write_text("- 1\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    assert (e.value.key, e.value.problem) == ("s.yaml: <root>", "expected a mapping, got list")


def test_an_existing_scenario_file_without_a_suffix_is_loaded_by_its_path(tmp_path):
    # only a name that is no file is looked up among the shipped ones ("hover" -> scenarios/hover.yaml)
    f = tmp_path / "myfield"
    f.write_text("name: mine\nduration_s: 7\n")
    s = load_scenario(f)
    assert (s.name, s.duration_s, s.source) == ("mine", 7.0, str(f))
    assert load_scenario(str(f)).source == str(f)


def test_config_error_helpers_by_hand():
    e = ce.ConfigError("a.b", "bad")
    assert (str(e), e.key, e.problem, e.where, e.details) == ("a.b: bad", "a.b", "bad", None, "")
    assert str(ce.ConfigError("", "just the problem")) == "just the problem"
    assert (ce.join("faults", 0), ce.join("a", "b"), ce.join("", "b"), ce.join("", 2)) == ("faults[0]", "a.b", "b", "[2]")
    with pytest.raises(ConfigError) as x:
        ce.require_mapping(3, "")
    assert (x.value.key, x.value.problem) == ("<root>", "expected a mapping, got int")
    with pytest.raises(ConfigError) as x:
        ce.check_keys({1: 2}, ("a",), "p")
    assert (x.value.key, x.value.problem) == ("p.1", "keys must be strings")
    with pytest.raises(ConfigError) as x:
        ce.check_keys({"c": 2}, ("b", "a"), "p")
    assert (x.value.key, x.value.problem) == ("p.c", "unknown key (allowed: a, b)")
    ce.check_keys({"a": 1}, ("a", "b"), "p", required=("a",))


def test_as_number_ends_open_and_closed():
    assert ce.as_number(1, "k") == 1.0 and isinstance(ce.as_number(1, "k"), float)
    assert ce.as_number(0.0, "k", 0.0, 1.0) == 0.0 and ce.as_number(1.0, "k", 0.0, 1.0) == 1.0
    for args, problem in [((0.0, "k", 0.0, 1.0, True), "0.0 out of range: must be > 0.0"),
                          ((1.0, "k", 0.0, 1.0, False, True), "1.0 out of range: must be < 1.0"),
                          ((1.5, "k", None, 1.0), "1.5 out of range: must be <= 1.0"),
                          ((-0.5, "k", 0.0), "-0.5 out of range: must be >= 0.0"),
                          ((True, "k"), "expected a number, got bool True"),
                          (("1", "k"), "expected a number, got str '1'"),
                          ((math.inf, "k"), "must be finite, got inf"), ((math.nan, "k"), "must be finite, got nan")]:
        with pytest.raises(ConfigError) as x:
            ce.as_number(*args)
        assert (x.value.key, x.value.problem) == ("k", problem)
    assert ce.as_number(0.5, "k", 0.0, 1.0, True, True) == 0.5


def test_as_vector_bool_str_int_by_hand():
    assert ce.as_vector([1, 2], "v", 2) == (1.0, 2.0) and ce.as_vector((1, 2), "v", 2, 0.0, 2.0) == (1.0, 2.0)
    for args, key, problem in [(("x", "v", 2), "v", "expected a list of 2 numbers, got str"),
                               (([1], "v", 2), "v", "expected 2 numbers, got 1"),
                               (([1, 3], "v", 2, 0.0, 2.0), "v[1]", "3.0 out of range: must be <= 2.0"),
                               (([-1, 1], "v", 2, 0.0), "v[0]", "-1.0 out of range: must be >= 0.0")]:
        with pytest.raises(ConfigError) as x:
            ce.as_vector(*args)
        assert (x.value.key, x.value.problem) == (key, problem)
    assert ce.as_bool(False, "b") is False
    with pytest.raises(ConfigError) as x:
        ce.as_bool("yes", "b")
    assert x.value.problem == "expected true or false, got str 'yes'"
    assert ce.as_str("a", "s", ("a", "b")) == "a" and ce.as_str("z", "s") == "z"
    with pytest.raises(ConfigError) as x:
        ce.as_str("c", "s", ("a", "b"))
    assert x.value.problem == "'c' is not one of a, b"
    assert ce.as_int(4, "i", 1, 4) == 4 and ce.as_int(1, "i", 1, 4) == 1 and ce.as_int(-7, "i") == -7
    for v, problem in [(5, "5 out of range [1, 4]"), (0, "0 out of range [1, 4]"),
                       (True, "expected an integer, got bool True"), (1.0, "expected an integer, got float 1.0")]:
        with pytest.raises(ConfigError) as x:
            ce.as_int(v, "i", 1, 4)
        assert x.value.problem == problem
    with pytest.raises(ConfigError) as x:
        ce.as_int(-1, "i", 0)
    assert x.value.problem == "-1 out of range [0, None]"


def test_yaml_locations_by_hand():
    text = "a:\n  b: 1\n  c:\n    - 5\n    - d: 2\nz: 3\n"
    assert ce.yaml_location(text, "a") == (1, 1)
    assert ce.yaml_location(text, "a.b") == (2, 3)
    assert ce.yaml_location(text, "a.c[0]") == (4, 7)
    assert ce.yaml_location(text, "a.c[1].d") == (5, 7)
    assert ce.yaml_location(text, "z") == (6, 1)
    assert ce.yaml_location(text, "a.c[2]") is None and ce.yaml_location(text, "a.x") is None
    assert ce.yaml_location(text, "a.b.q") is None and ce.yaml_location("a: [1\n", "a") is None
    assert ce.yaml_location("", "a") is None and ce.yaml_location("x: 1\n", "") == (1, 1)
    try:
        yaml.safe_load("a: 1\n  b: [2\n")
    except yaml.YAMLError as exc:
        line, col, problem = ce.yaml_error_location(exc)
        assert (line, col) == (2, 4) and problem == exc.problem
    assert ce.yaml_error_location(ValueError("x")) is None
    err = ce.located("f.yaml", text, ce.ConfigError("a.c[1].d", "bad"))
    assert err.where == "f.yaml:5:7"
    assert ce.located("f.yaml", text, ce.ConfigError("a.q", "bad")).where is None
    assert ce.located("f.yaml", text, ce.ConfigError("", "bad")).where is None


def test_yaml_error_location_reports_the_problem_not_the_context_and_as_str_names_its_key():
    try:
        yaml.safe_load("a: [1\n")
    except yaml.YAMLError as exc:
        assert str(exc).splitlines()[0] == "while parsing a flow sequence"     # the context line
        assert ce.yaml_error_location(exc) == (2, 1, "expected ',' or ']', but got '<stream end>'")
    with pytest.raises(ConfigError) as x:
        ce.as_str("c", "s.k", ("a", "b"))
    assert x.value.key == "s.k"
    with pytest.raises(ConfigError) as x:
        ce.as_str(3, "s.k")
    assert (x.value.key, x.value.problem) == ("s.k", "expected a string, got int")


@pytest.mark.parametrize("bad, key, problem", [
    ({"payload": {"tank": {"lx_m": 5.1}}}, "payload.tank.lx_m", "5.1 out of range: must be <= 5.0"),
    ({"payload": {"tank": {"offset_frd_m": [-2.1, 0, 0]}}}, "payload.tank.offset_frd_m[0]",
     "-2.1 out of range: must be >= -2.0"),
    ({"payload": {"tank": {"damping_ratio": 1.1}}}, "payload.tank.damping_ratio", "1.1 out of range: must be <= 1.0"),
    ({"initial": {"pos_ned": [0, -1.1e6, 0]}}, "initial.pos_ned[1]", "-1100000.0 out of range: must be >= -1000000.0"),
])
def test_scenario_other_range_ends(bad, key, problem):
    with pytest.raises(ConfigError) as e:
        scenario_from_mapping(bad)
    assert (e.value.key, e.value.problem) == (key, problem)


def test_scenario_yaml_error_without_a_position_names_the_file(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("name: x\x07\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    assert (e.value.key, e.value.problem) == (
        str(f), "not valid YAML: unacceptable character #x0007: special characters are not allowed")
    assert e.value.where is None and "position" in e.value.details


def test_motor_positions_scale_with_the_arm():
    # l = d / sqrt(2) = 2 m for d = 2 sqrt(2) m (the round airframe's l = 1 cannot tell x l from x / l)
    af = airframe_from_mapping({**ROUND_AF, "arm_length_m": 2.0 * math.sqrt(2.0)})
    for i, want in zip((1, 2, 3, 4), [(2.0, 2.0, 0.0), (-2.0, -2.0, 0.0), (2.0, -2.0, 0.0), (-2.0, 2.0, 0.0)]):
        assert af.motor_position_frd(i) == pytest.approx(want)
    shipped = load_airframe()                    # d = 0.74 m: l = 0.5233 m
    assert shipped.motor_position_frd(3) == pytest.approx((0.74 / math.sqrt(2.0), -0.74 / math.sqrt(2.0), 0.0))


def test_plant_model_paper_sets_every_switch_to_the_papers_and_the_scenario_still_wins():
    from sitl_plant.scenario import PAPER_PLANT
    sc = scenario_from_mapping({"plant_model": "paper"})
    assert sc.plant_model == "paper"
    assert sc.airframe == PAPER_PLANT["airframe"] == {"motor_model": "first_order", "aerodynamics": False,
                                                      "ground_contact": "rigid"}
    af = sc.airframe_model()
    assert (af.motor_model, af.aerodynamics, af.ground_contact) == ("first_order", False, "rigid")
    assert sc.sensors.model == "ideal" and dict(sc.autopilot) == {"SYS_CTRL_ALLOC": 0}
    # the scenario's own entries win over the preset's, the rest of the preset stays
    own = scenario_from_mapping({"plant_model": "paper", "airframe": {"aerodynamics": True},
                                 "sensors": {"model": "estimator"}, "autopilot": {"SYS_CTRL_ALLOC": 1}})
    assert own.airframe == {"motor_model": "first_order", "aerodynamics": True, "ground_contact": "rigid"}
    assert own.sensors.model == "estimator" and dict(own.autopilot) == {"SYS_CTRL_ALLOC": 1}
    full = scenario_from_mapping({})
    assert (full.plant_model, full.airframe, dict(full.autopilot), full.sensors.model) == ("full", {}, {}, "ideal")
    with pytest.raises(ConfigError, match="plant_model"):
        scenario_from_mapping({"plant_model": "printed"})
