"""Flight-log speed figures: caller-side cost per call (us) and the writer's sustained rate.

    python bench/bench_flightlog.py [--calls N]

1. Caller cost: N calls of each logging method with the queue large enough that nothing drops;
   the time is what the control loop pays (the writer thread runs concurrently, as in flight).
2. Sustained: a 250 Hz-like tick (state + setpoint + axes + command + motors + timing = 8 MCAP
   messages) pushed as fast as possible; messages written per wall second until close().
3. Read-back: open_log() + flight_metrics() time for the file from (2).
4. Jitter: wake-up lateness of a 250 Hz paced loop logging one tick per period, with and
   without the writer thread (it shares the GIL with the loop).
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from companion.evaluation import flight_metrics
from companion.flightlog import FlightLogWriter, open_log

AXES = {a: {"z1": 0.1, "z2": 0.2, "z3": 0.3, "nn": 0.4, "u": 0.5, "u_sat": 0.45, "x_d": 0.05}
        for a in ("roll", "pitch", "yaw")}
Q, W, P, V, E = (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3), (1.0, 2.0, -3.0), (0.4, 0.5, 0.6), (0.01, 0.02, 0.5)


def tick(w: FlightLogWriter, t: float) -> None:
    w.vehicle_state(t, Q, W, P, V, E)
    w.setpoint(t, 0.03, -0.04, 0.5, 98.1, P, (0.0, 0.0, 0.0), "path")
    w.control_axes(t, AXES)
    w.command(t, (0.5, -0.5, 0.1), 98.1, (0.01, -0.01, 0.02, 0.2), "actuator")
    w.motors(t, (0.2, 0.21, 0.22, 0.23))
    w.timing(t, 0.004, 0.0007, 0)


def caller_cost(tmp: Path, n: int) -> None:
    calls = {
        "vehicle_state": lambda w, t: w.vehicle_state(t, Q, W, P, V, E),
        "setpoint": lambda w, t: w.setpoint(t, 0.03, -0.04, 0.5, 98.1, P, None, "path"),
        "control_axes": lambda w, t: w.control_axes(t, AXES),
        "command": lambda w, t: w.command(t, (0.5, -0.5, 0.1), 98.1, (0, 0, 0, 0.2), "act"),
        "motors": lambda w, t: w.motors(t, (0.2, 0.21, 0.22, 0.23)),
        "timing": lambda w, t: w.timing(t, 0.004, 0.0007, 0),
        "event": lambda w, t: w.event(t, "INFO", "x"),
    }
    # lambda overhead measured separately and subtracted
    def empty(w, t):
        return None
    print(f"caller-side cost per call (median of 5 x {n} calls, lambda overhead subtracted):")
    base = []
    for _ in range(5):
        t0 = time.perf_counter()
        for i in range(n):
            empty(None, i * 1e-3)
        base.append((time.perf_counter() - t0) / n)
    b = statistics.median(base)
    for name, fn in calls.items():
        w = FlightLogWriter(tmp / f"cost_{name}.mcap", {}, queue_size=10 * n)
        runs = []
        for r in range(5):
            t0 = time.perf_counter()
            for i in range(n):
                fn(w, r * n * 1e-3 + i * 1e-3)
            runs.append((time.perf_counter() - t0) / n)
        w.close()
        print(f"  {name:14s} {(statistics.median(runs) - b) * 1e6:6.2f} us   (dropped {w.dropped})")


def sustained(tmp: Path, ticks: int) -> Path:
    path = tmp / "sustained.mcap"
    w = FlightLogWriter(path, {"run": {"scenario": "bench", "controller": "bench"}},
                        queue_size=ticks * 6 + 10)
    t0 = time.perf_counter()
    for i in range(ticks):
        tick(w, i * 0.004)
    t_enqueue = time.perf_counter() - t0
    w.close()
    t_total = time.perf_counter() - t0
    n = w.messages_written
    print(f"sustained: {ticks} ticks -> {n} MCAP messages, {path.stat().st_size / 1e6:.2f} MB")
    print(f"  enqueue {t_enqueue:.3f} s ({t_enqueue / ticks * 1e6:.1f} us per 6-call tick), "
          f"written by close() after {t_total:.3f} s")
    print(f"  writer sustained rate: {n / t_total:,.0f} messages/s "
          f"= {ticks / t_total:,.0f} ticks/s (a 250 Hz loop needs 250 ticks/s)")
    return path


def read_back(path: Path) -> None:
    t0 = time.perf_counter()
    log = open_log(path)
    t1 = time.perf_counter()
    m = flight_metrics(log)
    t2 = time.perf_counter()
    print(f"read-back: open_log {t1 - t0:.3f} s, flight_metrics {t2 - t1:.3f} s "
          f"({m['duration_s']:.1f} s of vehicle time)")


def loop_jitter(tmp: Path, seconds: float = 5.0, rate_hz: float = 250.0) -> None:
    """Wake-up lateness of a paced loop that logs one tick per period, with and without a
    writer (the writer thread shares the GIL with the loop)."""
    period = 1.0 / rate_hz
    for with_log in (False, True):
        w = FlightLogWriter(tmp / "jitter.mcap", {}) if with_log else None
        late = []
        t_next = time.perf_counter() + period
        for i in range(int(seconds * rate_hz)):
            while time.perf_counter() < t_next - 0.0005:
                time.sleep(0.0002)
            while time.perf_counter() < t_next:
                pass
            late.append(time.perf_counter() - t_next)
            if w is not None:
                tick(w, i * period)
            t_next += period
        if w is not None:
            w.close()
        late.sort()
        print(f"  {'with' if with_log else 'without'} writer: wake-up lateness median "
              f"{late[len(late) // 2] * 1e6:.0f} us, p99 {late[int(0.99 * len(late))] * 1e6:.0f} us, "
              f"max {late[-1] * 1e6:.0f} us")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--ticks", type=int, default=22500, help="default: 90 s at 250 Hz")
    ap.add_argument("--jitter-s", type=float, default=5.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        caller_cost(tmp, args.calls)
        read_back(sustained(tmp, args.ticks))
        print(f"250 Hz paced loop, {args.jitter_s:g} s:")
        loop_jitter(tmp, args.jitter_s)


if __name__ == "__main__":
    main()
