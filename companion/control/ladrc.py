"""Linear ADRC control law (Eq. 30) and its bandwidth tuning (Eqs. 26-27). Pure functions."""
from __future__ import annotations

from typing import NamedTuple


class LadrcTuning(NamedTuple):
    s_cl: float     # closed-loop pole, 1/s (< 0)
    s_eso: float    # observer pole, 1/s (< 0)
    kp: float       # K_P = s_CL^2, 1/s^2
    kd: float       # K_D = -2 s_CL, 1/s


def bandwidth_tuning(settle_time_s: float, k_eso: float) -> LadrcTuning:
    """Eqs. 26-27: s_CL = -6/T_settle, s_ESO = k_eso * s_CL, K_P = s_CL^2, K_D = -2 s_CL."""
    if settle_time_s <= 0 or k_eso <= 0:
        raise ValueError(f"need settle_time_s > 0 and k_eso > 0, got {settle_time_s}, {k_eso}")
    s_cl = -6.0 / settle_time_s
    return LadrcTuning(s_cl, k_eso * s_cl, s_cl * s_cl, -2.0 * s_cl)


def ladrc_law(kp: float, kd: float, g0: float, error: float, z2: float, f_hat: float) -> float:
    """Eq. 30: u = (K_P (x_d - z1) - K_D z2 - f^) / g0.

    error = x_d - z1 (rad; wrapped by the caller for yaw), z2 rate estimate (rad/s),
    f_hat disturbance estimate (rad/s^2), g0 = 1/J. Returns torque, N m (unsaturated).
    """
    return (kp * error - kd * z2 - f_hat) / g0
