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

import numpy as np

from companion.flight_summary import (  # noqa: F401 (the definitions live there)
    CUT_SHORT, FAULT_MERGE_S, FAULT_MIN_LEVEL, FAULT_WINDOW_S, FAULT_WORDS, GROUND_BAND_M,
    IGNORED_PHASES, MAX_POS_ERROR_M, MAX_TILT_DEG, MAX_TOUCHDOWN_SPEED_MPS, PATH_PHASES,
    POS_CHECK_PHASES, SAT_EPS, STALE_EVENT_PREFIX, FlightSummary, is_fault_event, is_motor_fault,
    starts_new_fault)
from companion.flightlog import FlightLogError
from companion.flightlog.reader import scan_log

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


class _FlightMetrics(FlightSummary):
    """The metrics of the module docstring, from messages fed in log order (one pass, memory
    independent of the flight's length; the events are kept, they are few). The results row is
    the running FlightSummary's (flight_summary.py); the log adds timing, events and the
    per-fault windows (from every angle-error pair: an event may be read after its pairs)."""

    def __init__(self, path):
        super().__init__()
        self.path = path
        self.events = []
        self.compute, self.period = _Histogram(), _Histogram()
        self.missed_max = None
        self.timing_samples = 0
        from array import array
        self.err = (array("d"), array("d"), array("d"))   # t, roll, pitch error (deg) per pair
        self.trace = None               # {channel: list} when asked (flight_trace)

    # ------------------------------------------------------------------ per message
    def feed(self, topic: str, t: float, m: dict) -> None:
        if topic == _STATE:
            w = (_STATE, t, self.path)
            self.state(t, _num(_field(m, ("euler", "roll"), w)), _num(_field(m, ("euler", "pitch"), w)),
                       _num(_field(m, ("quat", "x"), w)), _num(_field(m, ("quat", "y"), w)),
                       *(_num(_field(m, ("pos_ned", a), w)) for a in "xyz"),
                       _num(_field(m, ("vel_ned", "z"), w)))
        elif topic == _SETPOINT:
            w = (_SETPOINT, t, self.path)
            self.setpoint(t, _num(_field(m, ("roll_d",), w)), _num(_field(m, ("pitch_d",), w)),
                          *(_num(_field(m, ("pos_ned_d", a), w)) for a in "xyz"),
                          _field(m, ("phase",), w))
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
            outputs = m.get("outputs") if isinstance(m, dict) else None
            self.motors(t, outputs if isinstance(outputs, list) else None)

    def _angle_pair(self, t, sp, st, er, ep) -> None:
        self.err[0].append(t)
        self.err[1].append(er)
        self.err[2].append(ep)
        if self.trace is not None:
            self._trace(t, sp, st, er, ep)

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
            if is_motor_fault(e.get("level") if isinstance(e, dict) else None, msg) \
                    and starts_new_fault(out[-1] if out else None, t):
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
        run = metadata.get("run", {})
        m: dict = {"scenario": run.get("scenario", "?"), "controller": run.get("controller", "?"),
                   "path": str(path), "complete": complete}
        # events come from several threads (link events are forwarded in batches): log-time order
        self.events.sort(key=lambda e: e[0])
        for t, e in self.events:
            self.verdict_event(t, e.get("message", "") if isinstance(e, dict) else "")
        m.update(self.verdict("no vehicle state in the log"))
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

    Keys: scenario, controller, path, complete, duration_s, t_last_s (the last state
    sample's time, None without one), rms_roll_err_deg,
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
