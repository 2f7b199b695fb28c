"""`companion` command line: sitl (plant as a separate process + a whole flight), fly, review.

    companion sitl [--scenario scenario3] [--controller frbfnn-adrc] [--output torque|attitude]
                   [--config FILE] [--log-dir DIR] [--duration S] [--mission paper|hover-step]
                   [--rate-hz R] [--signing | --signing-key HEX|@FILE]
    companion fly  --connect udpin:0.0.0.0:14540 [same flight options] [--lockstep]
                   [--signing-key HEX|@FILE]
    companion review LOG
    companion logs recover IN OUT

Exit codes: 0 flight flown and in control; 1 lost control, flight aborted, link lost or plant
died; 2 bad input (message, no traceback); 3 failsafe (the autopilot took control, landed).
"""
from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

EXIT_OK, EXIT_FLIGHT_FAILED, EXIT_BAD_INPUT, EXIT_FAILSAFE = 0, 1, 2, 3
ADAPTED_NETWORK_ATTACHMENT = "network_adapted.json"   # model file of the networks at the end
PLANT_OUTPUT_ATTACHMENT = "plant_output.txt"           # companion sitl: the plant's stdout/stderr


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
    r.add_argument("--verbose", action="store_true", help="full details of errors")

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


def network_status(cfg) -> str:
    """What the network starts from and whether it adapts (printed and logged)."""
    name = cfg.controller
    if name in ("adrc", "px4"):
        return f"no network ({name})"
    n = cfg.data["network"]
    kind = "classical RBFNN" if name == "nneso-adrc" else "fractional-gradient RBFNN"
    if n["model_file"]:
        start = f"{kind} loaded from model file {n['model_file']}"
    else:
        start = f"{kind} untrained (default centres, zero weights)"
    return start + (", online-adapted" if n["online"] else ", not adapted (fixed)")


def make_mission(cfg, params):
    from companion.control import Mission
    if cfg.get("flight.mission") == "hover-step":
        h = cfg.get("flight.hover_step")
        return Mission.hover_step(altitude_m=h["altitude_m"], step_ned=tuple(h["step_ned"]),
                                  hold_s=h["hold_s"], speed_mps=h["speed_mps"],
                                  yaw_rad=params.mission.yaw_rad)
    return Mission(params)


# ----------------------------------------------------------------------------- live status
class StatusLine:
    """One line on a terminal, rewritten in place twice a second while a flight runs:
    vehicle time, mission phase, speed against real time. Silent when stream is not a TTY
    (pipes, logs, CI), so scripted output stays the results alone."""

    PERIOD_S = 0.5

    def __init__(self, loop, stream=None):
        self.loop = loop
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._stop = threading.Event()
        self._thread = None
        self._last = (time.monotonic(), 0.0)

    def text(self, now: float | None = None) -> str:
        loop = self.loop
        now = time.monotonic() if now is None else now
        s = loop.last_sample
        t = s.t_s if s is not None else 0.0
        wall0, t_prev = self._last
        speed = (t - t_prev) / (now - wall0) if now > wall0 else 0.0
        self._last = (now, t)
        mission = f"mission {t - loop.t0:5.1f} s, " if loop.t0 is not None else ""
        return (f"vehicle time {t:6.1f} s, {mission}phase {loop.phase}, "
                f"{speed:4.2f}x real time")

    def show(self, text: str) -> None:
        if self.enabled:
            self.stream.write("\r\033[K" + text)
            self.stream.flush()

    def _run(self) -> None:
        while not self._stop.wait(self.PERIOD_S):
            self.show(self.text())

    def start(self) -> "StatusLine":
        if self.enabled:
            self._last = (time.monotonic(), 0.0)
            self._thread = threading.Thread(target=self._run, name="status", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)

    def clear(self) -> None:
        if self.enabled:
            self.stream.write("\r\033[K")
            self.stream.flush()


# ----------------------------------------------------------------------------- one flight
class Flight:
    """Everything one flight needs, built from the config; `fly()` returns an exit code."""

    def __init__(self, cfg, scenario: str, link, plant: subprocess.Popen | None = None,
                 plant_log: Path | None = None, connect_timeout_s: float | None = None,
                 log_file: Path | None = None, verbose: bool = False):
        from companion.config import build_control_params
        from companion.control import PositionController, make_attitude_controller
        self.cfg, self.scenario, self.link = cfg, scenario, link
        self.plant, self.plant_log = plant, plant_log
        self.log_file, self.verbose = log_file, verbose
        self.connect_timeout_s = connect_timeout_s or cfg.get("link.connect_timeout_s")
        self.params = build_control_params(cfg)
        rate = cfg.get("loop.rate_hz")
        try:
            self.controller = make_attitude_controller(cfg.controller, self.params, period_s=1.0 / rate)
        except (ValueError, OSError) as exc:
            raise UsageError(f"controller {cfg.controller}: {exc}") from None
        self.position = PositionController(self.params)
        self.mission = make_mission(cfg, self.params)
        self.plant_died = False

    def _open_writer(self):
        from companion.flightlog import FlightLogWriter, log_path, run_metadata
        cfg = self.cfg
        path = self.log_file or log_path(cfg.get("log.dir"), self.scenario, cfg.controller)
        extra = {"network": network_status(cfg), "output_mode": cfg.output_mode,
                 "loop_mode": cfg.get("loop.mode"), "loop_rate_hz": cfg.get("loop.rate_hz"),
                 "mission": cfg.get("flight.mission"), "connection": self.link.spec.pymavlink_device(),
                 "config_source": cfg.source or "defaults",
                 "mission_duration_s": f"{self.mission.duration_s:.3f}",
                 "signing": "on" if self.link.signing is not None else "off"}
        if self.plant is not None:
            extra["plant_command"] = " ".join(self.plant.args)
        attachments = {"config.yaml": cfg.to_yaml().encode()}
        mf = cfg.data["network"]["model_file"]
        if mf and cfg.controller not in ("adrc", "px4"):
            try:
                attachments[Path(mf).name] = Path(mf).read_bytes()
            except OSError:
                pass
        return FlightLogWriter(path, run_metadata(self.scenario, cfg.controller, cfg.to_yaml(), extra),
                               attachments, flush_interval_s=cfg.get("log.flush_interval_s"),
                               on_error=self._log_stopped)

    @staticmethod
    def _log_stopped(text: str) -> None:
        """The writer thread cannot write any more (disk full...): say so once; flying goes on."""
        print(f"\ncompanion: warning: {text}", file=sys.stderr, flush=True)

    def _plant_alive(self) -> bool:
        return self.plant is None or self.plant.poll() is None

    def _connect(self) -> None:
        end = time.monotonic() + self.connect_timeout_s
        while time.monotonic() < end:
            if self.link.wait_heartbeat(0.1):
                return
            if not self._plant_alive():
                self.plant_died = True
                raise ConnectionError(f"the plant exited with code {self.plant.returncode} before "
                                      f"its first heartbeat")
        raise ConnectionError(f"no autopilot heartbeat on {self.link.spec.pymavlink_device()} "
                              f"within {self.connect_timeout_s} s")

    def _request_streams(self) -> None:
        from companion.link import request_state_streams
        cfg = self.cfg
        rate = cfg.get("link.stream_rate_hz") or cfg.get("loop.rate_hz")
        to, n = cfg.get("link.command_timeout_s"), cfg.get("link.command_retries")
        for mid, r in request_state_streams(self.link, rate, to, n):
            print(f"companion: warning: autopilot answered {r} to SET_MESSAGE_INTERVAL({mid})",
                  file=sys.stderr)

    def fly(self) -> int:
        from companion.flightlog import FlightLogError
        from companion.link import LinkError
        from companion.loop import (FlightLoop, LockstepPacer, MonotonicPacer, OffboardSequencer,
                                    RealtimeSampler)
        cfg = self.cfg
        try:
            self._connect()
            self._request_streams()
        except (ConnectionError, LinkError) as exc:
            line = self._plant_error_line()
            if line and not self.verbose:   # the plant refused its input: its one line says why
                print(line, file=sys.stderr)
            else:
                print(f"companion: {exc}", file=sys.stderr)
                self._show_plant_log()
            return EXIT_FLIGHT_FAILED
        try:
            writer = self._open_writer()   # before arming: no log, no flight
        except FlightLogError as exc:
            print(f"companion: {exc}; nothing was flown", file=sys.stderr)
            return EXIT_FLIGHT_FAILED
        loop = FlightLoop(self.link, self.controller, self.position, self.mission, writer, cfg,
                          vehicle=self.params.vehicle)
        if cfg.get("loop.mode") == "lockstep":
            pacer = LockstepPacer(self.link, cfg.get("link.sample_timeout_s"))
        else:
            pacer = RealtimeSampler(self.link, MonotonicPacer(cfg.get("loop.rate_hz"),
                                                              cfg.get("loop.spin_s")))
        seq = OffboardSequencer(self.link, loop, cfg)
        watchdog = threading.Thread(target=self._watch_plant, args=(loop,), daemon=True)
        writer.event(0.0, "INFO", f"companion start: controller {cfg.controller}, output "
                                  f"{cfg.output_mode}, {cfg.get('loop.mode')} {cfg.get('loop.rate_hz')} Hz, "
                                  f"{network_status(cfg)}")
        wall0 = time.monotonic()
        interrupted = False
        status = self.status = StatusLine(loop)
        seq.start()
        watchdog.start()
        status.start()
        try:
            loop.run(pacer)
        except KeyboardInterrupt:
            # Ctrl-C / SIGTERM: hand over to the autopilot's AUTO.LAND, keep ticking until it is
            # down and disarmed (a second Ctrl-C stops at once), then close the log.
            interrupted = True
            loop.abort("interrupted (Ctrl-C)")
            loop._event(loop._last_t or 0.0, "WARNING", "interrupted by the user: landing")
            status.clear()
            print("companion: interrupted; landing (Ctrl-C again to stop at once)", file=sys.stderr)
            lander = threading.Thread(target=seq.finish_after_abort, name="lander", daemon=True)
            lander.start()
            try:
                loop.run(pacer)
            except KeyboardInterrupt:
                loop.stop("interrupted twice")
            lander.join(2.0)
        wall = time.monotonic() - wall0
        status.stop()
        status.show("flight over; evaluating the flight log...")
        seq.join(2.0)
        loop.record_end()            # "flight end: REASON" in the log (companion review tells it)
        self._attach_adapted_network(writer, loop)
        self._stop_plant()
        self._attach_plant_output(writer)
        try:
            writer.close()
        except FlightLogError as exc:          # already reported when it happened; the flight went on
            print(f"companion: flight log incomplete: {exc}", file=sys.stderr)
        return self._report(loop, seq, writer.path, wall, interrupted)

    def _attach_adapted_network(self, writer, loop) -> None:
        """Store the networks as online adaptation left them (model-file format) in the log, so
        a flight's learning can seed the next one (`network.model_file`) or offline training."""
        from companion.control.attitude import AXES
        from companion.control.model_file import ModelFileError, model_bytes
        ctl = self.controller
        if ctl is None or not self.cfg.get("network.online"):
            return
        nets = {name: ax.network for name, ax in zip(AXES, ctl.axes) if ax.network is not None}
        if not nets:
            return
        provenance = {"source_logs": [writer.path.name],
                      "dates": [time.strftime("%Y-%m-%dT%H:%M:%S%z")],
                      "sample_count": loop.steps,
                      "origin": f"online adaptation during this flight, started from: "
                                f"{network_status(self.cfg)}"}
        try:
            writer.attach_at_close(ADAPTED_NETWORK_ATTACHMENT, model_bytes(nets, provenance))
        except ModelFileError as exc:
            loop._event(loop._last_t or 0.0, "WARNING", f"adapted network not stored: {exc}")

    def _stop_plant(self) -> None:
        stop_plant(self.plant)

    def _attach_plant_output(self, writer) -> None:
        """The plant's whole output goes into the flight log it belongs to (attachment)."""
        if self.plant_log is None:
            return
        try:
            writer.attach_at_close(PLANT_OUTPUT_ATTACHMENT, self.plant_log.read_bytes())
        except OSError:
            pass

    def _watch_plant(self, loop) -> None:
        while not loop.stop_requested.is_set():
            if not self._plant_alive():
                self.plant_died = True
                loop._event(loop._last_t or 0.0, "ERROR",
                            f"plant process exited (code {self.plant.returncode})")
                loop.stop("plant died")
                return
            time.sleep(0.1)

    def _plant_error_line(self) -> str:
        """The plant's own one-line error when it exited with 'bad input' (code 2), else ''."""
        if self.plant is None or self.plant.poll() != EXIT_BAD_INPUT or self.plant_log is None:
            return ""
        try:
            lines = self.plant_log.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def _show_plant_log(self) -> None:
        if self.plant_log is not None and self.plant_log.exists():
            tail = self.plant_log.read_text(errors="replace").strip().splitlines()[-15:]
            if tail:
                print("plant output (last lines):\n  " + "\n  ".join(tail), file=sys.stderr)

    def _report(self, loop, seq, log_file, wall_s: float, interrupted: bool) -> int:
        from companion.evaluation import flight_metrics, results_table
        try:
            metrics = flight_metrics(log_file)      # streaming: ~3 s for a 92 s, 70 MB log
            self.status.clear()
            print(results_table([metrics]))
            if not metrics.get("in_control", False):
                for f in metrics.get("failed", []):
                    print(f"  lost control: {f}")
        except Exception as exc:  # a broken log must still leave a report
            self.status.clear()
            metrics = {"in_control": False}
            print(f"companion: could not evaluate the log: {exc}", file=sys.stderr)
        print(f"flight log: {log_file}")
        print(f"network: {network_status(self.cfg)}")
        n = loop.observer_input_counts
        if n["motors"] or n["command"]:
            print(f"observer input: torque rebuilt from the motor outputs in {n['motors']} steps, "
                  f"own command in {n['command']} (outputs stale or missing)")
        sim_s = loop.streamed_s
        cs = sorted(loop.compute_s)
        timing = ""
        if cs:
            timing = (f"; step compute median {statistics.median(cs) * 1e6:.0f} us, "
                      f"p99 {cs[int(0.99 * (len(cs) - 1))] * 1e6:.0f} us, missed deadlines {loop.missed + loop.pacer_missed}")
        print(f"end: {loop.end_reason or 'stopped'}; {loop.steps} steps, {sim_s:.2f} s vehicle time in "
              f"{wall_s:.2f} s wall ({sim_s / wall_s if wall_s > 0 else 0:.2f}x){timing}")
        c = self.link.counters
        print(f"link: {c['rx']} messages received ({c['bad_data']} bad, {c['ignored_source']} from other "
              f"systems), {c['tx_setpoints']} setpoints and {c['tx_commands']} commands sent; "
              f"rejected: {self.link.rejected_summary()}" + _signing_summary(self.link))
        if loop.holds:
            print(f"state went stale {loop.holds} times (held level at the thrust estimate)")
        ok = (metrics.get("in_control", False) and not loop.lost_control and not self.plant_died
              and not seq.error and not interrupted
              and loop.end_reason in ("mission complete", "duration reached"))
        if self.plant_died:
            print("companion: the plant process died", file=sys.stderr)
            self._show_plant_log()
        elif seq.error:
            print(f"companion: flight aborted: {seq.error}", file=sys.stderr)
        elif loop.end_reason == "link lost":
            print(f"companion: link lost: nothing from the autopilot for "
                  f"{self.cfg.get('link.link_loss_s')} s; flight stopped (the autopilot's "
                  f"offboard-loss failsafe has the vehicle)", file=sys.stderr)
        elif loop.takeover:
            print(f"companion: {loop.takeover}; the autopilot flew the rest", file=sys.stderr)
            return EXIT_FAILSAFE
        return EXIT_OK if ok else EXIT_FLIGHT_FAILED


def _signing_summary(link) -> str:
    """'; signed, rejected: N unsigned, N badly signed, N replayed' for the link: line ('' unsigned)."""
    if link.signing is None:
        return ""
    from companion.signing import KIND_TEXT
    r = link.signing.rejected
    return "; signed, rejected: " + ", ".join(f"{r[k]} {KIND_TEXT[k]}" for k in KIND_TEXT)


# ----------------------------------------------------------------------------- subcommands
def stop_plant(plant) -> None:
    """SIGTERM the plant we started (it prints its summary and exits), kill it after 10 s."""
    if plant is None or plant.poll() is not None:
        return
    plant.send_signal(signal.SIGTERM)
    try:
        plant.wait(10.0)
    except subprocess.TimeoutExpired:
        plant.kill()
        plant.wait()


def make_link(cfg, connection):
    """The CompanionLink the config describes (ids, heartbeat, signing key, inbound limits)."""
    from companion.link import CompanionLink
    return CompanionLink(connection, cfg.get("link.system_id"), cfg.get("link.component_id"),
                         cfg.get("link.target_system"), cfg.get("link.target_component"),
                         cfg.get("link.heartbeat_hz"), signing_key=cfg.signing_key(),
                         input_limits=cfg.get("link.input_limits"))


def _load(args, extra: dict):
    from companion.config import load_config
    return load_config(args.config, {**_overrides(args), **extra})


def scenario_label(scenario: str) -> str:
    """The name a flight log and its table row carry: a shipped scenario's name as given, a
    scenario YAML file's own `name:` (the file stem if it has none or cannot be read; the plant
    reports what is wrong with it)."""
    p = Path(scenario)
    if p.suffix.lower() not in (".yaml", ".yml") or not p.is_file():
        return scenario
    import yaml
    try:
        name = (yaml.safe_load(p.read_text(encoding="utf-8")) or {}).get("name")
    except (OSError, ValueError, AttributeError, yaml.YAMLError):
        name = None
    return name if isinstance(name, str) and name.strip() else p.stem


def cmd_sitl(args) -> int:
    from companion.flightlog import log_path
    from companion.link import ConnectionSpec
    from companion.signing import new_key
    if args.signing and args.signing_key:
        raise UsageError("give --signing (a fresh key) or --signing-key, not both")
    extra = {"loop.mode": "lockstep"}
    if args.signing:   # a fresh key, set like a user's so the logged config says so (redacted)
        extra["link.signing_key"] = new_key().hex()
    cfg = _load(args, extra)
    check_log_dir(cfg.get("log.dir"))                # before the plant starts, long before arming
    key = cfg.signing_key()
    # bind first on a free port (port 0: the OS picks), then tell the plant where to send
    link = make_link(cfg, ConnectionSpec("udpin", host="127.0.0.1", port=0))
    port = link.conn.port.getsockname()[1]
    link.spec = ConnectionSpec("udpin", host="127.0.0.1", port=port)
    rate = cfg.get("loop.rate_hz")
    rate_arg = str(int(rate)) if float(rate).is_integer() else str(rate)
    # --parent-pid: the plant stops when we are gone, even after a SIGKILL that runs no cleanup
    cmd = [sys.executable, "-m", "sitl_plant", "run", "--scenario", args.scenario, "--lockstep",
           "--rate-hz", rate_arg, "--connect", f"udpout:127.0.0.1:{port}",
           "--parent-pid", str(os.getpid())] + (["--verbose"] if args.verbose else [])
    label = scenario_label(args.scenario)
    log_dir = Path(cfg.get("log.dir"))
    log_file = log_path(log_dir, label, cfg.controller)
    # the plant's output sits beside its flight log while it runs; it ends up inside the log
    plant_log = log_file.with_suffix(".plant.txt")
    plant_out = open(plant_log, "w+b")
    key_fds = ()
    if key is not None:
        # the key goes to the plant through an inherited pipe it reads as @/dev/fd/N: never on a
        # command line (ps), in the environment (/proc/PID/environ, inherited further) or on disk
        # (nothing left behind if we are killed). 64 hex digits fit the pipe buffer at once.
        r_fd, w_fd = os.pipe()
        os.write(w_fd, key.hex().encode("ascii"))
        os.close(w_fd)
        key_fds = (r_fd,)
        cmd += ["--signing-key", f"@/dev/fd/{r_fd}"]
    # own session: a terminal's Ctrl-C reaches only the companion, which lands and then stops the plant
    try:
        plant = subprocess.Popen(cmd, stdout=plant_out, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, start_new_session=True, pass_fds=key_fds)
    finally:
        for fd in key_fds:
            os.close(fd)
    code = EXIT_FLIGHT_FAILED
    try:
        link.start()
        flight = Flight(cfg, label, link, plant, plant_log, args.plant_timeout, log_file=log_file,
                        verbose=args.verbose)
        code = flight.fly()
        if flight.plant_died and plant.returncode == EXIT_BAD_INPUT:
            code = EXIT_BAD_INPUT
    finally:
        link.close()
        stop_plant(plant)
        plant_out.close()
        if code == EXIT_OK or (code == EXIT_BAD_INPUT and not log_file.exists() and not args.verbose):
            # in the log as an attachment / a bad scenario already said why in one line
            try:
                os.unlink(plant_log)
            except OSError:
                pass
        else:
            print(f"plant output: {plant_log} (also attached to the flight log)"
                  if log_file.exists() else f"plant output: {plant_log}", file=sys.stderr)
    return code


def cmd_fly(args) -> int:
    extra = {}
    if args.connect:
        extra["link.connection"] = args.connect
    extra["loop.mode"] = "lockstep" if args.lockstep else "realtime"
    cfg = _load(args, extra)
    check_log_dir(cfg.get("log.dir"))                # before connecting, long before arming
    link = make_link(cfg, cfg.get("link.connection"))
    try:
        link.start()
        return Flight(cfg, args.scenario, link).fly()
    finally:
        link.close()


def cmd_review(args) -> int:
    from companion.evaluation import review
    from companion.flightlog import FlightLogError
    try:
        print(review(args.log))
    except FlightLogError as exc:
        raise UsageError(str(exc)) from None
    except FileNotFoundError:
        raise UsageError(f"{args.log}: no such file") from None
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


def check_log_dir(log_dir) -> Path:
    """Create the log directory and prove a file can be written there, before anything flies:
    UsageError (one line) if not."""
    import tempfile
    d = Path(log_dir)
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise UsageError(f"log directory {str(d)!r} is not writable: {exc.strerror or exc}; "
                         f"nothing was flown (set --log-dir or log.dir)") from None
    return d


def _sigterm_as_interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    from companion.config import ConfigError
    from companion.link import LinkError
    args = build_parser().parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        return {"sitl": cmd_sitl, "fly": cmd_fly, "review": cmd_review,
                "logs": cmd_logs}[args.command](args)
    except (ConfigError, LinkError, UsageError) as exc:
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
