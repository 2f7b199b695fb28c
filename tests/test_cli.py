"""`companion` command line (companion/cli.py): argument types, the parser's defaults and usage
errors, the config overrides each option sets, and each subcommand's own checks, in-process.
Nothing flies: the flight, bench, evaluate, collect and train entry points are replaced by
recorders, so each test checks what the CLI handed them, what it printed and its exit code."""
from __future__ import annotations

import argparse
import contextlib
import io
import signal
from types import SimpleNamespace

import pytest
from cli_table import run_main

import companion.cli as cli

KEY_HEX = "00112233445566778899aabbccddeeff" * 2


def run(argv):
    """main(argv) -> (exit code, stdout, stderr)."""
    return run_main(cli.main, argv)


def parse(argv):
    return cli.build_parser().parse_args(argv)


# ------------------------------------------------------------------------- argument types
def test_positive_float():
    assert cli._positive_float("2.5") == 2.5 and cli._positive_float("1e-3") == 0.001
    for text, problem in (("x", "expected a number, got 'x'"), ("0", "must be > 0, got '0'"),
                          ("-2", "must be > 0, got '-2'"), ("nan", "must be > 0, got 'nan'"),
                          ("inf", "must be > 0, got 'inf'")):
        with pytest.raises(argparse.ArgumentTypeError) as e:
            cli._positive_float(text)
        assert str(e.value) == problem


def test_non_negative_float():
    assert cli._non_negative_float("0") == 0.0 and cli._non_negative_float("3") == 3.0
    for text, problem in (("x", "expected a number, got 'x'"),
                          ("-1", "must be >= 0 (0 = the whole mission), got '-1'"),
                          ("nan", "must be >= 0 (0 = the whole mission), got 'nan'"),
                          ("inf", "must be >= 0 (0 = the whole mission), got 'inf'")):
        with pytest.raises(argparse.ArgumentTypeError) as e:
            cli._non_negative_float(text)
        assert str(e.value) == problem


def test_signing_key_arg_keeps_the_text_and_names_a_bad_one(tmp_path):
    assert cli._signing_key_arg(KEY_HEX) == KEY_HEX
    f = tmp_path / "key"
    f.write_text(KEY_HEX)
    assert cli._signing_key_arg(f"@{f}") == f"@{f}"
    with pytest.raises(argparse.ArgumentTypeError, match="64 hex digits"):
        cli._signing_key_arg("abcd")


# ------------------------------------------------------------------------------- the parser
def test_sitl_and_fly_defaults_leave_the_config_alone():
    a = parse(["sitl"])
    assert (a.command, a.scenario, a.plant_timeout, a.signing) == ("sitl", "scenario3", 30.0, False)
    for k in ("controller", "output", "config", "log_dir", "duration", "mission", "autonomous",
              "rate_hz", "signing_key"):
        assert getattr(a, k) is None, k
    assert cli._overrides(a) == {} and a.verbose is False
    f = parse(["fly"])
    assert (f.connect, f.lockstep, f.scenario) == (None, False, "external")


def test_every_flight_option_becomes_its_config_key():
    a = parse(["fly", "--controller", "adrc", "--output", "rates", "--log-dir", "L", "--duration", "0",
               "--mission", "hover-step", "--rate-hz", "250", "--signing-key", KEY_HEX,
               "--autonomous", "never", "--config", "c.yaml", "--connect", "udpin:0.0.0.0:1", "--lockstep",
               "--verbose"])
    assert cli._overrides(a) == {
        "controller.name": "adrc", "output.mode": "rates", "log.dir": "L", "flight.duration_s": 0.0,
        "flight.mission": "hover-step", "loop.rate_hz": 250.0, "link.signing_key": KEY_HEX,
        "flight.autonomous": "never"}
    assert (a.config, a.connect, a.lockstep, a.verbose) == ("c.yaml", "udpin:0.0.0.0:1", True, True)


def test_other_subcommands_defaults():
    b = parse(["bench"])
    assert (b.controller, b.rate_hz, b.config, b.seconds, b.json, b.verbose) == (None, None, None, 3.0, None, False)
    c = parse(["collect", "--out", "D"])
    assert (c.out, c.seed, c.rate_hz, c.controller, c.limit, c.config) == ("D", 1, 250.0, "adrc", None, None)
    t = parse(["train", "a.mcap", "b", "--out", "O"])
    assert (t.logs, t.out, t.epochs, t.seed, t.install, t.config) == (["a.mcap", "b"], "O", None, 0, False, None)
    e = parse(["evaluate"])
    assert (e.scenarios, e.controllers, e.seeds, e.workers, e.ray, e.envelope, e.no_progress) == \
        (None, None, None, None, None, False, False)
    r = parse(["review", "x.mcap"])
    assert (r.log, r.out, r.verbose) == ("x.mcap", None, False)
    lg = parse(["logs", "recover", "in.mcap", "out.mcap"])
    assert (lg.logs_command, lg.input, lg.output) == ("recover", "in.mcap", "out.mcap")
    s = parse(["service", "install"])
    assert (s.service_command, s.user, s.force, s.connect, s.config, s.unit_dir, s.print_only) == \
        ("install", False, False, None, None, None, False)


@pytest.mark.parametrize("argv, text", [
    ([], "the following arguments are required: COMMAND"),
    (["hover"], "argument COMMAND: invalid choice: 'hover'"),
    (["sitl", "--controller", "pid"], "argument --controller: invalid choice: 'pid'"),
    (["sitl", "--rate-hz", "0"], "argument --rate-hz: must be > 0, got '0'"),
    (["fly", "--duration", "-1"], "argument --duration: must be >= 0 (0 = the whole mission), got '-1'"),
    (["sitl", "--signing-key", "ab"], "argument --signing-key: "),
    (["bench", "--seconds", "nan"], "argument --seconds: must be > 0, got 'nan'"),
    (["evaluate", "--workers", "2", "--ray", "auto"], "not allowed with argument"),
    (["logs"], "the following arguments are required: LOGS_COMMAND"),
    (["logs", "recover", "in.mcap"], "the following arguments are required: OUT"),
    (["service", "install", "--bogus"], "unrecognized arguments: --bogus"),
    (["service"], "the following arguments are required: SERVICE_COMMAND"),
    (["collect"], "the following arguments are required: --out"),
])
def test_usage_errors_are_usage_then_one_companion_error_line(argv, text):
    code, out, err = run(argv)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert lines[0].startswith("usage: companion")
    assert lines[-1].startswith("companion: error: ") and text in lines[-1], err
    assert sum(ln.startswith("companion: error: ") for ln in lines) == 1


def test_help_is_the_overview_and_the_start_here_text():
    text = cli.build_parser().format_help()
    assert cli.OVERVIEW in text and cli.START_HERE in text     # raw, not re-wrapped


# ----------------------------------------------------------------------------- subcommands
@pytest.fixture
def flights(monkeypatch):
    """fly_sitl / fly_connected replaced by recorders returning exit code 0."""
    import companion.flight as flight
    calls = {}

    def fly_sitl(cfg, scenario, **kw):
        calls["sitl"] = (cfg, scenario, kw)
        return SimpleNamespace(exit_code=3)

    def fly_connected(cfg, scenario, **kw):
        calls["fly"] = (cfg, scenario, kw)
        return SimpleNamespace(exit_code=1)
    monkeypatch.setattr(flight, "fly_sitl", fly_sitl)
    monkeypatch.setattr(flight, "fly_connected", fly_connected)
    monkeypatch.setattr(signal, "signal", lambda *a: None)
    return calls


def test_sitl_loads_the_config_with_the_options_in_lockstep(flights):
    code, out, err = run(["sitl", "--scenario", "hover", "--controller", "adrc", "--rate-hz", "250",
                          "--plant-timeout", "5", "--verbose"])
    assert (code, err) == (3, "")                      # fly_sitl's exit code, passed through
    cfg, scenario, kw = flights["sitl"]
    assert scenario == "hover" and kw["plant_timeout_s"] == 5.0 and kw["verbose"] is True
    assert cfg.get("loop.mode") == "lockstep" and cfg.get("controller.name") == "adrc"
    assert cfg.get("loop.rate_hz") == 250.0 and cfg.get("link.signing_key") in (None, "")
    from companion.status_line import StatusLine
    assert kw["status_factory"] is StatusLine


def test_sitl_signing_is_a_fresh_key_and_not_with_a_given_one(flights):
    code, _, _ = run(["sitl", "--signing"])
    key = flights["sitl"][0].get("link.signing_key")
    assert code == 3 and len(bytes.fromhex(key)) == 32
    run(["sitl", "--signing"])
    assert flights["sitl"][0].get("link.signing_key") != key          # fresh each time
    flights.clear()
    code, out, err = run(["sitl", "--signing", "--signing-key", KEY_HEX])
    assert code == 2 and "sitl" not in flights
    assert err == "companion: error: give --signing (a fresh key) or --signing-key, not both\n"


def test_fly_sets_connection_and_clock(flights):
    code, _, err = run(["fly", "--connect", "udpin:0.0.0.0:14999"])
    assert (code, err) == (1, "")
    cfg, scenario, kw = flights["fly"]
    assert scenario == "external" and cfg.get("link.connection") == "udpin:0.0.0.0:14999"
    assert cfg.get("loop.mode") == "realtime" and kw["journal"] is True and kw["rotate_logs"] is True
    run(["fly", "--lockstep", "--scenario", "field7"])
    cfg, scenario, _ = flights["fly"]
    assert cfg.get("loop.mode") == "lockstep" and scenario == "field7"
    from companion.config import load_config
    assert cfg.get("link.connection") == load_config().get("link.connection")   # not given: config's


def test_a_config_error_is_one_line_with_its_place_and_details_on_verbose(flights, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("loop:\n  rate_hz: -5\n")
    code, out, err = run(["sitl", "--config", str(bad)])
    assert code == 2 and out == "" and "sitl" not in flights
    assert err.splitlines() == [f"{bad}:2:3: loop.rate_hz: must be in [1, 1000] Hz, got -5.0"], err
    broken = tmp_path / "broken.yaml"
    broken.write_text("loop: [\n")
    _, _, quiet = run(["fly", "--config", str(broken)])
    code, _, loud = run(["fly", "--config", str(broken), "--verbose"])
    assert code == 2 and len(quiet.splitlines()) == 1 and len(loud.splitlines()) > 1
    assert loud.splitlines()[0] == quiet.splitlines()[0]
    code, _, err = run(["fly", "--connect", "bogus://x"])
    assert code == 2 and err.startswith("companion: error: ") and len(err.splitlines()) == 1


def test_interrupted_is_exit_1_and_sigterm_is_an_interrupt(monkeypatch):
    import companion.flight as flight
    installed = {}
    monkeypatch.setattr(signal, "signal", lambda s, h: installed.__setitem__(s, h))

    def fly_sitl(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(flight, "fly_sitl", fly_sitl)
    code, out, err = run(["sitl"])
    assert (code, out, err) == (1, "", "companion: interrupted\n")
    assert installed[signal.SIGTERM] is cli._sigterm_as_interrupt
    with pytest.raises(KeyboardInterrupt):
        cli._sigterm_as_interrupt(signal.SIGTERM, None)


def test_bench_exit_code_is_the_headroom_verdict_and_json_errors_are_usage(monkeypatch, tmp_path):
    import companion.benchmark as bench
    seen = {}

    def run_bench(cfg, loop_s):
        seen["loop_s"], seen["rate"] = loop_s, cfg.get("loop.rate_hz")
        return SimpleNamespace(headroom=seen.get("headroom", 2.0), report=lambda: "REPORT")
    monkeypatch.setattr(bench, "run_bench", run_bench)
    monkeypatch.setattr(bench, "write_json", lambda r, p: seen.__setitem__("json", p))
    code, out, err = run(["bench", "--seconds", "0.5", "--rate-hz", "500", "--json", "x.json"])
    assert (code, out, err) == (0, "REPORT\n", "")
    assert seen == {"loop_s": 0.5, "rate": 500.0, "json": "x.json"}
    seen["headroom"] = 1.99
    assert run(["bench"])[0] == 1
    seen["headroom"] = 2.0

    def no_space(r, p):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(bench, "write_json", no_space)
    code, out, err = run(["bench", "--json", str(tmp_path / "b.json")])
    assert code == 2 and err == f"companion: error: --json {tmp_path / 'b.json'}: No space left on device\n"

    def cannot(cfg, loop_s):
        raise OSError("no such controller binary")
    monkeypatch.setattr(bench, "run_bench", cannot)
    code, _, err = run(["bench"])
    assert code == 2 and err == "companion: error: bench: no such controller binary\n"


def test_review_errors_are_usage(tmp_path):
    code, out, err = run(["review", str(tmp_path / "none.mcap")])
    assert code == 2 and err.startswith("companion: error: ") and "none.mcap" in err
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a log")
    code, out, err = run(["review", str(bad)])
    assert code == 2 and err == f"companion: error: {bad}: not an MCAP file (bad magic b'not a lo')\n"


def test_review_prints_the_review_and_its_plots(monkeypatch):
    import companion.analysis as evaluation
    import companion.analysis.review_plots as plots
    monkeypatch.setattr(evaluation, "review", lambda p: f"REVIEW {p}")
    monkeypatch.setattr(plots, "review_plots", lambda p, out: [f"{out}/a.png", f"{out}/b.png"])
    assert run(["review", "x.mcap"]) == (0, "REVIEW x.mcap\n", "")
    assert run(["review", "x.mcap", "--out", "P"]) == (0, "REVIEW x.mcap\nplot: P/a.png\nplot: P/b.png\n", "")

    def missing(p):
        raise FileNotFoundError(p)
    monkeypatch.setattr(evaluation, "review", missing)
    assert run(["review", "y.mcap"]) == (2, "", "companion: error: y.mcap: no such file\n")


def test_collect_and_train_check_their_counts(monkeypatch):
    import companion.experiment.collect as collect
    import companion.training.run as train
    got = {}

    def fake_collect(out, seed, base_cfg, rate_hz, controller, limit):
        got["collect"] = (out, seed, rate_hz, controller, limit)
        return {"flights": [{"exit_code": 0, "log": "a"}, {"exit_code": 1, "log": None}]}
    monkeypatch.setattr(collect, "collect", fake_collect)
    assert run(["collect", "--out", "D", "--limit", "0"]) == (2, "", "companion: error: --limit must be >= 1, got 0\n")
    code, out, _ = run(["collect", "--out", "D", "--seed", "4", "--limit", "2", "--rate-hz", "100"])
    assert code == 0 and got["collect"] == ("D", 4, 100.0, "adrc", 2)
    assert out == "collected 2 flights (1 in control) into D; manifest: D/manifest.json\n"
    monkeypatch.setattr(collect, "collect", lambda *a, **k: {"flights": [{"exit_code": 1, "log": None}]})
    assert run(["collect", "--out", "D"])[0] == 1                   # no log at all: failed

    def fake_train(logs, out, cfg, epochs, seed, install):
        got["train"] = (logs, out, epochs, seed, install)
        if logs == ["none"]:
            raise train.TrainingInputError("none: no flight logs")
        return "TRAINED"
    monkeypatch.setattr(train, "train_command", fake_train)
    assert run(["train", "l.mcap", "--out", "O", "--epochs", "0"]) == \
        (2, "", "companion: error: --epochs must be >= 1, got 0\n")
    assert run(["train", "l.mcap", "--out", "O", "--epochs", "2", "--seed", "3", "--install"]) == (0, "TRAINED\n", "")
    assert got["train"] == (["l.mcap"], "O", 2, 3, True)
    assert run(["train", "none", "--out", "O"]) == (2, "", "companion: error: none: no flight logs\n")


def test_logs_recover_refuses_an_existing_output_and_prints_the_summary(monkeypatch, tmp_path):
    import companion.flightlog.recover as recover
    out_file = tmp_path / "o.mcap"
    monkeypatch.setattr(recover, "recover_log",
                        lambda i, o: SimpleNamespace(summary=lambda: f"recovered {i} -> {o}"))
    assert run(["logs", "recover", "in.mcap", str(out_file)]) == (0, f"recovered in.mcap -> {out_file}\n", "")
    out_file.write_bytes(b"")
    assert run(["logs", "recover", "in.mcap", str(out_file)]) == \
        (2, "", f"companion: error: {out_file}: already exists; give a new output name\n")


def test_service_install_checks_before_writing(tmp_path):
    code, out, err = run(["service", "install", "--print", "--connect", "/dev/ttyTHS1,921600"])
    assert code == 0 and err == "" and "\n[Unit]\n" in out and "--connect /dev/ttyTHS1,921600" in out
    assert not list(tmp_path.iterdir())
    auto = tmp_path / "auto.yaml"
    auto.write_text("flight:\n  autonomous: always\n")
    code, out, err = run(["service", "install", "--unit-dir", str(tmp_path / "u"), "--config", str(auto)])
    assert code == 2 and out == "" and not (tmp_path / "u").exists()
    assert err == (f"companion: error: {auto}: flight.autonomous is 'always': a service restarted "
                   f"after every flight would take off again on its own; the service needs 'sitl' or "
                   f"'never' (the pilot arms and selects OFFBOARD)\n")
    code, out, err = run(["service", "install", "--unit-dir", str(tmp_path / "u")])
    assert code == 0 and out.startswith(f"wrote {tmp_path / 'u'}/") and err == ""


@pytest.fixture
def evaluations(monkeypatch):
    import companion.evaluation.evaluate as ev
    calls = {}

    def evaluate(cfg, out, **kw):
        calls["cfg"], calls["out"], calls["kw"] = cfg, out, kw
        return SimpleNamespace(text="TABLE", failures=calls.get("failures", 0))
    monkeypatch.setattr(ev, "evaluate", evaluate)
    return calls


def test_evaluate_passes_its_options_and_overrides(evaluations, tmp_path):
    code, out, err = run(["evaluate", "--duration", "4", "--mission", "hover-step", "--rate-hz", "200",
                          "--seeds", "2", "--workers", "3", "--controllers", "adrc", "px4",
                          "--scenarios", "hover", "some.yaml", "--out", str(tmp_path / "E"), "--envelope",
                          "--no-progress"])
    assert (code, out, err) == (0, "TABLE\n", "")
    kw = evaluations["kw"]
    assert kw["overrides"] == {"flight.duration_s": 4.0, "flight.mission": "hover-step", "loop.rate_hz": 200.0}
    assert evaluations["cfg"].get("loop.rate_hz") == 200.0 and evaluations["out"] == tmp_path / "E"
    assert kw["scenarios"][0] == "hover" and kw["scenarios"][1].endswith("/some.yaml") and \
        kw["scenarios"][1].startswith("/")                    # a file path is made absolute
    assert (kw["controllers"], kw["seeds"], kw["workers"], kw["ray_address"]) == (["adrc", "px4"], 2, 3, None)
    assert (kw["envelope"], kw["progress"], kw["config_file"]) == (True, False, None)
    assert kw["command"].startswith("companion evaluate --duration 4 --mission hover-step")
    evaluations["failures"] = 1
    code, _, _ = run(["evaluate", "--out", str(tmp_path / "E")])
    assert code == 1
    kw = evaluations["kw"]
    assert kw["overrides"] == {} and kw["scenarios"] is None and kw["progress"] is True
    from companion.config import load_config
    assert kw["workers"] == (load_config().get("evaluate.workers") or None)


def test_evaluate_model_file_none_default_or_an_existing_file(evaluations, tmp_path):
    out = ["--out", str(tmp_path / "E")]
    run(["evaluate", "--model-file", "NONE", *out])
    assert evaluations["kw"]["overrides"] == {"network.model_file": None}
    run(["evaluate", "--model-file", "default", *out])
    assert evaluations["kw"]["overrides"] == {"network.model_file": "default"}
    from companion.control.model_file import DEFAULT_MODEL
    assert DEFAULT_MODEL == "default"
    model = tmp_path / "m.json"
    import shutil
    from pathlib import Path

    import companion
    shipped = sorted((Path(companion.__file__).parent / "models").glob("*.json"))[0]
    shutil.copy(shipped, model)
    run(["evaluate", "--model-file", str(model), *out])
    assert evaluations["kw"]["overrides"] == {"network.model_file": str(model.resolve())}
    evaluations.clear()
    code, _, err = run(["evaluate", "--model-file", str(tmp_path / "nope.json"), *out])
    assert code == 2 and "cfg" not in evaluations
    assert err == f"companion: error: --model-file {tmp_path / 'nope.json'}: no such file\n"


@pytest.mark.parametrize("argv, text", [
    (["--seeds", "0"], "--seeds must be >= 1, got 0"),
    (["--workers", "0"], "--workers must be >= 1, got 0"),
])
def test_evaluate_counts_below_one_are_usage_errors(evaluations, argv, text):
    assert run(["evaluate", *argv]) == (2, "", f"companion: error: {text}\n")
    assert "cfg" not in evaluations


def test_evaluate_ray_without_ray_installed_says_how_to_install(evaluations, monkeypatch):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "ray" else real(n, *a))
    assert run(["evaluate", "--ray", "auto"]) == \
        (2, "", "companion: error: --ray needs Ray: pip install -e '.[cluster]'\n")


# ------------------------------------------------------------ the interface, option by option
def test_every_option_is_the_reviewed_one():
    """Flags, defaults, types, choices, metavars and help texts of every option and subcommand
    (what --help shows), against the reviewed table tests/data/companion_options.json (an
    intended change: `python tests/cli_table.py`, then review its diff)."""
    from cli_table import expected, option_table
    got, want = option_table(cli.build_parser()), expected("companion")
    assert [r.get("flags", r.get("prog")) for r in got] == [r.get("flags", r.get("prog")) for r in want]
    for g, w in zip(got, want):
        assert g == w


def test_the_parser_error_prints_usage_then_one_line_and_exits_2():
    p = cli._Parser(prog="companion x")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as e:
        p.error("bad thing")
    assert e.value.code == 2 and err.getvalue() == "usage: companion x [-h]\ncompanion: error: bad thing\n"


def test_evaluate_records_the_command_line_and_resolves_the_config(evaluations, tmp_path, monkeypatch):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("loop:\n  rate_hz: 250\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("sys.argv", ["companion", "evaluate", "--config", "c.yaml", "--out", "E"])
    code, _, err = run(None)                                     # argv from sys.argv
    assert (code, err) == (0, "")
    kw = evaluations["kw"]
    assert kw["command"] == "companion evaluate --config c.yaml --out E"
    assert kw["config_file"] == str(cfg.resolve()) and evaluations["cfg"].get("loop.rate_hz") == 250.0


def test_sitl_and_fly_take_the_model_file_as_evaluate_does(flights, tmp_path):
    run(["sitl", "--model-file", "none"])
    assert flights["sitl"][0].get("network.model_file") is None
    run(["fly", "--model-file", "default"])
    assert flights["fly"][0].get("network.model_file") == "default"
    flights.clear()
    code, _, err = run(["sitl", "--model-file", str(tmp_path / "nope.json")])
    assert code == 2 and "sitl" not in flights
    assert err == f"companion: error: --model-file {tmp_path / 'nope.json'}: no such file\n"
