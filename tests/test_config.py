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
    assert p.network.q == d["network"]["q"] and p.network.model_file == "default"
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


@pytest.mark.parametrize("rate", [1000, 500, 1000 / 3, 333.33, 250, 200, 125, 100])
def test_loop_rates_with_a_whole_ms_period_are_accepted(rate):
    # (50 and 1 Hz are whole-ms periods too, but too slow for the default observer:
    # tests/test_config_bounds.py)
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
                                f"attitude loop, not by {controller}; use torque (PX4 <= 1.13) or "
                                f"rates output, or controller px4 for the autopilot's loop")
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
        # it is checked against (e.g. thrust_min_n < thrust_max_n), or a key whose plausibility
        # bound reads it and says so (flight.hover_step.speed_mps: at most position.vel_max_z_mps)
        assert exc.key.startswith(path) or exc.key.split(".")[0] == path.split(".")[0] \
            or exc.key == "output.mode" or path in exc.problem, (exc.key, path)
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


# ------------------------------------------------------------------ every rule's edges, exact text (issue 12)
from companion.config import (REDACTED, CompanionConfig, _as_config_error, yaml_location)  # noqa: E402

KEY = "0123456789abcdef" * 4


def refused(overrides, user=None):
    with pytest.raises(ConfigError) as e:
        parse_config(user or {}, overrides)
    return e.value.key, e.value.problem


RULE_EDGES = [
    # key, accepted values, refused value, problem (values the plausibility bounds refuse,
    # tests/test_config_bounds.py, are not among the accepted ones: loop.rate_hz 1,
    # link.max_sample_age_s and flight.hover_step.altitude_m 1e-9)
    ("link.system_id", (1, 255), 0, "must be in [1, 255], got 0"),
    ("link.system_id", (), 256, "must be in [1, 255], got 256"),
    ("link.component_id", (1, 255), 0, "must be in [1, 255], got 0"),
    ("link.target_system", (1, 255), 256, "must be in [1, 255], got 256"),
    ("link.target_component", (0, 255), -1, "must be in [0, 255], got -1"),
    ("link.target_component", (), 256, "must be in [0, 255], got 256"),
    ("link.command_retries", (0, 100), 101, "must be in [0, 100], got 101"),
    ("link.command_retries", (), -1, "must be in [0, 100], got -1"),
    ("link.heartbeat_hz", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("link.command_timeout_s", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("link.connect_timeout_s", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("link.sample_timeout_s", (1e-9,), -1.0, "must be > 0, got -1.0"),
    ("link.link_loss_s", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("link.max_sample_age_s", (0.002,), 0.0, "must be > 0, got 0.0"),
    ("link.input_limits.max_angle_rad", (3.14159266, 10.0), 3.14159265, "must be in [3.14159266, 10.0], got 3.14159265"),
    ("link.input_limits.max_angle_rad", (), 10.01, "must be in [3.14159266, 10.0], got 10.01"),
    ("link.input_limits.max_rate_rad_s", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("link.input_limits.max_position_m", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("link.input_limits.max_speed_m_s", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("link.input_limits.max_time_jump_s", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("link.offboard_prestream_s", (0.0,), -0.1, "must be >= 0, got -0.1"),
    ("link.stream_rate_hz", (0.0,), -1.0, "must be >= 0, got -1.0"),
    ("loop.rate_hz", (100.0, 1000.0), 0.5, "must be in [1, 1000] Hz, got 0.5"),
    ("loop.rate_hz", (), 1001.0, "must be in [1, 1000] Hz, got 1001.0"),
    ("loop.rate_hz", (), 400.0, "must be 1000/N Hz for a whole N (samples are stamped in whole ms); 400 Hz is a "
                                "2.5 ms period: use 500 or 333.333 Hz"),
    ("loop.rate_hz", (), 999.0, "must be 1000/N Hz for a whole N (samples are stamped in whole ms); 999 Hz is a "
                                "1.001 ms period: use 1000 or 500 Hz"),
    ("loop.mode", ("realtime", "lockstep"), "auto", "must be one of lockstep, realtime, got 'auto'"),
    ("loop.spin_s", (0.0, 0.01), 0.0101, "must be in [0.0, 0.01], got 0.0101"),
    ("loop.spin_s", (), -1e-9, "must be in [0.0, 0.01], got -1e-09"),
    ("loop.deadline_fraction", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("controller.name", ("adrc", "nneso-adrc", "frbfnn-adrc"), "pid",
     "must be one of frbfnn-adrc, adrc, nneso-adrc, px4, got 'pid'"),
    ("flight.mission", ("hover-step", "paper"), "square", "must be one of paper, hover-step, got 'square'"),
    ("flight.duration_s", (0.0,), -1.0, "must be >= 0, got -1.0"),
    ("flight.disarm_timeout_s", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("flight.on_start_in_air", ("land", "hold"), "takeoff", "must be one of land, hold, got 'takeoff'"),
    ("flight.hover_step.altitude_m", (0.5,), 0.0, "must be > 0, got 0.0"),
    ("flight.hover_step.hold_s", (0.0,), -1.0, "must be >= 0, got -1.0"),
    ("flight.hover_step.speed_mps", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("log.dir", ("x",), "  ", "must not be empty"),
    ("log.flush_interval_s", (1e-9,), 0.0, "must be > 0, got 0.0"),
    ("link.connection", ("udpout:127.0.0.1:14580",), "bogus",
     "connection string 'bogus': expected one of udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
     "tcpin:HOST:PORT or /dev/DEVICE,BAUD"),
    ("link.signing_key", (KEY, None), "abc", "the key must be 64 hex digits (a 32-byte key), got 3 characters"),
]


@pytest.mark.parametrize("key, ok, bad, problem", RULE_EDGES)
def test_each_rule_accepts_its_edges_and_names_what_it_refuses(key, ok, bad, problem):
    for v in ok:
        assert parse_config({}, {key: v}).get(key) == v
    assert refused({key: bad}) == (key, problem)


@pytest.mark.parametrize("key, value, problem", [
    ("network.online", 1, "must be true or false, got 1"),
    ("link.system_id", 1.5, "must be an integer, got 1.5"),
    ("link.system_id", True, "must be an integer, got True"),
    ("loop.rate_hz", "fast", "must be a number, got str 'fast'"),
    ("loop.rate_hz", None, "must be a number, got null None"),
    ("loop.rate_hz", False, "must be a number, got bool False"),
    ("loop.rate_hz", math.inf, "must be finite, got inf"),
    ("loop.mode", 3, "must be a string, got int 3"),
    ("network.model_file", 3, "must be a string or null, got int 3"),
    ("link.signing_key", 1234, "must be a quoted string (64 hex digits or @FILE) or null, got int"),
    ("vehicle.inertia_kgm2", [1.0, 2.0], "must be a list of 3 numbers, got 2"),
    ("vehicle.inertia_kgm2", "big", "must be a list, got str 'big'"),
    ("mission.waypoints_ned", [], "must not be empty"),
    ("flight.hover_step", 3, "must be a mapping, got int 3"),
])
def test_type_checks_name_the_key_and_the_value(key, value, problem):
    assert refused({key: value}) == (key, problem)


def test_type_checks_inside_lists_and_unknown_keys():
    assert refused({"vehicle.inertia_kgm2": [1.0, "x", 2.0]}) == ("vehicle.inertia_kgm2[1]", "must be a number, got str 'x'")
    assert refused({"mission.waypoints_ned": [[0, 0, -1], [0, 0]]}) == ("mission.waypoints_ned[1]",
                                                                       "must be a list of 3 numbers, got 2")
    k, p = refused({"loop.rate": 5.0})
    assert k == "loop.rate" and p == "unknown key (known here: rate_hz, mode, spin_s, deadline_fraction, headroom_check_s, lockstep_spin_s)"
    c = parse_config({}, {"loop.rate_hz": 500, "vehicle.inertia_kgm2": [1, 2, 3]})
    assert c.get("loop.rate_hz") == 500.0 and isinstance(c.get("loop.rate_hz"), float)
    assert c.get("vehicle.inertia_kgm2") == [1.0, 2.0, 3.0]
    assert all(isinstance(v, float) for v in c.get("vehicle.inertia_kgm2"))


def test_parse_config_root_checks_and_merging():
    with pytest.raises(ConfigError) as e:
        parse_config([1])
    assert (e.value.key, e.value.problem) == ("<root>", "config must be a mapping of sections, got list")
    with pytest.raises(ConfigError) as e:
        parse_config({1: {}})
    assert (e.value.key, e.value.problem) == ("1", "keys must be strings")
    c = parse_config({"loop": {"rate_hz": 500.0, "mode": "realtime"}}, {"loop.rate_hz": 250.0}, source="u.yaml",
                     user_text="loop: {}")
    assert (c.get("loop.rate_hz"), c.get("loop.mode"), c.source, c.user_text) == (250.0, "realtime", "u.yaml", "loop: {}")
    assert c.overrides == {"loop.rate_hz": 250.0} and c.get("loop.spin_s") == 0.0001
    assert parse_config(None).data == parse_config({}).data == parse_config({}, None).data
    assert c.section("loop") is c.data["loop"]
    with pytest.raises(KeyError):
        c.get("loop.nothing")
    with pytest.raises(KeyError):
        c.get("loop.rate_hz.deeper")


def test_px4_and_the_output_mode():
    c = parse_config({"controller": {"name": "px4"}})
    assert (c.controller, c.output_mode) == ("px4", "attitude")
    assert parse_config({}, {"controller.name": "px4", "output.mode": "attitude"}).output_mode == "attitude"
    assert refused({"controller.name": "px4", "output.mode": "torque"}) == (
        "output.mode", "controller px4 has no torque output (the autopilot flies its own attitude loop); "
                       "use attitude")
    assert refused({"output.mode": "torque"}, {"controller": {"name": "px4"}}) == (
        "output.mode", "controller px4 has no torque output (the autopilot flies its own attitude loop); "
                       "use attitude")
    assert refused({}, {"controller": {"name": "px4"}, "output": {"mode": "torque"}})[0] == "output.mode"
    c = parse_config({}, {"controller.name": "adrc"})
    assert (c.controller, c.output_mode) == ("adrc", "torque")
    k, p = refused({"output.mode": "attitude"})
    assert k == "output.mode" and p == ("attitude output is flown by the autopilot's own attitude loop, not by "
                                       "frbfnn-adrc; use torque (PX4 <= 1.13) or rates output, or controller px4 "
                                       "for the autopilot's loop")
    assert refused({"output.mode": "thrust"}) == ("output.mode", "must be one of torque, attitude, rates, got 'thrust'")


def test_to_yaml_redacts_the_signing_key_and_signing_key_resolves_it(tmp_path):
    c = parse_config({}, {"link.signing_key": KEY})
    text = c.to_yaml()
    assert KEY not in text and yaml.safe_load(text)["link"]["signing_key"] == REDACTED
    assert yaml.safe_load(text)["loop"] == c.data["loop"]
    assert c.data["link"]["signing_key"] == KEY                       # the config itself keeps it
    assert c.signing_key() == bytes.fromhex(KEY)
    plain = parse_config({})
    assert yaml.safe_load(plain.to_yaml())["link"]["signing_key"] is None and plain.signing_key() is None
    f = tmp_path / "key"
    f.write_text(KEY + "\n")
    c = parse_config({}, {"link.signing_key": f"@{f}"})
    assert c.signing_key() == bytes.fromhex(KEY)
    f.unlink()
    with pytest.raises(ConfigError) as e:
        c.signing_key()
    assert e.value.key == "link.signing_key"


def test_core_errors_become_config_errors_with_their_key():
    e = _as_config_error(ValueError("config key 'network.q': must be in [0, 1], got 2"), "network")
    assert (e.key, e.problem) == ("network.q", "must be in [0, 1], got 2")
    e = _as_config_error(ValueError("something else: odd"), "network")
    assert (e.key, e.problem) == ("network", "something else: odd")
    e = _as_config_error(ValueError("config key 'x"), "network")
    assert (e.key, e.problem) == ("network", "config key 'x")
    assert refused({"network.q": 2.0}) == ("network.q", "must be in [0, 1], got 2.0")
    assert refused({"position.thrust_min_n": 500.0}) == ("position.thrust_min_n",
                                                        "must be >= 0 and < position.thrust_max_n")
    assert refused({"vehicle.mixer.arm_m": 0.0}) == ("vehicle.mixer.arm_m", "must be a finite number > 0, got 0.0")
    assert refused({"attitude.ladrc.k_eso": 0.0}) == ("attitude.ladrc.k_eso", "must be a finite number > 0, got 0.0")
    assert refused({"attitude.backstepping.k1": [1.0, 1.0, 0.0]}) == (
        "attitude.backstepping.k1[2]", "must be a finite number > 0, got 0.0")
    assert refused({"attitude.law": "pid"})[0] == "attitude.law"
    assert refused({"mission.hold_s": -1.0})[0] == "mission.hold_s"


def test_companion_yaml_location_by_hand():
    text = "a:\n  b: 1\n  c:\n    - 5\n    - d: 2\na2: 3\n"
    assert yaml_location(text, "a") == (1, 1) and yaml_location(text, "a.b") == (2, 3)
    assert yaml_location(text, "a.c[0]") == (4, 7) and yaml_location(text, "a.c[1].d") == (5, 7)
    assert yaml_location(text, "a2") == (6, 1)
    assert yaml_location(text, "a.c[2]") is None and yaml_location(text, "a.x") is None
    assert yaml_location(text, "a.b.q") is None and yaml_location("a: [1\n", "a") is None
    assert yaml_location("k: 1\nk: 2\n", "k") == (2, 1)                 # the last of a repeated key


def test_load_config_locates_errors_and_scrubs_keys(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("loop:\n  mode: auto\n")
    with pytest.raises(ConfigError) as e:
        load_config(f)
    assert (e.value.key, e.value.where) == ("loop.mode", f"{f}:2:3")
    f.write_text(f"link:\n  signing_key: [{KEY}\n")      # the parser quotes (part of) the key's line
    with pytest.raises(ConfigError) as e:
        load_config(f)
    assert e.value.key == "" and KEY[:16] not in e.value.details and REDACTED in e.value.details
    assert e.value.where.startswith(f"{f}:")
    with pytest.raises(ConfigError) as e:
        load_config(tmp_path / "none.yaml")
    assert (e.value.key, e.value.problem) == ("", f"cannot read config file {tmp_path / 'none.yaml'}: "
                                                  "No such file or directory")
    f.write_text("loop:\n  rate_hz: 500\n")
    c = load_config(str(f), {"loop.mode": "realtime"})
    assert (c.get("loop.rate_hz"), c.get("loop.mode"), c.source) == (500.0, "realtime", str(f))
    assert c.user_text == "loop:\n  rate_hz: 500\n"
    with pytest.raises(ConfigError) as e:
        load_config(None, {"loop.mode": "auto"})
    assert e.value.where is None
    assert isinstance(load_config(), CompanionConfig)


@pytest.mark.parametrize("autonomous, under_sitl, flying_the_companion", [
    ("always", True, True), ("always", False, True),
    ("sitl", True, True), ("sitl", False, False),
    ("never", True, False), ("never", False, False)])
def test_who_arms_and_selects_offboard(autonomous, under_sitl, flying_the_companion):
    cfg = parse_config({"flight": {"autonomous": autonomous}})
    assert cfg.autonomous(under_sitl) is flying_the_companion


def test_a_yaml_error_without_a_position_names_the_file(tmp_path):
    # pyyaml's ReaderError (a character YAML does not allow) has no problem_mark
    bad = tmp_path / "ctrl.yaml"
    bad.write_text("loop:\n  rate_hz: 500\x07\n")
    with pytest.raises(ConfigError) as e:
        load_config(bad)
    assert str(e.value).startswith(f"{bad} is not valid YAML: unacceptable character #x0007")
    assert e.value.where is None and e.value.key == "" and "\n" not in str(e.value)


def _drift_error(monkeypatch, section: str) -> ConfigError:
    """The ConfigError of loading {} when default.yaml's `section` has a key no dataclass has."""
    import companion.config as config
    real = config.defaults

    def drifted():
        d = real()
        node = d
        for part in section.split("."):
            node = node[part]
        node["not_in_the_dataclass"] = 1.0
        return d
    monkeypatch.setattr(config, "defaults", drifted)
    with pytest.raises(ConfigError) as e:
        parse_config({})
    monkeypatch.setattr(config, "defaults", real)
    return e.value


def test_a_control_core_that_does_not_match_default_yaml_is_named_by_section(monkeypatch):
    # default.yaml and the core's dataclasses drifting apart (a key one has and the other not)
    # is named by the section, not reported as a TypeError
    for section in ("attitude.ladrc", "attitude.backstepping", "vehicle.mixer", "vehicle", "attitude",
                    "network", "position", "mission"):
        e = _drift_error(monkeypatch, section)
        assert e.key == section and "does not match the control core's parameters" in e.problem
    assert parse_config({}).controller == "frbfnn-adrc"


def test_a_config_error_has_no_details_unless_the_yaml_parser_gave_some(tmp_path):
    with pytest.raises(ConfigError) as e:
        parse_config({"loop": {"rate_hz": -5}})
    assert (e.value.key, e.value.where, e.value.details) == ("loop.rate_hz", None, "")
    assert ConfigError("a.b", "bad").details == "" and str(ConfigError("", "bad")) == "bad"


def test_a_default_of_a_type_the_checker_does_not_know_is_named(monkeypatch):
    import datetime

    import companion.config as config
    real = config.defaults

    def with_a_date():             # YAML reads 2024-01-01 as a date: not a type defaults may hold
        d = real()
        d["log"]["since"] = datetime.date(2024, 1, 1)
        return d
    monkeypatch.setattr(config, "defaults", with_a_date)
    with pytest.raises(ConfigError) as e:
        parse_config({"log": {"since": "2025-01-01"}})
    assert (e.value.key, e.value.problem) == ("log.since", "unsupported default type date")


def _tuples(v):
    if isinstance(v, dict):
        return {k: _tuples(x) for k, x in v.items()}
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def test_every_shell_section_is_built_once_into_its_typed_settings():
    # the typed sections hold exactly the merged tree's values (lists as tuples), user values included
    import dataclasses

    from companion import settings
    from companion.config import CORE_SECTIONS, SHELL_SECTIONS
    c = parse_config({"loop": {"rate_hz": 500}, "link": {"input_limits": {"max_rate_rad_s": 20}},
                      "evaluate": {"envelope": {"motor_sets": ["4"]}}})
    for name in SHELL_SECTIONS:
        assert dataclasses.asdict(getattr(c, name)) == _tuples(c.data[name]), name
    assert c.loop.rate_hz == 500.0 and isinstance(c.loop.rate_hz, float)
    assert isinstance(c.link.input_limits, settings.InputLimits) and c.link.input_limits.max_rate_rad_s == 20.0
    assert c.evaluate.envelope.motor_sets == ("4",) and c.flight.hover_step.step_ned == (1.0, 0.0, 0.0)
    assert c.control == build_control_params(c) and c.control.network.model_file == "default"
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.loop.rate_hz = 1.0
    assert set(SHELL_SECTIONS) | {"controller", "excitation", *CORE_SECTIONS} == set(defaults())


def test_a_shell_section_that_does_not_match_default_yaml_is_named(monkeypatch):
    for section in ("link", "link.input_limits", "flight.hover_step", "log.rotation", "health",
                    "evaluate.sensor_noise", "evaluate.envelope"):
        e = _drift_error(monkeypatch, section)
        assert e.key == section and "does not match the shell's settings" in e.problem
