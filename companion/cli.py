"""`companion` command line: sitl (plant as a separate process + a whole flight), fly, review,
collect (the data-collection set), train (offline network training).
The flights themselves are companion.flight (fly_sitl, fly_connected); this module parses.

    companion sitl [--scenario scenario3] [--controller frbfnn-adrc] [--output torque|attitude]
                   [--config FILE] [--log-dir DIR] [--duration S] [--mission paper|hover-step]
                   [--rate-hz R] [--signing | --signing-key HEX|@FILE]
    companion fly  --connect udpin:0.0.0.0:14540 [same flight options] [--lockstep]
                   [--signing-key HEX|@FILE]
    companion review LOG [--out DIR]
    companion collect --out DIR [--seed N] [--rate-hz R] [--controller NAME] [--limit N]
    companion train LOG... --out DIR [--epochs N] [--seed N] [--install]
    companion logs recover IN OUT

Exit codes: 0 flight flown and in control; 1 lost control, flight aborted, link lost or plant
died; 2 bad input (message, no traceback); 3 failsafe (the autopilot took control, landed).
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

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
  companion COMMAND --help               the options of one command

every default lives in companion/default.yaml; --config FILE overlays it. Exit codes: 0 flown and
in control, 1 lost control / aborted / link lost / plant died, 2 bad input (one line; --verbose
for details), 3 failsafe (the autopilot took control and landed)."""


def _signing_key_arg(text: str) -> str:
    """--signing-key HEX|@FILE, checked here so the error names the option (never the key)."""
    from companion.signing import SigningKeyError, parse_key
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
    from companion.config import CONTROLLERS, MISSIONS, OUTPUT_MODES
    p = _Parser(prog="companion", description=OVERVIEW, epilog=START_HERE,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    def flight_options(sp):
        sp.add_argument("--controller", choices=CONTROLLERS, help="attitude controller (default: config)")
        sp.add_argument("--output", choices=OUTPUT_MODES, help="torque or attitude setpoints")
        sp.add_argument("--config", metavar="FILE", help="YAML overlaid on the defaults")
        sp.add_argument("--log-dir", metavar="DIR", help="where the MCAP flight log goes")
        sp.add_argument("--duration", type=_non_negative_float, metavar="S",
                        help="land after S vehicle seconds of mission (0: fly the whole mission)")
        sp.add_argument("--mission", choices=MISSIONS, help="paper (~90 s) or hover-step (~15 s)")
        sp.add_argument("--rate-hz", type=_positive_float, metavar="R", help="control loop rate")
        sp.add_argument("--signing-key", type=_signing_key_arg, metavar="HEX|@FILE",
                        help="MAVLink 2 signing key: 64 hex digits, or @FILE holding them "
                             "(prefer @FILE: a command line is visible to ps)")
        sp.add_argument("--verbose", action="store_true", help="full details of errors")

    s = sub.add_parser("sitl", help="start the SITL plant as a separate process and fly a mission")
    s.add_argument("--scenario", default="scenario3", help="plant scenario (default scenario3)")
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
    return p


# command-line option -> the config key it overrides (given options only)
_OPTION_KEYS = (("controller", "controller.name"), ("output", "output.mode"), ("log_dir", "log.dir"),
                ("duration", "flight.duration_s"), ("mission", "flight.mission"),
                ("rate_hz", "loop.rate_hz"), ("signing_key", "link.signing_key"))


def _overrides(args) -> dict:
    return {key: getattr(args, opt) for opt, key in _OPTION_KEYS if getattr(args, opt) is not None}


# ----------------------------------------------------------------------------- subcommands
def _load(args, extra: dict):
    from companion.config import load_config
    return load_config(args.config, {**_overrides(args), **extra})


def cmd_sitl(args) -> int:
    from companion.flight import fly_sitl
    from companion.signing import new_key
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
    return fly_connected(cfg, args.scenario, status_factory=StatusLine).exit_code


def cmd_review(args) -> int:
    from companion.evaluation import review
    from companion.flightlog import FlightLogError
    try:
        print(review(args.log))
        if args.out:
            from companion.evaluation.review_plots import review_plots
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


def _sigterm_as_interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    from companion.config import ConfigError
    from companion.link import LinkError
    args = build_parser().parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        return {"sitl": cmd_sitl, "fly": cmd_fly, "review": cmd_review, "collect": cmd_collect,
                "train": cmd_train, "logs": cmd_logs}[args.command](args)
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
