"""The flight's results row, sample by sample, in O(1) memory: the definitions of the flight
metrics (companion/analysis/metrics.py's module docstring) as one running summary.

`FlightSummary` is fed typed samples in time order — `state`, `setpoint`, `motors`, `event` —
and `result()` gives the results row's numbers and the in-control verdict. Pure: no I/O, no
clock. Two users:

- the control loop (companion/loop.py) feeds it every tick it flies, so a flight whose log
  stopped (a full disk, log.max_mb) still has what the loop measured;
- the log reader (`companion.analysis.metrics`) feeds it the messages it reads back and adds
  the log-only figures (timing, events, per-fault windows).

Memory: a fixed number of running statistics, plus the last RECENT_PAIRS angle-error pairs so
that a fault announced a little after its time (link events reach the loop in batches) still
counts the pairs that followed it.
"""
from __future__ import annotations

import math
import re
from collections import deque

from companion.flightlog.events import END_EVENT_PREFIX, NORMAL_ENDS
from companion.flightlog.schemas import LOG_LEVELS, level_number

# Verdict thresholds and phase names (the mission's phases: companion/control/mission.py).
MAX_TILT_DEG = 60.0
MAX_TOUCHDOWN_SPEED_MPS = 1.0
MAX_POS_ERROR_M = 3.0
GROUND_BAND_M = 0.10
PATH_PHASES = ("path",)
POS_CHECK_PHASES = ("takeoff", "path")
IGNORED_PHASES = ("idle", "done")  # idle: the pre-arm setpoint stream on the ground
# A fault event: level WARNING or worse, and one of these as a whole word ("default" is not).
FAULT_WORDS = ("fault", "failsafe", "failure")
_FAULT_RE = re.compile(r"\b(?:%s)s?\b" % "|".join(FAULT_WORDS), re.IGNORECASE)
FAULT_MIN_LEVEL = LOG_LEVELS["WARNING"]
CUT_SHORT = "flight cut short: "     # the failed entry of a cut-short flight: CUT_SHORT + reason
FAULT_WINDOW_S = 10.0                # angle errors after each fault, s
FAULT_MERGE_S = 0.5                  # fault events closer than this are one fault (motors 2 and 3)
_MOTOR_FAULT_RE = re.compile(r"\bmotor \d+ fault\b", re.IGNORECASE)
_ABORT_LANDING_RE = re.compile(r": landing$")   # "flight duration 4 s reached: landing" (loop.py)
STALE_EVENT_PREFIX = "state stale"   # "state stale (0.10 s without a sample): holding level ..."
SAT_EPS = 1e-3                       # a motor output within this of 0 or 1 is saturated
RECENT_PAIRS = 4096                  # angle-error pairs kept for a late fault event (4 s at 1 kHz)
_NAN = math.nan
_R2D = 180.0 / math.pi
_TWO_PI = 2.0 * math.pi


def is_fault_event(level, text: str) -> bool:
    """True for an event that reports a fault: WARNING or worse and naming a fault, failure or
    failsafe as a word (the plant's "SIM: motor 2 fault gain ...", the autopilot's "Failsafe: ...")."""
    try:
        level = int(level)
    except (TypeError, ValueError):
        return False
    return level >= FAULT_MIN_LEVEL and _FAULT_RE.search(text or "") is not None


def is_motor_fault(level, text) -> bool:
    """A fault event that starts a fault window: the plant's announcement `motor N fault`."""
    return is_fault_event(level, text) and _MOTOR_FAULT_RE.search(text or "") is not None


def starts_new_fault(last_t, t: float) -> bool:
    """A motor fault at t is a new fault unless it follows the last one within FAULT_MERGE_S."""
    return last_t is None or t - last_t > FAULT_MERGE_S


class _Stat:
    """Running RMS and max |x| over finite values (rms() / max_abs() without the array)."""
    __slots__ = ("n", "sq", "mx")

    def __init__(self):
        self.n, self.sq, self.mx = 0, 0.0, -1.0

    def add(self, x: float) -> None:
        if math.isfinite(x):
            self.n += 1
            self.sq += x * x
            a = abs(x)
            if a > self.mx:
                self.mx = a

    @property
    def rms(self) -> float:
        return math.sqrt(self.sq / self.n) if self.n else _NAN

    @property
    def max(self) -> float:
        return self.mx if self.n else _NAN


class FlightSummary:
    """The running flight metrics (see the module docstring). Angles rad in, deg out; NED m."""

    def __init__(self):
        self.n_state = 0
        self.t_first = self.t_last = None
        self.roll, self.pitch, self.pos, self.tilt = _Stat(), _Stat(), _Stat(), _Stat()
        self.failed_pos = self.failed_tilt = None
        self.failed_pos_t = None        # when the position error first reached MAX_POS_ERROR_M, s
        self.prev_state = None          # (t, roll, pitch, x, y, z) of the latest state sample
        self.pending = []               # setpoints newer than the latest state: wait for the next
        self.td_best = None             # (vz, t) of the touchdown candidate
        self.prev_band = None           # (in band, vz, t) of the previous state sample
        self.ground_t = None            # first ground contact in the path phase, s
        self.effort = _Stat()
        self.sat_s = 0.0
        self.prev_motor = None          # (t, saturated) of the previous airborne motor sample
        self.end_reason = None          # the last `flight end: REASON` event's reason
        self._end_t = -math.inf
        self.abort_t = math.inf         # the companion's own hand-over to a landing, s
        self.stale_holds = 0
        self.fault_t = None             # the latest fault's time, s (None: no fault yet)
        self._fault_end = -math.inf     # the end of its window, s
        self.fault_roll, self.fault_pitch = _Stat(), _Stat()
        self._recent = deque(maxlen=RECENT_PAIRS)   # (t, roll err, pitch err) deg

    # ------------------------------------------------------------------ samples
    def state(self, t: float, roll: float, pitch: float, qx: float, qy: float,
              x: float, y: float, z: float, vz: float) -> None:
        """A state sample: Euler roll, pitch (rad), quaternion x, y (body->world), NED position
        (m) and down velocity (m/s)."""
        self.n_state += 1
        if self.t_first is None:
            self.t_first = t
        self.t_last = t
        state = (t, roll, pitch, x, y, z)
        # setpoints waiting between the previous state and this one: the nearer wins (tie: earlier)
        if self.pending:
            prev = self.prev_state
            for sp in self.pending:
                near = prev if prev is not None and (sp[0] - prev[0]) <= (t - sp[0]) else state
                self._pair(sp, near)
            self.pending.clear()
        self.prev_state = state
        c = 1.0 - 2.0 * (qx * qx + qy * qy)
        tilt = math.degrees(math.acos(-1.0 if c < -1.0 else 1.0 if c > 1.0 else c)) \
            if math.isfinite(c) else _NAN
        self.tilt.add(tilt)
        if self.failed_tilt is None and tilt >= MAX_TILT_DEG:
            self.failed_tilt = f"tilt {tilt:.1f} deg >= {MAX_TILT_DEG:g} deg at t={t:.2f} s"
        in_band = z >= -GROUND_BAND_M
        if in_band:
            pb = self.prev_band
            if pb is not None and not pb[0]:
                self._touchdown(pb[1], pb[2])     # the sample before the entry into the band
            self._touchdown(vz, t)
        self.prev_band = (in_band, vz, t)

    def _touchdown(self, vz: float, t: float) -> None:
        v = vz if math.isfinite(vz) else -math.inf
        if self.td_best is None or v > self.td_best[0]:
            self.td_best = (v, t)

    def setpoint(self, t: float, roll_d: float, pitch_d: float, x_d: float, y_d: float,
                 z_d: float, phase) -> None:
        """A setpoint: desired roll, pitch (rad), reference position NED (m), mission phase.
        Paired with its own tick's state (or the nearest one in time)."""
        sp = (t, roll_d, pitch_d, x_d, y_d, z_d, phase)
        prev = self.prev_state
        if prev is not None and prev[0] >= t:
            self._pair(sp, prev)                  # its own tick's state (or an older setpoint)
        else:
            self.pending.append(sp)

    def _pair(self, sp, st) -> None:
        t, roll_d, pitch_d, xd, yd, zd, phase = sp
        if phase not in IGNORED_PHASES:
            er = ((roll_d - st[1] + math.pi) % _TWO_PI - math.pi) * _R2D
            ep = ((pitch_d - st[2] + math.pi) % _TWO_PI - math.pi) * _R2D
            self.roll.add(er)
            self.pitch.add(ep)
            self._angle_pair(t, sp, st, er, ep)
        e = math.sqrt((xd - st[3]) ** 2 + (yd - st[4]) ** 2 + (zd - st[5]) ** 2)
        if phase in PATH_PHASES:
            self.pos.add(e)
            if self.ground_t is None and st[5] >= -GROUND_BAND_M:
                self.ground_t = t
        if (self.failed_pos is None and phase in POS_CHECK_PHASES and math.isfinite(e)
                and e >= MAX_POS_ERROR_M):
            self.failed_pos_t = t
            self.failed_pos = (f"position error {e:.2f} m >= {MAX_POS_ERROR_M:g} m at "
                               f"t={t:.2f} s ({phase})")

    def _angle_pair(self, t, sp, st, er, ep) -> None:
        """One angle-error pair (deg): into the fault window it falls in."""
        self._recent.append((t, er, ep))
        if self.fault_t is not None and self.fault_t <= t < self._fault_end:
            self.fault_roll.add(er)
            self.fault_pitch.add(ep)

    def motors(self, t: float, outputs) -> None:
        """Motor throttles 0..1 (a sequence; anything else: not a motor sample)."""
        prev, self.prev_motor = self.prev_motor, None
        st = self.prev_state
        if (not isinstance(outputs, (list, tuple)) or not outputs or st is None
                or not st[5] < -GROUND_BAND_M):
            return                                        # on the ground or unknown: not flying
        try:
            s = [float(v) for v in outputs]
        except TypeError:                                 # a None among them
            return
        total = sum(s)
        if not math.isfinite(total):                      # a NaN or inf among them
            return
        n = len(s)
        mean = total / n
        self.effort.add(math.sqrt(sum([(v - mean) * (v - mean) for v in s]) / n))
        if prev is not None and prev[1] and t > prev[0]:
            self.sat_s += t - prev[0]
        self.prev_motor = (t, min(s) <= SAT_EPS or max(s) >= 1.0 - SAT_EPS)

    # ------------------------------------------------------------------ events
    def event(self, t: float, level, text) -> None:
        """An event line (level name or number): the end reason, the companion's landing, stale
        holds, and a motor fault starting a fault window."""
        self.verdict_event(t, text)
        if isinstance(text, str) and is_motor_fault(level_number(level), text) \
                and starts_new_fault(self.fault_t, t):
            start = max(t, self._fault_end)       # pairs before it are in the last window already
            self.fault_t, self._fault_end = t, t + FAULT_WINDOW_S
            for tp, er, ep in self._recent:      # the pairs that came before the event did
                if start <= tp < self._fault_end:
                    self.fault_roll.add(er)
                    self.fault_pitch.add(ep)

    def verdict_event(self, t: float, text) -> None:
        """The events the verdict reads: `flight end: REASON` (the last one wins), the
        companion's own hand-over to a landing, the stale-state holds."""
        if not isinstance(text, str):
            return
        if text.startswith(END_EVENT_PREFIX) and t >= self._end_t:
            self.end_reason, self._end_t = text[len(END_EVENT_PREFIX):], t
        if _ABORT_LANDING_RE.search(text) and t < self.abort_t:
            self.abort_t = t
        if text.startswith(STALE_EVENT_PREFIX):
            self.stale_holds += 1

    # ------------------------------------------------------------------ result
    def flush(self) -> None:
        """Pair the setpoints newer than the last state with that state (at the end)."""
        prev = self.prev_state
        for sp in self.pending:
            if prev is not None:
                self._pair(sp, prev)
        self.pending.clear()

    def verdict(self, no_state: str) -> dict:
        """The results row's numbers and the in-control verdict (companion/analysis/metrics.py's definitions);
        no_state: the failed entry when no state sample came ("no vehicle state in the log")."""
        self.flush()
        n = self.n_state
        end = self.end_reason
        m = {"duration_s": float(self.t_last - self.t_first) if n else 0.0,
             "t_last_s": self.t_last,   # the last state sample's time, s (None: none)
             "rms_roll_err_deg": self.roll.rms, "rms_pitch_err_deg": self.pitch.rms,
             "max_roll_err_deg": self.roll.max, "max_pitch_err_deg": self.pitch.max,
             "pos_rms_err_m": self.pos.rms, "max_pos_err_m": self.pos.max,
             "end_reason": end,         # None: an older log, or one whose writer never got there
             "cut_short": end is not None and end not in NORMAL_ENDS}
        failed: list[str] = []
        if m["cut_short"]:
            failed.append(CUT_SHORT + end)
        # the companion's own hand-over to AUTO.LAND (duration reached, Ctrl-C) keeps logging the
        # mission phase it interrupted: a touchdown after it is that landing, not a loss, and the
        # autopilot's landing is not the mission's path (it lands where it is)
        failed_pos = self.failed_pos if self.failed_pos and self.failed_pos_t < self.abort_t else None
        if failed_pos:
            failed.append(failed_pos)
        failed_ground = None
        if self.ground_t is not None and self.ground_t < self.abort_t:
            failed_ground = f"ground contact before landing at t={self.ground_t:.2f} s (path)"
            failed.append(failed_ground)
        impact = False
        if n:
            m["max_tilt_deg"] = self.tilt.max
            if self.failed_tilt:
                failed.append(self.failed_tilt)
            v, t = self.td_best if self.td_best is not None else (0.0, None)
            v = max(0.0, v) if math.isfinite(v) else 0.0
            m["touchdown_speed_mps"] = v
            if v > MAX_TOUCHDOWN_SPEED_MPS:
                impact = True
                failed.append(f"ground impact at {v:.2f} m/s > {MAX_TOUCHDOWN_SPEED_MPS:g} m/s at "
                              f"t={t:.2f} s")
        else:
            m["max_tilt_deg"] = _NAN
            m["touchdown_speed_mps"] = _NAN
            failed.append(no_state)
        m["in_control"] = not failed
        m["failed"] = failed
        m["control_effort"] = self.effort.rms
        m["saturated_s"] = self.sat_s
        loc = []
        if failed_ground:
            loc.append("ground contact before landing")
        if self.failed_tilt:
            loc.append("tilt")
        if impact:
            loc.append("ground impact")
        if failed_pos:
            loc.append("position error")
        if end == "link lost":
            loc.append("link loss")
        m["loss_of_control"] = loc
        # the companion's stale-state holds (wall-clock, loop.py): a loaded machine shows here
        m["stale_holds"] = self.stale_holds
        return m

    def result(self, no_state: str = "no vehicle state") -> dict:
        """verdict() and the angle errors over the fault windows (NaN without faults)."""
        m = self.verdict(no_state)
        m.update(fault_rms_roll_err_deg=self.fault_roll.rms,
                 fault_rms_pitch_err_deg=self.fault_pitch.rms,
                 fault_max_roll_err_deg=self.fault_roll.max,
                 fault_max_pitch_err_deg=self.fault_pitch.max)
        return m


LOOP_RECORD_NOTE = "results from the loop's own record"


def with_loop_record(log_metrics: dict | None, own: dict, log_stopped: bool,
                     log_stopped_t_s: float | None = None) -> dict:
    """The flight's results row from the log's metrics (None: the log could not be read) and
    the loop's own record `own` (FlightSummary.result()).

    The log stopped (log_stopped_t_s: the vehicle time of the last tick it holds, None if it
    holds none) or cannot be read: the loop's numbers and verdict replace the log's (its other
    figures stay, for what they cover); ``results_from: "loop"``, ``log_stopped`` and
    ``log_stopped_t_s`` say so. Otherwise the log's row, and in control only if both records say
    so (the loop's failures added when only it saw them)."""
    m = dict(log_metrics or {})
    if log_metrics is None or log_stopped:
        m.update(own)
        m["failed"] = list(own["failed"])
        m["results_from"] = "loop"
        m["log_stopped"] = bool(log_stopped)
        m["log_stopped_t_s"] = log_stopped_t_s
        return m
    m["results_from"] = "log"
    m["log_stopped"] = False
    m["log_stopped_t_s"] = None
    if m.get("in_control") and not own["in_control"]:
        m["in_control"] = False
        m["failed"] = list(m.get("failed") or []) + list(own["failed"])
        m["loss_of_control"] = list(own["loss_of_control"])
    return m


def log_stopped_text(m: dict) -> str:
    """'log stopped at t=12.340 s: results from the loop's own record' ('' for a whole log)."""
    if m.get("results_from") != "loop":
        return ""
    t = m.get("log_stopped_t_s")
    if not m.get("log_stopped"):
        where = "log unreadable"
    elif t is None:
        where = "log stopped before its first tick"
    else:
        where = f"log stopped at t={t:.3f} s"
    return f"{where}: {LOOP_RECORD_NOTE}"
