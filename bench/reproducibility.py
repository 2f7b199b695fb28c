"""Fly the same lockstep flight N times (same config, scenario, seed, plant options) and print how
far the runs differ: the vehicle times of the hand-overs, the /tick stream (less the wall-clock
timing field) and the metrics. In lockstep all of it should be identical (docs/results.md).

    python bench/reproducibility.py --runs 3                    # hover-step, 250 Hz, fault at 2.5 s
    python bench/reproducibility.py --runs 3 --controller adrc --rate-hz 1000

Each flight is companion.flight.fly_sitl: its own plant process on real UDP, a real MCAP log.
"""
from __future__ import annotations

import argparse
import io
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

SCENARIO = """name: hoverfault
description: hover-step with a gain fault on motor 1 at 2.5 s plant time (bench/reproducibility.py)
duration_s: 20
initial: {pos_ned: [0, 0, 0], yaw_deg: 0}
faults:
  - {t: 2.5, motors: [1], kind: gain, magnitude: 0.8}
"""
MARKS = ("OFFBOARD accepted", "arm accepted", "mission starts", "lift-off", "AUTO.LAND accepted",
         "flight end")


def main(argv=None) -> int:
    from companion.config import load_config
    from companion.evaluation.campaign import plant_args_for
    from companion.flight import fly_sitl
    from companion.flightlog import open_log
    from companion.flightlog.digest import tick_digest
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--controller", default="frbfnn-adrc")
    ap.add_argument("--rate-hz", type=float, default=250.0)
    ap.add_argument("--duration", type=float, default=3.0, help="flight.duration_s (mission s)")
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        scen = Path(tmp) / "hoverfault.yaml"
        scen.write_text(SCENARIO)
        rows = []
        for i in range(a.runs):
            cfg = load_config(None, {"flight.mission": "hover-step", "loop.rate_hz": a.rate_hz,
                                     "flight.duration_s": a.duration, "controller.name": a.controller,
                                     "log.dir": str(Path(tmp) / f"run{i}")})
            r = fly_sitl(cfg, str(scen), plant_args=list(plant_args_for(cfg, a.seed)),
                         out=io.StringIO(), err=io.StringIO())
            log = open_log(r.log_path)
            marks = {}
            for t, m in log.messages("/events"):
                for k in MARKS:
                    if k in m.get("message", "") and k not in marks:
                        marks[k] = t
            n, digest = tick_digest(log)
            rows.append((n, digest, marks, r.metrics.get("rms_roll_err_deg"), r.end_reason))
            print(f"run {i}: {r.end_reason}; {n} ticks, /tick digest {digest}; rms roll error "
                  f"{r.metrics.get('rms_roll_err_deg'):.4f} deg; " +
                  ", ".join(f"{k} {v:.3f} s" for k, v in marks.items()), flush=True)
    for k in MARKS:
        ts = [m[k] for _, _, m, _, _ in rows if k in m]
        if ts:
            print(f"{k:20s} vehicle time {min(ts):.3f} .. {max(ts):.3f} s")
    rms = [r[3] for r in rows]
    print(f"rms roll error {min(rms):.4f} .. {max(rms):.4f} deg; ticks "
          f"{min(r[0] for r in rows)} .. {max(r[0] for r in rows)}; "
          f"{len({r[1] for r in rows})} distinct /tick stream(s) in {a.runs} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
