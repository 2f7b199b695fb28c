import math

import pytest
from hypothesis import given, strategies as st

from sitl_plant.autopilot.params import PARAM_NAMES, AutopilotParams, load_autopilot_params, params_from_mapping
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


@given(st.dictionaries(st.sampled_from(PARAM_NAMES + ("bogus",)),
                       st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=3),
                                 st.booleans(), st.integers(-10, 100))))
def test_random_mappings_give_valid_params_or_config_error(d):
    try:
        p = params_from_mapping(d)
    except ConfigError as e:
        assert e.key.startswith("autopilot")
        return
    assert all(math.isfinite(v) for _, v in p.param_table())
