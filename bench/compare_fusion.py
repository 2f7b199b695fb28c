"""Closed-loop experiment on one axis to choose the network fusion default (design notes §6).

Plant: J theta'' = alpha(t) * tau_sat + d(t), J = 2.28 kg m^2 (roll), |tau| <= 125.6 N m,
d(t) = A sin(2 pi 1.7 t) (sloshing-like) + a constant offset, control-gain fault alpha = 0.8 from t_fault.
Reference: angle steps. Sensors: angle and rate with Gaussian noise (seeded).
Compares adrc (ESO only) against the network variants with online adaptation, each with the frbfnn
(q < 1) and the classical (q = 1, NNESO) update, at the configured step and a larger classical step.
Controller settings come from companion/default.yaml (attitude.ladrc, network), overridden per row.

Run: python bench/compare_fusion.py [--seconds 12] [--rate 1000] [--seeds 3]
"""
from __future__ import annotations

import argparse
import math
import os
import random
import sys

import yaml

from companion.control.attitude import AxisController
from companion.control.frbfnn import RbfNetwork, default_centres

J, TMAX = 2.28, 125.6


def run(variant: dict, cfg: dict, seconds: float, rate: float, seed: int, amp: float, t_fault: float) -> float:
    lad, net = cfg["attitude"]["ladrc"], dict(cfg["network"])
    net.update(variant.get("net", {}))
    T = 1.0 / rate
    network = None
    if variant["fusion"] != "off":
        scale = tuple(net["input_scale"]) + (TMAX,)
        network = RbfNetwork(default_centres(net["neurons"], 4), scale, net["width"], kernel=net["kernel"],
                             kappa=net["kappa"], q=net["q"], step=net["step"], step_frac=net["step_frac"],
                             nu=net["nu"], negative_weights=net["negative_weights"],
                             weight_floor=net["weight_floor"])
    ctl = AxisController(1.0 / J, lad["settle_time_s"][0], lad["k_eso"], TMAX, network=network,
                         fusion=variant["fusion"], blend_lambda=net["blend_lambda"], online=net["online"],
                         deriv_cutoff_hz=net["deriv_cutoff_hz"], gamma_limit=net["gamma_limit"], period_s=T)
    rng = random.Random(seed)
    th, om = 0.0, 0.0
    sub = 5
    h = T / sub
    tun = ctl.tuning
    xm, vm = 0.0, 0.0                      # ideal closed loop x'' = K_P (ref - x) - K_D x' (Eq. 25)
    se, n, sf, nf = 0.0, 0, 0.0, 0
    for k in range(int(seconds * rate)):
        t = k * T
        ref = 0.15 if (t % 4.0) < 2.0 else -0.15
        y = th + rng.gauss(0.0, 0.002)
        r = om + rng.gauss(0.0, 0.02)
        u, _ = ctl.step(y, r, ref, T)
        alpha = 0.8 if t >= t_fault else 1.0
        for j in range(sub):
            tt = t + j * h
            d = amp * math.sin(2 * math.pi * 1.7 * tt) + 10.0
            a = (alpha * u + d) / J
            th += om * h + 0.5 * a * h * h
            om += a * h
        for j in range(sub):
            am = tun.kp * (ref - xm) - tun.kd * vm
            xm += vm * h + 0.5 * am * h * h
            vm += am * h
        e2 = (th - xm) ** 2                # deviation from the ideal disturbance-free response
        se += e2
        n += 1
        if t >= t_fault:
            sf += e2
            nf += 1
    return math.sqrt(se / n), math.sqrt(sf / max(nf, 1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--amp", type=float, default=40.0, help="disturbance torque amplitude, N m")
    ap.add_argument("--fault-at", type=float, default=6.0)
    a = ap.parse_args(argv)
    here = os.path.dirname(os.path.abspath(__file__))
    with open(os.path.join(here, "..", "companion", "default.yaml")) as f:
        cfg = yaml.safe_load(f)
    net = cfg["network"]
    big = 10 * net["classical_step"]     # the literature warning: tune the classical step too
    rows = [("adrc", {"fusion": "off"})]
    for fusion in ("residual", "blend"):
        rows += [
            (f"frbfnn {fusion} q={net['q']} nu={net['nu']}", {"fusion": fusion}),
            (f"nneso  {fusion} q=1 step={net['classical_step']}",
             {"fusion": fusion, "net": {"q": 1.0, "step": net["classical_step"], "step_frac": 0.0}}),
            (f"frbfnn {fusion} q={net['q']} steps x10",
             {"fusion": fusion, "net": {"step": 10 * net["step"], "step_frac": 10 * net["step_frac"]}}),
            (f"nneso  {fusion} q=1 step={big:g}",
             {"fusion": fusion, "net": {"q": 1.0, "step": big, "step_frac": 0.0}}),
        ]
    print(f"one axis J={J}, |tau|<={TMAX} N m, {a.rate:g} Hz, {a.seconds:g} s, disturbance {a.amp:g} N m "
          f"@1.7 Hz + 10 N m, gain fault 0.8 at {a.fault_at:g} s, noise 0.002 rad / 0.02 rad/s, "
          f"seeds {a.seeds}; T_settle {cfg['attitude']['ladrc']['settle_time_s'][0]} s, "
          f"k_eso {cfg['attitude']['ladrc']['k_eso']}")
    print("RMS deviation from the ideal closed loop (Eq. 25 response to the same reference), mrad, mean over seeds")
    print(f"{'controller':40s} {'whole run':>10s} {'after fault':>12s}")
    for name, v in rows:
        res = [run(v, cfg, a.seconds, a.rate, s, a.amp, a.fault_at) for s in range(a.seeds)]
        whole = sum(r[0] for r in res) / len(res)
        fault = sum(r[1] for r in res) / len(res)
        print(f"{name:40s} {1000 * whole:10.3f} {1000 * fault:12.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
