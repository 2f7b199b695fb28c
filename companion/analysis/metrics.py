"""Flight metrics from a flight log: tracking errors, tilt, touchdown speed, the "stayed in
control" verdict, fault events and loop timing.

Pure functions on numpy arrays (angles rad in, degrees out where a name says ``_deg``), plus the
thin ``flight_metrics(log)`` that pulls the arrays out of a ``FlightLog``.

Definitions (docs/flightlog.md):
- Angle errors: for each setpoint sample (phases other than ``idle`` and ``done``) the nearest state sample in
  time; error = wrap(setpoint - state). RMS and max |error|, degrees.
- Position error: |pos_ned_d - pos_ned| (3-D, m) over setpoint samples in the ``path`` phase.
- Tilt: angle between body z and world z, cos(tilt) = 1 - 2(qx^2 + qy^2).
- Touchdown speed: the largest down-velocity among state samples in the ground band
  (pos_ned z >= -GROUND_BAND_M) and the sample just before each entry into the band.
- Cut short: the log's ``flight end: REASON`` event (written by the companion as the flight
  ends) names a reason other than NORMAL_ENDS (link lost, failsafe, interrupted, plant died...);
  such a flight is not in control, whatever its errors (``end_reason``, ``cut_short``).
- In control iff: not cut short; max tilt < 60 deg; touchdown speed <= 1 m/s (any phase: a touchdown faster
  than 1 m/s is an impact even while landing); position error < 3 m in every setpoint sample of
  the ``takeoff`` and ``path`` phases; no ground contact (state in the ground band) in the ``path``
  phase. Each failed criterion is named with where it failed.
- Fault windows: for each fault time (a fault event naming ``motor N fault``, the plant's
  announcement; events within FAULT_MERGE_S are one fault), the angle errors of the
  FAULT_WINDOW_S after it: RMS and max |error| per window, and over all windows together.
- Control effort: the RMS over airborne motor-output samples (the latest state outside the
  ground band) of the differential throttle, sqrt(mean_i (s_i - mean s)^2): the attitude part of
  the motor commands, comparable across controllers (px4's included). Time saturated: airborne
  seconds with any motor output within SAT_EPS of 0 or 1 (each sample counts the gap to the next).
- Loss of control (``loss_of_control``): the kinds among ground contact before landing, tilt
  past MAX_TILT_DEG, ground impact, position error and link loss (a cut-short end "link lost").
"""
from __future__ import annotations

import math
import re

import numpy as np

from companion.flightlog import FlightLogError
from companion.flightlog.events import END_EVENT_PREFIX, NORMAL_ENDS
from companion.flightlog.reader import scan_log
from companion.flightlog.schemas import LOG_LEVELS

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


def is_fault_event(level, text: str) -> bool:
    """True for an event that reports a fault: WARNING or worse and naming a fault, failure or
    failsafe as a word (the plant's "SIM: motor 2 fault gain ...", the autopilot's "Failsafe: ...")."""
    try:
        level = int(level)
    except (TypeError, ValueError):
        return False
    return level >= FAULT_MIN_LEVEL and _FAULT_RE.search(text or "") is not None


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap to [-pi, pi)."""
    return (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def nearest_indices(t_ref: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """For each t_query, the index of the nearest t_ref (t_ref sorted, non-empty)."""
    t_ref = np.asarray(t_ref, dtype=float)
    t_query = np.asarray(t_query, dtype=float)
    i = np.clip(np.searchsorted(t_ref, t_query), 1, max(len(t_ref) - 1, 1))
    if len(t_ref) == 1:
        return np.zeros(len(t_query), dtype=int)
    left_closer = (t_query - t_ref[i - 1]) <= (t_ref[i] - t_query)
    return np.where(left_closer, i - 1, i)


def rms(x: np.ndarray) -> float:
    """Root mean square ignoring NaN; NaN if nothing is left."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def max_abs(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else math.nan


def tilt_deg(qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
    """Tilt of body z from world z (deg) for unit quaternions body->world."""
    c = 1.0 - 2.0 * (np.asarray(qx) ** 2 + np.asarray(qy) ** 2)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def touchdown_speed(z_ned: np.ndarray, vz_ned: np.ndarray, band_m: float = GROUND_BAND_M) -> tuple:
    """(largest down speed m/s at ground contact, index of that sample) or (0.0, None)."""
    z = np.asarray(z_ned, dtype=float)
    vz = np.asarray(vz_ned, dtype=float)
    band = z >= -band_m
    entries = np.flatnonzero(band[1:] & ~band[:-1])  # sample before each entry into the band
    idx = np.union1d(np.flatnonzero(band), entries)
    if idx.size == 0:
        return 0.0, None
    k = idx[np.nanargmax(np.where(np.isfinite(vz[idx]), vz[idx], -np.inf))]
    return max(0.0, float(vz[k])), int(k)


def percentile(x: np.ndarray, q: float) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.percentile(x, q)) if x.size else math.nan


def _phase_mask(phases: np.ndarray, names) -> np.ndarray:
    return np.isin(np.asarray(phases, dtype=object), list(names))


_STATE, _SETPOINT, _TIMING, _EVENTS = "/vehicle/state", "/setpoint", "/timing", "/events"
_MOTORS = "/motors"
METRIC_TOPICS = (_STATE, _SETPOINT, _TIMING, _EVENTS, _MOTORS)
_NAN = math.nan
_R2D = 180.0 / math.pi
_TWO_PI = 2.0 * math.pi


def _num(v) -> float:
    return _NAN if v is None else float(v)


def _field(msg: dict, keys: tuple, where):
    v = msg
    for k in keys:
        if isinstance(v, dict) and k in v:
            v = v[k]
        elif v is None:
            return None
        else:
            topic, t, path = where
            raise FlightLogError(f"{path}: {topic} message at t={t:.3f} s has no field "
                                 f"{'.'.join(keys)!r}")
    return v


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


class _Histogram:
    """Percentiles (numpy's linear method) of values kept on a 0.1 us grid: memory is the number
    of distinct microseconds seen, not the number of samples."""

    def __init__(self):
        self.counts: dict[int, int] = {}
        self.n = 0

    def add(self, v: float) -> None:
        if math.isfinite(v):
            k = int(round(v * 1e7))
            self.counts[k] = self.counts.get(k, 0) + 1
            self.n += 1

    def percentile(self, q: float) -> float:
        if not self.n:
            return _NAN
        rank = q / 100.0 * (self.n - 1)
        lo, frac = int(math.floor(rank)), rank - math.floor(rank)
        keys = sorted(self.counts)
        seen, v_lo, v_hi = 0, None, None
        for k in keys:
            seen += self.counts[k]
            if v_lo is None and seen > lo:
                v_lo = k
            if seen > lo + 1 or (frac == 0.0 and v_lo is not None):
                v_hi = k
                break
        v_hi = v_lo if v_hi is None or frac == 0.0 else v_hi
        return (v_lo + frac * (v_hi - v_lo)) * 1e-7


class _FlightMetrics:
    """The metrics of the module docstring, from messages fed in log order (one pass, memory
    independent of the flight's length; the events are kept, they are few)."""

    def __init__(self, path):
        self.path = path
        self.n_state = 0
        self.t_first = self.t_last = None
        self.roll, self.pitch, self.pos, = _Stat(), _Stat(), _Stat()
        self.tilt = _Stat()
        self.failed_pos = self.failed_tilt = None
        self.failed_pos_t = None        # when the position error first reached MAX_POS_ERROR_M, s
        self.prev_state = None          # (t, roll, pitch, x, y, z) of the latest state sample
        self.pending = []               # setpoints newer than the latest state: wait for the next
        self.td_best = None             # (vz, t) of the touchdown candidate
        self.prev_band = None           # (in band, vz, t) of the previous state sample
        self.events = []
        self.compute, self.period = _Histogram(), _Histogram()
        self.missed_max = None
        self.timing_samples = 0
        from array import array
        self.err = (array("d"), array("d"), array("d"))   # t, roll, pitch error (deg) per pair
        self.ground_t = None            # first ground contact in the path phase, s
        self.failed_ground = None
        self.effort = _Stat()
        self.sat_s = 0.0
        self.prev_motor = None          # (t, saturated) of the previous airborne motor sample
        self.trace = None               # {channel: list} when asked (flight_trace)

    # ------------------------------------------------------------------ per message
    def feed(self, topic: str, t: float, m: dict) -> None:
        if topic == _STATE:
            self._state(t, m)
        elif topic == _SETPOINT:
            self._setpoint(t, m)
        elif topic == _TIMING:
            self.timing_samples += 1
            self.compute.add(_num(_field(m, ("compute_s",), (topic, t, self.path))))
            self.period.add(_num(_field(m, ("period_s",), (topic, t, self.path))))
            missed = _num(_field(m, ("missed",), (topic, t, self.path)))
            if math.isfinite(missed) and (self.missed_max is None or missed > self.missed_max):
                self.missed_max = missed
        elif topic == _EVENTS:
            self.events.append((t, m))
        elif topic == _MOTORS:
            self._motors(t, m.get("outputs") if isinstance(m, dict) else None)

    def _motors(self, t, outputs) -> None:
        prev, self.prev_motor = self.prev_motor, None
        st = self.prev_state
        if (not isinstance(outputs, list) or not outputs or st is None
                or not st[5] < -GROUND_BAND_M):
            return                                        # on the ground or unknown: not flying
        s = [_num(v) for v in outputs]
        if not all(math.isfinite(v) for v in s):
            return
        mean = sum(s) / len(s)
        self.effort.add(math.sqrt(sum((v - mean) ** 2 for v in s) / len(s)))
        if prev is not None and prev[1] and t > prev[0]:
            self.sat_s += t - prev[0]
        self.prev_motor = (t, any(v <= SAT_EPS or v >= 1.0 - SAT_EPS for v in s))

    def _state(self, t, m) -> None:
        w = (_STATE, t, self.path)
        roll, pitch = _num(_field(m, ("euler", "roll"), w)), _num(_field(m, ("euler", "pitch"), w))
        qx, qy = _num(_field(m, ("quat", "x"), w)), _num(_field(m, ("quat", "y"), w))
        x, y, z = (_num(_field(m, ("pos_ned", a), w)) for a in "xyz")
        vz = _num(_field(m, ("vel_ned", "z"), w))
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

    def _setpoint(self, t, m) -> None:
        w = (_SETPOINT, t, self.path)
        sp = (t, _num(_field(m, ("roll_d",), w)), _num(_field(m, ("pitch_d",), w)),
              _num(_field(m, ("pos_ned_d", "x"), w)), _num(_field(m, ("pos_ned_d", "y"), w)),
              _num(_field(m, ("pos_ned_d", "z"), w)), _field(m, ("phase",), w))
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
            self.err[0].append(t)
            self.err[1].append(er)
            self.err[2].append(ep)
            if self.trace is not None:
                self._trace(t, sp, st, er, ep)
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

    def _trace(self, t, sp, st, er, ep) -> None:
        tr = self.trace
        if tr["t"] and t - tr["t"][-1] < tr["period_s"]:
            return
        for k, v in (("t", t), ("roll_deg", st[1] * _R2D), ("pitch_deg", st[2] * _R2D),
                     ("roll_d_deg", sp[1] * _R2D), ("pitch_d_deg", sp[2] * _R2D),
                     ("roll_err_deg", er), ("pitch_err_deg", ep), ("x", st[3]), ("y", st[4]),
                     ("z", st[5]), ("x_d", sp[3]), ("y_d", sp[4]), ("z_d", sp[5])):
            tr[k].append(round(v, 6) if math.isfinite(v) else None)

    def fault_times(self) -> list:
        """Log times (s) of the faults the plant announced, merged within FAULT_MERGE_S."""
        out: list = []
        for t, e in sorted(self.events, key=lambda x: x[0]):
            msg = e.get("message", "") if isinstance(e, dict) else ""
            if is_fault_event(e.get("level") if isinstance(e, dict) else None, msg) \
                    and _MOTOR_FAULT_RE.search(msg) and (not out or t - out[-1] > FAULT_MERGE_S):
                out.append(t)
        return out

    def _fault_windows(self, times) -> tuple:
        t = np.frombuffer(self.err[0], dtype=float)
        er = np.frombuffer(self.err[1], dtype=float)
        ep = np.frombuffer(self.err[2], dtype=float)
        windows, union = [], np.zeros(t.shape, dtype=bool)
        for tf in times:
            sel = (t >= tf) & (t < tf + FAULT_WINDOW_S)
            union |= sel
            windows.append({"t_s": tf, "rms_roll_err_deg": rms(er[sel]),
                            "rms_pitch_err_deg": rms(ep[sel]), "max_roll_err_deg": max_abs(er[sel]),
                            "max_pitch_err_deg": max_abs(ep[sel])})
        overall = {"fault_rms_roll_err_deg": rms(er[union]), "fault_rms_pitch_err_deg": rms(ep[union]),
                   "fault_max_roll_err_deg": max_abs(er[union]),
                   "fault_max_pitch_err_deg": max_abs(ep[union])}
        return windows, overall

    # ------------------------------------------------------------------ result
    def result(self, metadata: dict, path, complete: bool) -> dict:
        prev = self.prev_state
        for sp in self.pending:                   # newer than the last state: that state
            if prev is not None:
                self._pair(sp, prev)
        self.pending.clear()
        run = metadata.get("run", {})
        m: dict = {"scenario": run.get("scenario", "?"), "controller": run.get("controller", "?"),
                   "path": str(path), "complete": complete}
        n = self.n_state
        m["duration_s"] = float(self.t_last - self.t_first) if n else 0.0
        m.update(rms_roll_err_deg=self.roll.rms, rms_pitch_err_deg=self.pitch.rms,
                 max_roll_err_deg=self.roll.max, max_pitch_err_deg=self.pitch.max,
                 pos_rms_err_m=self.pos.rms, max_pos_err_m=self.pos.max)
        failed: list[str] = []
        end = None
        self.events.sort(key=lambda e: e[0])   # log-time order: the last end event wins
        for _, e in self.events:
            msg = e.get("message", "") if isinstance(e, dict) else ""
            if isinstance(msg, str) and msg.startswith(END_EVENT_PREFIX):
                end = msg[len(END_EVENT_PREFIX):]
        m["end_reason"] = end          # None: an older log, or one whose writer never got there
        m["cut_short"] = end is not None and end not in NORMAL_ENDS
        if m["cut_short"]:
            failed.append(CUT_SHORT + end)
        # the companion's own hand-over to AUTO.LAND (duration reached, Ctrl-C) keeps logging the
        # mission phase it interrupted: a touchdown after it is that landing, not a loss, and the
        # autopilot's landing is not the mission's path (it lands where it is)
        abort_t = min((t for t, e in self.events if isinstance(e, dict)
                       and _ABORT_LANDING_RE.search(str(e.get("message", "")))), default=math.inf)
        if self.failed_pos and self.failed_pos_t >= abort_t:
            self.failed_pos = None
        if self.failed_pos:
            failed.append(self.failed_pos)
        if self.ground_t is not None and self.ground_t < abort_t:
            self.failed_ground = f"ground contact before landing at t={self.ground_t:.2f} s (path)"
            failed.append(self.failed_ground)
        if n:
            m["max_tilt_deg"] = self.tilt.max
            if self.failed_tilt:
                failed.append(self.failed_tilt)
            v, t = self.td_best if self.td_best is not None else (0.0, None)
            v = max(0.0, v) if math.isfinite(v) else 0.0
            m["touchdown_speed_mps"] = v
            if v > MAX_TOUCHDOWN_SPEED_MPS:
                failed.append(f"ground impact at {v:.2f} m/s > {MAX_TOUCHDOWN_SPEED_MPS:g} m/s at "
                              f"t={t:.2f} s")
        else:
            m["max_tilt_deg"] = _NAN
            m["touchdown_speed_mps"] = _NAN
            failed.append("no vehicle state in the log")
        m["in_control"] = not failed
        m["failed"] = failed
        # events come from several threads (link events are forwarded in batches): log-time order
        self.events.sort(key=lambda e: e[0])
        m["events"] = len(self.events)
        m["fault_events"] = [(t, e.get("message", "")) for t, e in self.events
                             if is_fault_event(e.get("level"), e.get("message", ""))]
        m["timing_samples"] = self.timing_samples
        m["compute_median_ms"] = self.compute.percentile(50) * 1e3
        m["compute_p99_ms"] = self.compute.percentile(99) * 1e3
        m["period_median_ms"] = self.period.percentile(50) * 1e3
        m["missed_deadlines"] = int(self.missed_max) if self.missed_max is not None else 0
        times = self.fault_times()
        m["fault_times_s"] = times
        m["fault_windows"], overall = self._fault_windows(times)
        m.update(overall)
        m["control_effort"] = self.effort.rms
        m["saturated_s"] = self.sat_s
        loc = []
        if self.failed_ground:
            loc.append("ground contact before landing")
        if self.failed_tilt:
            loc.append("tilt")
        if any(f.startswith("ground impact") for f in failed):
            loc.append("ground impact")
        if self.failed_pos:
            loc.append("position error")
        if end == "link lost":
            loc.append("link loss")
        m["loss_of_control"] = loc
        # the companion's stale-state holds (wall-clock, loop.py): a loaded machine shows here
        m["stale_holds"] = sum(1 for _, e in self.events if isinstance(e, dict)
                               and str(e.get("message", "")).startswith(STALE_EVENT_PREFIX))
        return m


TRACE_CHANNELS = ("t", "roll_deg", "pitch_deg", "roll_d_deg", "pitch_d_deg", "roll_err_deg",
                  "pitch_err_deg", "x", "y", "z", "x_d", "y_d", "z_d")


def scan_flight(path, trace_hz: float | None = None) -> tuple:
    """One streaming pass over a log file: (metrics dict, LogInfo, events [(t, dict)]). With
    trace_hz, the metrics also hold ``trace``: the paired state and setpoint (angles and errors
    deg, positions NED m) at most trace_hz samples a second, for figures (TRACE_CHANNELS)."""
    acc = _FlightMetrics(path)
    if trace_hz:
        acc.trace = {k: [] for k in TRACE_CHANNELS}
        acc.trace["period_s"] = 1.0 / trace_hz

    def on_message(topic, t_ns, msg):
        acc.feed(topic, t_ns / 1e9, msg)

    info = scan_log(path, on_message, METRIC_TOPICS)
    m = acc.result(info.metadata, info.path, info.complete)
    if acc.trace is not None:
        acc.trace.pop("period_s")
        m["trace"] = acc.trace
    return m, info, acc.events


def flight_metrics(log) -> dict:
    """Metrics of one flight log — a path (read streaming, memory bounded whatever the log's
    size) or a ``companion.flightlog.FlightLog`` already in memory; see the module docstring.

    Keys: scenario, controller, path, complete, duration_s, rms_roll_err_deg,
    rms_pitch_err_deg, max_roll_err_deg, max_pitch_err_deg, pos_rms_err_m, max_pos_err_m,
    max_tilt_deg, touchdown_speed_mps, in_control (bool), failed (list of str),
    fault_events (list of (t_s, text)), events (int), compute_median_ms (0.1 us resolution),
    compute_p99_ms, period_median_ms, missed_deadlines (int), timing_samples (int),
    fault_times_s (list), fault_windows (list of dicts per fault), fault_rms_roll_err_deg,
    fault_rms_pitch_err_deg, fault_max_roll_err_deg, fault_max_pitch_err_deg (NaN without
    faults), control_effort, saturated_s, loss_of_control (list of str), stale_holds (int: the
    companion's stale-state holds, which a loaded machine causes even in lockstep).
    """
    if not hasattr(log, "messages"):
        return scan_flight(log)[0]
    import heapq
    acc = _FlightMetrics(log.path)
    def tagged(rank, topic):
        return ((t, rank, topic, m) for t, m in log.messages(topic))

    streams = [tagged(rank, topic) for rank, topic in enumerate(METRIC_TOPICS)  # state first
               if topic in log.topics()]
    for t, _, topic, m in heapq.merge(*streams, key=lambda x: (x[0], x[1])):
        acc.feed(topic, t, m)
    return acc.result(log.metadata, log.path, log.complete)
