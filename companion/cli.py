"""`companion` command line: sitl (plant as a separate process + a whole flight), fly, review,
collect (the data-collection set), train (offline network training), evaluate (campaigns),
bench (this computer's headroom), service (the systemd unit), logs recover.
The flights themselves are companion.flight (fly_sitl, fly_connected); this module parses.

    companion sitl [--scenario scenario3] [--controller frbfnn-adrc] [--output torque|rates|attitude]
                   [--config FILE] [--log-dir DIR] [--duration S] [--mission paper|hover-step]
                   [--rate-hz R] [--model-file FILE|default|none] [--signing | --signing-key HEX|@FILE]
    companion fly  --connect udpin:0.0.0.0:14540 [same flight options] [--lockstep]
                   [--signing-key HEX|@FILE]
    companion review LOG [--out DIR]
    companion collect --out DIR [--seed N] [--rate-hz R] [--controller NAME] [--limit N]
    companion train LOG... --out DIR [--epochs N] [--seed N] [--install]
    companion logs recover IN OUT
    companion service install [--user] [--force] [--connect CONN] [--config FILE] [--unit-dir DIR]
    companion bench [--controller frbfnn-adrc] [--rate-hz R] [--config FILE] [--seconds S] [--json PATH]
    companion evaluate [--scenarios S ...] [--controllers C ...] [--seeds N] [--duration S]
                       [--mission M] [--rate-hz R] [--model-file FILE|default|none] [--config FILE]
                       [--out DIR] [--workers N | --ray ADDRESS] [--envelope]

Exit codes: 0 flight flown and in control; 1 lost control, flight aborted, link lost or plant
died; 2 bad input (message, no traceback); 3 failsafe (the autopilot took control, landed).
`companion bench`: 0 headroom >= 2x, 1 under 2x, 2 bad input.
"""
from __future__ import annotations

import argparse
import shlex
import signal
import sys
import threading
from pathlib import Path

from mavwire.pipe_guard import guard_console

# the wiring of one flight is the library module companion.flight; this is its command line
from companion.flight import EXIT_BAD_INPUT, EXIT_FLIGHT_FAILED, EXIT_OK, FlightSetupError


class UsageError(Exception):
    """Bad user input: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: exit 2 with our prefix
        self.print_usage(sys.stderr)
        print(f"companion: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


OVERVIEW = """\
The onboard companion-computer service: flies a quadrotor's attitude with a per-axis ADRC whose
observer is corrected by an online RBF network (frbfnn-adrc; adrc, nneso-adrc and the autopilot's
own px4 loop for comparison), over MAVLink 2, and records each flight to an MCAP log."""

START_HERE = """\
start here:
  companion sitl                         the main job: a SITL plant as a separate process, the
                                         paper's ~92 s mission (scenario3, frbfnn-adrc), results
  companion sitl --mission hover-step --scenario hover      a 15 s test flight
  companion review logs/<file>.mcap      metrics and events of one flight log
  companion bench                        on the companion computer, before the first flight:
                                         control and loop step time against the loop period
  companion evaluate --seeds 2           scenarios x controllers x seeds on all cores: table, figures
  companion COMMAND --help               the options of one command

every default lives in companion/default.yaml; --config FILE overlays it. Exit codes: 0 flown and
in control, 1 lost control / aborted / link lost / plant died, 2 bad input (one line; --verbose
for details), 3 failsafe (the autopilot took control and landed)."""


def _signing_key_arg(text: str) -> str:
    """--signing-key HEX|@FILE, checked here so the error names the option (never the key)."""
    from mavwire.signing import SigningKeyError, parse_key
    try:
        parse_key(text)
    except SigningKeyError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _non_negative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be >= 0 (0 = the whole mission), got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    from companion.config import AUTONOMY, CONTROLLERS, MISSIONS, OUTPUT_MODES
    p = _Parser(prog="companion", description=OVERVIEW, epilog=START_HERE,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    def flight_options(sp):
        sp.add_argument("--controller", choices=CONTROLLERS, help="attitude controller (default: config)")
        sp.add_argument("--output", choices=OUTPUT_MODES, help="torque (PX4 <= 1.13), rates (PX4 >= 1.14, "
                        "ArduPilot) or attitude (controller px4)")
        sp.add_argument("--config", metavar="FILE", help="YAML overlaid on the defaults")
        sp.add_argument("--log-dir", metavar="DIR", help="where the MCAP flight log goes")
        sp.add_argument("--duration", type=_non_negative_float, metavar="S",
                        help="land after S vehicle seconds of mission (0: fly the whole mission)")
        sp.add_argument("--mission", choices=MISSIONS, help="paper (~90 s) or hover-step (~15 s)")
        sp.add_argument("--autonomous", choices=AUTONOMY,
                        help="who arms and selects OFFBOARD: always (the companion), sitl (the "
                             "companion only under `sitl`; default), never (the pilot on the RC)")
        sp.add_argument("--rate-hz", type=_positive_float, metavar="R", help="control loop rate, Hz (default: the config's loop.rate_hz, 1000; in SITL 1000/N for a whole N)")
        sp.add_argument("--model-file", metavar="FILE|default|none",
                        help="network start for nneso-adrc/frbfnn-adrc: default = the shipped "
                             "trained model (the default), none = untrained, or a model file")
        sp.add_argument("--signing-key", type=_signing_key_arg, metavar="HEX|@FILE",
                        help="MAVLink 2 signing key: 64 hex digits, or @FILE holding them "
                             "(prefer @FILE: a command line is visible to ps)")
        sp.add_argument("--verbose", action="store_true", help="full details of errors")

    s = sub.add_parser("sitl", help="start the SITL plant as a separate process and fly a mission")
    s.add_argument("--scenario", default="scenario3",
                   help="a sitl-plant scenario: a shipped name (hover, scenario1, scenario2, scenario3, "
                        "...: `sitl-plant run --help` lists them) or a YAML file (default scenario3)")
    s.add_argument("--plant-timeout", type=_positive_float, default=30.0, metavar="S",
                   help="wall seconds to wait for the plant's first heartbeat")
    s.add_argument("--signing", action="store_true",
                   help="sign the link with a fresh random key, handed to the plant over a pipe")
    flight_options(s)

    f = sub.add_parser("fly", help="fly against an external autopilot (realtime pacing)")
    f.add_argument("--connect", metavar="CONN", help="e.g. udpin:0.0.0.0:14540 or /dev/ttyTHS1,921600")
    f.add_argument("--lockstep", action="store_true", help="step once per state sample (SITL lockstep)")
    f.add_argument("--scenario", default="external", help="name recorded in the log")
    flight_options(f)

    r = sub.add_parser("review", help="print a text review of a flight log")
    r.add_argument("log", help="MCAP flight log")
    r.add_argument("--out", metavar="DIR", help="also write PNG plots of the flight to DIR")
    r.add_argument("--verbose", action="store_true", help="full details of errors")

    b = sub.add_parser("bench", help="time this machine's control and loop step against the loop period")
    b.add_argument("--controller", choices=CONTROLLERS, help="attitude controller (default: config)")
    b.add_argument("--rate-hz", type=_positive_float, metavar="R",
                   help="control loop rate, Hz (default: the config's loop.rate_hz, 1000)")
    b.add_argument("--config", metavar="FILE", help="YAML overlaid on the defaults")
    b.add_argument("--seconds", type=_positive_float, default=3.0, metavar="S",
                   help="wall seconds of loop steps at the rate (default 3)")
    b.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    b.add_argument("--verbose", action="store_true", help="full details of errors")

    ev = sub.add_parser("evaluate", help="seeded campaign: scenarios x controllers x seeds in "
                                         "parallel (local pool or Ray), results table and figures")
    ev.add_argument("--scenarios", nargs="+", metavar="S", help="default: config evaluate.scenarios")
    ev.add_argument("--controllers", nargs="+", choices=CONTROLLERS, metavar="C",
                    help="default: config evaluate.controllers")
    ev.add_argument("--seeds", type=int, metavar="N", help="seeds 0..N-1 (default: evaluate.seeds)")
    ev.add_argument("--duration", type=_non_negative_float, metavar="S",
                    help="land after S vehicle seconds of mission (0: the whole mission)")
    ev.add_argument("--mission", choices=MISSIONS, help="paper or hover-step (envelope: hover-step)")
    ev.add_argument("--rate-hz", type=_positive_float, metavar="R", help="control loop rate, Hz (default: the config's loop.rate_hz, 1000; in SITL 1000/N for a whole N)")
    ev.add_argument("--model-file", metavar="FILE|default|none",
                    help="network model file for nneso-adrc/frbfnn-adrc; default = the shipped trained model, none = untrained")
    ev.add_argument("--config", metavar="FILE", help="YAML overlaid on the defaults")
    ev.add_argument("--out", metavar="DIR", help="campaign directory (default: evaluate.out_dir); "
                                                 "a rerun skips flights already there")
    where = ev.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="flights at once in the local pool (default: evaluate.workers, 0 = all cores)")
    where.add_argument("--ray", metavar="ADDRESS",
                       help="run the flights on the Ray cluster at ADDRESS (HOST:PORT, 'auto', or "
                            "'local' for a throwaway local instance); pip install -e '.[cluster]'")
    ev.add_argument("--envelope", action="store_true",
                    help="the fault-tolerance envelope instead: loe sweep (evaluate.envelope)")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar (lines only)")
    ev.add_argument("--verbose", action="store_true", help="full details of errors")

    c = sub.add_parser("collect", help="fly the data-collection set (normal, payload, faults, "
                                       "excitation) in lockstep SITL; logs + manifest.json")
    c.add_argument("--out", required=True, metavar="DIR", help="directory for logs/, scenarios/ and manifest.json")
    c.add_argument("--seed", type=int, default=1, help="the set's seed (fault times, motors, payloads, noise)")
    c.add_argument("--rate-hz", type=_positive_float, default=250.0, metavar="R",
                   help="control loop rate of the collection flights (default 250)")
    c.add_argument("--controller", default="adrc", choices=CONTROLLERS, help="who flies (default adrc)")
    c.add_argument("--limit", type=int, default=None, metavar="N", help="fly only the first N flights")
    c.add_argument("--config", metavar="FILE", help="YAML overlaid on the defaults")

    t = sub.add_parser("train", help="train the FRBFNN and the classical RBFNN offline on flight logs")
    t.add_argument("logs", nargs="+", metavar="LOG", help="MCAP logs, directories of them, or a collect manifest.json")
    t.add_argument("--out", required=True, metavar="DIR", help="report, figures and model files go here")
    t.add_argument("--epochs", type=int, default=None, metavar="N", help="passes over the training samples (default 8)")
    t.add_argument("--seed", type=int, default=0, help="split seed (which segment of each 39 is test)")
    t.add_argument("--install", action="store_true",
                   help="also copy the trained models over the shipped default models under companion/models/")
    t.add_argument("--config", metavar="FILE", help="YAML overlaid on the defaults (network settings)")

    lg = sub.add_parser("logs", help="flight-log tools (recover)")
    lsub = lg.add_subparsers(dest="logs_command", required=True, parser_class=_Parser,
                             metavar="LOGS_COMMAND")
    rc = lsub.add_parser("recover", help="rewrite a truncated log (killed flight) as a clean, indexed MCAP")
    rc.add_argument("input", metavar="IN", help="the truncated MCAP flight log")
    rc.add_argument("output", metavar="OUT", help="the MCAP file to write (must not exist)")
    rc.add_argument("--verbose", action="store_true", help="full details of errors")

    sv = sub.add_parser("service", help="the systemd service that runs `companion fly` (install)")
    ssub = sv.add_subparsers(dest="service_command", required=True, parser_class=_Parser,
                             metavar="SERVICE_COMMAND")
    si = ssub.add_parser("install", help="write the systemd unit (docs/deploy.md \"The service\")")
    si.add_argument("--user", action="store_true", help="a user unit (~/.config/systemd/user), no root")
    si.add_argument("--force", action="store_true", help="replace an existing unit")
    si.add_argument("--connect", metavar="CONN", help="the autopilot link, e.g. /dev/ttyTHS1,921600")
    si.add_argument("--config", metavar="FILE", help="YAML the service flies with (checked now)")
    si.add_argument("--unit-dir", metavar="DIR", help="write the unit here instead (packaging, tests)")
    si.add_argument("--print", dest="print_only", action="store_true", help="print the unit, write nothing")
    si.add_argument("--verbose", action="store_true", help="full details of errors")
    return p


# command-line option -> the config key it overrides (given options only)
_OPTION_KEYS = (("controller", "controller.name"), ("output", "output.mode"), ("log_dir", "log.dir"),
                ("duration", "flight.duration_s"), ("mission", "flight.mission"),
                ("rate_hz", "loop.rate_hz"), ("signing_key", "link.signing_key"),
                ("autonomous", "flight.autonomous"))


def _overrides(args) -> dict:
    return {key: getattr(args, opt, None) for opt, key in _OPTION_KEYS
            if getattr(args, opt, None) is not None}


# ----------------------------------------------------------------------------- subcommands
def _model_file_override(args) -> dict:
    """--model-file FILE|default|none as the network.model_file override ({} when not given)."""
    if getattr(args, "model_file", None) is None:
        return {}
    from companion.control.model_file import DEFAULT_MODEL
    mf = (None if args.model_file.lower() == "none" else DEFAULT_MODEL
          if args.model_file == DEFAULT_MODEL else str(Path(args.model_file).resolve()))
    if mf not in (None, DEFAULT_MODEL) and not Path(mf).is_file():
        raise UsageError(f"--model-file {args.model_file}: no such file")
    return {"network.model_file": mf}


def _load(args, extra: dict):
    from companion.config import load_config
    return load_config(args.config, {**_overrides(args), **_model_file_override(args), **extra})


def cmd_sitl(args) -> int:
    from companion.flight import fly_sitl
    from mavwire.signing import new_key
    from companion.status_line import StatusLine
    if args.signing and args.signing_key:
        raise UsageError("give --signing (a fresh key) or --signing-key, not both")
    extra = {"loop.mode": "lockstep"}
    if args.signing:   # a fresh key, set like a user's so the logged config says so (redacted)
        extra["link.signing_key"] = new_key().hex()
    cfg = _load(args, extra)
    return fly_sitl(cfg, args.scenario, plant_timeout_s=args.plant_timeout, verbose=args.verbose,
                    status_factory=StatusLine).exit_code


def cmd_fly(args) -> int:
    from companion.flight import fly_connected
    from companion.status_line import StatusLine
    extra = {}
    if args.connect:
        extra["link.connection"] = args.connect
    extra["loop.mode"] = "lockstep" if args.lockstep else "realtime"
    cfg = _load(args, extra)
    # the service's journal gets the health reports; rotation before and after (a season of
    # flights must not fill the disk)
    return fly_connected(cfg, args.scenario, status_factory=StatusLine, journal=True,
                         rotate_logs=True).exit_code


def cmd_bench(args) -> int:
    from companion.benchmark import MIN_HEADROOM, run_bench, write_json
    cfg = _load(args, {})
    try:
        result = run_bench(cfg, loop_s=args.seconds)
    except OSError as exc:
        raise UsageError(f"bench: {exc}") from None
    print(result.report())
    if args.json:
        try:
            write_json(result, args.json)
        except OSError as exc:
            raise UsageError(f"--json {args.json}: {exc.strerror or exc}") from None
    return EXIT_OK if result.headroom >= MIN_HEADROOM else EXIT_FLIGHT_FAILED


def cmd_service(args) -> int:
    from companion.config import load_config
    from companion.link import parse_connection
    from companion.service import unit
    if args.connect:
        parse_connection(args.connect)            # LinkError: one line, exit 2, nothing written
    if args.config:                               # ConfigError: the service would not start
        cfg = load_config(args.config, {"link.connection": args.connect} if args.connect else {})
        if cfg.flight.autonomous == "always":  # each restart would fly the mission again
            raise UsageError(f"{args.config}: flight.autonomous is 'always': a service restarted "
                             f"after every flight would take off again on its own; the service "
                             f"needs 'sitl' or 'never' (the pilot arms and selects OFFBOARD)")
    text = unit.render_unit(unit.fly_command(args.connect, args.config), args.user)
    if args.print_only:
        print(text, end="")
        return EXIT_OK
    directory = Path(args.unit_dir) if args.unit_dir else unit.unit_dir(args.user)
    try:
        path = unit.install_unit(text, directory, force=args.force)
    except unit.InstallError as exc:
        raise UsageError(str(exc)) from None
    print(f"wrote {path}\n{unit.next_steps(args.user)}")
    return EXIT_OK


def cmd_review(args) -> int:
    from companion.analysis import review
    from companion.flightlog import FlightLogError
    try:
        print(review(args.log))
        if args.out:
            from companion.analysis.review_plots import review_plots
            for path in review_plots(args.log, args.out):
                print(f"plot: {path}")
    except FlightLogError as exc:
        raise UsageError(str(exc)) from None
    except FileNotFoundError:
        raise UsageError(f"{args.log}: no such file") from None
    return EXIT_OK


def cmd_collect(args) -> int:
    from companion.config import load_config
    from companion.experiment.collect import MANIFEST, collect
    cfg = load_config(args.config)
    if args.limit is not None and args.limit < 1:
        raise UsageError(f"--limit must be >= 1, got {args.limit}")
    m = collect(args.out, seed=args.seed, base_cfg=cfg, rate_hz=args.rate_hz,
                controller=args.controller, limit=args.limit)
    ok = sum(1 for f in m["flights"] if f["exit_code"] == EXIT_OK)
    print(f"collected {len(m['flights'])} flights ({ok} in control) into {args.out}; "
          f"manifest: {Path(args.out) / MANIFEST}")
    return EXIT_OK if any(f["log"] for f in m["flights"]) else EXIT_FLIGHT_FAILED


def cmd_train(args) -> int:
    from companion.config import load_config
    from companion.training.run import TrainingInputError, train_command
    cfg = load_config(args.config)
    if args.epochs is not None and args.epochs < 1:
        raise UsageError(f"--epochs must be >= 1, got {args.epochs}")
    try:
        print(train_command(args.logs, args.out, cfg, epochs=args.epochs, seed=args.seed,
                            install=args.install))
    except TrainingInputError as exc:
        raise UsageError(str(exc)) from None
    return EXIT_OK


def cmd_logs(args) -> int:
    from companion.flightlog import FlightLogError
    from companion.flightlog.recover import recover_log
    if Path(args.output).exists():
        raise UsageError(f"{args.output}: already exists; give a new output name")
    try:
        rec = recover_log(args.input, args.output)
    except FlightLogError as exc:
        raise UsageError(str(exc)) from None
    print(rec.summary())
    return EXIT_OK


def cmd_evaluate(args) -> int:
    from companion.evaluation.evaluate import evaluate
    overrides = {}
    for opt, key in (("duration", "flight.duration_s"), ("mission", "flight.mission"),
                     ("rate_hz", "loop.rate_hz")):
        if getattr(args, opt) is not None:
            overrides[key] = getattr(args, opt)
    overrides.update(_model_file_override(args))
    if args.seeds is not None and args.seeds < 1:
        raise UsageError(f"--seeds must be >= 1, got {args.seeds}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.ray is not None:
        import importlib.util
        if importlib.util.find_spec("ray") is None:
            raise UsageError("--ray needs Ray: pip install -e '.[cluster]'")
        from companion.evaluation.campaign import ray_unreachable
        problem = ray_unreachable(args.ray)
        if problem:
            raise UsageError(problem)
    config_file = str(Path(args.config).resolve()) if args.config else None
    from companion.config import load_config
    cfg = load_config(config_file, overrides)            # validates everything before flying
    scenarios = [str(Path(s).resolve()) if Path(s).suffix in (".yaml", ".yml") else s
                 for s in args.scenarios] if args.scenarios else None
    out = Path(args.out or cfg.evaluate.out_dir)
    summary = evaluate(cfg, out, config_file=config_file, overrides=overrides, scenarios=scenarios,
                       controllers=args.controllers, seeds=args.seeds,
                       workers=args.workers or cfg.evaluate.workers or None,
                       ray_address=args.ray, envelope=args.envelope,
                       progress=not args.no_progress,
                       command=shlex.join(["companion"] + args.argv))
    print(summary.text)
    return EXIT_OK if not summary.failures else EXIT_FLIGHT_FAILED


def _sigterm_as_interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    from companion.config import ConfigError
    from companion.link import LinkError
    if argv is None:             # a process of its own: a closed console pipe drops output, not the flight
        guard_console()
    args = build_parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        return {"sitl": cmd_sitl, "fly": cmd_fly, "review": cmd_review, "collect": cmd_collect,
                "train": cmd_train, "logs": cmd_logs, "service": cmd_service, "bench": cmd_bench,
                "evaluate": cmd_evaluate}[args.command](args)
    except (ConfigError, LinkError, UsageError, FlightSetupError) as exc:
        where = getattr(exc, "where", None)   # FILE:LINE:COL of a config error
        print(f"{where}: {exc}" if where else f"companion: error: {exc}", file=sys.stderr)
        if getattr(args, "verbose", False) and getattr(exc, "details", ""):
            print(exc.details, file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("companion: interrupted", file=sys.stderr)
        return EXIT_FLIGHT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
