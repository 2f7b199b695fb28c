"""The autopilot's rate loop as the plant of our attitude loop (`output.mode: rates`, PX4 >= 1.14).

In rates mode the companion commands body rates (SET_ATTITUDE_TARGET, attitude ignored) and the
autopilot's own rate controller tracks them. Seen from our attitude loop, per axis:

    x1' = x2,    x2' = (u - x2) / tau + f          (u: commanded body rate, rad/s)

the rate loop as a first-order lag with time constant tau (s, identified from a rate step in SITL:
bench/identify_rate_loop.py), and f (rad/s^2) what the lag does not explain: the motor fault, the
sloshing load, the lag model's own error. This is the paper's axis model (Eq. 18) with the input
gain g0 = 1/tau and a KNOWN state term -x2/tau, which the observers here model (model-assisted
ESO) instead of leaving it in f, so z3 still estimates the fault and load disturbance.

Law (Eq. 30 with the known term moved out of f): the closed loop x1'' = K_P e - K_D x2 of the
torque mode needs (u - x2)/tau + f = K_P e - K_D z2, i.e.

    u = z2 + tau (K_P e - K_D z2 - f^)  ==  ladrc_law(K_P, K_D, 1/tau, e, z2, f^ - z2/tau)

so the axis controller reuses its law with f^ - g0 z2 (control/attitude.py, rate_loop_tau_s).

Discrete observers (ZOH of the lag over one period T, alpha = exp(-T/tau), beta = 1 - alpha):
    Phi = [[1, tau beta, tau (T - tau beta)], [0, alpha, tau beta], [0, 0, 1]]
    Gam = [T - tau beta, beta, 0]
`RateLoopEso`: the angle is measured (the paper's ESO); current-observer gains L put all three
eigenvalues of (I - L C) Phi at b = exp(s_ESO T), solved from the characteristic polynomial,
which is affine in L (rank-one update of Phi).
`RateLoopRateEso`: the gyro rate is measured (the `observer: rate` option); (x2, f) observed with
Phi2 = [[alpha, tau beta], [0, 1]]: both eigenvalues at b for m1 = 1 - b^2/alpha,
m2 = (1 - b)^2 / (tau beta) (trace 2b, determinant b^2). As tau -> inf both reduce to the torque-
mode observers (control/eso.py) with g0 u -> u/tau.
Plain floats, no I/O.
"""
from __future__ import annotations

import math

from .eso import TWO_PI, _AxisObserver


def lag_transition(tau_s: float, period_s: float) -> tuple:
    """(Phi rows, Gam) of the rate-lag axis over one period (ZOH), for tau_s > 0, period_s > 0."""
    if not (tau_s > 0.0 and period_s > 0.0):
        raise ValueError(f"need tau_s > 0 and period_s > 0, got {tau_s}, {period_s}")
    t = period_s
    x = t / tau_s
    beta = -math.expm1(-x)                        # 1 - alpha without cancellation
    alpha = 1.0 - beta
    # T - tau beta = tau (x - beta): a series where the difference would cancel (tau >> T)
    c = x * x * (0.5 - x / 6.0 + x * x / 24.0) if x < 1e-3 else x - beta
    tb = tau_s * beta
    phi = ((1.0, tb, tau_s * tau_s * c), (0.0, alpha, tb), (0.0, 0.0, 1.0))
    gam = (tau_s * c, beta, 0.0)
    return phi, gam


def _charpoly3(m) -> tuple[float, float, float]:
    """(trace, sum of principal 2x2 minors, determinant) of a 3x3 matrix (rows)."""
    (a, b, c), (d, e, f), (g, h, i) = m
    c1 = a + e + i
    c2 = (a * e - b * d) + (a * i - c * g) + (e * i - f * h)
    c3 = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return c1, c2, c3


def _det3(m) -> float:
    return _charpoly3(m)[2]


def angle_lag_gains(s_eso: float, period_s: float, tau_s: float) -> tuple[float, float, float]:
    """Current-observer gains (l1, l2, l3) of the angle-measured rate-lag ESO: the three
    eigenvalues of (I - L C) Phi at b = exp(s_ESO T). s_eso (1/s) < 0."""
    if not (s_eso < 0.0 and period_s > 0.0):
        raise ValueError(f"need s_eso < 0 and period_s > 0, got {s_eso}, {period_s}")
    phi, _ = lag_transition(tau_s, period_s)
    r = phi[0]                                   # C Phi

    def coeffs(l):
        return _charpoly3([[phi[i][j] - l[i] * r[j] for j in range(3)] for i in range(3)])

    c0 = coeffs((0.0, 0.0, 0.0))
    cols = []
    for k in range(3):
        ck = coeffs(tuple(1.0 if j == k else 0.0 for j in range(3)))
        cols.append(tuple(ck[i] - c0[i] for i in range(3)))
    b = math.exp(s_eso * period_s)
    rhs = (3.0 * b - c0[0], 3.0 * b * b - c0[1], b ** 3 - c0[2])
    jac = [[cols[k][i] for k in range(3)] for i in range(3)]    # d c_i / d l_k
    d = _det3(jac)
    out = []
    for k in range(3):                            # Cramer's rule
        mk = [[rhs[i] if j == k else jac[i][j] for j in range(3)] for i in range(3)]
        out.append(_det3(mk) / d)
    return out[0], out[1], out[2]


def rate_lag_gains(s_eso: float, period_s: float, tau_s: float) -> tuple[float, float]:
    """Current-observer gains (m1, m2) of the rate-measured rate-lag ESO: both eigenvalues at b."""
    if not (s_eso < 0.0 and period_s > 0.0):
        raise ValueError(f"need s_eso < 0 and period_s > 0, got {s_eso}, {period_s}")
    phi, _ = lag_transition(tau_s, period_s)
    alpha, tb = phi[1][1], phi[1][2]
    b = math.exp(s_eso * period_s)
    return 1.0 - b * b / alpha, (1.0 - b) ** 2 / tb


class RateLoopEso(_AxisObserver):
    """Angle-measured ESO on the rate-lag model. g0 = 1/tau (1/s); u_applied = the commanded
    (saturated) body rate, rad/s. Same interface as eso.DiscreteEso."""

    __slots__ = ("l1", "l2", "l3", "p01", "p02", "p11", "p12", "g0_", "g1_")

    def _set_gains(self, period_s: float) -> None:
        tau = 1.0 / self.g0
        self.l1, self.l2, self.l3 = angle_lag_gains(self.s_eso, period_s, tau)
        phi, gam = lag_transition(tau, period_s)
        self.p01, self.p02, self.p11, self.p12 = phi[0][1], phi[0][2], phi[1][1], phi[1][2]
        self.g0_, self.g1_ = gam[0], gam[1]

    def update(self, y: float, u_applied: float, rate: float = 0.0) -> None:
        """Predict over the last period with the commanded rate u, correct with the angle y."""
        z2, z3 = self.z2, self.z3
        zb1 = self.z1 + self.p01 * z2 + self.p02 * z3 + self.g0_ * u_applied
        zb2 = self.p11 * z2 + self.p12 * z3 + self.g1_ * u_applied
        e = y - zb1
        if self.wrap:
            e = (e + math.pi) % TWO_PI - math.pi
        self.z1 = zb1 + self.l1 * e
        self.z2 = zb2 + self.l2 * e
        self.z3 = z3 + self.l3 * e
        if self.wrap:
            self.z1 = (self.z1 + math.pi) % TWO_PI - math.pi


class RateLoopRateEso(_AxisObserver):
    """Gyro-aided ESO on the rate-lag model: (z2, z3) from the measured rate, z1 = the measured
    angle. Same interface as eso.RateEso."""

    __slots__ = ("m1", "m2", "alpha", "tb", "beta")

    def _set_gains(self, period_s: float) -> None:
        tau = 1.0 / self.g0
        self.m1, self.m2 = rate_lag_gains(self.s_eso, period_s, tau)
        phi, gam = lag_transition(tau, period_s)
        self.alpha, self.tb, self.beta = phi[1][1], phi[1][2], gam[1]

    def update(self, y: float, u_applied: float, rate: float = 0.0) -> None:
        """Predict the rate with the commanded rate u, correct with the measured rate."""
        zb2 = self.alpha * self.z2 + self.tb * self.z3 + self.beta * u_applied
        e = rate - zb2
        self.z2 = zb2 + self.m1 * e
        self.z3 = self.z3 + self.m2 * e
        self.z1 = (y + math.pi) % TWO_PI - math.pi if self.wrap else y
