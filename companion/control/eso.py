"""Third-order linear extended state observer (ESO) of one axis, Eqs. 17-21, 28-29.

Plant per axis (Eq. 18): x1' = x2, x2' = f + g0*u, total disturbance f as x3.
`DiscreteEso`: only x1 (the angle) is measured, as in the paper (the default).
`RateEso`: gyro-aided option: the measured body rate is x2, so a second-order observer estimates
(x2, f) from it and x1 is the measured angle itself. It never differentiates the angle, so
attitude noise no longer reaches z3 through the observer gains (docs/results.md, noisy scenario).

Discrete form: the ZOH "current" observer of Miklosovic & Gao (2006), design notes §5:
    predict  zb = Phi z(k-1) + Gam u(k-1)       (ZOH of A, B over one period T)
    correct  z(k) = zb + L (y(k) - zb1)
with L = (1-b^3, 3/(2T) (1-b)^2 (1+b), (1-b)^3/T^2), b = exp(s_ESO*T), which puts all three
eigenvalues of the error dynamics (I - L C) Phi at b. The u fed in must be the SATURATED
control actually applied (anti-windup).
Plain floats: this runs every control step.
"""
from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def continuous_gains(s_eso: float) -> tuple[float, float, float]:
    """Eq. 29: d1 = -3 s, d2 = 3 s^2, d3 = -s^3, putting the continuous observer's poles at s_ESO (1/s, < 0)."""
    return -3.0 * s_eso, 3.0 * s_eso * s_eso, -s_eso ** 3


def discrete_gains(s_eso: float, period_s: float) -> tuple[float, float, float]:
    """Current-observer gains (l1, l2, l3) for continuous pole s_ESO (1/s, < 0) and sample period T (s)."""
    if not (s_eso < 0.0 and period_s > 0.0):
        raise ValueError(f"need s_eso < 0 and period_s > 0, got {s_eso}, {period_s}")
    b = math.exp(s_eso * period_s)
    t = period_s
    return 1.0 - b ** 3, 1.5 / t * (1.0 - b) ** 2 * (1.0 + b), (1.0 - b) ** 3 / (t * t)


class _AxisObserver:
    """What both observers share: z1 angle (rad), z2 rate (rad/s), z3 total disturbance f
    (rad/s^2); g0 input gain 1/J (1/(kg m^2)); s_eso observer pole (1/s, < 0); period_s sample
    period T (s), gains recomputed by set_period(); wrap: the angle wraps at +-pi (yaw)."""

    __slots__ = ("g0", "s_eso", "period_s", "wrap", "z1", "z2", "z3")

    def __init__(self, g0: float, s_eso: float, period_s: float, wrap: bool = False):
        self.g0 = g0
        self.s_eso = s_eso
        self.wrap = wrap
        self.period_s = 0.0
        self.set_period(period_s)
        self.z1 = self.z2 = self.z3 = 0.0

    def set_period(self, period_s: float) -> None:
        """Recompute the discrete gains for a new sample period T (s)."""
        self._set_gains(period_s)
        self.period_s = period_s

    def _set_gains(self, period_s: float) -> None:
        raise NotImplementedError

    def reset(self, z1: float = 0.0, z2: float = 0.0, z3: float = 0.0) -> None:
        self.z1, self.z2, self.z3 = z1, z2, z3


class DiscreteEso(_AxisObserver):
    """One axis' discrete third-order ESO measuring the angle only (the paper's).
    wrap: the innovation is wrapped and z1 kept in [-pi, pi)."""

    __slots__ = ("l1", "l2", "l3")

    def _set_gains(self, period_s: float) -> None:
        self.l1, self.l2, self.l3 = discrete_gains(self.s_eso, period_s)

    def update(self, y: float, u_applied: float, rate: float = 0.0) -> None:
        """One step: predict over the last period with the applied (saturated) u, correct with y(k).
        (rate is unused: the paper's observer measures the angle only.)"""
        t = self.period_s
        a = self.z3 + self.g0 * u_applied            # x2' over the last period
        zb1 = self.z1 + t * self.z2 + 0.5 * t * t * a
        zb2 = self.z2 + t * a
        e = y - zb1
        if self.wrap:
            e = (e + math.pi) % TWO_PI - math.pi
        self.z1 = zb1 + self.l1 * e
        self.z2 = zb2 + self.l2 * e
        self.z3 = self.z3 + self.l3 * e
        if self.wrap:
            self.z1 = (self.z1 + math.pi) % TWO_PI - math.pi


def rate_gains(s_eso: float, period_s: float) -> tuple[float, float]:
    """Current-observer gains (m1, m2) of the rate-measured observer: both error-dynamics
    eigenvalues at b = exp(s_ESO T). (I - M C) Phi has characteristic polynomial
    lambda^2 - (2 - m1 - m2 T) lambda + (1 - m1), so m1 = 1 - b^2, m2 = (1 - b)^2 / T."""
    if not (s_eso < 0.0 and period_s > 0.0):
        raise ValueError(f"need s_eso < 0 and period_s > 0, got {s_eso}, {period_s}")
    b = math.exp(s_eso * period_s)
    return 1.0 - b * b, (1.0 - b) ** 2 / period_s


class RateEso(_AxisObserver):
    """Gyro-aided ESO of one axis: z2 and z3 observed from the measured rate; z1 is the measured
    angle. Same interface as DiscreteEso, with the rate passed to update()."""

    __slots__ = ("m1", "m2")

    def _set_gains(self, period_s: float) -> None:
        self.m1, self.m2 = rate_gains(self.s_eso, period_s)

    def update(self, y: float, u_applied: float, rate: float = 0.0) -> None:
        """One step: predict the rate with the applied (saturated) u, correct with the measured rate."""
        zb2 = self.z2 + self.period_s * (self.z3 + self.g0 * u_applied)
        e = rate - zb2
        self.z2 = zb2 + self.m1 * e
        self.z3 = self.z3 + self.m2 * e
        self.z1 = (y + math.pi) % TWO_PI - math.pi if self.wrap else y
