"""Plausibility bounds of the companion's configuration (companion/config_bounds.py, issue 20 item 3).

Hand-derived edges at the defaults: weight (26.8 + 0) * 9.8 = 262.64 N; arm l = 0.523259 m, so
d = sqrt(2) l = 0.74 m; vehicle.thrust_max_n 480 N; k = 0.044967 m; loop.rate_hz 1000, so the
largest observer pole is 2 pi 1000/10 = 628.3 rad/s; k_eso 5; velocity limits 2 (xy) and 1 (z) m/s.
"""
import copy
import math

import pytest
from hypothesis import given, settings, strategies as st

from companion.config import ConfigError, defaults, parse_config
from companion.config_bounds import BOUNDS, out_of_bounds

DEFAULTS = defaults()


def base_key(key):
    return key.split("[")[0]


def tree_get(tree):
    """A `get` over a nested dict: 'a.b' and 'a.b[i]'."""
    def get(dotted):
        node = tree
        for part in dotted.split("."):
            name, _, index = part.partition("[")
            node = node[name]
            if index:
                node = node[int(index.rstrip("]"))]
        return node
    return get


def set_value(tree, key, value):
    """The tree with `key` (maybe 'a.b[i]') set to value (a copy)."""
    tree = copy.deepcopy(tree)
    *parents, last = base_key(key).split(".")
    node = tree
    for p in parents:
        node = node[p]
    if "[" in key:
        node[last][int(key.split("[")[1].rstrip("]"))] = value
    else:
        node[last] = value
    return tree


def override(key, value):
    """parse_config overrides setting `key` (an element of a list: the whole list)."""
    name = base_key(key)
    return {name: tree_get(set_value(DEFAULTS, key, value))(name)}


def row(key, unit):
    (b,) = [b for b in BOUNDS if b.key == key and b.unit == unit]
    return b


# key, unit (tells two rows of one key apart), values inside, values outside (all at the defaults)
EDGES = [
    ("vehicle.mass_kg", "kg", (0.02, 26.8, 1000.0), (0.019, 1001.0, 1e12)),
    ("vehicle.gravity_mps2", "m/s^2", (9.7, 9.8, 10.0), (9.69, 10.01, 1.62)),
    ("vehicle.mixer.arm_m", "m", (0.02, 3.5), (0.0199, 3.51)),
    ("vehicle.mixer.yaw_moment_per_thrust_m", "m", (0.001, 0.5), (0.00099, 0.51)),
    ("vehicle.thrust_max_n", "", (328.31, 480.0, 2626.39), (328.29, 2626.41, 1e12)),   # 1.25, 10 x 262.64
    # radius of gyration sqrt(J/26.8) in [0.1 d, d + l] = [0.074, 1.2633] m: J in [0.1468, 42.77]
    ("vehicle.inertia_kgm2[0]", "m", (0.15, 2.28, 42.7), (0.14, 42.8)),
    ("vehicle.inertia_kgm2[1]", "m", (0.15, 2.28), (0.14, 1e12)),
    ("vehicle.inertia_kgm2[2]", "m", (0.15, 3.857), (0.14,)),
    # J_i <= J_j + J_k: J0 <= 2.28 + 3.857 = 6.137, J2 <= 4.56
    ("vehicle.inertia_kgm2[0]", "kg m^2", (2.28, 6.13), (6.14,)),
    ("vehicle.inertia_kgm2[1]", "kg m^2", (6.13,), (6.14,)),
    ("vehicle.inertia_kgm2[2]", "kg m^2", (3.857, 4.55), (4.57,)),
    # 0.5..2 x l 480/2 = 125.58 N m: [62.79, 251.17]
    ("vehicle.torque_max_nm[0]", "N m", (62.8, 125.6, 251.1), (62.7, 251.2)),
    ("vehicle.torque_max_nm[1]", "N m", (62.8, 251.1), (62.7, 251.2)),
    ("vehicle.torque_max_nm[2]", "N m", (4.0, 10.79), (10.8,)),             # k 480/2 = 10.792
    ("attitude.ladrc.settle_time_s[0]", "s", (0.05, 0.5, 20.0), (0.049, 20.1, 1e-6)),
    ("attitude.ladrc.settle_time_s[1]", "s", (0.05, 20.0), (0.049, 20.1)),
    ("attitude.ladrc.settle_time_s[2]", "s", (0.05, 20.0), (0.049, 20.1)),
    ("attitude.ladrc.k_eso", "", (1.0, 5.0, 20.0), (0.99, 20.1)),
    ("network.deriv_cutoff_hz", "Hz", (20.0, 499.9), (500.0, 1000.0)),
    ("output.rate_max_rad_s[0]", "rad/s", (1.5, 31.41), (31.42, 1e12)),      # 1800 deg/s = 31.416 rad/s
    ("output.rate_max_rad_s[1]", "rad/s", (31.41,), (31.42,)),
    ("output.rate_max_rad_s[2]", "rad/s", (0.8, 31.41), (31.42,)),
    ("position.kp_pos[0]", "1/s", (0.1, 1.0, 2.0), (0.0, 0.09, 2.01)),
    ("position.kp_pos[1]", "1/s", (0.1, 1.5), (0.0, 1.51)),
    ("position.kp_vel[0]", "1/s", (1.2, 5.0), (0.0, 1.19, 5.01)),
    ("position.kp_vel[1]", "1/s", (2.0, 15.0), (0.0, 1.99, 15.01)),
    ("position.ki_vel[0]", "1/s^2", (0.0, 60.0), (60.1,)),
    ("position.ki_vel[1]", "1/s^2", (0.2, 3.0), (0.0, 0.19, 3.01)),
    ("position.vel_max_xy_mps", "m/s", (1.0, 20.0), (0.09, 20.1)),
    ("position.vel_max_z_mps", "m/s", (1.0, 4.0), (0.49, 4.1)),
    ("position.accel_max_xy_mps2", "m/s^2", (2.0, 15.0), (1.9, 15.1)),
    ("position.tilt_max_rad", "rad", (0.349, 1.553), (0.34, 1.56)),
    ("position.integ_max_xy_mps2", "m/s^2", (9.8,), (9.81,)),
    ("position.integ_max_z_mps2", "m/s^2", (9.8,), (9.81,)),
    ("position.thrust_max_n", "N", (262.7, 480.0), (262.6, 480.1)),        # (262.64, 480]
    ("position.thrust_min_n", "N", (0.1, 262.6), (0.0, 262.7)),            # (0, 262.64)
    ("mission.takeoff_speed_mps", "m/s", (1.0,), (1.01,)),
    ("mission.land_speed_mps", "m/s", (1.0,), (1.01,)),
    ("mission.cruise_speed_mps", "m/s", (2.0,), (2.01,)),
    ("flight.hover_step.speed_mps", "m/s", (1.0, 3.0, 20.0), (20.01, 100.0)),
    ("flight.hover_step.altitude_m", "m", (0.5, 120.0), (0.49, 121.0)),
    ("link.max_sample_age_s", "s", (0.002, 1.0), (0.0019, 1.01)),
]
# rows whose limit is the loop rate: their edges at 1000 Hz (628.3 rad/s), tested by row
RATE_ROWS = [("attitude.ladrc.settle_time_s[%d]" % i, "rad/s") for i in range(3)] + [
    (f"attitude.backstepping.{k}[{i}]", "1/s") for k in ("k1", "k2") for i in range(3)]


def test_every_bound_has_hand_picked_edges():
    tested = {(k, u) for k, u, _, _ in EDGES} | set(RATE_ROWS)
    assert {(b.key, b.unit) for b in BOUNDS} == tested


def test_the_shipped_defaults_are_inside_every_bound():
    get = tree_get(DEFAULTS)
    assert [b.key for b in BOUNDS if b.problem(get)] == []
    assert out_of_bounds(get) is None
    parse_config({})                                   # and they load


@pytest.mark.parametrize("key, unit, inside, outside", EDGES)
def test_each_bound_accepts_inside_and_refuses_outside_by_its_row(key, unit, inside, outside):
    b = row(key, unit)
    for v in inside:
        assert b.problem(tree_get(set_value(DEFAULTS, key, v))) is None, v
    for v in outside:
        get = tree_get(set_value(DEFAULTS, key, v))
        problem = b.problem(get)
        assert problem is not None and f"must be in {b.range_text(get)}" in problem, v
        assert problem.endswith(f"got {v:.6g}") and "\n" not in problem


@pytest.mark.parametrize("key, unit, inside, outside", EDGES)
def test_a_config_outside_a_bound_is_refused_naming_the_key(key, unit, inside, outside):
    for v in outside:
        with pytest.raises(ConfigError) as exc:
            parse_config({}, override(key, v))
        assert exc.value.key == key and "must be in " in exc.value.problem, (v, str(exc.value))


@pytest.mark.parametrize("key, unit", RATE_ROWS)
def test_observer_and_backstepping_poles_stay_below_a_tenth_of_the_sample_rate(key, unit):
    b = row(key, unit)
    get = tree_get(DEFAULTS)
    assert b.limits(get) == pytest.approx((0.0, 2 * math.pi * 1000 / 10))
    if "ladrc" in key:     # |s_ESO| = 5 * 6/T: T = 0.0478 s is 627.6 rad/s, 0.0477 s is 628.9
        inside, outside = 0.0478, 0.0477
    else:
        inside, outside = 628.0, 629.0
    assert b.problem(tree_get(set_value(DEFAULTS, key, inside))) is None
    problem = b.problem(tree_get(set_value(DEFAULTS, key, outside)))
    assert b.range_text(get) in ("[0, 628.3]", "(0, 628.3]")
    assert problem and f"must be in {b.range_text(get)} " in problem and "loop.rate_hz" in problem


@pytest.mark.parametrize("rate", [50, 1])
def test_a_loop_too_slow_for_the_observer_is_refused_naming_the_rate(rate):
    # 50 Hz: 2 pi 50/10 = 31.4 rad/s < the roll observer's 5 * 6/0.5 = 60 rad/s
    with pytest.raises(ConfigError) as exc:
        parse_config({"loop": {"rate_hz": rate}})
    assert exc.value.key == "attitude.ladrc.settle_time_s[0]" and "loop.rate_hz" in exc.value.problem
    assert f"must be in [0, {2 * math.pi * rate / 10:.4g}] rad/s" in exc.value.problem


def test_the_issues_absurd_values_are_refused_in_one_line():
    def message(over):
        with pytest.raises(ConfigError) as exc:
            parse_config({}, over)
        return str(exc.value)
    assert message({"vehicle.mass_kg": 1e12}) == (
        "vehicle.mass_kg: must be in [0.02, 1000] kg (a 27 g Crazyflie 2.1 to a 600 kg passenger "
        "multirotor), got 1e+12")
    assert message({"vehicle.thrust_max_n": 1e12}) == (      # 1e12/262.64 = 3.807e9
        "vehicle.thrust_max_n: thrust-to-weight vehicle.thrust_max_n/((vehicle.mass_kg + "
        "vehicle.payload_kg)*vehicle.gravity_mps2) = 3.807e+09 must be in [1.25, 10] (hover at 80 % "
        "to 10 % of full thrust, PX4's MPC_THR_HOVER range 0.1..0.8), got 1e+12")
    assert message({"position.kp_vel": [0.0, 0.0]}).startswith(
        "position.kp_vel[0]: must be in [1.2, 5] 1/s")
    assert message({"flight.hover_step.speed_mps": 100.0}).startswith(
        "flight.hover_step.speed_mps: must be in (0, 20] m/s")
    assert message({"attitude.ladrc.settle_time_s": [1e-6, 0.5, 2.0]}).startswith(
        "attitude.ladrc.settle_time_s[0]: must be in [0.05, 20] s")
    # a payload the thrust cannot carry: 480/((26.8 + 20) 9.8) = 1.047
    assert "= 1.047 must be in [1.25, 10]" in message({"vehicle.payload_kg": 20.0})


BOUNDED_KEYS = sorted({b.key for b in BOUNDS})
magnitudes = st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                       st.floats(-3, 13).map(lambda e: 10.0 ** e),      # every order of magnitude
                       st.floats(0.0, 30.0))


@given(st.sampled_from(BOUNDED_KEYS), magnitudes)
@settings(max_examples=500, deadline=None)
def test_any_value_of_a_bounded_key_is_accepted_inside_or_refused_naming_it(key, value):
    try:
        cfg = parse_config({}, override(key, value))
    except ConfigError as exc:              # any other exception fails the test (a traceback)
        short = base_key(key)
        assert exc.key.startswith(short) or short in exc.problem, (key, value, str(exc))
        assert "\n" not in str(exc)
        return
    assert out_of_bounds(cfg.get) is None   # accepted: inside every bound, this one too
    assert [b.key for b in BOUNDS if b.key == key and b.problem(cfg.get)] == []


def test_a_float_without_a_dot_is_a_number_as_in_yaml_1_2(tmp_path):
    from companion.config import load_config, parse_yaml
    assert parse_yaml("a: 1e12\nb: -2E+2\nc: 5e-3\nd: '1e3'\ne: 12\nf: 1e\n") == {
        "a": 1e12, "b": -200.0, "c": 0.005, "d": "1e3", "e": 12, "f": "1e"}
    f = tmp_path / "c.yaml"
    f.write_text("vehicle:\n  mass_kg: 3e1\n")          # 30 kg, not the string '3e1'
    assert load_config(f).get("vehicle.mass_kg") == 30.0


def test_every_bounded_key_is_in_the_configuration_doc():
    from pathlib import Path
    doc = (Path(__file__).parent.parent / "docs" / "configuration.md").read_text(encoding="utf-8")
    missing = {base_key(b.key) for b in BOUNDS
               if base_key(b.key) not in doc and base_key(b.key).rsplit(".", 1)[-1] not in doc}
    assert missing == set()
