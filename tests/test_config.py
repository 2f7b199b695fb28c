"""Companion config: defaults in default.yaml only, overlay, and errors that name the key path."""
import math

import pytest
import yaml
from hypothesis import given, settings, strategies as st

from companion.config import (ConfigError, build_control_params, default_text, defaults, load_config,
                              parse_config)


def leaves(tree, path=""):
    """(dotted path, value) of every scalar/vector leaf of a nested dict."""
    for k, v in tree.items():
        p = f"{path}.{k}" if path else k
        if isinstance(v, dict):
            yield from leaves(v, p)
        else:
            yield p, v


DEFAULT_LEAVES = dict(leaves(defaults()))


def test_defaults_are_the_documented_ones():
    cfg = load_config()
    assert cfg.get("loop.rate_hz") == 1000.0 and cfg.get("loop.mode") == "lockstep"
    assert cfg.get("link.component_id") == 191 and cfg.get("link.connection") == "udpin:0.0.0.0:14540"
    assert cfg.get("vehicle.torque_max_nm") == [125.6, 125.6, 4.0]
    assert cfg.get("vehicle.thrust_max_n") == 480.0
    assert cfg.controller == "frbfnn-adrc" and cfg.output_mode == "torque"
    assert cfg.get("log.dir") == "logs"


def test_control_dataclasses_carry_exactly_the_yaml_values():
    d = defaults()
    p = build_control_params(load_config())
    assert p.vehicle.inertia_kgm2 == tuple(d["vehicle"]["inertia_kgm2"])
    assert p.attitude.ladrc.settle_time_s == tuple(d["attitude"]["ladrc"]["settle_time_s"])
    assert p.network.q == d["network"]["q"] and p.network.model_file is None
    assert p.mission.waypoints_ned[1] == tuple(d["mission"]["waypoints_ned"][1])
    assert p.position.kp_vel == tuple(d["position"]["kp_vel"])


def test_user_file_overlays_defaults(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("loop:\n  rate_hz: 250\ncontroller:\n  name: adrc\n")
    cfg = load_config(f)
    assert cfg.get("loop.rate_hz") == 250.0 and isinstance(cfg.get("loop.rate_hz"), float)
    assert cfg.get("loop.mode") == "lockstep"  # untouched key keeps its default
    assert cfg.controller == "adrc"
    assert cfg.source == str(f) and "rate_hz: 250" in cfg.user_text
    assert yaml.safe_load(cfg.to_yaml())["loop"]["rate_hz"] == 250.0


def test_dotted_overrides_win_over_the_file(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("loop:\n  rate_hz: 250\n")
    cfg = load_config(f, {"loop.rate_hz": 500, "log.dir": "elsewhere"})
    assert cfg.get("loop.rate_hz") == 500.0 and cfg.get("log.dir") == "elsewhere"


@pytest.mark.parametrize("rate", [1000, 500, 1000 / 3, 333.33, 250, 200, 125, 100, 50, 1])
def test_loop_rates_with_a_whole_ms_period_are_accepted(rate):
    assert parse_config({"loop": {"rate_hz": rate}}).get("loop.rate_hz") == rate


@pytest.mark.parametrize("user, message", [
    ({"loop": {"rate_hz": -1}}, "loop.rate_hz: must be in [1, 1000] Hz, got -1.0"),
    ({"loop": {"rate_hz": 2000}}, "loop.rate_hz: must be in [1, 1000] Hz, got 2000.0"),
    ({"loop": {"rate_hz": 400}}, "loop.rate_hz: must be 1000/N Hz for a whole N (samples are stamped in "
                                 "whole ms); 400 Hz is a 2.5 ms period: use 500 or 333.333 Hz"),
    ({"vehicle": {"mixer": {"output_range": [2000, 1000]}}},
     "vehicle.mixer.output_range: throttle-1 value must exceed the throttle-0 one"),
    ({"attitude": {"observer_input": "guess"}}, "attitude.observer_input: must be one of ['motors', 'command']"),
    ({"loop": {"mode": "fast"}}, "loop.mode: must be one of lockstep, realtime, got 'fast'"),
    ({"loop": {"rat_hz": 1}}, "loop.rat_hz: unknown key"),
    ({"lop": {}}, "lop: unknown key"),
    ({"link": {"component_id": 191.5}}, "link.component_id: must be an integer, got 191.5"),
    ({"link": {"connection": "udpin:0.0.0.0"}}, "link.connection: connection string"),
    ({"vehicle": {"torque_max_nm": [1.0, 2.0]}}, "vehicle.torque_max_nm: must be a list of 3 numbers, got 2"),
    ({"vehicle": {"mass_kg": "heavy"}}, "vehicle.mass_kg: must be a number, got str 'heavy'"),
    ({"vehicle": {"mass_kg": float("nan")}}, "vehicle.mass_kg: must be finite"),
    ({"attitude": {"ladrc": {"settle_time_s": [-1, 0.5, 1.0]}}},
     "attitude.ladrc.settle_time_s[0]: must be a finite number > 0, got -1.0"),
    ({"network": {"online": "yes"}}, "network.online: must be true or false, got 'yes'"),
    ({"network": {"q": 1.5}}, "network.q: must be in [0, 1], got 1.5"),
    ({"mission": {"waypoints_ned": [[0.0, 0.0]]}}, "mission.waypoints_ned[0]: must be a list of 3 numbers"),
    ({"controller": {"name": "pid"}}, "controller.name: must be one of frbfnn-adrc, adrc, nneso-adrc, px4"),
    ({"controller": {"name": "px4"}, "output": {"mode": "torque"}}, "output.mode: controller px4 has no torque"),
    ({"flight": {"mission": "square"}}, "flight.mission: must be one of paper, hover-step"),
    ({"log": {"dir": "  "}}, "log.dir: must not be empty"),
    (["not", "a", "mapping"], "<root>: config must be a mapping"),
])
def test_bad_values_name_the_key(user, message):
    with pytest.raises(ConfigError) as exc:
        parse_config(user)
    assert str(exc.value).startswith(message)


@pytest.mark.parametrize("controller", ["adrc", "nneso-adrc", "frbfnn-adrc"])
def test_attitude_output_with_our_law_is_refused(controller):
    # SET_ATTITUDE_TARGET is flown by the autopilot's PID: the run would be px4 labelled as ours
    for user, over in (({"output": {"mode": "attitude"}, "controller": {"name": controller}}, {}),
                       ({}, {"output.mode": "attitude", "controller.name": controller})):
        with pytest.raises(ConfigError) as e:
            parse_config(user, over)
        assert str(e.value) == (f"output.mode: attitude output is flown by the autopilot's own "
                                f"attitude loop, not by {controller}; use torque output, or "
                                f"controller px4 for the autopilot's loop")
    assert parse_config({}, {"output.mode": "attitude", "controller.name": "px4"}).output_mode == "attitude"


def test_px4_controller_implies_attitude_output():
    assert parse_config({"controller": {"name": "px4"}}).output_mode == "attitude"
    assert parse_config({}, {"controller.name": "px4"}).output_mode == "attitude"


def test_file_problems_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("loop: [unclosed\n")
    with pytest.raises(ConfigError, match="^not valid YAML: expected ',' or ']'") as e:
        load_config(bad)
    assert e.value.where == f"{bad}:2:1" and "\n" not in str(e.value)    # one line, located
    assert "while parsing a flow sequence" in e.value.details            # the rest: --verbose
    bad.write_text("loop:\n  rate_hz: -5\n")
    with pytest.raises(ConfigError) as e:
        load_config(bad)
    assert e.value.where == f"{bad}:2:3" and e.value.key == "loop.rate_hz"
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert load_config(empty).get("loop.rate_hz") == 1000.0


def test_default_yaml_is_the_only_default_source():
    # every leaf the config exposes comes from default.yaml's text; nothing is added in code
    cfg = load_config()
    assert dict(leaves(cfg.data)) == DEFAULT_LEAVES
    assert "rate_hz: 1000.0" in default_text()


scalars = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 6, 10 ** 6),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                    st.lists(st.floats(-10, 10), max_size=4))


@given(st.sampled_from(sorted(DEFAULT_LEAVES)), scalars)
@settings(max_examples=400, deadline=None)
def test_random_leaf_values_load_or_fail_naming_that_key(path, value):
    user: dict = {}
    node = user
    parts = path.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    try:
        cfg = parse_config(user)
    except ConfigError as exc:
        # the error names the mutated key (or an element of it), or a key of the same section
        # it is checked against (e.g. thrust_min_n < thrust_max_n)
        assert exc.key.startswith(path) or exc.key.split(".")[0] == path.split(".")[0] \
            or exc.key == "output.mode", (exc.key, path)
        return
    got = cfg.get(path)
    if isinstance(got, float):
        assert math.isfinite(got)


@given(st.sampled_from(sorted({p.rsplit(".", 1)[0] for p in DEFAULT_LEAVES})),
       st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=10))
@settings(max_examples=200, deadline=None)
def test_unknown_keys_anywhere_are_rejected_by_path(section, key):
    parent = defaults()
    for p in section.split("."):
        parent = parent[p]
    if key in parent:
        return
    user: dict = {}
    node = user
    for p in section.split("."):
        node = node.setdefault(p, {})
    node[key] = 1
    with pytest.raises(ConfigError) as exc:
        parse_config(user)
    assert exc.value.key == f"{section}.{key}" and "unknown key" in exc.value.problem
