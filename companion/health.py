"""The companion's health as the ground sees it (pure: no I/O, no clock; the caller passes time).

`HealthMonitor.update(now_s, inputs)` turns what the control loop knows into
- `system_status`, the MAV_STATE the companion's HEARTBEAT carries: STANDBY (up, not flying our
  controller), ACTIVE (our controller has the vehicle, nothing degraded), CRITICAL (a degraded
  condition holds: network fallback, link stale, logging stopped, deadline misses);
- reports (`HealthReport`: MAV_SEVERITY, text of at most 50 characters, the STATUSTEXT field),
  one when a condition sets and one when it clears, never one per tick: a condition clears only
  after it has been absent for `clear_s`, so a flapping one costs at most a report pair per clear_s.
The service shell (companion/service/supervisor.py) sends them as STATUSTEXT and writes them to
the journal and the flight log. Table of conditions: docs/deploy.md "Health".
"""
from __future__ import annotations

from dataclasses import dataclass

# MAV_STATE (HEARTBEAT.system_status) and MAV_SEVERITY (STATUSTEXT.severity), common.xml
MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 3, 4, 5
SEV_CRITICAL, SEV_ERROR, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 3, 4, 5, 6
STATUSTEXT_MAX = 50
PREFIX = "companion: "

# degraded conditions: (key, severity when it sets, text when it sets, text when it clears)
DEGRADED = (
    ("network_fallback", SEV_WARNING, "network off ({axes}): plain ESO", None),   # stays off this flight
    ("link_stale", SEV_CRITICAL, "link stale: holding level", "link fresh again"),
    ("logging_stopped", SEV_ERROR, "flight log stopped", None),                   # never restarts
    ("deadline_misses", SEV_WARNING, "deadline misses {pct:.0f}% > {max_pct:g}%",
     "deadline misses back under {max_pct:g}%"),
)


@dataclass(frozen=True)
class HealthInputs:
    """What the loop knows at one evaluation. steps/missed are cumulative counts."""
    active: bool = False                 # our controller flies the vehicle (armed, OFFBOARD, mission)
    network_fallback: tuple = ()         # axes whose network switched off ('roll', ...)
    link_stale: bool = False             # newest state sample older than the hold threshold
    logging_stopped: bool = False        # the flight-log writer failed
    steps: int = 0
    missed: int = 0                      # steps whose compute exceeded the deadline


@dataclass(frozen=True)
class HealthReport:
    severity: int    # MAV_SEVERITY
    text: str        # "companion: ...", <= 50 characters


def _report(severity: int, text: str) -> HealthReport:
    return HealthReport(severity, (PREFIX + text)[:STATUSTEXT_MAX])


class HealthMonitor:
    """miss_fraction_max: more than this fraction of the steps of a `window_s` window over their
    deadline is "deadline misses"; clear_s: absence needed before a condition is reported clear."""

    def __init__(self, miss_fraction_max: float = 0.05, window_s: float = 1.0, clear_s: float = 1.0):
        if not 0.0 <= miss_fraction_max < 1.0:
            raise ValueError(f"miss_fraction_max must be in [0, 1), got {miss_fraction_max!r}")
        if not window_s > 0 or not clear_s >= 0:
            raise ValueError(f"window_s must be > 0 and clear_s >= 0, got {window_s!r}, {clear_s!r}")
        self.miss_fraction_max = miss_fraction_max
        self.window_s = window_s
        self.clear_s = clear_s
        self.active = False
        self.started = False
        self.held = {key: False for key, *_ in DEGRADED}     # as reported
        self._absent_since = {key: None for key, *_ in DEGRADED}
        self._window = None          # (start time, steps, missed) of the current miss window
        self._misses_high = False    # the last complete window was over the limit
        self._last_pct = 0.0

    @property
    def system_status(self) -> int:
        if any(self.held.values()):
            return MAV_STATE_CRITICAL
        return MAV_STATE_ACTIVE if self.active else MAV_STATE_STANDBY

    def start(self, detail: str = "") -> list[HealthReport]:
        """The service is up: one 'started' report."""
        self.started = True
        return [_report(SEV_INFO, "started" + (f" ({detail})" if detail else ""))]

    def _deadline_misses(self, now_s: float, steps: int, missed: int) -> bool:
        w = self._window
        if w is None or steps < w[1] or missed < w[2]:   # first call, or counters restarted
            self._window = (now_s, steps, missed)
            return self._misses_high
        if now_s - w[0] >= self.window_s:
            n = steps - w[1]
            if n > 0:
                frac = (missed - w[2]) / n
                self._misses_high = frac > self.miss_fraction_max
                self._last_pct = 100.0 * frac
            self._window = (now_s, steps, missed)
        return self._misses_high

    def update(self, now_s: float, inp: HealthInputs) -> list[HealthReport]:
        """Evaluate at time now_s (s, any monotonic base): the reports of what changed."""
        out = []
        if inp.active != self.active:
            self.active = inp.active
            out.append(_report(SEV_INFO, "controller active" if inp.active else "controller inactive"))
        now = {"network_fallback": bool(inp.network_fallback), "link_stale": inp.link_stale,
               "logging_stopped": inp.logging_stopped,
               "deadline_misses": self._deadline_misses(now_s, inp.steps, inp.missed)}
        fmt = {"axes": ",".join(inp.network_fallback), "pct": self._last_pct,
               "max_pct": 100.0 * self.miss_fraction_max}
        for key, severity, set_text, clear_text in DEGRADED:
            if now[key]:
                self._absent_since[key] = None
                if not self.held[key]:
                    self.held[key] = True
                    out.append(_report(severity, set_text.format(**fmt)))
            elif self.held[key] and clear_text is not None:
                since = self._absent_since[key]
                if since is None:
                    self._absent_since[key] = now_s
                if now_s - self._absent_since[key] >= self.clear_s:
                    self.held[key] = False
                    self._absent_since[key] = None
                    out.append(_report(SEV_NOTICE, clear_text.format(**fmt)))
        return out
