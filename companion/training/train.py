"""Offline training of many RBF networks at once, sample by sample, with the update of Eqs. 41-42.

The numbers are companion/control/frbfnn.py's (RbfNetwork.forward / update, the controller's
online rule), written for numpy so that every variant (update rule x step size) and every axis
trains in the same pass over the samples: weights W (V variants, A axes, m neurons), bias b (V, A).
For each sample, in order:
    gamma = W . phi + b,  e = y - gamma                              (Eqs. 31, 34)
    W <- W + e (q h + (1-q) h_nu P(W)) phi,  b <- b + e (q h + (1-q) h_nu P(b))   (Eqs. 41-42)
P as frbfnn.fractional_power (|w| floored, the `negative_weights` reading). A non-finite error
leaves that network unchanged (as RbfNetwork.update). The kernel activations depend only on the
inputs, so they are computed once for the whole data set (`activations`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class UpdateRule:
    """One network variant's update settings (RbfNetwork's q, step, step_frac, nu)."""
    name: str                   # e.g. 'frbfnn@0.01'
    kind: str                   # 'frbfnn' | 'rbfnn'
    q: float
    step: float
    step_frac: float
    nu: float

    def as_update(self, negative_weights: str, weight_floor: float) -> dict:
        """The RbfNetwork / model-file 'update' keyword set."""
        return {"q": self.q, "step": self.step, "step_frac": self.step_frac, "nu": self.nu,
                "negative_weights": negative_weights, "weight_floor": weight_floor}


def frbfnn_rule(step: float, q: float, nu: float) -> UpdateRule:
    """Mixed classical/fractional rule with h = h_nu = step (the paper's single 'learning step')."""
    return UpdateRule(f"frbfnn@{step:g}", "frbfnn", q, step, step, nu)


def rbfnn_rule(step: float) -> UpdateRule:
    """Classical RBFNN (q = 1), the NNESO baseline."""
    return UpdateRule(f"rbfnn@{step:g}", "rbfnn", 1.0, step, 0.0, 1.0)


def activations(X: np.ndarray, centres: np.ndarray, input_scale: np.ndarray, width: float,
                kernel: str = "gaussian", kappa: float = 1e-6) -> np.ndarray:
    """phi (N, A, m) of inputs X (N, A, d) in SI; centres (m, d) normalised, input_scale (A, d)."""
    xs = X / input_scale[None, :, :]
    if kernel == "gaussian":
        d2 = ((xs[:, :, None, :] - centres[None, None, :, :]) ** 2).sum(-1)
        return np.exp(-d2 / (width * width))
    if kernel == "cosine":
        dot = np.einsum("nad,md->nam", xs, centres)
        xn = np.sqrt((xs * xs).sum(-1))
        cn = np.sqrt((centres * centres).sum(-1))
        return dot / (xn[:, :, None] * cn[None, None, :] + kappa)
    raise ValueError(f"kernel must be 'gaussian' or 'cosine', got {kernel!r}")


def fractional_power(w: np.ndarray, expo: np.ndarray, negative_weights: str, floor: float) -> np.ndarray:
    """frbfnn.fractional_power on arrays: |w| floored at `floor`, to the power expo (0**0 = 1,
    0**e = 0), then read for w < 0 per `negative_weights`."""
    p = np.maximum(np.abs(w), floor) ** expo
    if negative_weights == "real-part":
        return np.where(w < 0.0, np.cos(math.pi * expo) * p, p)
    if negative_weights == "sign":
        return np.where(w < 0.0, -p, p)
    return p


class NetworkBank:
    """V x A networks sharing centres and width; `rules[v]` gives variant v's update."""

    def __init__(self, rules: list, n_axes: int, n_neurons: int, negative_weights: str = "abs",
                 weight_floor: float = 0.0, weights=None, bias=None):
        self.rules = list(rules)
        V = len(self.rules)
        self.W = np.zeros((V, n_axes, n_neurons)) if weights is None else np.array(weights, dtype=float)
        self.b = np.zeros((V, n_axes)) if bias is None else np.array(bias, dtype=float)
        self.negative_weights, self.weight_floor = negative_weights, float(weight_floor)
        self.qh = np.array([r.q * r.step for r in self.rules])[:, None]                 # (V, 1)
        self.fh = np.array([(1.0 - r.q) * r.step_frac for r in self.rules])[:, None]
        self.expo = np.array([1.0 - r.nu for r in self.rules])[:, None]
        self.fractional = bool(np.any(self.fh != 0.0))
        self._qh3, self._fh3, self._ex3 = self.qh[:, :, None], self.fh[:, :, None], self.expo[:, :, None]

    def predict(self, phi: np.ndarray) -> np.ndarray:
        """gamma (V, N, A) for activations phi (N, A, m)."""
        return np.einsum("vam,nam->vna", self.W, phi) + self.b[:, None, :]

    def mse(self, phi: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Mean square error (V, A) of targets y (N, A); NaN for a diverged network."""
        with np.errstate(over="ignore", invalid="ignore"):
            e = y[None] - self.predict(phi)
            return np.mean(e * e, axis=1)

    def step(self, phi_k: np.ndarray, y_k: np.ndarray) -> None:
        """One sample (Eqs. 31, 34, 41, 42) for every network: phi_k (A, m), y_k (A,)."""
        W, b = self.W, self.b
        e = y_k - ((W * phi_k).sum(-1) + b)                     # (V, A)
        if not np.isfinite(e).all():
            e = np.where(np.isfinite(e), e, 0.0)
        if self.fractional:
            nw, fl = self.negative_weights, self.weight_floor
            W += (e[:, :, None] * (self._qh3 + self._fh3 * fractional_power(W, self._ex3, nw, fl))) * phi_k
            b += e * (self.qh + self.fh * fractional_power(b, self.expo, nw, fl))
        else:
            g = e * self.qh
            W += g[:, :, None] * phi_k
            b += g

    def epoch(self, phi: np.ndarray, y: np.ndarray, order) -> None:
        """One pass over samples in `order` (indices into phi/y)."""
        with np.errstate(over="ignore", invalid="ignore"):
            for k in order:
                self.step(phi[k], y[k])


def segment_order(seg: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Sample indices with whole segments in a shuffled order, samples in time order inside each
    (an epoch visits stretches of flight in random order, each as it was flown)."""
    uniq = np.unique(seg)
    starts = {s: np.flatnonzero(seg == s) for s in uniq}
    return np.concatenate([starts[s] for s in rng.permutation(uniq)]) if len(uniq) else np.zeros(0, int)
