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

from sitl_plant.airframe import load_airframe
from sitl_plant.scenario import load_scenario
from sitl_plant.vehicle import Vehicle

VARIANTS = {
    "paper": {"motor_model": "first_order", "aerodynamics": False},
    "torque_limited": {"aerodynamics": False},
    "aerodynamics": {"motor_model": "first_order"},
    "default": {},
}


def advance_us(af, scenario_name: str, steps: int = 400) -> float:
    """CPU us per advance(1 ms) of a vehicle flying at 50 m, throttle wobbling as bench_plant.py's."""
    v = Vehicle(af, load_scenario(scenario_name))
    v._x[2] = -50.0
    v._on_ground = False
    v.set_armed(True)
    s = af.hover_throttle(v.total_mass)
    v.set_throttle([s] * 4)
    v.advance(1.0)                       # motors at speed (torque-limited spin-up ~0.5 s)
    t0 = time.process_time()
    for i in range(steps):
        if i % 4 == 0:
            d = 0.002 * ((i // 4) % 7 - 3)
            v.set_throttle([s + d, s - d, s + d, s - d])
        v.advance(0.001)
    return (time.process_time() - t0) / steps * 1e6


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
