"""Every user error is one line, never a traceback (issue 6).

Hypothesis, derandomized (same examples on every run, so CI is reproducible), drives:
- the config loader (`parse_config`, `load_config` on YAML text): the result is a config or a
  ConfigError whose one-line message names the key; nothing else is ever raised;
- the scenario loader (`scenario_from_mapping`, `load_scenario`): likewise with the plant's
  ConfigError;
- both command lines in-process (`main(argv)`, stderr captured): a bad argv exits non-zero with
  one error line and no traceback; a good argv gets past every check and is stopped where the
  flight would start (the link is replaced by a stop marker, so nothing flies).
The strategies build inputs from the valid ones (the defaults, the shipped names) and mutate
them with NaN, inf, huge, negative and zero numbers, wrong types and unknown keys, so that both
outcomes are reached by construction; a last test checks both were. A few subprocess runs check
the real entry points.
"""
from __future__ import annotations

import collections
import contextlib
import io
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from companion.config import ConfigError, defaults, load_config, parse_config
from sitl_plant.config_errors import ConfigError as PlantConfigError
from sitl_plant.scenario import DEFAULTS as SCENARIO_DEFAULTS, load_scenario, scenario_from_mapping

FUZZ = settings(derandomize=True, deadline=None, max_examples=300,
                suppress_health_check=[HealthCheck.too_slow])
OUTCOMES = collections.Counter()      # (fuzz target, "ok" | "error"): both must be reached


def leaves(tree, path=()):
    for k, v in tree.items():
        if isinstance(v, dict) and v:
            yield from leaves(v, path + (k,))
        else:
            yield path + (k,), v


CONFIG_LEAVES = sorted(leaves(defaults()))
SCENARIO_LEAVES = sorted(leaves(SCENARIO_DEFAULTS))

bad_numbers = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e12, -1e12, -1, -0.5,
                               0, 0.0, 1e-12, 2 ** 63, -(2 ** 63)])
numbers = st.one_of(bad_numbers, st.floats(allow_nan=True, allow_infinity=True),
                    st.integers(-10 ** 15, 10 ** 15))
wrong_types = st.one_of(st.none(), st.booleans(), st.text(max_size=8),
                        st.lists(st.integers(-3, 3), max_size=4), st.dictionaries(st.text(max_size=4),
                                                                                    st.integers(), max_size=2))


def near(default):
    """Values of the default's own kind (often valid) and of other kinds (invalid)."""
    if isinstance(default, bool):
        same = st.booleans()
    elif isinstance(default, (int, float)):
        same = st.one_of(st.just(default), st.floats(0.5, 2.0).map(lambda f: type(default)(default * f)
                                                                   if isinstance(default, float) else
                                                                   int(round(default * f))))
    elif isinstance(default, list):
        same = st.one_of(st.just(default), st.just([x * 0.9 if isinstance(x, float) else x for x in default]),
                         st.lists(numbers, min_size=len(default), max_size=len(default)),
                         st.lists(numbers, max_size=len(default) + 2))
    elif isinstance(default, str):
        same = st.one_of(st.just(default), st.text(max_size=10))
    else:
        same = st.just(default)
    return st.one_of(same, same, numbers, wrong_types)


@st.composite
def mutated(draw, tree_defaults, tree_leaves, max_changes=3):
    """A user mapping: a few leaves of the defaults set to near()/bad values, maybe an unknown key."""
    user: dict = {}
    for _ in range(draw(st.integers(0, max_changes))):
        path, default = draw(st.sampled_from(tree_leaves))
        node = user
        for p in path[:-1]:
            node = node.setdefault(p, {}) if isinstance(node.get(p, {}), dict) else node
        node[path[-1]] = draw(near(default))
    if draw(st.integers(0, 9)) == 0:
        path, _ = draw(st.sampled_from(tree_leaves))
        node = user
        for p in path[:-2]:
            node = node.setdefault(p, {}) if isinstance(node.get(p, {}), dict) else node
        node[draw(st.sampled_from(["bogus", "Rate_hz", "x"]))] = 1
    if draw(st.integers(0, 19)) == 0:
        return draw(wrong_types)     # not even a mapping
    return user


def one_line(msg: str) -> None:
    assert msg and "\n" not in msg.strip() and "Traceback" not in msg, repr(msg)


# ------------------------------------------------------------------------------ config loader
@FUZZ
@given(mutated(defaults(), CONFIG_LEAVES))
def test_config_mapping_loads_or_is_one_config_error(user):
    try:
        cfg = parse_config(user)
    except ConfigError as exc:
        one_line(str(exc))
        OUTCOMES["config", "error"] += 1
        return
    OUTCOMES["config", "ok"] += 1
    for path, _ in CONFIG_LEAVES:
        v = cfg.get(".".join(path))
        if isinstance(v, float):
            assert math.isfinite(v)


TMP = Path(tempfile.mkdtemp(prefix="fuzz-user-errors-"))


@FUZZ
@given(st.one_of(mutated(defaults(), CONFIG_LEAVES).map(lambda u: yaml.safe_dump(u, allow_unicode=True)),
                 st.text(max_size=40), st.sampled_from(["a: [1, 2", "::", "- 1\n- 2", "loop: {rate_hz: .nan}",
                                                        "loop:\n  rate_hz: 1e999", "\t", "loop: 3"])))
def test_config_file_loads_or_is_one_config_error(text):
    p = TMP / "fuzz.yaml"
    p.write_text(text, encoding="utf-8")
    try:
        load_config(p)
    except ConfigError as exc:
        where = getattr(exc, "where", None)
        one_line(f"{where}: {exc}" if where else str(exc))
        OUTCOMES["config file", "error"] += 1
        return
    OUTCOMES["config file", "ok"] += 1


# ---------------------------------------------------------------------------- scenario loader
@FUZZ
@given(mutated(SCENARIO_DEFAULTS, SCENARIO_LEAVES, max_changes=2))
def test_scenario_mapping_loads_or_is_one_config_error(data):
    try:
        sc = scenario_from_mapping(data)
    except PlantConfigError as exc:
        one_line(str(exc))
        OUTCOMES["scenario", "error"] += 1
        return
    OUTCOMES["scenario", "ok"] += 1
    scenario_length = sc.duration_s          # the scenario's planned length (a config value, not a timing)
    assert math.isfinite(scenario_length)
    assert scenario_length > 0
    assert sc.liquid_kg >= 0


@FUZZ
@given(st.one_of(mutated(SCENARIO_DEFAULTS, SCENARIO_LEAVES, max_changes=2).map(yaml.safe_dump),
                 st.text(max_size=40), st.sampled_from(["faults: [{t: .nan}]", "initial: {pos_ned: [0, 0, 1]}",
                                                        "duration_s: -1", "{", "name: [1]"])))
def test_scenario_file_loads_or_is_one_config_error(text):
    p = TMP / "fuzz_scenario.yaml"
    p.write_text(text, encoding="utf-8")
    try:
        load_scenario(p)
    except PlantConfigError as exc:
        where = getattr(exc, "where", None)
        one_line(f"{where}: {exc}" if where else str(exc))
        OUTCOMES["scenario file", "error"] += 1
        return
    OUTCOMES["scenario file", "ok"] += 1


# ------------------------------------------------------------------------------ the two CLIs
class ReachedFlight(BaseException):
    """Raised where the flight would start (not an Exception: no handler in main swallows it)."""


def _stop(*_a, **_k):
    raise ReachedFlight


GOOD_CFG = TMP / "good.yaml"
GOOD_CFG.write_text("loop:\n  rate_hz: 250\n")
BAD_CFG = TMP / "bad.yaml"
BAD_CFG.write_text("loop:\n  rate_hz: -3\n")
NOT_YAML = TMP / "notyaml.yaml"
NOT_YAML.write_text("loop: [1, 2\n")
BLOCKER = TMP / "a_file"
BLOCKER.write_text("")
NOT_MCAP = TMP / "not.mcap"
NOT_MCAP.write_bytes(b"\x00" * 16)

number_text = st.one_of(numbers.map(repr), numbers.map(str), st.text(max_size=6),
                        st.sampled_from(["", "nan", "-inf", "1e999", "-0", "0x10", "1_000", "250", "1000",
                                         "6", "0", "2.5"]))
files = st.sampled_from([str(GOOD_CFG), str(BAD_CFG), str(NOT_YAML), str(TMP / "missing.yaml")])
log_dirs = st.sampled_from([str(TMP / "logs"), str(BLOCKER / "logs")])


def opt(name, values):
    return st.tuples(st.just(name), values).map(list)


def companion_argv():
    flight = st.lists(st.one_of(
        opt("--controller", st.sampled_from(["adrc", "px4", "frbfnn-adrc", "nneso-adrc", "pid", ""])),
        opt("--output", st.sampled_from(["torque", "attitude", "both"])),
        opt("--config", files), opt("--log-dir", log_dirs), opt("--duration", number_text),
        opt("--mission", st.sampled_from(["paper", "hover-step", "circle"])),
        opt("--rate-hz", number_text), st.just(["--bogus"]), st.just(["--verbose"])), max_size=4)
    sitl = st.tuples(st.just(["sitl"]), flight, st.lists(st.one_of(
        opt("--scenario", st.sampled_from(["hover", "scenario3", "nope", str(NOT_YAML)])),
        opt("--plant-timeout", number_text)), max_size=2))
    fly = st.tuples(st.just(["fly"]), flight, st.lists(st.one_of(
        opt("--connect", st.sampled_from(["udpin:127.0.0.1:14540", "udpin:0.0.0.0:99999", "bogus:xx",
                                          "tcp:localhost:5760", ""])), st.just(["--lockstep"])), max_size=2))
    other = st.one_of(st.just([["review"], [], []]),
                      st.tuples(st.just(["review"]), st.just([str(NOT_MCAP)]), st.just([])),
                      st.tuples(st.just(["logs"]), st.sampled_from([[], ["recover"], ["recover", str(NOT_MCAP)],
                                                                    ["recover", str(NOT_MCAP), str(TMP / "o.mcap")],
                                                                    ["bogus"]]), st.just([])),
                      st.tuples(st.sampled_from([[], ["bogus"], ["--bogus"]]), st.just([]), st.just([])))
    return st.one_of(sitl, fly, other).map(lambda t: [a for part in t for group in
                                                      ([part] if part and isinstance(part[0], str) else part)
                                                      for a in group])


def plant_argv():
    run = st.lists(st.one_of(
        opt("--scenario", st.sampled_from(["hover", "scenario1", "nope", str(NOT_YAML), str(BAD_CFG)])),
        st.sampled_from([["--lockstep"], ["--realtime"], ["--speed-report"], ["--bogus"]]),
        opt("--rate-hz", number_text), opt("--duration", number_text), opt("--seed", number_text),
        opt("--lockstep-timeout", number_text), opt("--autopilot-params", files),
        opt("--connect", st.sampled_from(["udpout:127.0.0.1:14540", "bogus:xx"])),
        opt("--parent-pid", number_text)), max_size=4)
    params = st.lists(opt("--scenario", st.sampled_from(["hover", "scenario3", "nope", str(NOT_YAML)])),
                      max_size=2)
    return st.one_of(run.map(lambda o: ["run"] + [a for g in o for a in g]),
                     params.map(lambda o: ["params"] + [a for g in o for a in g]),
                     st.sampled_from([[], ["bogus"], ["--bogus"]]))


def run_main(main, argv) -> tuple:
    """main(argv) in-process -> ('flight' | exit code, stderr text)."""
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as e:      # argparse
            code = e.code
        except ReachedFlight:
            code = "flight"
    return code, err.getvalue()


def check_user_error(code, err: str, prefix: str, verbose: bool = False) -> None:
    """Non-zero, no traceback, one line naming the problem (argparse puts its usage first);
    --verbose asks for the parser's full text after that line."""
    assert code != 0, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    errors = [ln for ln in lines if not ln.startswith(("usage:", " "))]
    assert errors and (errors[0].startswith(f"{prefix}: error: ") or ": " in errors[0]), err
    if not verbose:
        assert len(errors) == 1 and lines[-1] == errors[0], err


@FUZZ
@given(companion_argv())
def test_companion_cli_bad_input_is_one_line(argv):
    import companion.cli as cli
    import companion.flight as flight
    cwd = os.getcwd()
    os.chdir(TMP)                      # nothing a fuzzed argv creates lands in the work tree
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(flight, "CompanionLink", _stop)     # where a flight opens its link
            code, err = run_main(cli.main, argv)
    finally:
        os.chdir(cwd)
    if code == "flight" or code == 0:
        OUTCOMES["companion cli", "ok"] += 1
        assert "Traceback" not in err
        return
    OUTCOMES["companion cli", "error"] += 1
    check_user_error(code, err, "companion", "--verbose" in argv)


@FUZZ
@given(plant_argv())
def test_plant_cli_bad_input_is_one_line(argv):
    import sitl_plant.cli as cli
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cli.mav, "open_link", _stop)
        code, err = run_main(cli.main, argv)
    if code == "flight" or code == 0:
        OUTCOMES["plant cli", "ok"] += 1
        assert "Traceback" not in err
        return
    OUTCOMES["plant cli", "error"] += 1
    check_user_error(code, err, "sitl-plant", "--verbose" in argv)


def test_the_fuzzers_reached_both_good_and_bad_inputs():
    if not OUTCOMES:
        pytest.skip("run with the fuzz tests above")
    print(dict(OUTCOMES))
    targets = {t for t, _ in OUTCOMES}
    for t in targets:
        assert OUTCOMES[t, "ok"] > 0 and OUTCOMES[t, "error"] > 0, dict(OUTCOMES)


# ------------------------------------------------------------------- the real entry points
@pytest.mark.parametrize("argv", [
    ["companion", "sitl", "--rate-hz", "nan"],
    ["companion", "sitl", "--config", str(BAD_CFG)],
    ["companion", "fly", "--config", str(NOT_YAML)],
    ["companion", "logs", "recover", str(NOT_MCAP), str(TMP / "out.mcap")],
    ["sitl_plant", "run", "--duration", "-1"],
    ["sitl_plant", "run", "--scenario", str(NOT_YAML)],
    ["sitl_plant", "params", "--scenario", "nope"],
])
def test_real_entry_points_print_one_line(argv):
    p = subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True, timeout=60)
    check_user_error(p.returncode, p.stderr, "companion" if argv[0] == "companion" else "sitl-plant")
