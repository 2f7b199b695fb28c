"""Text output of log evaluation: the CLI's results table and the review of one log."""
from __future__ import annotations

import math
from typing import Iterable, Mapping

from companion.flightlog.schemas import LOG_LEVELS

from .metrics import CUT_SHORT, scan_flight

_LEVEL_NAMES = {v: k for k, v in LOG_LEVELS.items()}

# (header, metrics key, width, format) of the results table, one row per flight.
_COLUMNS = (
    ("scenario", "scenario", 14, "s"),
    ("controller", "controller", 12, "s"),
    ("rms_roll_deg", "rms_roll_err_deg", 12, ".3f"),
    ("rms_pitch_deg", "rms_pitch_err_deg", 13, ".3f"),
    ("max_roll_deg", "max_roll_err_deg", 12, ".2f"),
    ("max_pitch_deg", "max_pitch_err_deg", 13, ".2f"),
    ("pos_rms_m", "pos_rms_err_m", 9, ".3f"),
    ("max_tilt_deg", "max_tilt_deg", 12, ".1f"),
)


def _cell(value, width: int, fmt: str) -> str:
    if fmt == "s":
        s = str(value)
        return (s if len(s) <= width else s[: width - 1] + "~").ljust(width)
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-".rjust(width)
    return format(value, fmt).rjust(width)


def _verdict(row: Mapping) -> str:
    if row.get("in_control"):
        return "yes"
    failed = row.get("failed") or []
    # a cut-short flight says why (NO (link lost)); otherwise the first word of each failed
    # criterion: position / tilt / ground / no
    reasons = ",".join(f[len(CUT_SHORT):] if f.startswith(CUT_SHORT) else f.split()[0]
                       for f in failed)
    return f"NO ({reasons})" if reasons else "NO"


def results_table(rows: Iterable[Mapping]) -> str:
    """Fixed-width table of flight_metrics() rows; angles in deg, position in m.
    Columns: scenario, controller, RMS roll/pitch error, max roll/pitch error, position RMS
    error (path phase), max tilt, in control."""
    rows = list(rows)
    # text columns widen to their longest value: a name is never cut
    cols = [(h, k, max([w] + [len(str(r.get(k))) for r in rows]) if f == "s" else w, f)
            for h, k, w, f in _COLUMNS]
    head = " ".join(_cell(h, w, "s") if f == "s" else h.rjust(w) for h, _, w, f in cols)
    lines = [head + "  in_control", "-" * (len(head) + 12)]
    for row in rows:
        cells = " ".join(_cell(row.get(k), w, f) for _, k, w, f in cols)
        lines.append(f"{cells}  {_verdict(row)}")
    return "\n".join(lines)


def review(path) -> str:
    """A text review of one flight log: file state, run metadata, metrics, verdict, events."""
    m, log, events = scan_flight(path)     # one streaming pass: memory bounded by the events
    run = log.metadata.get("run", {})
    out = [f"flight log {log.path}"]
    out.append("  complete" if log.complete else f"  INCOMPLETE: {log.problem}")
    for k in sorted(run):
        out.append(f"  {k}: {run[k]}")
    if "wall_time" in log.metadata:
        out.append(f"  wall start: {log.metadata['wall_time'].get('start_iso', '?')}")
    if log.attachments:
        out.append("  attachments: " + ", ".join(
            f"{n} ({len(b)} B)" for n, b in log.attachments.items()))
    out.append("")
    out.append(results_table([m]))
    out.append("")
    out.append(f"duration {m['duration_s']:.2f} s; max position error (path) "
               f"{_cell(m['max_pos_err_m'], 0, '.3f')} m; touchdown speed "
               f"{_cell(m['touchdown_speed_mps'], 0, '.2f')} m/s")
    if m.get("end_reason"):
        out.append(f"flight ended: {m['end_reason']}" + (" (cut short)" if m["cut_short"] else ""))
    if m["in_control"]:
        out.append("stayed in control")
    else:
        out.append("LOST CONTROL:")
        out.extend(f"  - {f}" for f in m["failed"])
    if m["timing_samples"]:
        out.append(f"loop timing: period median {m['period_median_ms']:.3f} ms, compute median "
                   f"{m['compute_median_ms']:.3f} ms, p99 {m['compute_p99_ms']:.3f} ms, "
                   f"missed deadlines {m['missed_deadlines']} ({m['timing_samples']} samples)")
    else:
        out.append("loop timing: no samples")
    out.append(f"fault events: {len(m['fault_events'])}")
    out.append("")
    out.append(f"events ({len(events)}):")
    for t, e in events:
        level = _LEVEL_NAMES.get(e.get("level"), str(e.get("level")))
        out.append(f"  {t:9.3f} s  {level:<7} {e.get('message', '')}")
    return "\n".join(out)
