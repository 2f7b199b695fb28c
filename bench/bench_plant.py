"""Bench of the bare plant physics: µs per advance(1 ms) step, simulated s per wall s, and the
plant's whole tick without the wire (measure + built-in autopilot + advance), the physics part
of the lockstep floor.

Run: python bench/bench_plant.py [--seconds 5]
Prints figures only (no assertions). Median of 3 runs. `advance_us()` and `plant_tick_us()`
return the numbers (bench/run.py).
"""
from __future__ import annotations

import argparse
import random
import statistics
import time

import numpy as np

from sitl_plant.airframe import load_airframe
from sitl_plant.dynamics import QuadrotorModel, initial_state
from sitl_plant.scenario import load_scenario, scenario_from_mapping
from sitl_plant.sensors import CHANNELS, NormalBlocks
from sitl_plant.vehicle import Vehicle


def flying_vehicle(af, scenario_name):
    v = Vehicle(af, load_scenario(scenario_name))
    v._x[2] = -50.0
    v._on_ground = False
    v.set_armed(True)
    return v


def bench_advance(af, scenario_name, sim_seconds, clock=time.perf_counter, settle_s=0.0):
    """(us per advance(1 ms), simulated s per clock s) with a wobbling hover throttle; settle_s of
    hover first (untimed) lets the motors reach their speed."""
    v = flying_vehicle(af, scenario_name)
    s = af.hover_throttle(v.total_mass)
    if settle_s > 0.0:
        v.set_throttle([s] * 4)
        v.advance(settle_s)
    n = int(sim_seconds / 0.001)
    t0 = clock()
    for i in range(n):
        if i % 4 == 0:
            d = 0.002 * ((i // 4) % 7 - 3)
            v.set_throttle([s + d, s - d, s + d, s - d])
        v.advance(0.001)
    wall = clock() - t0
    return wall / n * 1e6, sim_seconds / wall


def plant_tick_us(scenario_name: str = "scenario3", sim_seconds: float = 2.0, runs: int = 3) -> float:
    """Median us per 1 ms plant tick in flight, in-process, no wire: Vehicle.measure, the built-in
    autopilot's step on a direct actuator setpoint (the companion's torque mode) and advance."""
    from sitl_plant.autopilot import modes
    from sitl_plant.autopilot.flight_controller import FlightController
    from sitl_plant.autopilot.setpoints import validate_actuator_controls
    af = load_airframe()
    out = []
    for _ in range(runs):
        v = flying_vehicle(af, scenario_name)
        fc = FlightController(af)
        s = af.hover_throttle(v.total_mass)
        fc.on_actuator_setpoint(0.0, validate_actuator_controls((0.0, 0.0, 0.0, s), 0)[0])
        fc.request_mode(modes.OFFBOARD)
        fc.request_arm(True, True, False)
        assert fc.armed and fc.mode == modes.OFFBOARD
        n = int(sim_seconds / 0.001)
        t0 = time.perf_counter()
        for i in range(n):
            t = v.t
            meas = v.measure()
            sp, _ = validate_actuator_controls((0.0, 0.0, 0.0, s, 0, 0, 0, 0), int(t * 1000))
            fc.on_actuator_setpoint(t, sp)
            thr = fc.step(t, 0.001, meas.quat, meas.rates_frd, meas.pos_ned, meas.vel_ned, v.landed,
                          v.total_mass)
            v.set_armed(True)
            v.set_throttle(thr)
            v.advance(0.001)
        out.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(out)


def advance_us(scenario_name: str = "scenario3", sim_seconds: float = 2.0, runs: int = 3) -> float:
    """Median us per advance(1 ms) (RK4 physics only)."""
    af = load_airframe()
    return statistics.median(bench_advance(af, scenario_name, sim_seconds)[0] for _ in range(runs))


def bench_rk4(af, n=20000):
    m = QuadrotorModel(af, (0, 0, 0.15), (0.25, 0.25), 0.05, 8.0)
    x = initial_state((0, 0, -10))
    w = [270.0, 270.0, 270.0, 270.0]
    t0 = time.perf_counter()
    for _ in range(n):
        x = m.rk4_step(x, 0.001, w)
    return (time.perf_counter() - t0) / n * 1e6


def bench_noise(n=30000):
    r = random.Random(0)
    t0 = time.perf_counter()
    for _ in range(n):
        (r.gauss(0, 1), r.gauss(0, 1), r.gauss(0, 1))
    t_rand = (time.perf_counter() - t0) / n * 1e6
    g = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(n):
        g.normal(0, 1, 3)
    t_np = (time.perf_counter() - t0) / n * 1e6
    blocks = NormalBlocks(0)
    t0 = time.perf_counter()
    for _ in range(n):
        (blocks.draw(), blocks.draw(), blocks.draw())
    t_blk = (time.perf_counter() - t0) / n * 1e6
    return t_rand, t_np, t_blk


def bench_measure(af, n=20000):
    sc = scenario_from_mapping({"sensors": {"seed": 1, "noise": {c: 0.01 for c in CHANNELS}}})
    v = Vehicle(af, sc)
    v._on_ground = False
    t0 = time.perf_counter()
    for _ in range(n):
        v.measure()
    return (time.perf_counter() - t0) / n * 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per run")
    a = ap.parse_args()
    af = load_airframe()
    for name in ("hover", "scenario3"):
        runs = [bench_advance(af, name, a.seconds) for _ in range(3)]
        us = statistics.median(r[0] for r in runs)
        rt = statistics.median(r[1] for r in runs)
        print(f"{name:10s} advance(1 ms): {us:6.1f} us/step   {rt:6.1f} simulated s per wall s")
    print(f"bare rk4_step with slosh (8 kg): {statistics.median(bench_rk4(af) for _ in range(3)):6.1f} us")
    tr, tn, tb = bench_noise()
    print(f"3 gaussian draws: random.Random.gauss {tr:.2f} us, numpy Generator.normal(size=3) {tn:.2f} us,"
          f" numpy blocks of 4096 {tb:.2f} us")
    print(f"vehicle.measure() with noise on every channel: {bench_measure(af):.1f} us")
    print(f"plant tick (measure + autopilot + advance), scenario3: {plant_tick_us(sim_seconds=a.seconds):6.1f} us")


if __name__ == "__main__":
    main()
