"""The service's supervisor, ticked by the control loop (FlightLoop.on_tick) on every iteration:
feeds the systemd watchdog (notify.py), and every `health.period_s` evaluates the health state
machine (companion/health.py) and sends what changed as STATUSTEXT to the autopilot (PX4
forwards it to the ground station: docs/deploy.md), sets the system_status of our HEARTBEAT,
writes it to the journal (stderr, with its sd-daemon priority prefix under systemd) and to the
flight log, and keeps systemd's STATUS= line current. A tick that is not due costs one clock read.
"""
from __future__ import annotations

import os
import time

from companion.control.attitude import AXES
from companion.health import PREFIX, SEV_INFO, STATUSTEXT_MAX, HealthInputs, HealthMonitor, HealthReport
from companion.service.notify import SystemdNotifier, WatchdogFeeder
from companion.settings import HealthSettings

_SEVERITY_LEVEL = {0: "FATAL", 1: "FATAL", 2: "FATAL", 3: "ERROR", 4: "WARNING", 5: "INFO", 6: "INFO",
                   7: "DEBUG"}


class ServiceSupervisor:
    def __init__(self, link, health: HealthSettings, writer=None, journal=None, notifier=None,
                 clock=time.monotonic, env=None):
        """health: the config's `health` section (CompanionConfig.health)."""
        self.monitor = HealthMonitor(health.deadline_miss_fraction, health.window_s, health.clear_s)
        self.period_s = health.period_s
        self.link, self.writer, self.journal = link, writer, journal
        self.notifier = notifier if notifier is not None else SystemdNotifier(env)
        self.feeder = WatchdogFeeder(self.notifier)
        self.clock = clock
        env = os.environ if env is None else env
        self._prefix_priority = bool(env.get("JOURNAL_STREAM"))   # stderr goes to the journal
        self._next_s = None
        self.sent = []            # every HealthReport sent this run, in order
        self.errors = 0           # health evaluations that raised (the loop went on)

    # ----------------------------------------------------------------- lifecycle
    def start(self, detail: str = "") -> None:
        self._emit(self.monitor.start(detail), None)

    def ready(self) -> None:
        """The control loop runs: READY=1 (systemd starts the watchdog from here)."""
        self.notifier.ready(self._status_line())

    def stopping(self, reason: str, loop=None) -> None:
        """The loop has ended: a last report, STOPPING=1 (the watchdog stops; TimeoutStopSec
        covers evaluating and closing the log)."""
        self._emit([HealthReport(SEV_INFO, (PREFIX + "flight over: " + reason)[:STATUSTEXT_MAX])], loop)
        self.notifier.stopping(f"flight over: {reason}")

    # ----------------------------------------------------------------- the loop's tick
    def tick(self, loop) -> None:
        now = self.clock()
        self.feeder.feed(now)
        if self._next_s is not None and now < self._next_s:
            return
        self._next_s = now + self.period_s
        try:
            reports = self.monitor.update(now, self.inputs(loop))
            if reports:
                self._emit(reports, loop)
        except Exception as exc:   # never stop the control loop; say it once per kind
            self.errors += 1
            if self.errors == 1:
                self.journal_line(3, f"companion: health evaluation failed: {type(exc).__name__}: {exc}")

    @staticmethod
    def inputs(loop) -> HealthInputs:
        s = loop.last_sample
        ctl = loop.controller
        return HealthInputs(
            active=(loop.t0 is not None and not loop.takeover and not loop.mission_done.is_set()
                    and s is not None and s.armed and s.offboard),
            network_fallback=(tuple(n for n, ax in zip(AXES, ctl.axes) if ax.network_fault)
                              if ctl is not None else ()),
            link_stale=s is not None and loop.sample_age_s() > loop.max_sample_age_s,
            logging_stopped=loop.writer is not None and bool(loop.writer.failed),
            steps=loop.steps, missed=loop.missed)

    # ----------------------------------------------------------------- out
    def _status_line(self) -> str:
        names = {3: "standby", 4: "active", 5: "degraded"}
        held = [k.replace("_", " ") for k, v in self.monitor.held.items() if v]
        return names.get(self.monitor.system_status, "?") + (f": {', '.join(held)}" if held else "")

    def _emit(self, reports, loop) -> None:
        self.link.system_status = self.monitor.system_status
        for r in reports:
            self.sent.append(r)
            try:
                self.link.send_statustext(r.severity, r.text)
            except Exception as exc:      # a send error must never stop the control loop
                self.journal_line(3, f"companion: STATUSTEXT not sent: {exc}")
            self.journal_line(r.severity, r.text)
            if self.writer is not None:
                t = loop.last_sample.t_s if loop is not None and loop.last_sample is not None else 0.0
                self.writer.event(t, _SEVERITY_LEVEL[r.severity], "health: " + r.text)
        self.notifier.status(self._status_line())

    def journal_line(self, severity: int, text: str) -> None:
        """One line on stderr; under systemd with the sd-daemon(3) '<N>' priority prefix (MAV_SEVERITY
        numbers are syslog's), so `journalctl -p warning -u companion` filters it."""
        j = self.journal
        if j is None:
            return
        try:
            clear = "\r\033[K" if j.isatty() else ""
            j.write(f"{clear}<{severity}>{text}\n" if self._prefix_priority else f"{clear}{text}\n")
            j.flush()
        except (OSError, ValueError):
            pass
