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
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29)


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
                 "_phi", "_inv_w2", "_cnorm", "_expo")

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

    @property
    def input_scale(self) -> list[float]:
        return [1.0 / s for s in self.inv_scale]

    @property
    def phi(self) -> list[float]:
        """Kernel activations of the last forward pass."""
        return list(self._phi)

    def forward(self, x: Sequence[float]) -> float:
        """gamma(x) (Eq. 31); remembers the activations for the next `update`."""
        xs = [xi * si for xi, si in zip(x, self.inv_scale)]
        phi = self._phi
        w = self.weights
        out = self.bias
        if self.kernel == "gaussian" and len(xs) == 4:    # unrolled hot path for the paper's 4 inputs
            k = self._inv_w2
            x0, x1, x2, x3 = xs
            exp = math.exp
            for i, c in enumerate(self.centres):
                d0, d1, d2, d3 = x0 - c[0], x1 - c[1], x2 - c[2], x3 - c[3]
                p = exp(-(d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) * k)
                phi[i] = p
                out += w[i] * p
        elif self.kernel == "gaussian":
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
