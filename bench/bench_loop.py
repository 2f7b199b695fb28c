"""Companion loop step cost per controller (µs, median / p99), the lockstep SITL speed, the
flight log's share of the loop's CPU, and realtime pacing against its empty-loop floor.

Part 1 (always): FlightLoop.step() on synthetic hover samples with a REAL CompanionLink sending
each setpoint over UDP (127.0.0.1, to a sink socket) and a real FlightLogWriter (temp dir):
compute = snapshot -> mission -> position -> attitude -> encode+send (the log calls follow it).
Part 2 (--sitl): a real `companion sitl --mission hover-step --scenario hover` flight per
controller (plant as a separate process, lockstep), printing its own timing line.

Part 3 (--log-share): process CPU time (every thread: loop, link reader, log writer) of N
loopback ticks (companion/benchmark.py: real MAVLink datagrams in, setpoint out) with the flight
log and without it; share = (with - without) / with.
Part 4 (--realtime S): `companion fly` (realtime pacing) against `sitl-plant run --realtime` for
S s of mission: period error |period - 1/rate| p99 and missed deadlines (periods with no step,
sum of round(period x rate) - 1) from its log's /timing, beside the empty-loop floor (the same
MonotonicPacer, no work, the same two figures) measured just before.

    python bench/bench_loop.py [--steps 5000] [--rate-hz 1000] [--sitl] [--log-share] [--realtime 60]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import math
import socket
import statistics
import tempfile
import time

from companion.cli import main as companion_main
from companion.config import build_control_params, parse_config
from companion.control import Mission, PositionController, make_attitude_controller
from companion.flightlog import FlightLogWriter, log_path, run_metadata
from companion.control.output import euler_to_quat as quat_from_euler
from companion.link import CompanionLink
from companion.vehicle_state import StateSample
from companion.loop import FlightLoop

CONTROLLERS = ("adrc", "nneso-adrc", "frbfnn-adrc", "px4")


def hover_sample(k: int, dt_ms: int) -> StateSample:
    t_ms = 1000 + k * dt_ms
    roll = 0.01 * math.sin(0.01 * k)
    return StateSample(seq=k + 1, t_ms=t_ms, t_s=t_ms * 1e-3, euler=(roll, -roll, 0.0),
                       rates_frd=(0.01, -0.01, 0.0), quat_wxyz=quat_from_euler(roll, -roll, 0.0),
                       pos_ned=(0.0, 0.0, -2.0), vel_ned=(0.0, 0.0, 0.0), pos_t_s=t_ms * 1e-3,
                       motors=(0.6,) * 4, motors_t_s=t_ms * 1e-3, armed=True, main_mode=6, sub_mode=0, system_status=4,
                       landed_state=2, rx_ns=time.monotonic_ns())


def bench_step(controller: str, steps: int, rate_hz: float) -> tuple[float, float]:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    port = sink.getsockname()[1]
    cfg = parse_config({}, {"controller.name": controller, "loop.rate_hz": rate_hz})
    params = build_control_params(cfg)
    link = CompanionLink(f"udpout:127.0.0.1:{port}", heartbeat_hz=1.0)
    with tempfile.TemporaryDirectory() as d:
        writer = FlightLogWriter(log_path(d, "bench", controller), run_metadata("bench", controller))
        loop = FlightLoop(link, make_attitude_controller(controller, params, 1.0 / rate_hz),
                          PositionController(params), Mission(params), writer, cfg, params.vehicle)
        loop.start_mission()
        dt_ms = max(1, int(round(1000 / rate_hz)))
        for k in range(steps):
            loop.step(hover_sample(k, dt_ms))
            if k % 256 == 0:
                with contextlib.suppress(BlockingIOError):
                    while sink.recv(4096):
                        pass
        writer.close()
    link.close()
    sink.close()
    cs = sorted(loop.compute_s[100:])  # skip warm-up
    return statistics.median(cs) * 1e6, cs[int(0.99 * (len(cs) - 1))] * 1e6


def bench_sitl(controller: str, rate_hz: float, duration: float | None) -> str:
    out = io.StringIO()
    with tempfile.TemporaryDirectory() as d:
        args = ["sitl", "--mission", "hover-step", "--scenario", "hover", "--controller", controller,
                "--log-dir", d, "--rate-hz", str(rate_hz)]
        if duration:
            args += ["--duration", str(duration)]
        t0 = time.monotonic()
        with contextlib.redirect_stdout(out):
            code = companion_main(args)
        wall = time.monotonic() - t0
    end = [ln for ln in out.getvalue().splitlines() if ln.startswith("end:")]
    return f"exit {code}, {wall:.1f} s wall incl. start-up; " + (end[0] if end else "(no end line)")


def log_cpu_share(controller: str = "frbfnn-adrc", steps: int = 5000, rate_hz: float = 1000.0) -> dict:
    """Process CPU seconds per loopback tick with and without the flight log, and the log's share."""
    from companion.benchmark import loop_step_times
    cfg = parse_config({}, {"controller.name": controller, "loop.rate_hz": rate_hz})
    cpu = {}
    for log in (False, True, False, True):        # interleaved: a load change hits both alike
        t0 = time.process_time()
        loop_step_times(cfg, steps, log=log, paced=False)
        cpu.setdefault(log, []).append((time.process_time() - t0) / steps)
    with_log, without = min(cpu[True]), min(cpu[False])
    return {"cpu_us_per_tick_with_log": with_log * 1e6, "cpu_us_per_tick_without_log": without * 1e6,
            "log_share": (with_log - without) / with_log, "steps": steps}


def _period_errors_us(periods_s, rate_hz: float) -> list[float]:
    nominal = 1.0 / rate_hz
    return sorted(abs(p - nominal) * 1e6 for p in periods_s)


def _skipped(periods_s, rate_hz: float) -> int:
    """Deadlines with no step: sum over periods of round(period / nominal) - 1 (the same rule for
    the empty loop and the flight)."""
    return sum(max(0, round(p * rate_hz) - 1) for p in periods_s)


def _p99(sorted_values):
    return sorted_values[int(0.99 * (len(sorted_values) - 1))] if sorted_values else math.nan


def pacer_floor(rate_hz: float = 1000.0, seconds: float = 10.0, spin_s: float | None = None) -> dict:
    """The empty loop: MonotonicPacer at rate_hz with no work for `seconds`; period error p99 (us)
    and the deadlines it missed (spin_s: companion/default.yaml's loop.spin_s unless given)."""
    from companion.loop import MonotonicPacer
    if spin_s is None:
        spin_s = parse_config({}, {}).loop.spin_s
    pacer = MonotonicPacer(rate_hz, spin_s)
    n = int(seconds * rate_hz)
    woke = []
    clock = time.perf_counter_ns
    for _ in range(n):
        pacer.wait_deadline()
        woke.append(clock())
    periods = [(b - a) * 1e-9 for a, b in zip(woke, woke[1:])]
    err = _period_errors_us(periods, rate_hz)
    return {"period_error_p99_us": _p99(err), "period_error_median_us": statistics.median(err),
            "missed": _skipped(periods, rate_hz), "pacer_missed": pacer.missed, "steps": n, "deadlines": n}


def realtime_flight(seconds: float = 60.0, rate_hz: float = 1000.0, controller: str = "frbfnn-adrc",
                    log_dir: str | None = None, config: str | None = None) -> dict:
    """`companion fly` (realtime) against `sitl-plant run --realtime`, `seconds` of the paper
    mission on scenario 3 (then it lands). Period error from the log's /timing periods, missed
    deadlines from the companion's end line."""
    import re
    import subprocess
    import sys
    from companion.flightlog import open_log
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rate = str(int(rate_hz)) if float(rate_hz).is_integer() else str(rate_hz)
    with tempfile.TemporaryDirectory() as tmp:
        d = log_dir or tmp
        plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "scenario3",
                                  "--realtime", "--rate-hz", rate, "--connect", f"udpout:127.0.0.1:{port}"],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            p = subprocess.run([sys.executable, "-m", "companion", "fly", "--connect", f"udpin:127.0.0.1:{port}",
                                "--controller", controller, "--rate-hz", rate, "--duration", str(seconds), "--autonomous", "always",
                                "--log-dir", d] + (["--config", config] if config else []),
                               capture_output=True, text=True, timeout=seconds * 3 + 120)
        finally:
            plant.terminate()
            plant.communicate(timeout=20)
        out = p.stdout + p.stderr
        m = re.search(r"^flight log: (.+\.mcap)$", p.stdout, re.M)
        missed = re.search(r"missed deadlines (\d+)", p.stdout)
        res = {"exit": p.returncode, "missed_cli": int(missed.group(1)) if missed else None,
               "output": out.strip().splitlines()[-6:]}
        if m:
            t = open_log(m.group(1)).arrays("/timing", ["period_s"])
            periods = [v for v in t["period_s"][1:] if v > 0]
            err = _period_errors_us(periods, rate_hz)
            res.update(period_error_p99_us=_p99(err), period_error_median_us=statistics.median(err),
                       steps=len(periods) + 1, missed=_skipped(periods, rate_hz),
                       deadlines=int(round((t["t"][-1] - t["t"][0]) * rate_hz)) + 1)
    return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--sitl", action="store_true", help="also fly a lockstep SITL hover-step per controller")
    ap.add_argument("--duration", type=float, default=None, help="SITL flight length (default: whole mission)")
    ap.add_argument("--log-share", action="store_true", help="the flight log's share of the loop's CPU")
    ap.add_argument("--realtime", type=float, metavar="S", help="a realtime flight of S s vs the pacer floor")
    a = ap.parse_args()
    print(f"FlightLoop.step() with real UDP send + MCAP writer, {a.steps} steps at {a.rate_hz:g} Hz")
    print(f"{'controller':<12} {'median_us':>10} {'p99_us':>10}")
    for c in CONTROLLERS:
        med, p99 = bench_step(c, a.steps, a.rate_hz)
        print(f"{c:<12} {med:>10.1f} {p99:>10.1f}")
    if a.log_share:
        r = log_cpu_share(steps=a.steps, rate_hz=a.rate_hz)
        print(f"\nloopback ticks, process CPU: {r['cpu_us_per_tick_with_log']:.0f} us/tick with the log, "
              f"{r['cpu_us_per_tick_without_log']:.0f} without: the log's share {100 * r['log_share']:.0f} %")
    if a.realtime:
        fl = pacer_floor(a.rate_hz, min(a.realtime, 10.0))
        rt = realtime_flight(a.realtime, a.rate_hz)
        print(f"\nempty-loop floor: period error p99 {fl['period_error_p99_us']:.0f} us, missed {fl['missed']} "
              f"of {fl['steps']}")
        print(f"realtime flight ({a.realtime:g} s, exit {rt['exit']}): period error p99 "
              f"{rt.get('period_error_p99_us', math.nan):.0f} us, missed {rt['missed']} of {rt.get('steps')}")
    if a.sitl:
        print(f"\ncompanion sitl --mission hover-step --scenario hover at {a.rate_hz:g} Hz (lockstep)")
        for c in CONTROLLERS:
            print(f"{c:<12} {bench_sitl(c, a.rate_hz, a.duration)}")


if __name__ == "__main__":
    main()
