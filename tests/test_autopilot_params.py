import math

import pytest
from hypothesis import given, settings, strategies as st

from sitl_plant.autopilot.params import (_SPEC, INTEGER_PARAMS, PARAM_NAMES, AutopilotParams, load_autopilot_params,
                                         params_from_mapping)
from sitl_plant.config_errors import ConfigError


def test_defaults_and_table():
    p = params_from_mapping({})
    assert p == AutopilotParams()
    table = dict(p.param_table())
    assert table["COM_OF_LOSS_T"] == 1.0 and table["MC_ROLLRATE_MAX"] == pytest.approx(math.degrees(1.5))


def test_override_lands_in_the_right_place():
    p = params_from_mapping({"MC_PITCH_P": 6.0, "MC_YAWRATE_MAX": 30, "COM_OF_LOSS_T": 0.5})
    assert p.gains.att_p == (4.5, 6.0, 1.5)
    assert p.gains.rate_max[2] == pytest.approx(math.radians(30))
    assert p.COM_OF_LOSS_T == 0.5
    assert dict(p.param_table())["MC_PITCH_P"] == 6.0


def test_bad_key_and_value_name_the_key(tmp_path):
    with pytest.raises(ConfigError, match="autopilot.MC_ROL_P"):
        params_from_mapping({"MC_ROL_P": 1.0})
    with pytest.raises(ConfigError, match="COM_OF_LOSS_T"):
        params_from_mapping({"COM_OF_LOSS_T": -1})
    f = tmp_path / "ap.yaml"
    f.write_text("MC_ROLL_P: [1, 2]\n")
    with pytest.raises(ConfigError, match="MC_ROLL_P"):
        load_autopilot_params(f)


# Ranges from the parameter table (sitl_plant/autopilot/params.py, PX4's documented ranges).
RANGES = {n: spec[2] for n, spec in _SPEC.items()}
DEG = {"MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX"}   # deg/s on the wire, rad/s inside
HYP = settings(derandomize=True, max_examples=150, deadline=None)


def in_range(name):
    lo, hi = RANGES[name]
    if name in INTEGER_PARAMS:
        return st.one_of(st.integers(lo, hi), st.integers(lo, hi).map(float))
    return st.one_of(st.sampled_from([lo, hi, (lo + hi) / 2]),
                     st.floats(lo, hi, allow_nan=False, allow_infinity=False),
                     st.integers(math.ceil(lo), math.floor(hi)))


def out_of_range(name):
    lo, hi = RANGES[name]
    bad = [math.nan, math.inf, -math.inf, 1e308, -1e308, lo - 1e-3, hi + 1e-3,
           lo - 1, hi * 2 + 1, True, False, None, "1.0", [lo]]
    return st.sampled_from(bad + ([lo + 0.5] if name in INTEGER_PARAMS else []))


def _land_alts_ordered(d) -> bool:
    """MPC_LAND_ALT2 below MPC_LAND_ALT1 (defaults 5 m, 10 m): a relation checked at load."""
    return d.get("MPC_LAND_ALT2", 5.0) < d.get("MPC_LAND_ALT1", 10.0)


valid_mappings = st.lists(st.sampled_from(PARAM_NAMES), unique=True, max_size=len(PARAM_NAMES)).flatmap(
    lambda names: st.fixed_dictionaries({n: in_range(n) for n in names})).filter(_land_alts_ordered)


@HYP
@given(valid_mappings)
def test_valid_mappings_land_every_value_and_keep_the_other_defaults(d):
    p = params_from_mapping(d)
    table, default = dict(p.param_table()), dict(AutopilotParams().param_table())
    for name in PARAM_NAMES:
        want = float(d[name]) if name in d else default[name]
        # deg -> rad -> deg round trip for the rate limits; exact for the others
        assert table[name] == pytest.approx(want, rel=1e-12 if name in DEG else 0, abs=0)
    if "MC_ROLLRATE_MAX" in d:
        assert p.gains.rate_max[0] == pytest.approx(d["MC_ROLLRATE_MAX"] * math.pi / 180.0, rel=1e-12)


@HYP
@given(valid_mappings, st.sampled_from(PARAM_NAMES).flatmap(lambda n: st.tuples(st.just(n), out_of_range(n))))
def test_one_bad_value_is_a_config_error_naming_that_key(d, bad):
    name, value = bad
    with pytest.raises(ConfigError) as e:
        params_from_mapping({**d, name: value})
    assert e.value.key == f"autopilot.{name}"


@HYP
@given(valid_mappings, st.text(min_size=1, max_size=12).filter(lambda k: k not in PARAM_NAMES))
def test_an_unknown_key_is_a_config_error_naming_it(d, key):
    with pytest.raises(ConfigError) as e:
        params_from_mapping({**d, key: 1.0})
    assert e.value.key == f"autopilot.{key}"


# ------------------------------------------------------------------ by hand (issue 12): the table itself
# The properties above take their ranges from _SPEC, so they cannot see a wrong range there; these
# literal ranges (PX4's parameter reference, rates in deg/s) and defaults can.
LITERAL = [
    ("COM_OF_LOSS_T", 0.1, 60.0, 1.0), ("COM_DISARM_LAND", 0.0, 60.0, 2.0), ("MPC_LAND_SPEED", 0.1, 5.0, 0.7),
    ("MPC_Z_VEL_MAX_DN", 0.5, 4.0, 1.5), ("MPC_LAND_ALT1", 0.0, 122.0, 10.0), ("MPC_LAND_ALT2", 0.0, 122.0, 5.0),
    ("MPC_LAND_ALT3", 0.0, 122.0, 1.0), ("MPC_LAND_CRWL", 0.1, 5.0, 0.3),
    ("MPC_TILTMAX_AIR", 1.0, 60.0, 20.0), ("SYS_CTRL_ALLOC", 0, 1, 1), ("CA_METHOD", 0, 2, 2), ("MC_AIRMODE", 0, 2, 0),
    ("CA_FAILURE_MODE", 0, 1, 0), ("FD_ACT_EN", 0, 1, 1), ("FD_ACT_MOT_THR", 0.0, 1.0, 0.2),
    ("FD_ACT_MOT_C2T", 0.0, 50.0, 2.0), ("FD_ACT_MOT_TOUT", 10, 10000, 100), ("SIM_TORQUE_NORM", 0, 1, 0),
    ("SIM_RNG_EN", 0, 1, 1), ("HTE_HT_NOISE", 0.0001, 1.0, 0.0036), ("HTE_ACC_GATE", 1.0, 10.0, 3.0),
    ("HTE_HT_ERR_INIT", 0.0, 1.0, 0.1), ("HTE_VZ_THR", 1.0, 10.0, 2.0),
    ("MC_ROLL_P", 0.0, 20.0, 4.5), ("MC_PITCH_P", 0.0, 20.0, 4.5),
    ("MC_YAW_P", 0.0, 20.0, 1.5), ("MC_YAW_WEIGHT", 0.0, 1.0, 0.4), ("MC_ROLLRATE_P", 0.0, 10.0, 0.25),
    ("MC_ROLLRATE_I", 0.0, 10.0, 0.25), ("MC_ROLLRATE_D", 0.0, 1.0, 0.004), ("MC_PITCHRATE_P", 0.0, 10.0, 0.25),
    ("MC_PITCHRATE_I", 0.0, 10.0, 0.25), ("MC_PITCHRATE_D", 0.0, 1.0, 0.004), ("MC_YAWRATE_P", 0.0, 10.0, 1.2),
    ("MC_YAWRATE_I", 0.0, 10.0, 0.3), ("MC_ROLLRATE_MAX", 1.0, 1800.0, math.degrees(1.5)),
    ("MC_PITCHRATE_MAX", 1.0, 1800.0, math.degrees(1.5)), ("MC_YAWRATE_MAX", 1.0, 1800.0, math.degrees(0.8)),
]


def test_param_table_order_and_defaults_by_hand():
    table = AutopilotParams().param_table()
    assert [n for n, _ in table] == [n for n, *_ in LITERAL] == list(PARAM_NAMES)
    for (name, value), (_, _, _, want) in zip(table, LITERAL):
        assert value == pytest.approx(want, rel=1e-12), name
        assert isinstance(value, float)


@pytest.mark.parametrize("name, lo, hi, _default", LITERAL)
def test_each_range_end_is_accepted_and_one_step_past_it_refused(name, lo, hi, _default):
    # the land altitudes' partner moved out of the way of the ALT2 < ALT1 relation
    partner = {"MPC_LAND_ALT1": {"MPC_LAND_ALT2": 0.0}, "MPC_LAND_ALT2": {"MPC_LAND_ALT1": 122.0}}
    for v in (lo, hi):
        if (name, v) in (("MPC_LAND_ALT1", 0.0), ("MPC_LAND_ALT2", 122.0)):
            continue                  # no partner value leaves room: the relation refuses them
        d = {**partner.get(name, {}), name: v}
        assert dict(params_from_mapping(d).param_table())[name] == pytest.approx(v, rel=1e-12)
    for v, word in ((lo - 1e-6 * max(1.0, abs(lo)), ">="), (hi + 1e-6 * hi, "<=")):
        with pytest.raises(ConfigError) as e:
            params_from_mapping({name: v})
        assert e.value.key == f"autopilot.{name}" and f"out of range: must be {word}" in e.value.problem


def test_each_name_lands_on_its_own_attribute_and_axis():
    p = params_from_mapping({"MC_ROLLRATE_P": 0.1, "MC_PITCHRATE_I": 0.2, "MC_YAWRATE_P": 0.3,
                             "MC_PITCHRATE_D": 0.01, "MC_ROLLRATE_MAX": 90.0, "MC_YAW_WEIGHT": 0.7,
                             "MC_YAW_P": 2.5, "COM_DISARM_LAND": 5, "MPC_LAND_SPEED": 1.5,
                             "MPC_TILTMAX_AIR": 30})
    g = p.gains
    assert g.rate_p == (0.1, 0.25, 0.3) and g.rate_i == (0.25, 0.2, 0.3) and g.rate_d == (0.004, 0.01, 0.0)
    assert g.rate_max == pytest.approx((math.pi / 2, 1.5, 0.8), rel=1e-12) and g.yaw_weight == 0.7
    assert g.att_p == (4.5, 4.5, 2.5)
    assert (p.COM_OF_LOSS_T, p.COM_DISARM_LAND, p.MPC_LAND_SPEED, p.MPC_TILTMAX_AIR) == (1.0, 5.0, 1.5, 30.0)
    two = params_from_mapping({"MC_ROLL_P": 1.0, "MC_YAW_P": 2.0})   # two axes of one tuple
    assert two.gains.att_p == (1.0, 4.5, 2.0)


def test_mapping_errors_name_their_path():
    with pytest.raises(ConfigError) as e:
        params_from_mapping([1], "ap.yaml")
    assert (e.value.key, e.value.problem) == ("ap.yaml", "expected a mapping, got list")
    assert params_from_mapping(None) == AutopilotParams()
    with pytest.raises(ConfigError) as e:
        params_from_mapping({"MC_ROLL_P": 99}, "ap.yaml")
    assert e.value.key == "ap.yaml.MC_ROLL_P"


def test_load_from_a_file_and_its_errors(tmp_path):
    assert load_autopilot_params(None) == AutopilotParams()
    f = tmp_path / "ap.yaml"
    f.write_text("COM_OF_LOSS_T: 0.5\nMC_YAWRATE_MAX: 45\n")
    p = load_autopilot_params(f)
    assert p.COM_OF_LOSS_T == 0.5 and p.gains.rate_max[2] == pytest.approx(math.pi / 4)
    assert load_autopilot_params(str(f)) == p
    f.write_text("")
    assert load_autopilot_params(f) == AutopilotParams()
    f.write_text("MC_ROLL_P: 30\n")
    with pytest.raises(ConfigError) as e:
        load_autopilot_params(f)
    assert e.value.key == f"{f}.MC_ROLL_P"
    with pytest.raises(ConfigError) as e:
        load_autopilot_params(tmp_path / "none.yaml")
    assert (e.value.key, e.value.problem) == (str(tmp_path / "none.yaml"), "cannot read: No such file or directory")
    f.write_bytes(b"\xff\xfe\x00MC")
    with pytest.raises(ConfigError) as e:
        load_autopilot_params(f)
    assert e.value.key == str(f) and e.value.problem.startswith("not a text file: ")
    f.write_text("COM_OF_LOSS_T: 1\n  MC_ROLL_P: [1\n")
    with pytest.raises(ConfigError) as e:
        load_autopilot_params(f)
    assert e.value.key == "" and e.value.problem.startswith("not valid YAML: ")
    assert e.value.where == f"{f}:2:12" and "line 2" in e.value.details


def test_a_yaml_error_without_a_position_names_the_file(tmp_path):
    f = tmp_path / "ap.yaml"
    f.write_text("MC_ROLL_P: 1\x07\n")                 # a reader error: no line/column mark
    with pytest.raises(ConfigError) as e:
        load_autopilot_params(f)
    assert (e.value.key, e.value.problem) == (
        str(f), "not valid YAML: unacceptable character #x0007: special characters are not allowed")
    assert e.value.where is None and "position 12" in e.value.details


@pytest.mark.parametrize("name", sorted(INTEGER_PARAMS))
def test_integer_parameters_refuse_a_fraction_and_store_an_int(name):
    lo, _ = RANGES[name]
    with pytest.raises(ConfigError) as e:
        params_from_mapping({name: lo + 0.5})
    assert e.value.key == f"autopilot.{name}" and "whole number" in e.value.problem
    v = getattr(params_from_mapping({name: float(lo)}), name)
    assert v == lo and type(v) is int


def test_a_scenario_autopilot_section_is_validated_and_the_file_wins_over_it(tmp_path):
    from sitl_plant.scenario import scenario_from_mapping
    sc = scenario_from_mapping({"autopilot": {"SYS_CTRL_ALLOC": 0, "MC_AIRMODE": 1}})
    assert load_autopilot_params(None, base=sc.autopilot).SYS_CTRL_ALLOC == 0
    f = tmp_path / "ap.yaml"
    f.write_text("MC_AIRMODE: 2\n")
    p = load_autopilot_params(f, base=sc.autopilot)
    assert (p.SYS_CTRL_ALLOC, p.MC_AIRMODE) == (0, 2)
    with pytest.raises(ConfigError) as e:
        scenario_from_mapping({"autopilot": {"CA_METHOD": 1.5}})
    assert e.value.key == "autopilot.CA_METHOD"
    with pytest.raises(ConfigError) as e:
        scenario_from_mapping({"autopilot": [1]})
    assert e.value.key == "autopilot"


@pytest.mark.parametrize("alt1, alt2", [(5.0, 5.0), (4.0, 5.0), (2.0, 0.0 + 3.0)])
def test_land_alt1_not_above_alt2_is_a_config_error_naming_alt1(alt1, alt2):
    with pytest.raises(ConfigError) as e:
        params_from_mapping({"MPC_LAND_ALT1": alt1, "MPC_LAND_ALT2": alt2})
    assert e.value.key == "autopilot.MPC_LAND_ALT1"
    assert params_from_mapping({"MPC_LAND_ALT1": alt2 + 0.1, "MPC_LAND_ALT2": alt2}).MPC_LAND_ALT1 == alt2 + 0.1
