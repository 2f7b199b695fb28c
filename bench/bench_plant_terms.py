"""Cost of each issue-19 plant term: us per Vehicle.advance(1 ms) in flight with the paper's
switches (motor_model: first_order, aerodynamics: false, the plant before these terms, bit for bit),
each term alone, and the shipped default. One process, the variants interleaved, CPU time
(time.process_time), best of many short rounds: on a shared machine the ratios hold where
bench_plant.py's wall-clock medians swing by 15 % or more.

Run: python bench/bench_plant_terms.py [--rounds 40]
Prints figures only (no assertions).
"""
from __future__ import annotations

import argparse
import time

from bench_plant import bench_advance

from sitl_plant.airframe import load_airframe

VARIANTS = {
    "paper": {"motor_model": "first_order", "aerodynamics": False},
    "torque_limited": {"aerodynamics": False},
    "aerodynamics": {"motor_model": "first_order"},
    "default": {},
}


def advance_us(af, scenario_name: str) -> float:
    """CPU us per advance(1 ms) over 0.4 s at 50 m, after 1 s of hover (motors at speed)."""
    return bench_advance(af, scenario_name, 0.4, clock=time.process_time, settle_s=1.0)[0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=40, help="interleaved rounds (best of)")
    a = ap.parse_args()
    afs = {k: load_airframe(overrides=v) for k, v in VARIANTS.items()}
    for name in ("hover", "scenario3"):
        best = {k: float("inf") for k in afs}
        for _ in range(a.rounds):
            for k, af in afs.items():
                best[k] = min(best[k], advance_us(af, name))
        base = best["paper"]
        print(f"{name:10s} " + "  ".join(f"{k} {v:5.1f} us ({100.0 * (v / base - 1.0):+.0f} %)"
                                        for k, v in best.items()))


if __name__ == "__main__":
    main()
