import math

import pytest
from hypothesis import given, settings, strategies as st

from sitl_plant.autopilot.params import _SPEC, PARAM_NAMES, AutopilotParams, load_autopilot_params, params_from_mapping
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
    return st.one_of(st.sampled_from([lo, hi, (lo + hi) / 2]),
                     st.floats(lo, hi, allow_nan=False, allow_infinity=False),
                     st.integers(math.ceil(lo), math.floor(hi)))


def out_of_range(name):
    lo, hi = RANGES[name]
    return st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, lo - 1e-3, hi + 1e-3,
                            lo - 1, hi * 2 + 1, True, False, None, "1.0", [lo]])


valid_mappings = st.lists(st.sampled_from(PARAM_NAMES), unique=True, max_size=len(PARAM_NAMES)).flatmap(
    lambda names: st.fixed_dictionaries({n: in_range(n) for n in names}))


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
