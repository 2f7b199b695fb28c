"""Quad-X mixer: normalised roll/pitch/yaw/thrust -> per-motor thrust (N) -> throttle sigma.

Contract (docs/architecture.md): thrust 1.0 = 4 F_max, roll/pitch 1.0 = 2 l F_max, yaw 1.0 = k_y.
    F_i = T/4 + s_r,i tau_r/(4l) + s_p,i tau_p/(4l) + s_y,i tau_y/(4k)        (inverse of Eq. 1)
    s_r = (-1, +1, +1, -1), s_p = (+1, -1, +1, -1), s_y = (+1, +1, -1, -1)
Saturation, PX4 airmode disabled (MultirotorMixer::mix_airmode_disabled): roll/pitch are kept,
collective thrust is only ever reduced to fit the top; if the bottom still saturates, roll/pitch
are scaled down together; yaw is added last and shed first (scaled to what fits).
Throttle: invert the steady-state motor curve sigma = (sqrt(F/c_T) - omega_b)/C_R, clipped to [0, 1].
"""
from __future__ import annotations

import math

S_ROLL = (-1.0, 1.0, 1.0, -1.0)
S_PITCH = (1.0, -1.0, 1.0, -1.0)
S_YAW = (1.0, 1.0, -1.0, -1.0)


class QuadXMixer:
    """Plain-float mixer for one airframe (anything with the Airframe attributes below)."""

    def __init__(self, airframe):
        self.f_max_n = float(airframe.max_thrust_n)                    # F_max, one motor, N
        self.arm_m = float(airframe.moment_arm_m)                      # l, m
        self.k_m = float(airframe.yaw_moment_per_thrust_m)             # k = C_m/c_T, m
        self.c_t = float(airframe.thrust_coeff)                        # c_T, N/(rad/s)^2
        self.gain_rad_s = float(airframe.motor_gain_rad_s)             # C_R, rad/s
        self.idle_rad_s = float(airframe.motor_idle_rad_s)             # omega_b, rad/s
        self.thrust_max_n = 4.0 * self.f_max_n                         # thrust 1.0, N
        self.rp_torque_max_nm = 2.0 * self.arm_m * self.f_max_n        # roll/pitch 1.0, N m
        self.yaw_torque_max_nm = float(airframe.yaw_torque_limit_nm)   # yaw 1.0, N m
        self.last_yaw_scale = 1.0   # fraction of the yaw demand that fitted (1 = none shed)
        self.last_rp_scale = 1.0    # fraction of roll/pitch that fitted

    def motor_thrusts(self, roll: float, pitch: float, yaw: float, thrust: float) -> list[float]:
        """Normalised demand (clipped to its range; NaN -> 0) -> 4 motor thrusts in [0, F_max], N."""
        roll, pitch, yaw = _clip(roll, -1.0, 1.0), _clip(pitch, -1.0, 1.0), _clip(yaw, -1.0, 1.0)
        thrust = _clip(thrust, 0.0, 1.0)
        fmax = self.f_max_n
        rp_per_motor = self.rp_torque_max_nm / (4.0 * self.arm_m)   # N per unit roll or pitch
        rp = [(S_ROLL[i] * roll + S_PITCH[i] * pitch) * rp_per_motor for i in range(4)]
        yw = [S_YAW[i] * yaw * self.yaw_torque_max_nm / (4.0 * self.k_m) for i in range(4)]
        rp_hi, rp_lo = max(rp), min(rp)
        rp_scale = 1.0
        if rp_hi - rp_lo > fmax:                     # cannot fit at any collective: scale roll/pitch
            rp_scale = fmax / (rp_hi - rp_lo)
            rp_hi, rp_lo = rp_hi * rp_scale, rp_lo * rp_scale
        c = thrust * self.thrust_max_n / 4.0
        if c + rp_hi > fmax:                         # top saturated: reduce collective only
            c = fmax - rp_hi
        if c + rp_lo < 0.0:                          # bottom saturated: never raise thrust (airmode off)
            s = c / -rp_lo
            rp_scale *= s
            rp_hi, rp_lo = rp_hi * s, rp_lo * s
        f = [c + rp_scale * v for v in rp]
        y_scale = 1.0                                 # shed yaw first: largest fraction that fits
        for fi, yi in zip(f, yw):
            if yi > 0.0 and fi + yi > fmax:
                y_scale = min(y_scale, max(0.0, fmax - fi) / yi)
            elif yi < 0.0 and fi + yi < 0.0:
                y_scale = min(y_scale, max(0.0, fi) / -yi)
        self.last_yaw_scale, self.last_rp_scale = y_scale, rp_scale
        return [_clip(fi + y_scale * yi, 0.0, fmax) for fi, yi in zip(f, yw)]

    def throttle(self, thrust_n: float) -> float:
        """Steady-state motor curve inverted: thrust N -> sigma in [0, 1]."""
        return thrust_to_throttle(thrust_n, self.c_t, self.idle_rad_s, self.gain_rad_s)

    def mix(self, roll: float, pitch: float, yaw: float, thrust: float) -> list[float]:
        """Normalised demand -> 4 throttles sigma in [0, 1] (motor order 1..4)."""
        return [self.throttle(f) for f in self.motor_thrusts(roll, pitch, yaw, thrust)]

    def body_wrench(self, thrusts_n) -> tuple[float, float, float, float]:
        """Eq. 1 forward: motor thrusts -> (collective N, tau_roll, tau_pitch, tau_yaw N m)."""
        f1, f2, f3, f4 = thrusts_n
        return (f1 + f2 + f3 + f4, self.arm_m * (f2 + f3 - f1 - f4), self.arm_m * (f1 + f3 - f2 - f4),
                self.k_m * (f1 + f2 - f3 - f4))


def thrust_to_throttle(thrust_n: float, c_t: float, idle_rad_s: float, gain_rad_s: float) -> float:
    """sigma = (sqrt(F/c_T) - omega_b)/C_R clipped to [0, 1]; 0 for F <= 0 or NaN."""
    if not thrust_n > 0.0:
        return 0.0
    return _clip((math.sqrt(thrust_n / c_t) - idle_rad_s) / gain_rad_s, 0.0, 1.0)


def _clip(x: float, lo: float, hi: float) -> float:
    if x != x:  # NaN
        return 0.0 if lo <= 0.0 <= hi else lo
    return lo if x < lo else hi if x > hi else x
