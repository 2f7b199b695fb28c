"""Touchdown speed per scenario x controller from `companion evaluate` campaign directories, as the
Markdown table of docs/landing.md (before -> after when two directories are given).

    companion evaluate --scenarios scenario1 scenario2 scenario3 --controllers frbfnn-adrc adrc px4 \\
        --seeds 1 --rate-hz 250 --workers 2 --out OUT [--duration 45]
    python bench/touchdown_table.py [BEFORE_OUT] AFTER_OUT

Each cell: the largest touchdown speed (m/s) over the seeds / the largest down speed below 1 m on
the final descent (from the flight log: the last time the vehicle was above 1 m to its entry into
the 0.1 m ground band), and the in-control count."""
from __future__ import annotations

import json
import sys
from pathlib import Path


def final_descent_peak_mps(log_path):
    """Largest down speed (m/s) from the last state above 1 m to the entry into the ground band;
    None when the log is not there (a campaign shipped without its logs)."""
    from companion.analysis.metrics import GROUND_BAND_M
    from companion.flightlog.reader import open_log
    from companion.flightlog.writer import FlightLogError
    try:
        st = [(m["pos_ned"]["z"], m["vel_ned"]["z"]) for _, m in open_log(log_path).messages("/vehicle/state")]
    except FlightLogError:
        return None
    above = [i for i, (z, _) in enumerate(st) if z < -1.0]
    peak = 0.0
    for z, vz in st[above[-1] if above else 0:]:
        if z >= -GROUND_BAND_M:
            break
        peak = max(peak, vz)
    return peak


def touchdowns(out_dir) -> dict:
    """{(scenario, controller): (max touchdown m/s, max final-descent m/s, in control, flights)}."""
    flights = json.loads((Path(out_dir) / "results.json").read_text())["flights"]
    rows: dict = {}
    for f in flights:
        if f.get("error"):
            continue
        v = f["metrics"].get("touchdown_speed_mps")
        d = final_descent_peak_mps(f["log_path"])
        k = (f["scenario"], f["controller"])
        best, dbest, ok, n = rows.get(k, (None, None, 0, 0))
        rows[k] = (v if best is None or (v is not None and v > best) else best,
                   d if dbest is None or (d is not None and d > dbest) else dbest,
                   ok + bool(f.get("in_control")), n + 1)
    return rows


def _cell(r) -> str:
    if r is None or r[0] is None:
        return "–"
    below = "–" if r[1] is None else f"{r[1]:.2f}"
    return f"{r[0]:.2f} / {below} ({r[2]}/{r[3]})"


def main(argv) -> int:
    if not 1 <= len(argv) <= 2 or any(a.startswith("-") for a in argv):
        print(__doc__, file=sys.stderr)
        return 2
    for d in argv:
        if not (Path(d) / "results.json").is_file():
            print(f"touchdown_table: {d}: no results.json (a `companion evaluate --out` directory)",
                  file=sys.stderr)
            return 2
    tables = [touchdowns(d) for d in argv]
    keys = list(dict.fromkeys(k for t in tables for k in t))
    head = "| scenario | controller | " + (
        "before: touchdown / below 1 m, m/s (in control) | after |" if len(tables) == 2
        else "touchdown / below 1 m, m/s (in control) |")
    print(head)
    print("|---|---|" + "---|" * len(tables))
    for k in keys:
        print(f"| {k[0]} | {k[1]} | " + " | ".join(_cell(t.get(k)) for t in tables) + " |")
    print()
    for name, t in zip(("before", "after") if len(tables) == 2 else ("all",), tables):
        vs = [r[0] for r in t.values() if r[0] is not None]
        print(f"max touchdown, {name}, over {sum(r[3] for r in t.values())} flights: {max(vs):.2f} m/s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
