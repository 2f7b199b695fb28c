"""Companion loop step cost per controller (µs, median / p99), and the lockstep SITL speed.

Part 1 (always): FlightLoop.step() on synthetic hover samples with a REAL CompanionLink sending
each setpoint over UDP (127.0.0.1, to a sink socket) and a real FlightLogWriter (temp dir):
compute = snapshot -> mission -> position -> attitude -> encode+send (the log calls follow it).
Part 2 (--sitl): a real `companion sitl --mission hover-step --scenario hover` flight per
controller (plant as a separate process, lockstep), printing its own timing line.

    python bench/bench_loop.py [--steps 5000] [--rate-hz 1000] [--sitl]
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
from companion.link import CompanionLink, StateSample, quat_from_euler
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--sitl", action="store_true", help="also fly a lockstep SITL hover-step per controller")
    ap.add_argument("--duration", type=float, default=None, help="SITL flight length (default: whole mission)")
    a = ap.parse_args()
    print(f"FlightLoop.step() with real UDP send + MCAP writer, {a.steps} steps at {a.rate_hz:g} Hz")
    print(f"{'controller':<12} {'median_us':>10} {'p99_us':>10}")
    for c in CONTROLLERS:
        med, p99 = bench_step(c, a.steps, a.rate_hz)
        print(f"{c:<12} {med:>10.1f} {p99:>10.1f}")
    if a.sitl:
        print(f"\ncompanion sitl --mission hover-step --scenario hover at {a.rate_hz:g} Hz (lockstep)")
        for c in CONTROLLERS:
            print(f"{c:<12} {bench_sitl(c, a.rate_hz, a.duration)}")


if __name__ == "__main__":
    main()
