"""What bounds the control step in CPython (issue 7; docs/control.md "Cost per step"). Prints only.

Run: python bench/bench_control_floor.py [--repeats 7] [--clock cpu|wall]
Figures (the minimum over repeats, the least disturbed on a shared machine):
- adapt_forward per call for 1, 10 and 20 neurons (the default network's settings): the cost
  per neuron (slope) and per call (intercept);
- single float operations in a loop: multiply, the fractional power, exp;
- numpy on the 3 x 30 activations at once: one ufunc call with `out=`, and how many of numpy's
  exp / power results differ from math.exp / ** in the last bit (numpy's SIMD kernels);
- the straight-line floor: the update + forward of 10 neurons generated as straight-line code in
  a generator whose locals hold the weights and activations (no lists, no loop, no weight-limit
  check, nothing written back): the least any pure-Python form of the same operations costs.
  It is an experiment, not the product: its state is invisible to `weights` and the guard.
"""
from __future__ import annotations

import argparse
import math
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from companion.control.frbfnn import RbfNetwork, default_centres  # noqa: E402

CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}


def _best(fn, n: int, repeats: int, clock: str) -> float:
    now = CLOCKS[clock]
    out = []
    for _ in range(repeats):
        t0 = now()
        fn(n)
        out.append((now() - t0) / n)
    return min(out)


def _network(m: int) -> RbfNetwork:
    from companion.config import build_control_params, load_config
    n = build_control_params(load_config(None)).network
    return RbfNetwork(default_centres(m, 4), (*n.input_scale, 125.6), n.width, q=n.q, step=n.step,
                      step_frac=n.step_frac, nu=n.nu, negative_weights=n.negative_weights,
                      weight_floor=n.weight_floor, weights=[(-1.0) ** i * (0.5 + 0.3 * i) for i in range(m)])


def _inputs(k: int = 4096):
    rng = random.Random(5)
    return [(rng.gauss(0, 2e-3), (rng.gauss(0, .2), rng.gauss(0, 1), rng.gauss(0, 10), rng.gauss(0, 50)))
            for _ in range(k)]


def adapt_forward_us(m: int, repeats: int, clock: str) -> float:
    net, seq = _network(m), _inputs()

    def run(n):
        af = net.adapt_forward
        for k in range(n):
            e, x = seq[k & 4095]
            af(e, x)
    return _best(run, 20000, repeats, clock) * 1e6


def op_ns(repeats: int, clock: str) -> dict:
    def mul(n, a=3.1, e=0.1):
        for _ in range(n):
            a * e; a * e; a * e; a * e; a * e  # noqa: E702
    def power(n, a=3.1, e=0.1):
        for _ in range(n):
            a ** e; a ** e; a ** e; a ** e; a ** e  # noqa: E702
    def exp(n, a=-3.1, f=math.exp):
        for _ in range(n):
            f(a); f(a); f(a); f(a); f(a)  # noqa: E702
    def empty(n):
        for _ in range(n):
            pass
    base = _best(empty, 200000, repeats, clock)
    return {k: (_best(f, 200000, repeats, clock) - base) / 5 * 1e9
            for k, f in (("multiply", mul), ("w ** (1-nu)", power), ("math.exp", exp))}


def numpy_figures(repeats: int, clock: str) -> dict:
    import numpy as np
    rng = np.random.default_rng(1)
    a, b, c = rng.uniform(-3.0, 0.0, 90), np.empty(90), rng.uniform(1e-3, 20.0, 90)

    def calls(fn):
        def run(n):
            for _ in range(n):
                fn()
        return _best(run, 20000, repeats, clock) * 1e9
    out = {"np.subtract(a, c, out=b), 90 elements": calls(lambda: np.subtract(a, c, out=b)),
           "np.exp(a, out=b)": calls(lambda: np.exp(a, out=b)),
           "ndarray.tolist(), 90 elements": calls(a.tolist)}
    xs = rng.uniform(-20.0, 0.0, 100000)
    ws = rng.uniform(1e-3, 20.0, 100000)
    out["np.exp != math.exp (fraction)"] = float(np.mean(np.exp(xs) != np.array([math.exp(v) for v in xs.tolist()])))
    out["np.power != ** (fraction)"] = float(np.mean(np.power(ws, 0.1) != np.array([v ** 0.1 for v in ws.tolist()])))
    return out


def _straight_line(net: RbfNetwork, guard: bool = False):
    """A generator running net's fractional update + forward as straight-line code over locals;
    guard: also the min and max of the weights, as adapt_forward finds them for the guard."""
    m = len(net.weights)
    ws = ", ".join(f"w{i}" for i in range(m))
    ps = ", ".join(f"p{i}" for i in range(m))
    src = ["def kernel(w, phi, b, k, exp):",
           "    qh, fh, nk, expo, fl, nfl, pfl, neg, s0, s1, s2, s3 = k",
           f"    {ws}, = w", f"    {ps}, = phi", "    out = None", "    while True:",
           "        error, (x0, x1, x2, x3) = yield out",
           "        x0 = x0 * s0; x1 = x1 * s1; x2 = x2 * s2; x3 = x3 * s3",
           "        if b > fl: pb = b ** expo",
           "        elif b < nfl: pb = (-b) ** expo * neg",
           "        elif b < 0.0: pb = pfl * neg",
           "        else: pb = pfl",
           "        out = b = b + error * (qh + fh * pb)"]
    if guard:
        src.append("        lo = 1e309; hi = -1e309")              # 1e309 reads as inf
    for i, (c0, c1, c2, c3) in enumerate(net.centres):
        src += [f"        if w{i} > fl: w{i} += error * (qh + fh * w{i} ** expo) * p{i}",
                f"        elif w{i} < nfl: w{i} += error * (qh + fh * ((-w{i}) ** expo * neg)) * p{i}",
                f"        elif w{i} < 0.0: w{i} += error * (qh + fh * (pfl * neg)) * p{i}",
                f"        else: w{i} += error * (qh + fh * pfl) * p{i}",
                *([f"        if w{i} < lo: lo = w{i}", f"        if w{i} > hi: hi = w{i}"] if guard else []),
                f"        d0 = x0 - {c0!r}; d1 = x1 - {c1!r}; d2 = x2 - {c2!r}; d3 = x3 - {c3!r}",
                f"        p{i} = exp((d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) * nk)",
                f"        out += w{i} * p{i}"]
    ns: dict = {}
    exec(compile("\n".join(src), "<straight-line kernel>", "exec"), ns)
    g = ns["kernel"](list(net.weights), list(net.phi), net.bias, net._hot, math.exp)
    next(g)
    return g


def straight_line_us(repeats: int, clock: str, guard: bool = False) -> tuple[float, bool]:
    seq = _inputs()
    ref, net = _network(10), _network(10)
    g = _straight_line(net, guard)
    same = all(g.send((e, x)).hex() == ref.adapt_forward(e, x).hex() for e, x in seq)

    def run(n):
        send = g.send
        for k in range(n):
            send(seq[k & 4095])
    return _best(run, 20000, repeats, clock) * 1e6, same


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    a = ap.parse_args(argv)
    print(f"python {sys.version.split()[0]}, min of {a.repeats}, {a.clock} clock")
    t = {m: adapt_forward_us(m, a.repeats, a.clock) for m in (1, 10, 20)}
    slope = (t[20] - t[1]) / 19
    print(f"adapt_forward, 1 / 10 / 20 neurons: {t[1]:.2f} / {t[10]:.2f} / {t[20]:.2f} us per call; "
          f"{slope * 1e3:.0f} ns per neuron, {t[1] - slope:.2f} us per call besides")
    for k, v in op_ns(a.repeats, a.clock).items():
        print(f"{k:45s} {v:6.1f} ns (beyond the loop)")
    for k, v in numpy_figures(a.repeats, a.clock).items():
        print(f"{k:45s} {v:6.1f} ns" if "fraction" not in k else f"{k:45s} {v:8.4f}")
    for guard in (False, True):
        us, same = straight_line_us(a.repeats, a.clock, guard)
        print(f"{'straight-line floor, 10 neurons, one axis' + (' + min/max' if guard else ''):45s} {us:6.2f} us "
              f"per call ({'bit-identical to' if same else 'DIFFERENT from'} adapt_forward; no lists)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
