"""On-board benchmark: this machine's control step and loop step against the loop period.

`companion bench` runs it before the first flight; `companion fly` runs a short one at start and
warns when the headroom is under 2x (docs/companion.md, "Headroom").

- control step: the configured attitude controller (3 axes, online adaptation as configured) on
  a synthetic hover, timed per call.
- loop step: one tick as the service lives it, without a plant: a loopback autopilot on
  127.0.0.1 sends the tick's real MAVLink datagrams (ATTITUDE_QUATERNION, LOCAL_POSITION_NED,
  ACTUATOR_OUTPUT_STATUS, ATTITUDE, as the autopilot streams them at the loop rate) to a real
  CompanionLink; its reader thread parses them, and `FlightLoop.step` runs the mission, position
  and attitude control, sends the setpoint over UDP and logs to a real flight log (a temporary
  directory). Timed from the first datagram sent to the end of the step, paced at the configured
  rate by the realtime pacer, so the log writer and the reader thread share the CPU as in flight.
headroom = period / p99 loop step: how many times the slow steps (1 in 100) fit the period.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import socket
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from companion.config import load_config
from companion.control import (AttitudeSetpoint, AxisState3, Mission, PositionController,
                               make_attitude_controller)
from companion.control.output import euler_to_quat
from companion.flightlog import FlightLogWriter, log_path, run_metadata
from companion.link import CompanionLink
from companion.loop import FlightLoop, MonotonicPacer
from companion.mav import mavlink

MIN_HEADROOM = 2.0          # `companion fly` warns below this
_WARMUP_STEPS = 50          # first steps (imports, caches, the writer starting) not counted


@dataclass(frozen=True)
class StepTimes:
    """Per-step wall times of one benchmark, microseconds."""
    steps: int
    median_us: float
    p99_us: float
    max_us: float

    @classmethod
    def of(cls, seconds: list[float]) -> "StepTimes":
        s = sorted(seconds)
        if not s:
            return cls(0, math.nan, math.nan, math.nan)
        return cls(len(s), statistics.median(s) * 1e6, s[int(0.99 * (len(s) - 1))] * 1e6, s[-1] * 1e6)


@dataclass(frozen=True)
class BenchResult:
    controller: str
    rate_hz: float
    control: StepTimes
    loop: StepTimes
    machine: str

    @property
    def period_us(self) -> float:
        return 1e6 / self.rate_hz

    @property
    def headroom(self) -> float:
        """period / p99 loop step (inf if the loop was not measured)."""
        p99 = self.loop.p99_us
        return self.period_us / p99 if p99 > 0 else math.inf

    def to_dict(self) -> dict:
        return {**asdict(self), "period_us": self.period_us, "headroom": self.headroom}

    def report(self) -> str:
        c, lp = self.control, self.loop
        verdict = ("OK" if self.headroom >= MIN_HEADROOM else
                   f"LOW: under {MIN_HEADROOM:g}x; lower loop.rate_hz or use a lighter controller")
        control = (f"median {c.median_us:7.1f} us   p99 {c.p99_us:7.1f} us   ({c.steps} steps)"
                   if c.steps else "none (px4: the autopilot runs the attitude loop)")
        return "\n".join([
            f"companion bench: {self.controller} at {self.rate_hz:g} Hz (period {self.period_us:.0f} us); "
            f"{self.machine}",
            f"control step (3-axis attitude law)            {control}",
            f"loop step (receive+parse+control+send+log)    median {lp.median_us:7.1f} us   "
            f"p99 {lp.p99_us:7.1f} us   max {lp.max_us:.0f} us ({lp.steps} steps)",
            f"headroom against the period: {self.period_us / lp.median_us:.1f}x at the median, "
            f"{self.headroom:.1f}x at p99 -> {verdict}"])


def machine_summary() -> str:
    return (f"python {platform.python_version()}, {platform.system()} {platform.machine()}, "
            f"{os.cpu_count()} CPUs")


def _hover_state(k: int):
    """A hovering vehicle with a small roll/pitch oscillation: (roll, pitch, yaw, p, q, r)."""
    s = math.sin(2e-3 * k)
    return 0.01 * s, -0.01 * s, 0.2, 0.02 * math.cos(2e-3 * k), -0.02 * s, 0.0


def control_step_times(cfg, steps: int) -> list[float]:
    """Wall seconds of each configured controller step (none for px4: the autopilot flies it)."""
    rate = cfg.loop.rate_hz
    ctl = make_attitude_controller(cfg.controller, cfg.control, 1.0 / rate)
    if ctl is None:
        return []
    sp, dt, clock = AttitudeSetpoint(0.01, -0.01, 0.2), 1.0 / rate, time.perf_counter_ns
    out = []
    for k in range(steps + _WARMUP_STEPS):
        st = AxisState3(*_hover_state(k))
        t0 = clock()
        ctl.step(st, sp, dt)
        out.append((clock() - t0) * 1e-9)
    return out[_WARMUP_STEPS:]


class LoopbackAutopilot:
    """The autopilot's side of a loopback link: packs and sends one tick's state datagrams,
    swallows what the companion sends back. Plain MAVLink 2 over UDP on 127.0.0.1."""

    def __init__(self):
        self.mavlink = mavlink
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.peer = None

    def connect(self, port: int) -> None:
        self.peer = ("127.0.0.1", port)

    def _send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.peer)

    def send_status(self) -> None:
        """HEARTBEAT (armed, OFFBOARD) and EXTENDED_SYS_STATE (in air)."""
        m = self.mavlink
        self._send(m.MAVLink_heartbeat_message(
            m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4,
            m.MAV_MODE_FLAG_SAFETY_ARMED | m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6 << 16,
            m.MAV_STATE_ACTIVE, 3))
        self._send(m.MAVLink_extended_sys_state_message(0, m.MAV_LANDED_STATE_IN_AIR))

    def send_tick(self, k: int, t_ms: int) -> None:
        m = self.mavlink
        roll, pitch, yaw, p, q, r = _hover_state(k)
        qw, qx, qy, qz = euler_to_quat(roll, pitch, yaw)
        self._send(m.MAVLink_attitude_quaternion_message(t_ms, qw, qx, qy, qz, p, q, r, [0.0] * 4))
        self._send(m.MAVLink_local_position_ned_message(t_ms, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0))
        self._send(m.MAVLink_actuator_output_status_message(t_ms * 1000, 4, [0.6] * 4 + [0.0] * 28))
        self._send(m.MAVLink_attitude_message(t_ms, roll, pitch, yaw, p, q, r))

    def drain(self) -> None:
        try:
            while self.sock.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def close(self) -> None:
        self.sock.close()


def loop_step_times(cfg, steps: int, log_dir: str | None = None, log: bool = True,
                    paced: bool = True) -> list[float]:
    """Wall seconds from a tick's first datagram to the end of its FlightLoop.step (see module doc).
    log=False flies without a flight log, paced=False runs the ticks back to back (both for
    bench/bench_loop.py's CPU accounting; the on-board figure is logged and paced)."""
    rate = cfg.loop.rate_hz
    params = cfg.control
    ap = LoopbackAutopilot()
    c = cfg.link
    link = CompanionLink(f"udpout:127.0.0.1:{ap.port}", c.system_id, c.component_id, c.target_system,
                         c.target_component, heartbeat_hz=1.0,
                         input_limits=dataclasses.asdict(c.input_limits))
    tmp = tempfile.TemporaryDirectory(prefix="companion-bench-") if log_dir is None else None
    writer = None
    out: list[float] = []
    try:
        link.start()
        # udpout: the link sends first (its heartbeat), which tells the loopback where it listens
        link.send_heartbeat()
        end = time.monotonic() + 2.0
        while ap.peer is None and time.monotonic() < end:
            try:
                _, addr = ap.sock.recvfrom(4096)
                ap.connect(addr[1])
            except BlockingIOError:
                time.sleep(1e-3)
        if ap.peer is None:
            raise OSError("loopback: the link sent nothing on 127.0.0.1")
        ap.send_status()
        d = tmp.name if tmp is not None else log_dir
        if log:
            writer = FlightLogWriter(log_path(d, "bench", cfg.controller),
                                     run_metadata("bench", cfg.controller, cfg.to_yaml()),
                                     flush_interval_s=cfg.log.flush_interval_s)
        loop = FlightLoop(link, make_attitude_controller(cfg.controller, params, 1.0 / rate),
                          PositionController(params),
                          Mission.named(cfg.flight.mission, params, cfg.flight.hover_step), writer, cfg,
                          vehicle=params.vehicle)
        loop.start_mission()
        pacer = MonotonicPacer(rate, cfg.loop.spin_s)
        dt_ms = 1000.0 / rate
        seq, clock = 0, time.perf_counter_ns
        for k in range(steps + _WARMUP_STEPS):
            if paced:
                pacer.wait_deadline()
            t0 = clock()
            ap.send_tick(k, 1000 + int(round(k * dt_ms)))
            s = link.wait_sample(seq, 2.0)
            if s is None:
                raise OSError(f"loopback: no state sample within 2 s at tick {k} (link counters "
                              f"{link.counters}, rejected: {link.rejected_summary()})")
            seq = s.seq
            loop.step(s)
            out.append((clock() - t0) * 1e-9)
            if k % 64 == 0:
                ap.drain()
    finally:
        if writer is not None:
            writer.close()
        link.close()
        ap.close()
        if tmp is not None:
            tmp.cleanup()
    return out[_WARMUP_STEPS:]


def run_bench(cfg, loop_s: float = 3.0, control_steps: int = 20000) -> BenchResult:
    """Both figures for the configured controller and rate; the loop step runs for loop_s wall s."""
    rate = cfg.loop.rate_hz
    control = StepTimes.of(control_step_times(cfg, control_steps))
    loop = StepTimes.of(loop_step_times(cfg, max(100, int(loop_s * rate))))
    return BenchResult(cfg.controller, rate, control, loop, machine_summary())


def headroom_warning(cfg, loop_s: float) -> str:
    """'' when the headroom is >= MIN_HEADROOM, else a one-line warning (a short run_bench)."""
    r = run_bench(cfg, loop_s=loop_s, control_steps=2000)
    if r.headroom >= MIN_HEADROOM:
        return ""
    return (f"companion: warning: loop headroom {r.headroom:.1f}x at {r.rate_hz:g} Hz (p99 loop step "
            f"{r.loop.p99_us:.0f} us of a {r.period_us:.0f} us period, {r.controller}; measured now "
            f"for {loop_s:g} s), under {MIN_HEADROOM:g}x: deadlines will be missed under load; "
            f"`companion bench` for details")


def write_json(result: BenchResult, path) -> None:
    Path(path).write_text(json.dumps(result.to_dict(), indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover
    print(run_bench(load_config(None)).report())
    sys.exit(0)
