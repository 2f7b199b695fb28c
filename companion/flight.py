"""One flight, as a library: build everything from a config, fly, return a result record.

The CLI (`companion sitl`, `companion fly`), the benchmarks and the tests all fly through here:

    result = fly_sitl(load_config(None), "scenario3")      # the plant as a separate process
    result = fly_connected(cfg, "external")                # an autopilot already on the link
    result.exit_code, result.end_reason, result.metrics, result.log_path

`Flight` writes its human report to `out` and its warnings to `err` (stdout/stderr by default;
give io.StringIO() to keep a batch of flights quiet). Exit codes: 0 flown and in control; 1 lost
control, aborted, link lost or plant died; 2 bad input; 3 failsafe (the autopilot took control).
"""
from __future__ import annotations

import dataclasses
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from companion.analysis import flight_metrics, results_table
from companion.benchmark import headroom_warning
from companion.control import Mission, PositionController, make_attitude_controller
from companion.control.attitude import AXES
from companion.control.model_file import ModelFileError, model_bytes, resolve_model_file
from companion.flightlog import FlightLogError, FlightLogWriter, log_path, run_metadata
from companion.flight_summary import log_stopped_text, with_loop_record
from companion.flightlog.events import NORMAL_ENDS
from companion.link import CompanionLink, ConnectionSpec, LinkError, request_state_streams
from companion.loop import FlightLoop, LockstepPacer, MonotonicPacer, RealtimeSampler
from companion.sequencers import OffboardSequencer, PilotSequencer
from companion.mav import mavlink
from companion.service.rotation import RotationPolicy, rotate_logs
from companion.service.supervisor import ServiceSupervisor
from mavwire.signing import KIND_TEXT

EXIT_OK, EXIT_FLIGHT_FAILED, EXIT_BAD_INPUT, EXIT_FAILSAFE = 0, 1, 2, 3
# the autopilot's HEARTBEAT carries its mode: when the pilot switches, we must see it within a
# few control periods (PX4 streams HEARTBEAT at 1 Hz unless asked; SET_MESSAGE_INTERVAL sets it)
PILOT_HEARTBEAT_HZ = 50.0
ADAPTED_NETWORK_ATTACHMENT = "network_adapted.json"   # model file of the networks at the end
PLANT_OUTPUT_ATTACHMENT = "plant_output.txt"           # companion sitl: the plant's stdout/stderr


LOCKSTEP_LOG_WAIT_S = 2.0   # lockstep, full log ring: wait this long for the writer before dropping a tick


class FlightSetupError(Exception):
    """Bad input found before anything flies (controller, log directory...): one line, exit 2."""


@dataclasses.dataclass
class FlightResult:
    """How one flight really ended."""
    exit_code: int
    end_reason: str                      # "mission complete", "link lost", "not connected", ...
    metrics: dict = dataclasses.field(default_factory=dict)   # companion.analysis.flight_metrics
    log_path: Path | None = None
    steps: int = 0
    vehicle_s: float = 0.0               # vehicle time streamed, s
    wall_s: float = 0.0                  # wall time from arming to the end of the loop, s
    plant_died: bool = False
    takeover: str = ""                   # the autopilot took control: why
    loop_record: dict = dataclasses.field(default_factory=dict)  # the loop's own (FlightSummary.result)

    @property
    def in_control(self) -> bool:
        return self.exit_code == EXIT_OK

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["log_path"] = str(self.log_path) if self.log_path is not None else None
        return d


class _NoStatus:
    """No live progress (the default for a library caller)."""

    def __init__(self, loop):
        pass

    def start(self):
        return self

    def stop(self) -> None:
        pass

    def show(self, text: str) -> None:
        pass

    def clear(self) -> None:
        pass


def network_status(cfg) -> str:
    """What the network starts from and whether it adapts (printed and logged)."""
    name = cfg.controller
    if name in ("adrc", "px4"):
        return f"no network ({name})"
    n = cfg.control.network
    kind = "classical RBFNN" if name == "nneso-adrc" else "fractional-gradient RBFNN"
    mf = resolve_model_file(n.model_file, name, cfg.output_mode)
    if mf and n.model_file == "default":
        start = f"{kind} loaded from the shipped trained model companion/models/{Path(mf).name}"
    elif mf:
        start = f"{kind} loaded from model file {mf}"
    elif n.model_file == "default":
        start = (f"{kind} untrained (default centres, zero weights): the shipped models are "
                 f"trained on torque, not on the rates mode's body-rate input")
    else:
        start = f"{kind} untrained (default centres, zero weights)"
    return start + (", online-adapted" if n.online else ", not adapted (fixed)")


# ----------------------------------------------------------------------------- one flight
class Flight:
    """Everything one flight needs, built from the config; `fly()` returns an exit code."""

    def __init__(self, cfg, scenario: str, link, plant: subprocess.Popen | None = None,
                 plant_log: Path | None = None, connect_timeout_s: float | None = None,
                 log_file: Path | None = None, verbose: bool = False, out=None, err=None,
                 status_factory=None, autonomous: bool = True, journal: bool = False):
        self.cfg, self.scenario, self.link = cfg, scenario, link
        self.journal = journal             # health reports on stderr too (the service's journal)
        self.autonomous = autonomous       # False: the pilot arms and selects OFFBOARD (hand-over)
        self.out = out if out is not None else sys.stdout     # the report
        self.err = err if err is not None else sys.stderr     # warnings and errors
        self.status_factory = status_factory or _NoStatus     # e.g. StatusLine: live progress
        self.plant, self.plant_log = plant, plant_log
        self.log_file, self.verbose = log_file, verbose
        self.connect_timeout_s = connect_timeout_s or cfg.link.connect_timeout_s
        self.params = cfg.control
        rate = cfg.loop.rate_hz
        try:
            self.controller = make_attitude_controller(cfg.controller, self.params, period_s=1.0 / rate,
                                                       rate_loop=cfg.rate_loop)
        except (ValueError, OSError) as exc:
            raise FlightSetupError(f"controller {cfg.controller}: {exc}") from None
        self.position = PositionController(self.params)
        self.mission = Mission.named(cfg.flight.mission, self.params, cfg.flight.hover_step)
        self.plant_died = False

    def _open_writer(self):
        cfg = self.cfg
        path = self.log_file or log_path(cfg.log.dir, self.scenario, cfg.controller)
        extra = {"network": network_status(cfg), "output_mode": cfg.output_mode,
                 "loop_mode": cfg.loop.mode, "loop_rate_hz": cfg.loop.rate_hz,
                 "mission": cfg.flight.mission, "connection": self.link.spec.pymavlink_device(),
                 "config_source": cfg.source or "defaults",
                 "mission_duration_s": f"{self.mission.duration_s:.3f}",
                 "signing": "on" if self.link.signing is not None else "off",
                 "autonomous": "yes" if self.autonomous else "no (the pilot arms and selects OFFBOARD)"}
        if self.plant is not None:
            extra["plant_command"] = " ".join(self.plant.args)
        attachments = {"config.yaml": cfg.to_yaml().encode()}
        mf = resolve_model_file(cfg.control.network.model_file, cfg.controller, cfg.output_mode)
        if mf:
            try:
                attachments[Path(mf).name] = Path(mf).read_bytes()
            except OSError:
                pass
        return FlightLogWriter(path, run_metadata(self.scenario, cfg.controller, cfg.to_yaml(), extra),
                               attachments, flush_interval_s=cfg.log.flush_interval_s,
                               on_error=self._log_stopped, max_bytes=int(cfg.log.max_mb * 1e6),
                               # lockstep: the plant waits for us, so the loop waits for the log
                               full_wait_s=LOCKSTEP_LOG_WAIT_S if cfg.loop.mode == "lockstep" else 0.0)

    def _log_stopped(self, text: str) -> None:
        """The writer thread cannot write any more (disk full...): say so once; flying goes on."""
        print(f"\ncompanion: warning: {text}", file=self.err, flush=True)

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
        link_cfg = self.cfg.link
        rate = link_cfg.stream_rate_hz or self.cfg.loop.rate_hz
        to, n = link_cfg.command_timeout_s, link_cfg.command_retries
        refused = []
        if not self.autonomous:     # the pilot's mode switches must be seen within a few ticks
            r = self.link.set_message_interval(mavlink.MAVLINK_MSG_ID_HEARTBEAT, PILOT_HEARTBEAT_HZ, to, n)
            if r != mavlink.MAV_RESULT_ACCEPTED:
                refused.append((mavlink.MAVLINK_MSG_ID_HEARTBEAT, r))
        for mid, r in refused + request_state_streams(self.link, rate, to, n):
            print(f"companion: warning: autopilot answered {r} to SET_MESSAGE_INTERVAL({mid})",
                  file=self.err)

    def fly(self) -> FlightResult:
        """Connect, fly the mission, close the log, evaluate it; the record of how it ended."""
        self.result = FlightResult(EXIT_FLIGHT_FAILED, "not flown")
        self.result.exit_code = self._fly()
        self.result.plant_died = self.plant_died
        return self.result

    def _fly(self) -> int:
        cfg = self.cfg
        if not self._connected():
            return EXIT_FLIGHT_FAILED
        try:
            writer = self._open_writer()   # before arming: no log, no flight
        except FlightLogError as exc:
            print(f"companion: {exc}; nothing was flown", file=self.err)
            self.result.end_reason = "no flight log"
            return EXIT_FLIGHT_FAILED
        loop = FlightLoop(self.link, self.controller, self.position, self.mission, writer, cfg,
                          vehicle=self.params.vehicle, autonomous=self.autonomous)
        seq = (OffboardSequencer if self.autonomous else PilotSequencer)(self.link, loop, cfg)
        writer.event(0.0, "INFO", f"companion start: controller {cfg.controller}, output "
                                  f"{cfg.output_mode}, {cfg.loop.mode} {cfg.loop.rate_hz} Hz, "
                                  f"{network_status(cfg)}")
        wall, interrupted = self._run(loop, seq, writer)
        self.status.show("flight over; evaluating the flight log...")
        loop.record_end()            # "flight end: REASON" in the log (companion review tells it)
        self._attach_adapted_network(writer, loop)
        self._stop_plant()
        self._attach_plant_output(writer)
        try:
            writer.close()
        except FlightLogError as exc:          # already reported when it happened; the flight went on
            print(f"companion: flight log incomplete: {exc}", file=self.err)
        if writer.dropped:                     # never silent (the log's events say when)
            print(f"companion: warning: the flight log dropped {writer.dropped} ticks: its ring was "
                  f"full (the disk or the writer process fell behind)", file=self.err)
        r = self.result
        r.log_path, r.wall_s, r.steps, r.vehicle_s = writer.path, wall, loop.steps, loop.streamed_s
        r.end_reason = loop.end_reason or "stopped"
        r.takeover = loop.takeover or ""
        return self._report(loop, seq, writer, wall, interrupted)

    def _connected(self) -> bool:
        """Wait for the autopilot and ask for the state streams; False (said why) if it is not there."""
        try:
            self._connect()
            self._request_streams()
        except (ConnectionError, LinkError) as exc:
            line = self._plant_error_line()
            if line and not self.verbose:   # the plant refused its input: its one line says why
                print(line, file=self.err)
            else:
                print(f"companion: {exc}", file=self.err)
                self._show_plant_log()
            self.result.end_reason = "not connected"
            return False
        return True

    def _pacer(self):
        """Lockstep: one step per state sample; realtime: the monotonic clock at loop.rate_hz."""
        cfg = self.cfg
        if cfg.loop.mode == "lockstep":
            return LockstepPacer(self.link, cfg.link.sample_timeout_s, cfg.loop.lockstep_spin_s)
        return RealtimeSampler(self.link, MonotonicPacer(cfg.loop.rate_hz, cfg.loop.spin_s))

    def _run(self, loop, seq, writer) -> tuple:
        """Fly the loop with its supervisor, plant watchdog and status line until it stops:
        (wall s from the start of the loop, interrupted by the user)."""
        cfg, pacer = self.cfg, self._pacer()
        watchdog = threading.Thread(target=self._watch_plant, args=(loop,), daemon=True)
        supervisor = ServiceSupervisor(self.link, cfg.health, writer, journal=self.err if self.journal else None)
        loop.on_tick = supervisor.tick      # systemd watchdog + health, once per loop iteration
        supervisor.start(f"{cfg.controller}, {cfg.output_mode}")
        supervisor.ready()
        wall0 = time.monotonic()
        interrupted = False
        status = self.status = self.status_factory(loop)
        seq.start()
        if not self.autonomous:            # said once on the terminal, not only in the log's events
            print("companion: waiting for the pilot to arm and select OFFBOARD (flight.autonomous off; "
                  "--autonomous always flies without the pilot)", file=self.err, flush=True)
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
            print("companion: interrupted; landing (Ctrl-C again to stop at once)", file=self.err)
            try:
                loop.run(pacer)      # the sequencer, stepped by the loop, lands and stops it
            except KeyboardInterrupt:
                loop.stop("interrupted twice")
        wall = time.monotonic() - wall0
        supervisor.stopping(loop.end_reason or "stopped", loop)
        status.stop()
        return wall, interrupted

    def _attach_adapted_network(self, writer, loop) -> None:
        """Store the networks as online adaptation left them (model-file format) in the log, so
        a flight's learning can seed the next one (`network.model_file`) or offline training."""
        ctl = self.controller
        if ctl is None or not self.cfg.control.network.online:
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
                print("plant output (last lines):\n  " + "\n  ".join(tail), file=self.err)

    def _report(self, loop, seq, writer, wall_s: float, interrupted: bool) -> int:
        log_file = writer.path
        log_metrics = None
        try:
            log_metrics = flight_metrics(log_file)      # streaming: ~3 s for a 92 s, 70 MB log
        except Exception as exc:  # a broken log must still leave a report: the loop's record
            print(f"companion: could not evaluate the log: {exc}", file=self.err)
        # a log that stopped (disk full, log.max_mb) or cannot be read: the loop's own record
        own = loop.own_record()
        own.setdefault("scenario", self.scenario)
        own.setdefault("controller", self.cfg.controller)
        self.result.loop_record = own
        stopped_t = None             # where the log's ticks end: as read back, else the writer's
        if writer.failed:
            stopped_t = (log_metrics or {}).get("t_last_s") or writer.stopped_t_s
        metrics = with_loop_record(log_metrics, own, writer.failed, stopped_t)
        self.status.clear()
        print(results_table([metrics]), file=self.out)
        note = log_stopped_text(metrics)
        if note:
            print(note, file=self.out)
        if not metrics.get("in_control", False):
            for f in metrics.get("failed", []):
                print(f"  lost control: {f}", file=self.out)
        self.result.metrics = metrics
        print(f"flight log: {log_file}", file=self.out)
        print(f"network: {network_status(self.cfg)}", file=self.out)
        n = loop.observer_input_counts
        if n["motors"] or n["command"]:
            print(f"observer input: torque rebuilt from the motor outputs in {n['motors']} steps, "
                  f"own command in {n['command']} (outputs stale or missing)", file=self.out)
        sim_s = loop.streamed_s
        cs = sorted(loop.compute_s)
        timing = ""
        if cs:
            timing = (f"; step compute median {statistics.median(cs) * 1e6:.0f} us, "
                      f"p99 {cs[int(0.99 * (len(cs) - 1))] * 1e6:.0f} us, missed deadlines {loop.missed + loop.pacer_missed}")
        print(f"end: {loop.end_reason or 'stopped'}; {loop.steps} steps, {sim_s:.2f} s vehicle time in "
              f"{wall_s:.2f} s wall ({sim_s / wall_s if wall_s > 0 else 0:.2f}x){timing}", file=self.out)
        c = self.link.counters
        print(f"link: {c['rx']} messages received ({c['bad_data']} bad, {c['ignored_source']} from other "
              f"systems), {c['tx_setpoints']} setpoints and {c['tx_commands']} commands sent; "
              f"rejected: {self.link.rejected_summary()}" + _signing_summary(self.link), file=self.out)
        if loop.holds:
            print(f"state went stale {loop.holds} times (held level at the thrust estimate)", file=self.out)
        ok = (metrics.get("in_control", False) and not loop.lost_control and not self.plant_died
              and not seq.error and not interrupted
              and loop.end_reason in NORMAL_ENDS)
        if self.plant_died:
            print("companion: the plant process died", file=self.err)
            self._show_plant_log()
        elif seq.error:
            print(f"companion: flight aborted: {seq.error}", file=self.err)
        elif loop.end_reason == "link lost":
            print(f"companion: link lost: nothing from the autopilot for "
                  f"{self.cfg.link.link_loss_s} s; flight stopped (the autopilot's "
                  f"offboard-loss failsafe has the vehicle)", file=self.err)
        elif loop.takeover:
            print(f"companion: {loop.takeover}; the autopilot flew the rest", file=self.err)
            return EXIT_FAILSAFE
        return EXIT_OK if ok else EXIT_FLIGHT_FAILED


def _signing_summary(link) -> str:
    """'; signed, rejected: N unsigned, N badly signed, N replayed' for the link: line ('' unsigned)."""
    if link.signing is None:
        return ""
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
    """The CompanionLink the config describes (ids, heartbeat, signing key and its state file,
    inbound limits)."""
    c = cfg.link
    key = cfg.signing_key()
    return CompanionLink(connection, c.system_id, c.component_id, c.target_system, c.target_component,
                         c.heartbeat_hz, signing_key=key,
                         input_limits=dataclasses.asdict(c.input_limits),
                         signing_state=cfg.signing_state_path() if key is not None else None)


def scenario_label(scenario: str) -> str:
    """The name a flight log and its table row carry: a shipped scenario's name as given, a
    scenario YAML file's own `name:` (the file stem if it has none or cannot be read; the plant
    reports what is wrong with it)."""
    p = Path(scenario)
    if p.suffix.lower() not in (".yaml", ".yml") or not p.is_file():
        return scenario
    try:
        name = (yaml.safe_load(p.read_text(encoding="utf-8")) or {}).get("name")
    except (OSError, ValueError, AttributeError, yaml.YAMLError):
        name = None
    return name if isinstance(name, str) and name.strip() else p.stem


def check_log_dir(log_dir) -> Path:
    """Create the log directory and prove a file can be written there, before anything flies:
    FlightSetupError (one line) if not."""
    d = Path(log_dir)
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise FlightSetupError(f"log directory {str(d)!r} is not writable: {exc.strerror or exc}; "
                         f"nothing was flown (set --log-dir or log.dir)") from None
    return d


def fly_sitl(cfg, scenario: str = "scenario3", *, plant_timeout_s: float = 30.0,
             plant_args=(), verbose: bool = False, out=None, err=None,
             status_factory=None) -> FlightResult:
    """Start the SITL plant as a separate process (lockstep, a free UDP port on 127.0.0.1, the
    config's rate and signing key), fly the mission against it, stop it. `plant_args`: extra
    `sitl-plant run` options. cfg must be in lockstep mode."""
    err_stream = err if err is not None else sys.stderr
    check_log_dir(cfg.log.dir)                       # before the plant starts, long before arming
    key = cfg.signing_key()
    # bind first on a free port (port 0: the OS picks), then tell the plant where to send
    link = make_link(cfg, ConnectionSpec("udpin", host="127.0.0.1", port=0))
    port = link.conn.port.getsockname()[1]
    link.spec = ConnectionSpec("udpin", host="127.0.0.1", port=port)
    rate = cfg.loop.rate_hz
    rate_arg = str(int(rate)) if float(rate).is_integer() else str(rate)
    # --parent-pid: the plant stops when we are gone, even after a SIGKILL that runs no cleanup
    cmd = [sys.executable, "-m", "sitl_plant", "run", "--scenario", scenario, "--lockstep",
           "--rate-hz", rate_arg, "--connect", f"udpout:127.0.0.1:{port}",
           "--parent-pid", str(os.getpid()), "--lockstep-spin-s", f"{cfg.loop.lockstep_spin_s:g}",
           ] + (["--verbose"] if verbose else []) + list(plant_args)
    label = scenario_label(scenario)
    log_dir = Path(cfg.log.dir)
    log_file = log_path(log_dir, label, cfg.controller)
    # the plant's output sits beside its flight log while it runs; it ends up inside the log
    plant_log = log_file.with_suffix(".plant.txt")
    plant_out = open(plant_log, "w+b")
    if key is not None:      # the plant keeps its own signing state beside ours
        own = cfg.signing_state_path()
        cmd += ["--signing-state", str(own.with_name(own.stem + "-plant" + own.suffix))]
    plant = _start_plant(cmd, key, plant_out)
    result = FlightResult(EXIT_FLIGHT_FAILED, "not flown")
    try:
        link.start()
        flight = Flight(cfg, label, link, plant, plant_log, plant_timeout_s, log_file=log_file,
                        verbose=verbose, out=out, err=err, status_factory=status_factory,
                        autonomous=cfg.autonomous(sitl=True))
        result = flight.fly()
        if flight.plant_died and plant.returncode == EXIT_BAD_INPUT:
            result.exit_code = EXIT_BAD_INPUT
    finally:
        link.close()
        stop_plant(plant)
        plant_out.close()
        code = result.exit_code
        if code == EXIT_OK or (code == EXIT_BAD_INPUT and not log_file.exists() and not verbose):
            # in the log as an attachment / a bad scenario already said why in one line
            try:
                os.unlink(plant_log)
            except OSError:
                pass
        else:
            print(f"plant output: {plant_log} (also attached to the flight log)"
                  if log_file.exists() else f"plant output: {plant_log}", file=err_stream)
    return result


def _start_plant(cmd: list, key: bytes | None, plant_out) -> subprocess.Popen:
    """The plant process, its output to `plant_out`, in its own session: a terminal's Ctrl-C
    reaches only the companion, which lands and then stops the plant. The signing key goes to
    the plant through an inherited pipe it reads as @/dev/fd/N: never on a command line (ps), in
    the environment (/proc/PID/environ, inherited further) or on disk (nothing left behind if we
    are killed). 64 hex digits fit the pipe buffer at once."""
    key_fds = ()
    if key is not None:
        r_fd, w_fd = os.pipe()
        os.write(w_fd, key.hex().encode("ascii"))
        os.close(w_fd)
        key_fds = (r_fd,)
        cmd = cmd + ["--signing-key", f"@/dev/fd/{r_fd}"]
    try:
        return subprocess.Popen(cmd, stdout=plant_out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, pass_fds=key_fds)
    finally:
        for fd in key_fds:
            os.close(fd)


def fly_connected(cfg, scenario: str = "external", *, out=None, err=None, status_factory=None,
                  journal: bool = False, rotate_logs: bool = False) -> FlightResult:
    """Fly against an autopilot on the config's `link.connection` (a real PX4 or a plant started
    elsewhere): realtime or lockstep as the config says. journal: health reports on `err` too
    (the service's journal); rotate_logs: apply log.rotation before and after the flight."""
    check_log_dir(cfg.log.dir)                       # before connecting, long before arming
    err_stream = err if err is not None else sys.stderr
    if rotate_logs:
        _rotate_logs(cfg, err_stream)                # the last flight's logs may have filled it
    link = make_link(cfg, cfg.link.connection)
    try:
        link.start()
        check_s = cfg.loop.headroom_check_s
        if check_s > 0 and cfg.loop.mode == "realtime":
            _warn_headroom(cfg, check_s, err_stream)
        return Flight(cfg, scenario, link, out=out, err=err, status_factory=status_factory,
                      autonomous=cfg.autonomous(sitl=False), journal=journal).fly()
    finally:
        link.close()
        if rotate_logs:
            _rotate_logs(cfg, err_stream)


def _warn_headroom(cfg, seconds: float, err=None) -> None:
    """Time this machine's loop step now, for `seconds`, at the configured rate and controller
    (companion/benchmark.py); one warning line when the headroom is under 2x. Measured at start,
    not stored: the figure depends on the config, the software and what else runs right now."""
    try:
        text = headroom_warning(cfg, seconds)
    except Exception as exc:   # advisory only: say why, fly anyway (Flight reports a bad controller)
        text = f"companion: warning: headroom check not run ({type(exc).__name__}: {exc})"
    if text:
        print(text, file=err if err is not None else sys.stderr, flush=True)


def _rotate_logs(cfg, err) -> None:
    """Flight-log rotation by size, age and free disk (config log.rotation); says what it deleted."""
    res = rotate_logs(cfg.log.dir, RotationPolicy.from_config(cfg.log.rotation))
    if res.deleted or res.errors:
        print(f"companion: {res.summary()}", file=err)
