"""RBF network with the mixed classical/fractional gradient update (Eqs. 31-42). Plain floats.

Forward (Eq. 31): gamma = sum_i w_i phi_i(x~) + b, x~ = x / input_scale (per input).
Kernels: Gaussian phi_i = exp(-|x~ - c_i|^2 / sigma^2) (Eq. 32);
         cosine   phi_i = x~.c_i / (|x~| |c_i| + kappa) (Eq. 33).
Update (Eqs. 41-42), e = d - gamma (the instantaneous error of eps = e^2/2, Eq. 34):
    w_i <- w_i + e (q h + (1-q) h_nu P(w_i)) phi_i,    b <- b + e (q h + (1-q) h_nu P(b)),
Gamma(2-nu) folded into h_nu. P(w) is w^(1-nu), which is complex for w < 0; `negative_weights`:
    'abs'       |w|^(1-nu)                                  (default: only rescales the step, never flips it)
    'real-part' |w|^(1-nu) for w >= 0, cos(pi(1-nu)) |w|^(1-nu) for w < 0   (authors' code; 0 at nu = 0.5)
    'sign'      sign(w) |w|^(1-nu)     (turns the step uphill for w < 0; kept for comparison only)
|w| is floored at `weight_floor` inside P: with floor 0 and q = 0, P(0) = 0 and a weight starting at 0
never moves; the floor (or any q > 0) lets it leave 0. sign(0) is read as +1.
q = 1 is the classical RBF network (NNESO baseline).

Hot path: `adapt_forward(e, x)` is `update(e)` then `forward(x)` in one pass over the neurons, with
the same floating-point operations in the same order (bit-identical; tests/test_control_frbfnn.py
checks it, tests/test_e2e_tick_digest.py pins the flights), the classical rule (q = 1) in a pass of its own. P(w) costs one pow per weight per step: every weight moves every step under online
adaptation (phi_i > 0), so a cache of |w|^(1-nu) would never hit; the saving is in the loop, not
the power (docs/control.md, "Step cost").
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29)
_INF = math.inf


def _radical_inverse(i: int, base: int) -> float:
    f, r = 1.0, 0.0
    while i > 0:
        f /= base
        r += f * (i % base)
        i //= base
    return r


def default_centres(neurons: int, inputs: int) -> list[list[float]]:
    """Deterministic spread of centres over the normalised box [-1, 1]^inputs (Halton points 1..m)."""
    if inputs > len(_PRIMES):
        raise ValueError(f"default centres support at most {len(_PRIMES)} inputs")
    return [[2.0 * _radical_inverse(i, _PRIMES[k]) - 1.0 for k in range(inputs)]
            for i in range(1, neurons + 1)]


def fractional_power(w: float, expo: float, negative_weights: str, floor: float) -> float:
    """P(w) = w^expo (expo = 1 - nu) read for real weights per `negative_weights` (see module doc)."""
    a = abs(w)
    if a < floor:
        a = floor
    p = a ** expo if a > 0.0 else (1.0 if expo == 0.0 else 0.0)
    if w < 0.0:
        if negative_weights == "real-part":
            return math.cos(math.pi * expo) * p
        if negative_weights == "sign":
            return -p
    return p


class RbfNetwork:
    """One-output RBF network. Inputs in SI, normalised by `input_scale` before the kernel."""

    __slots__ = ("centres", "inv_scale", "width", "kernel", "kappa", "weights", "bias",
                 "q", "step", "step_frac", "nu", "negative_weights", "weight_floor",
                 "_phi", "_inv_w2", "_cnorm", "_expo", "_cti", "_neg", "_pfl", "_fast4",
                 "_qh", "_fh", "_nk", "_hot", "w_lo", "w_hi")

    def __init__(self, centres: Sequence[Sequence[float]], input_scale: Sequence[float],
                 width: float, kernel: str = "gaussian", kappa: float = 1e-6,
                 weights: Optional[Sequence[float]] = None, bias: float = 0.0,
                 q: float = 1.0, step: float = 0.01, step_frac: float = 0.0, nu: float = 1.0,
                 negative_weights: str = "abs", weight_floor: float = 0.0):
        # Keyword defaults here are only conveniences for tests; the controller passes every value
        # from NetworkParams / the model file.
        self.centres = [list(map(float, c)) for c in centres]
        n_in = len(input_scale)
        if not self.centres or any(len(c) != n_in for c in self.centres):
            raise ValueError(f"centres must be a non-empty list of {n_in}-vectors")
        if any(not (s > 0) for s in input_scale):
            raise ValueError(f"input_scale entries must be > 0, got {list(input_scale)}")
        if kernel not in ("gaussian", "cosine"):
            raise ValueError(f"kernel must be 'gaussian' or 'cosine', got {kernel!r}")
        if negative_weights not in ("real-part", "abs", "sign"):
            raise ValueError(f"negative_weights must be 'real-part', 'abs' or 'sign', got {negative_weights!r}")
        self.inv_scale = [1.0 / float(s) for s in input_scale]
        self.width = float(width)
        self.kernel = kernel
        self.kappa = float(kappa)
        m = len(self.centres)
        self.weights = [0.0] * m if weights is None else [float(w) for w in weights]
        if len(self.weights) != m:
            raise ValueError(f"{len(self.weights)} weights for {m} centres")
        self.bias = float(bias)
        self.q, self.step, self.step_frac, self.nu = float(q), float(step), float(step_frac), float(nu)
        self.negative_weights = negative_weights
        self.weight_floor = float(weight_floor)
        self._phi = [0.0] * m
        self._inv_w2 = 1.0 / (self.width * self.width)
        self._cnorm = [math.sqrt(sum(v * v for v in c)) for c in self.centres]
        self._expo = 1.0 - self.nu
        # hoisted for the hot path: (index, centre...) rows; P's factor for w < 0 and P at the floor
        self._cti = tuple((i, *c) for i, c in enumerate(self.centres))
        self._neg = {"abs": 1.0, "sign": -1.0,
                     "real-part": math.cos(math.pi * self._expo)}[negative_weights]
        self._pfl = fractional_power(self.weight_floor, self._expo, "abs", self.weight_floor)
        self._fast4 = self.kernel == "gaussian" and n_in == 4
        self._qh = self.q * self.step                    # as update() computes them
        self._fh = (1.0 - self.q) * self.step_frac
        self._nk = -self._inv_w2                          # -(d2) k == d2 (-k) exactly
        # adapt_forward's constants in one tuple: one unpack instead of a dozen attribute loads
        # (like _qh, _fh above they are fixed here: the update rule and scales are set once)
        self._hot = (self._qh, self._fh, self._nk, self._expo, self.weight_floor, -self.weight_floor,
                     self._pfl, self._neg, *self.inv_scale) if self._fast4 else ()

    @property
    def input_scale(self) -> list[float]:
        return [1.0 / s for s in self.inv_scale]

    @property
    def phi(self) -> list[float]:
        """Kernel activations of the last forward pass."""
        return list(self._phi)

    def forward(self, x: Sequence[float]) -> float:
        """gamma(x) (Eq. 31); remembers the activations for the next `update`."""
        phi = self._phi
        w = self.weights
        out = self.bias
        if self._fast4:                                   # unrolled hot path for the paper's 4 inputs
            s = self.inv_scale
            x0, x1, x2, x3 = x[0] * s[0], x[1] * s[1], x[2] * s[2], x[3] * s[3]
            nk = self._nk
            exp = math.exp
            for i, c0, c1, c2, c3 in self._cti:
                d0 = x0 - c0
                d1 = x1 - c1
                d2 = x2 - c2
                d3 = x3 - c3
                p = exp((d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) * nk)
                phi[i] = p
                out += w[i] * p
            return out
        xs = [xi * si for xi, si in zip(x, self.inv_scale)]
        if self.kernel == "gaussian":
            k = self._inv_w2
            for i, c in enumerate(self.centres):
                d2 = 0.0
                for xi, ci in zip(xs, c):
                    d = xi - ci
                    d2 += d * d
                p = math.exp(-d2 * k)
                phi[i] = p
                out += w[i] * p
        else:
            xn = math.sqrt(sum(v * v for v in xs))
            for i, c in enumerate(self.centres):
                dot = 0.0
                for xi, ci in zip(xs, c):
                    dot += xi * ci
                p = dot / (xn * self._cnorm[i] + self.kappa)
                phi[i] = p
                out += w[i] * p
        return out

    def update(self, error: float) -> None:
        """Eqs. 41-42 with e = target - gamma, using the activations of the last forward pass."""
        if error != error or error in (math.inf, -math.inf):
            return
        qh = self.q * self.step
        fh = (1.0 - self.q) * self.step_frac
        w = self.weights
        phi = self._phi
        if fh == 0.0:
            g = error * qh
            for i in range(len(w)):
                w[i] += g * phi[i]
            self.bias += g
            return
        expo, nw, fl = self._expo, self.negative_weights, self.weight_floor
        for i in range(len(w)):
            w[i] += error * (qh + fh * fractional_power(w[i], expo, nw, fl)) * phi[i]
        self.bias += error * (qh + fh * fractional_power(self.bias, expo, nw, fl))

    def adapt_forward(self, error: float, x: Sequence[float]) -> float:
        """`update(error)` then `forward(x)` in one pass over the neurons; bit-identical to the
        two calls (the same operations in the same order), about half their cost. Also leaves
        w_lo, w_hi = min and max of the updated weights (equal to min()/max() whenever the
        weights are finite; a non-finite weight makes the output non-finite)."""
        # the reference path for other kernels and a NaN/inf error (update() ignores it)
        if not (self._fast4 and -_INF < error < _INF):
            self.update(error)
            self.w_lo, self.w_hi = min(self.weights), max(self.weights)
            return self.forward(x)
        qh, fh, nk, expo, fl, nfl, pfl, neg, s0, s1, s2, s3 = self._hot
        w = self.weights
        phi = self._phi
        x0 = x[0] * s0
        x1 = x[1] * s1
        x2 = x[2] * s2
        x3 = x[3] * s3
        exp = math.exp
        lo = _INF
        hi = -_INF
        if fh == 0.0:
            # the classical gradient alone (q = 1, nneso-adrc): update() is w_i += (e q h) phi_i.
            # The same pass as below without P; kept apart so that neither loop tests which it is.
            g = error * qh
            out = self.bias = self.bias + g
            for i, c0, c1, c2, c3 in self._cti:
                wi = w[i] + g * phi[i]
                if wi < lo:
                    lo = wi
                if wi > hi:
                    hi = wi
                d0 = x0 - c0
                d1 = x1 - c1
                d2 = x2 - c2
                d3 = x3 - c3
                phi[i] = p = exp((d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) * nk)
                w[i] = wi
                out += wi * p
            self.w_lo = lo
            self.w_hi = hi
            return out
        # P(w) as fractional_power(w, expo, negative_weights, fl), its branches reordered for the
        # common case |w| > fl; neg is P's factor for w < 0 (1, -1 or cos(pi expo)), pfl = P(fl).
        # (A NaN weight takes the last branch; it stays NaN whatever P is.)
        b = self.bias
        if b > fl:
            p = b ** expo
        elif b < nfl:
            p = (-b) ** expo * neg
        elif b < 0.0:                                     # -fl <= b < 0: |b| floored to fl
            p = pfl * neg
        else:
            p = pfl                                       # 0 <= b <= fl
        out = self.bias = b + error * (qh + fh * p)
        for i, c0, c1, c2, c3 in self._cti:
            wi = w[i]
            if wi > fl:                                   # the same branches for each weight
                wi += error * (qh + fh * wi ** expo) * phi[i]
            elif wi < nfl:
                wi += error * (qh + fh * ((-wi) ** expo * neg)) * phi[i]
            elif wi < 0.0:
                wi += error * (qh + fh * (pfl * neg)) * phi[i]
            else:
                wi += error * (qh + fh * pfl) * phi[i]
            if wi < lo:
                lo = wi
            if wi > hi:
                hi = wi
            d0 = x0 - c0
            d1 = x1 - c1
            d2 = x2 - c2
            d3 = x3 - c3
            phi[i] = p = exp((d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) * nk)
            w[i] = wi
            out += wi * p
        self.w_lo = lo
        self.w_hi = hi
        return out
