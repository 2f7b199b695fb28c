"""Per-step cost of the control core (prints figures; no assertions).

Run: python bench/bench_control.py [--steps 20000] [--repeats 3] [--clock wall|cpu]
Figures: median over repeats of microseconds per step (wall clock, or this thread's CPU time:
the comparable figure while other processes load the machine).
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time


from companion.control.attitude import AttitudeSetpoint, AxisState3, make_attitude_controller
from companion.control.eso import DiscreteEso
from companion.control.ladrc import bandwidth_tuning, ladrc_law
from companion.control.mission import Mission
from companion.control.params import ControlParams
from companion.control.position import PositionController


def load_params() -> ControlParams:
    """The control core's parameters from companion/default.yaml, built as the service builds them."""
    from companion.config import build_control_params, load_config
    return build_control_params(load_config(None))


CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}


def timeit(fn, steps: int, repeats: int, clock: str = "wall") -> float:
    """Median over repeats of us per step. clock 'cpu' (this thread's CPU time) is the figure to
    compare on a shared machine: other processes' load stretches wall time, not CPU time."""
    now = CLOCKS[clock]
    out = []
    for _ in range(repeats):
        t0 = now()
        fn(steps)
        out.append((now() - t0) / steps * 1e6)
    return statistics.median(out)


def _attitude_inputs(steps: int) -> list:
    """The bench's input sequence, built before the clock starts: a slow roll/pitch/rate wave."""
    out = []
    for k in range(steps):
        s = math.sin(k * 1e-3)
        out.append(AxisState3(0.01 * s, -0.01 * s, 0.2, 0.1 * s, 0.05, 0.0))
    return out


def attitude_step_us(name: str = "frbfnn-adrc", steps: int = 20000, repeats: int = 3,
                     clock: str = "wall") -> float:
    """Median over repeats of us per 3-axis attitude step of `name` (default config; bench/run.py).
    Only `step()` is timed: the AxisState3 inputs are built beforehand (building one with the
    NamedTuple's Python-level __new__ costs ~0.3 us, `input_build_us`)."""
    p = load_params()
    ctl = make_attitude_controller(name, p)
    sp = AttitudeSetpoint(0.1, -0.05, 0.2)
    states = _attitude_inputs(steps)

    def run(n):
        step = ctl.step
        for k in range(n):
            step(states[k], sp, 0.001)
    return timeit(run, steps, repeats, clock)


def input_build_us(steps: int = 20000, repeats: int = 3, clock: str = "wall") -> float:
    """Median us per AxisState3(...) built as the step figure's inputs (what the bench timed
    with the step until issue 7's control-step work)."""
    def run(n):
        for k in range(n):
            s = math.sin(k * 1e-3)
            AxisState3(0.01 * s, -0.01 * s, 0.2, 0.1 * s, 0.05, 0.0)
    return timeit(run, steps, repeats, clock)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="wall")
    a = ap.parse_args(argv)
    p = load_params()
    T = 0.001

    def eso_ladrc(n):
        tun = bandwidth_tuning(0.5, 5.0)
        eso = DiscreteEso(1 / 2.28, tun.s_eso, T)
        u = 0.0
        for k in range(n):
            eso.update(0.01 * math.sin(k * 1e-3), u)
            u = ladrc_law(tun.kp, tun.kd, eso.g0, 0.1 - eso.z1, eso.z2, eso.z3)

    def position(n):
        pc = PositionController(p)
        m = Mission(p)
        refs = [m.reference(0.01 * k) for k in range(1000)]
        for k in range(n):
            pc.step((0.1, 0.2, -1.9), (0.0, 0.1, 0.0), 0.01, refs[k % 1000], T)

    def mission(n):
        m = Mission(p)
        for k in range(n):
            m.reference(0.0045 * k)

    print(f"python {sys.version.split()[0]}, {a.steps} steps, median of {a.repeats}, {a.clock} clock; network online="
          f"{p.network.online}, fusion={p.network.fusion}, neurons={p.network.neurons}")
    print(f"{'ESO + LADRC law, one axis':45s} {timeit(eso_ladrc, a.steps, a.repeats, a.clock):8.2f} us/step")
    for name in ("adrc", "nneso-adrc", "frbfnn-adrc"):
        print(f"{'3-axis attitude step ' + name:45s} {attitude_step_us(name, a.steps, a.repeats, a.clock):8.2f} us/step")
    print(f"{'  inputs AxisState3(...), not timed above':45s} {input_build_us(a.steps, a.repeats, a.clock):8.2f} us/step")
    print(f"{'position step':45s} {timeit(position, a.steps, a.repeats, a.clock):8.2f} us/step")
    print(f"{'mission reference(t)':45s} {timeit(mission, a.steps, a.repeats, a.clock):8.2f} us/call")
    return 0


if __name__ == "__main__":
    sys.exit(main())
