"""Hover-thrust estimator: PX4's ZeroOrderHoverThrustEkf (src/modules/mc_hover_thrust_estimator/
zero_order_hover_thrust_ekf.cpp/.hpp), fed as MulticopterHoverThrustEstimator.cpp feeds it: armed,
in the air, 0.001 < dt < 1 s, the vertical acceleration (up positive, m/s^2) and the vertical
component of the applied collective thrust (normalised, up positive).

One state, the hover thrust h (constant model), measurement a_z = g T / h - g:
    predict:  P += q dt^2                                   (q = HTE_HT_NOISE^2)
    H = -g T / h^2,  S = max(H P H + R, R),  innov = a_z - (g T / h - g),  K = P H / S
    gate:     innov^2 / (gate^2 S) < 1 -> h = clip(h + K innov, 0.1, 0.9), P = clip((1 - K H) P, 1e-10, 1)
              else, when the low-passed signed test ratio exceeds 0.2, P += 1e3 q dt (recovery)
    R adapts: R = clip((1 - a) R + a ((res - res_lpf)^2 + H P H), 1, 400), a = dt/(2 s + dt)
The measurement noise is scaled by max(|vz| - HTE_VZ_THR + 1, 1)^2 (the drag / prop-wash guard).
Why the plant needs it: its AUTO.LAND and loiter feed the vertical-speed loop a hover thrust; the
nominal m g / (4 F_max) is 18 % short with two motors at 80 % gain (scenario 2), and the slow
vertical integrator then let AUTO.LAND descend at ~1.1 m/s instead of MPC_LAND_SPEED.
"""
from __future__ import annotations

import math

G = 9.80665
NOISE_LEARNING_TC_S = 2.0     # _noise_learning_time_constant
LPF_TC_S = 1.0                # _lpf_time_constant
ACC_VAR_INIT = 5.0            # resetAccelNoise(), (m/s^2)^2


class HoverThrustEstimator:
    def __init__(self, hover_thrust: float, ht_noise: float = 0.0036, acc_gate: float = 3.0,
                 ht_err_init: float = 0.1, vz_thr_m_s: float = 2.0):
        self.q = ht_noise * ht_noise
        self.gate = acc_gate
        self.ht_err_init = ht_err_init
        self.vz_thr = vz_thr_m_s
        self.reset(hover_thrust)

    def reset(self, hover_thrust: float) -> None:
        """Disarmed: the estimate restarts from hover_thrust (PX4: MPC_THR_HOVER)."""
        self.hover_thrust = min(max(hover_thrust, 0.1), 0.9)
        self.var = self.ht_err_init * self.ht_err_init
        self.acc_var = ACC_VAR_INIT
        self.residual_lpf = 0.0
        self.ratio_lpf = 0.0

    def update(self, dt: float, acc_up_m_s2: float, thrust_up: float, vz_m_s: float = 0.0) -> float:
        """One fusion step -> the hover thrust estimate (normalised)."""
        if not (0.001 < dt < 1.0) or not (math.isfinite(acc_up_m_s2) and math.isfinite(thrust_up)):
            return self.hover_thrust
        self.var += self.q * dt * dt
        h = self.hover_thrust
        scale = max(abs(vz_m_s) - self.vz_thr + 1.0, 1.0)
        r = self.acc_var * scale * scale
        hh = -G * thrust_up / (h * h)
        s = max(hh * self.var * hh + r, r)
        innov = acc_up_m_s2 - (G * thrust_up / h - G)
        k = self.var * hh / s
        ratio = innov * innov / (self.gate * self.gate * s)
        residual = innov
        if ratio < 1.0:
            self.hover_thrust = min(max(h + k * innov, 0.1), 0.9)
            self.var = min(max((1.0 - k * hh) * self.var, 1e-10), 1.0)
            residual = acc_up_m_s2 - (G * thrust_up / self.hover_thrust - G)
        elif abs(self.ratio_lpf) > 0.2:
            self.var += 1e3 * self.q * dt
        a = dt / (LPF_TC_S + dt)
        self.residual_lpf = (1.0 - a) * self.residual_lpf + a * residual
        signed = math.copysign(min(ratio, 1.0), innov)
        self.ratio_lpf = (1.0 - a) * self.ratio_lpf + a * signed
        a = dt / (NOISE_LEARNING_TC_S + dt)
        nb = residual - self.residual_lpf
        self.acc_var = min(max((1.0 - a) * self.acc_var + a * (nb * nb + hh * self.var * hh), 1.0), 400.0)
        return self.hover_thrust
