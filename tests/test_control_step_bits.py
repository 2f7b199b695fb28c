"""The optimised attitude step gives main's numbers to the last bit.

`_MainAxis` below is the axis step as it stood before the speed work (issue 7), kept here as the
reference: the same observer, law and guard, with the network's readable `update()` + `forward()`
(+ min/max of the weights) in place of the fused `adapt_forward`. Both run the same long random
input sequences from the same constructed controllers; every torque, every diagnostic, the
weights, bias and activations are compared by `float.hex()` (so -0.0 and NaN payloads count).
"""
import copy
import dataclasses
import math
import random

import pytest

from companion.config import build_control_params, load_config
from companion.control import AttitudeSetpoint, AxisState3, make_attitude_controller
from companion.control.backstepping import eq60_law, sound_law
from companion.control.ladrc import ladrc_law


class _MainAxis:
    """Main's AxisController.step (commit 9f395d1), state of its own, config read from `ax`."""

    def __init__(self, ax):
        self.ax = ax
        self.eso = copy.deepcopy(ax.eso)
        self.net = copy.deepcopy(ax.network)
        self.network_fault = ""
        self.u_applied = self.z3_start = 0.0
        self.started = False
        self.rate_prev = self.f_filt = self.z3_prev = self.gamma_raw = 0.0
        self.lpf_dt = self.lpf_a = 0.0

    def set_applied(self, torque_nm):
        if torque_nm == torque_nm:
            self.u_applied = torque_nm

    def step(self, angle, rate, angle_d, dt, on_ground=False):
        a, eso = self.ax, self.eso
        if dt != eso.period_s:
            eso.set_period(dt)
        if on_ground or not self.started:
            eso.reset(angle, rate, 0.0 if on_ground else self.z3_start)
            self.z3_start = 0.0
            self.rate_prev = rate
            self.f_filt = self.z3_prev = self.gamma_raw = 0.0
            self.started = not on_ground
        else:
            eso.update(angle, self.u_applied, rate)
        z1, z2, z3 = eso.z1, eso.z2, eso.z3
        u_prev = self.u_applied
        gamma = 0.0
        net = self.net
        if net is not None and self.started and not self.network_fault:
            if a.online:
                if dt != self.lpf_dt:
                    self.lpf_dt = dt
                    self.lpf_a = dt / (dt + 1.0 / (2.0 * math.pi * a.cutoff_hz))
                f_raw = (rate - self.rate_prev) / dt - a.g0 * u_prev + a.lag * self.rate_prev
                self.f_filt += self.lpf_a * (f_raw - self.f_filt)
                target = self.f_filt - self.z3_prev if a.fusion == "residual" else self.f_filt
                net.update(target - self.gamma_raw)
            g = net.forward((angle, rate, z3, u_prev))
            w_lo, w_hi = min(net.weights), max(net.weights)
            wl = a.weight_limit
            if not (-1e300 < g < 1e300) or not (-wl <= net.bias <= wl and -wl <= w_lo and w_hi <= wl):
                w = net.weights
                self.network_fault = (f"network output {g!r}" if not -1e300 < g < 1e300 else
                                      f"network weights beyond {wl:g} (bias {net.bias:.3g}, "
                                      f"range {min(w):.3g}..{max(w):.3g})")
                self.gamma_raw = 0.0
                f_hat = z3
            else:
                self.gamma_raw = g
                lim = a.gamma_limit
                gamma = lim if g > lim else -lim if g < -lim else g
                f_hat = z3 + gamma if a.fusion == "residual" else \
                    a.blend_lambda * z3 + (1.0 - a.blend_lambda) * gamma
        else:
            f_hat = z3
        self.rate_prev = rate
        self.z3_prev = z3
        err = angle_d - z1
        if a.wrap:
            err = (err + math.pi) % (2.0 * math.pi) - math.pi
        f_law = f_hat - a.lag * z2 if a.lag else f_hat
        if a.law == "ladrc":
            u = ladrc_law(a.tuning.kp, a.tuning.kd, a.g0, err, z2, f_law)
        elif a.law == "backstepping":
            u = eq60_law(a.k1, a.k2, a.k3, a.g0, -err, z2, f_law)
        else:
            u = sound_law(a.k1, a.k2, a.g0, -err, z2, f_law)
        m = a.torque_max_nm
        if u != u:
            u = 0.0
        u_sat = m if u > m else -m if u < -m else u
        self.u_applied = u_sat
        return u_sat, (z1, z2, z3, gamma, f_hat, u, u_prev)


def _hex(v):
    return [x.hex() for x in v]


def _inputs(seed, steps, specials=False):
    """A random flight-like sequence: (state, setpoint, dt, on_ground, applied torque or None)."""
    rng = random.Random(seed)
    ang, rate = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    out = []
    for k in range(steps):
        for i in range(3):
            rate[i] = 0.98 * rate[i] + rng.gauss(0.0, 0.3)
            ang[i] = math.remainder(ang[i] + 0.001 * rate[i] + rng.gauss(0.0, 0.002), 2 * math.pi)
        att = [*ang, *rate]
        if specials and rng.random() < 0.003:
            att[rng.randrange(6)] = rng.choice([math.nan, math.inf, -math.inf, 1e6, -0.0])
        sp = (rng.gauss(0.0, 0.2), rng.gauss(0.0, 0.2), rng.uniform(-math.pi, math.pi))
        dt = 0.004 if 1500 <= k < 1600 else 0.001
        ground = k < 20 or 2500 <= k < 2550
        applied = None if rng.random() < 0.5 else (rng.gauss(0, 30), rng.gauss(0, 30), rng.gauss(0, 1))
        out.append((att, sp, dt, ground, applied))
    return out


def _fly_both(p, name, seq, weights=None):
    ctl = make_attitude_controller(name, p)
    if weights is not None:                         # start every network from these weights, bias 0
        for ax in ctl.axes:
            n = len(ax.network.weights)
            ax.network.weights = [weights[k % len(weights)] for k in range(n)]
            ax.network.bias = 0.0
    ref = [_MainAxis(ax) for ax in ctl.axes]
    n_faults = 0
    for k, (att, sp, dt, ground, applied) in enumerate(seq):
        if applied is not None:
            ctl.set_applied_torque(applied)
            for r, t in zip(ref, applied):
                r.set_applied(t)
        cmd = ctl.step(AxisState3(*att), AttitudeSetpoint(*sp), dt, ground)
        for i, r in enumerate(ref):
            u, d = r.step(att[i], att[3 + i], sp[i], dt, ground)
            assert _hex((cmd.torque_nm[i], *cmd.diag[i])) == _hex((u, *d)), (name, k, i)
            assert ctl.axes[i].network_fault == r.network_fault, (name, k, i)
        if k % 97 == 0 or k == len(seq) - 1:
            for ax, r in zip(ctl.axes, ref):
                if r.net is not None:
                    assert _hex((*ax.network.weights, ax.network.bias, *ax.network.phi)) == \
                        _hex((*r.net.weights, r.net.bias, *r.net.phi)), (name, k)
    for ax in ctl.axes:
        n_faults += bool(ax.network_fault)
    return n_faults


def _default():
    return build_control_params(load_config(None))


@pytest.mark.parametrize("name", ["adrc", "nneso-adrc", "frbfnn-adrc"])
def test_default_configuration_matches_main_to_the_bit(name):
    """The flight configuration (companion/default.yaml, the shipped trained models)."""
    assert _fly_both(_default(), name, _inputs(1, 6000)) == 0


def _variant(**kw):
    p = _default()
    att = {k: kw.pop(k) for k in ("observer", "law") if k in kw}
    if "observer" in att:
        p = dataclasses.replace(p, attitude=dataclasses.replace(
            p.attitude, ladrc=dataclasses.replace(p.attitude.ladrc, observer=att["observer"])))
    if "law" in att:
        p = dataclasses.replace(p, attitude=dataclasses.replace(p.attitude, law=att["law"]))
    return dataclasses.replace(p, network=dataclasses.replace(p.network, **kw))


@pytest.mark.parametrize("name", ["nneso-adrc", "frbfnn-adrc"])
@pytest.mark.parametrize("kw", [
    dict(negative_weights="sign"), dict(negative_weights="real-part", weight_floor=0.0),
    dict(model_file=None, weight_floor=0.0), dict(fusion="blend", blend_lambda=0.3, observer="angle"),
    dict(online=False), dict(law="backstepping-sound", nu=0.5, q=0.2),
    dict(weight_limit=8.0),                       # the guard trips mid-run
], ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()))
def test_other_configurations_match_main_to_the_bit(name, kw):
    _fly_both(_variant(**kw), name, _inputs(2, 3000))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_weight_guard_trips_at_the_same_step_as_main(sign):
    """One weight starts just inside the limit, the others and the bias well inside: the
    adaptation pushes it over, on the positive side and on the negative one; the fault and its
    step must be main's."""
    w = [sign * 4.999] + [sign * 0.1 * k for k in range(1, 10)]
    assert _fly_both(_variant(weight_limit=5.0), "frbfnn-adrc", _inputs(3, 400), weights=w) > 0


@pytest.mark.parametrize("name", ["adrc", "frbfnn-adrc"])
def test_non_finite_and_huge_inputs_match_main_to_the_bit(name):
    _fly_both(_default(), name, _inputs(4, 3000, specials=True))
