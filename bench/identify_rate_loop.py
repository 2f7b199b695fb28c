"""Identify the autopilot's rate loop as a first-order lag per axis (output.rate_loop_tau_s).

Starts the SITL plant as a separate process (lockstep, real UDP on 127.0.0.1), takes off on body-
rate setpoints (SET_ATTITUDE_TARGET, attitude ignored, as `output.mode: rates` flies), hovers, then
steps one axis' commanded rate to +step for hold_s and back to 0, one axis after the other. For
each step, tau is the least-squares fit of the discrete lag w(k+1) = a w(k) + (1 - a) u(k),
a = exp(-T/tau), to the measured rate from the step to hold_s later (a grid over tau, then a
golden-section refinement); t63 (the first time the rate reaches 63 % of the step) is printed
beside it as a model-free check.

    python bench/identify_rate_loop.py [--rate-hz 250] [--step 0.3] [--hold 0.6 0.6 2.5]

Prints one line per axis: tau_s, t63_s, rms fit error. Put tau_s into output.rate_loop_tau_s.
On an aircraft, fly the same steps in a manual rate mode and fit the logged rates the same way.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import threading
import time

from companion.link import CompanionLink, ConnectionSpec
from companion.mav import mavlink

HOVER_THRUST = 26.8 * 9.8 / 480.0        # the bundled airframe, empty tank (scenario hover)
AXES = ("roll", "pitch", "yaw")


def lag_sse(tau_s: float, t, u, w) -> float:
    """Sum of squared errors of the discrete lag (period from t) driven by u, started at w[0]."""
    sse, y = 0.0, w[0]
    for k in range(1, len(t)):
        a = math.exp(-(t[k] - t[k - 1]) / tau_s)
        y = a * y + (1.0 - a) * u[k - 1]
        sse += (y - w[k]) ** 2
    return sse


def fit_tau(t, u, w, lo: float = 0.005, hi: float = 5.0) -> float:
    """Least-squares tau (s) of the lag from u to w: log grid, then golden section."""
    grid = [lo * (hi / lo) ** (i / 60.0) for i in range(61)]
    i = min(range(len(grid)), key=lambda j: lag_sse(grid[j], t, u, w))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    g = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(40):
        c, d = b - g * (b - a), a + g * (b - a)
        if lag_sse(c, t, u, w) < lag_sse(d, t, u, w):
            b = d
        else:
            a = c
    return 0.5 * (a + b)


def t63(t, w, w0: float, step: float) -> float:
    for tk, wk in zip(t, w):
        if (wk - w0) / step >= 0.632:
            return tk - t[0]
    return math.nan


class Stepper:
    """The setpoint schedule (vehicle time since arming) and the record of what was flown."""

    def __init__(self, step: float, holds):
        self.step, self.holds = step, holds
        self.t_arm = None
        self.climb_s, self.settle_s = 2.5, 2.0
        self.windows = []            # (axis, t_start, t_end) of each step
        t = self.climb_s + self.settle_s
        for i, h in enumerate(holds):
            self.windows.append((i, t, t + h))
            t += h + 2.0             # back to 0 and settle
        self.end_s = t
        self.rec = []                # (t, axis rates measured, rates commanded)

    def command(self, t: float):
        if self.t_arm is None:
            return (0.0, 0.0, 0.0), 0.0
        tm = t - self.t_arm
        if tm < self.climb_s:
            return (0.0, 0.0, 0.0), HOVER_THRUST * 1.08
        rates = [0.0, 0.0, 0.0]
        for axis, a, b in self.windows:
            if a <= tm < b:
                rates[axis] = self.step
        return tuple(rates), HOVER_THRUST


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate-hz", type=float, default=250.0)
    ap.add_argument("--step", type=float, default=0.3, help="rate step, rad/s")
    ap.add_argument("--hold", type=float, nargs=3, default=(0.6, 0.6, 2.5),
                    help="step length per axis (roll pitch yaw), s")
    args = ap.parse_args(argv)

    link = CompanionLink(ConnectionSpec("udpin", host="127.0.0.1", port=0), 1, 191, 1, 1, 1.0)
    port = link.conn.port.getsockname()[1]
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover",
                              "--lockstep", "--rate-hz", f"{args.rate_hz:g}",
                              "--connect", f"udpout:127.0.0.1:{port}", "--parent-pid", str(os.getpid())],
                             stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    st = Stepper(args.step, args.hold)
    try:
        link.start()
        if not link.wait_heartbeat(20.0):
            print("no heartbeat from the plant", file=sys.stderr)
            return 1
        for mid in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            link.set_message_interval(mid, args.rate_hz)
        armed = threading.Event()

        def sequence():
            time.sleep(0.5)
            link.set_mode_offboard()
            link.arm(True)
            armed.set()

        threading.Thread(target=sequence, daemon=True).start()
        seq = 0
        while True:
            s = link.wait_sample(seq, 5.0)
            if s is None:
                print("state samples stopped", file=sys.stderr)
                return 1
            seq = s.seq
            if armed.is_set() and st.t_arm is None:
                st.t_arm = s.t_s
            rates, thrust = st.command(s.t_s)
            link.send_rates_target(s.t_ms, rates, thrust)
            if st.t_arm is not None:
                st.rec.append((s.t_s - st.t_arm, s.rates_frd, rates))
                if s.t_s - st.t_arm > st.end_s:
                    break
    finally:
        link.close()
        plant.terminate()
        plant.wait(10)
    print(f"rate-loop identification: plant scenario hover, lockstep {args.rate_hz:g} Hz, "
          f"step {args.step:g} rad/s")
    for axis, a, b in st.windows:
        seg = [r for r in st.rec if a - 1e-9 <= r[0] < b]
        t = [r[0] for r in seg]
        w = [r[1][axis] for r in seg]
        u = [r[2][axis] for r in seg]
        tau = fit_tau(t, u, w)
        rms = math.sqrt(lag_sse(tau, t, u, w) / max(len(t) - 1, 1))
        print(f"  {AXES[axis]:5s} tau_s {tau:.3f}  t63_s {t63(t, w, w[0], args.step):.3f}  "
              f"rms fit error {rms:.4f} rad/s over {b - a:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
