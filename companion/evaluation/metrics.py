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
- In control iff: max tilt < 60 deg; touchdown speed <= 1 m/s (any phase: a touchdown faster
  than 1 m/s is an impact even while landing); position error < 3 m in every setpoint sample of
  the ``takeoff`` and ``path`` phases. Each failed criterion is named with where it failed.
"""
from __future__ import annotations

import math
import re

import numpy as np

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


def flight_metrics(log) -> dict:
    """Metrics of one flight log (a ``companion.flightlog.FlightLog``); see the module docstring.

    Keys: scenario, controller, path, complete, duration_s, rms_roll_err_deg,
    rms_pitch_err_deg, max_roll_err_deg, max_pitch_err_deg, pos_rms_err_m, max_pos_err_m,
    max_tilt_deg, touchdown_speed_mps, in_control (bool), failed (list of str),
    fault_events (list of (t_s, text)), events (int), compute_median_ms, compute_p99_ms,
    period_median_ms, missed_deadlines (int), timing_samples (int).
    """
    run = log.metadata.get("run", {})
    m: dict = {
        "scenario": run.get("scenario", "?"), "controller": run.get("controller", "?"),
        "path": str(log.path), "complete": log.complete,
    }
    st = log.arrays("/vehicle/state", ["euler.roll", "euler.pitch", "quat.x", "quat.y",
                                       "pos_ned.x", "pos_ned.y", "pos_ned.z", "vel_ned.z"])
    sp = log.arrays("/setpoint", ["roll_d", "pitch_d", "pos_ned_d.x", "pos_ned_d.y",
                                  "pos_ned_d.z", "phase"])
    failed: list[str] = []
    n = len(st["t"])
    m["duration_s"] = float(st["t"][-1] - st["t"][0]) if n else 0.0

    nan = math.nan
    m.update(rms_roll_err_deg=nan, rms_pitch_err_deg=nan, max_roll_err_deg=nan,
             max_pitch_err_deg=nan, pos_rms_err_m=nan, max_pos_err_m=nan)
    if n and len(sp["t"]):
        keep = ~_phase_mask(sp["phase"], IGNORED_PHASES)
        k = nearest_indices(st["t"], sp["t"])
        e_roll = np.degrees(wrap_angle(sp["roll_d"] - st["euler.roll"][k]))[keep]
        e_pitch = np.degrees(wrap_angle(sp["pitch_d"] - st["euler.pitch"][k]))[keep]
        m.update(rms_roll_err_deg=rms(e_roll), rms_pitch_err_deg=rms(e_pitch),
                 max_roll_err_deg=max_abs(e_roll), max_pitch_err_deg=max_abs(e_pitch))
        e_pos = np.sqrt(sum((sp[f"pos_ned_d.{a}"] - st[f"pos_ned.{a}"][k]) ** 2 for a in "xyz"))
        path = _phase_mask(sp["phase"], PATH_PHASES)
        m["pos_rms_err_m"] = rms(e_pos[path])
        m["max_pos_err_m"] = max_abs(e_pos[path])
        check = _phase_mask(sp["phase"], POS_CHECK_PHASES) & np.isfinite(e_pos)
        if np.any(e_pos[check] >= MAX_POS_ERROR_M):
            j = np.flatnonzero(check & (e_pos >= MAX_POS_ERROR_M))[0]
            failed.append(f"position error {e_pos[j]:.2f} m >= {MAX_POS_ERROR_M:g} m at "
                          f"t={sp['t'][j]:.2f} s ({sp['phase'][j]})")

    if n:
        tilt = tilt_deg(st["quat.x"], st["quat.y"])
        m["max_tilt_deg"] = max_abs(tilt)
        if np.any(tilt >= MAX_TILT_DEG):
            j = int(np.flatnonzero(tilt >= MAX_TILT_DEG)[0])
            failed.append(f"tilt {tilt[j]:.1f} deg >= {MAX_TILT_DEG:g} deg at t={st['t'][j]:.2f} s")
        v, j = touchdown_speed(st["pos_ned.z"], st["vel_ned.z"])
        m["touchdown_speed_mps"] = v
        if v > MAX_TOUCHDOWN_SPEED_MPS:
            failed.append(f"ground impact at {v:.2f} m/s > {MAX_TOUCHDOWN_SPEED_MPS:g} m/s at "
                          f"t={st['t'][j]:.2f} s")
    else:
        m["max_tilt_deg"] = nan
        m["touchdown_speed_mps"] = nan
        failed.append("no vehicle state in the log")
    m["in_control"] = not failed
    m["failed"] = failed

    events = list(log.messages("/events"))
    m["events"] = len(events)
    m["fault_events"] = [(t, e.get("message", "")) for t, e in events
                         if is_fault_event(e.get("level"), e.get("message", ""))]

    tm = log.arrays("/timing", ["compute_s", "period_s", "missed"])
    m["timing_samples"] = len(tm["t"])
    m["compute_median_ms"] = percentile(tm["compute_s"], 50) * 1e3
    m["compute_p99_ms"] = percentile(tm["compute_s"], 99) * 1e3
    m["period_median_ms"] = percentile(tm["period_s"], 50) * 1e3
    missed = tm["missed"]   # cumulative count: the last (largest) value is the total
    m["missed_deadlines"] = int(np.nanmax(missed)) if np.any(np.isfinite(missed)) else 0
    return m
