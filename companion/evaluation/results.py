"""The campaign's results table: mean +- std over seeds per scenario x controller, as Markdown
and JSON. Pure: records in (companion.evaluation.campaign), text and dicts out.

Only flights that were flown count (a record with `error` is listed under failures); a flight
that lost control counts, and the `in control` column says how many of the seeds stayed in
control. std is the sample standard deviation (ddof 1), 0 for a single seed. A flight whose log
stopped early (disk full, log.max_mb) counts with the loop's own record (its metrics'
``results_from: loop``): the `in control` cell says how many, `logs_stopped_text` lists them.
"""
from __future__ import annotations

import math

from companion.flight_summary import log_stopped_text

# (metric key, column heading, format) in table order
COLUMNS = (
    ("rms_roll_err_deg", "RMS roll err °", "{:.3f}"),
    ("rms_pitch_err_deg", "RMS pitch err °", "{:.3f}"),
    ("max_roll_err_deg", "max roll err °", "{:.2f}"),
    ("max_pitch_err_deg", "max pitch err °", "{:.2f}"),
    ("fault_max_roll_err_deg", "max roll err 10 s after faults °", "{:.2f}"),
    ("fault_rms_roll_err_deg", "RMS roll err 10 s after faults °", "{:.3f}"),
    ("pos_rms_err_m", "pos RMS m", "{:.3f}"),
    ("max_pos_err_m", "pos max m", "{:.3f}"),
    ("max_tilt_deg", "max tilt °", "{:.1f}"),
    ("touchdown_speed_mps", "touchdown m/s", "{:.2f}"),
    ("control_effort", "effort (diff. throttle RMS)", "{:.4f}"),
    ("saturated_s", "saturated s", "{:.2f}"),
    ("stale_holds", "stale-state holds", "{:.0f}"),
)


def mean_std(values) -> tuple:
    """(mean, sample std, n) over the finite values; (nan, nan, 0) if none."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    n = len(v)
    if not n:
        return math.nan, math.nan, 0
    mean = sum(v) / n
    std = math.sqrt(sum((x - mean) ** 2 for x in v) / (n - 1)) if n > 1 else 0.0
    return mean, std, n


def aggregate(records: list, group: str = "campaign") -> list:
    """One row per (scenario, controller) in first-seen order: n flown, n in control, seeds and
    {metric: {mean, std, n}}."""
    rows: dict = {}
    for r in records:
        if r.get("group", "campaign") != group or r.get("error"):
            continue
        row = rows.setdefault((r["scenario"], r["controller"]),
                              {"scenario": r["scenario"], "controller": r["controller"],
                               "flights": 0, "in_control": 0, "loop_record": 0, "seeds": [],
                               "_m": []})
        row["flights"] += 1
        row["loop_record"] += (r.get("metrics") or {}).get("results_from") == "loop"
        row["in_control"] += bool(r.get("in_control"))
        row["seeds"].append(r["seed"])
        row["_m"].append(r.get("metrics", {}))
    out = []
    for row in rows.values():
        ms = row.pop("_m")
        row["metrics"] = {}
        for key, _, _ in COLUMNS:
            mean, std, n = mean_std(m.get(key) for m in ms)
            row["metrics"][key] = {"mean": None if n == 0 else mean, "std": None if n == 0 else std,
                                   "n": n}
        row["seeds"].sort()
        out.append(row)
    return out


def _cell(stat: dict, fmt: str) -> str:
    if stat["mean"] is None:
        return "–"
    if stat.get("n", 2) < 2:       # one seed: no spread to show (not "± 0.000")
        return fmt.format(stat["mean"])
    return f"{fmt.format(stat['mean'])} ± {fmt.format(stat['std'])}"


def markdown_table(rows: list, columns=COLUMNS) -> str:
    """The rows as a GitHub Markdown table (mean ± std over seeds)."""
    head = ["scenario", "controller", "in control"] + [c[1] for c in columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        k = r.get("loop_record", 0)
        cells = [r["scenario"], r["controller"], f"{r['in_control']}/{r['flights']}"
                 + (f" ({k} from the loop's own record: log stopped)" if k else "")]
        cells += [_cell(r["metrics"][k], fmt) for k, _, fmt in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def max_touchdown(records: list):
    """(largest touchdown speed m/s, its record) over the flights flown, or (None, None)."""
    best = (None, None)
    for r in records:
        v = r.get("metrics", {}).get("touchdown_speed_mps") if not r.get("error") else None
        if v is not None and math.isfinite(float(v)) and (best[0] is None or v > best[0]):
            best = (float(v), r)
    return best


def max_touchdown_text(records: list) -> str:
    """'max touchdown over N flights: V m/s (scenario controller seed S)', '' if none flown."""
    v, r = max_touchdown(records)
    if v is None:
        return ""
    n = sum(1 for x in records if not x.get("error"))
    return (f"max touchdown over {n} flights: {v:.2f} m/s ({r['scenario']} {r['controller']} "
            f"seed {r['seed']})")


def failures_text(records: list) -> str:
    """One line per flight that could not be flown ('' if none)."""
    return "\n".join(f"- {r['scenario']} {r['controller']} seed {r['seed']}: {r['error']}"
                     for r in records if r.get("error"))


def logs_stopped_text(records: list) -> str:
    """One line per flown flight whose log stopped early, and where ('' if none)."""
    return "\n".join(f"- {r['scenario']} {r['controller']} seed {r['seed']}: "
                     f"{log_stopped_text(r.get('metrics') or {})}"
                     for r in records if not r.get("error")
                     and (r.get("metrics") or {}).get("results_from") == "loop")


def per_flight(records: list) -> list:
    """Scalar metrics of every flight (for results.json), without the traces."""
    out = []
    for r in records:
        m = r.get("metrics", {})
        out.append({"hash": r["hash"], "group": r.get("group", "campaign"), "scenario": r["scenario"],
                    "controller": r["controller"], "seed": r["seed"], "case": r.get("case", []),
                    "error": r.get("error"), "in_control": r.get("in_control"),
                    "end_reason": r.get("end_reason"), "log_path": r.get("log_path"),
                    "log_stopped": log_stopped_text(r.get("metrics") or {}) or None,
                    "wall_s": r.get("wall_s"),
                    "metrics": {k: v for k, v in m.items() if not isinstance(v, (list, dict))},
                    "loss_of_control": m.get("loss_of_control", []),
                    "fault_windows": m.get("fault_windows", [])})
    return out
