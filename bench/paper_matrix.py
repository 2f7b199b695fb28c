"""Fly the paper's mission for every scenario x controller with `companion sitl` and print one
results table (the table in the issue notes and README comes from this script).

    python bench/paper_matrix.py [--scenarios scenario1 scenario2 scenario3]
                                 [--controllers px4 adrc nneso-adrc frbfnn-adrc]
                                 [--log-dir logs/matrix] [--rate-hz 1000] [--config FILE] [--jobs 1]

Each flight is a separate `companion sitl` process (which starts its own plant process), so the
figures are exactly what a user gets from the main job. A line is printed as each flight starts
and as each ends (exit code, wall time, log), then the table.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from companion.analysis import flight_metrics, results_table


def fly(scenario: str, controller: str, log_dir: Path, rate_hz: float | None,
        config: Path | None = None) -> tuple:
    out_dir = log_dir / f"{scenario}_{controller}"
    out_dir.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "companion", "sitl", "--scenario", scenario,
           "--controller", controller, "--log-dir", str(out_dir)]
    if rate_hz:
        cmd += ["--rate-hz", str(rate_hz)]
    if config:
        cmd += ["--config", str(config)]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.monotonic() - t0
    logs = sorted(out_dir.glob("*.mcap"))
    return scenario, controller, proc.returncode, wall, (logs[-1] if logs else None), proc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["scenario1", "scenario2", "scenario3"])
    ap.add_argument("--controllers", nargs="+",
                    default=["px4", "adrc", "nneso-adrc", "frbfnn-adrc"])
    ap.add_argument("--log-dir", type=Path, default=Path("logs/matrix"))
    ap.add_argument("--rate-hz", type=float, default=None, help="default: the config's loop rate")
    ap.add_argument("--config", type=Path, default=None, help="YAML overlay for every flight")
    ap.add_argument("--jobs", type=int, default=1, help="flights in parallel (each is 2 processes)")
    args = ap.parse_args(argv)

    combos = [(s, c) for s in args.scenarios for c in args.controllers]
    n, t0 = len(combos), time.monotonic()
    print(f"{n} flights, {max(1, args.jobs)} at a time (each ~1-1.5 min at 1 kHz)", flush=True)

    def one(i_sc):
        i, (scenario, controller) = i_sc
        print(f"flight {i + 1} of {n}: {scenario} {controller}, flying", flush=True)
        return i, fly(scenario, controller, args.log_dir, args.rate_hz, args.config)

    results = [None] * n
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        done = 0
        for fut in as_completed([pool.submit(one, x) for x in enumerate(combos)]):
            i, r = fut.result()
            results[i] = r
            done += 1
            scenario, controller, rc, wall, log, _ = r
            print(f"[{done}/{n} done, {time.monotonic() - t0:.0f} s] {scenario} {controller}: "
                  f"exit {rc}, {wall:.1f} s wall, {log}", flush=True)

    rows, failures = [], 0
    for scenario, controller, rc, wall, log, proc in results:
        if log is None:
            failures += 1
            print(proc.stdout[-2000:], proc.stderr[-2000:], sep="\n")
            continue
        m = flight_metrics(log)
        rows.append(dict(m, scenario=scenario, controller=controller))
        failures += rc != 0
    print()
    print(results_table(rows))
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
