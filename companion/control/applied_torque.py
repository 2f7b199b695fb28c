"""The torque the autopilot's mixer actually applied, rebuilt from its motor outputs.

When motors saturate, the autopilot's mixer sheds yaw and scales roll/pitch (PX4
MultirotorMixer, airmode off); the companion's own per-axis box limit does not see that. The
ESO must be fed the control really applied (design notes §5, anti-windup), so the flight loop
rebuilds it from ACTUATOR_OUTPUT_STATUS with the airframe's mixer geometry. A motor's *fault*
(Eq. 13) is not in the outputs: it stays in the disturbance f the observer estimates.

Model (docs/control.md "Observer input"), PX4 quad X, motors 1 FR, 2 RL, 3 FL, 4 RR:
    sigma_i = (raw_i - raw_min) / (raw_max - raw_min)                 output -> throttle [0, 1]
    F_i     = F_max ((1 - r) sigma_i + r)^2                           steady speed C_R sigma + w_b, F = c_T w^2
    tau_roll = l (F2 + F3 - F1 - F4), tau_pitch = l (F1 + F3 - F2 - F4),
    tau_yaw  = k (F1 + F2 - F3 - F4)                                   Eq. 1
with r = w_b/(C_R + w_b) (idle speed fraction), l the roll/pitch arm, k = C_m/c_T.
Pure, plain floats.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

# a raw output this far outside [raw_min, raw_max] (as a fraction of the range) is not a throttle
OUTPUT_TOLERANCE = 0.05


class MotorOutputModel:
    """mixer: params.MixerParams; motor_thrust_max_n: one motor's thrust at full throttle (N)."""

    __slots__ = ("f_max", "r", "arm", "k", "lo", "span")

    def __init__(self, mixer, motor_thrust_max_n: float):
        self.f_max = float(motor_thrust_max_n)
        self.r = float(mixer.idle_speed_fraction)
        self.arm = float(mixer.arm_m)
        self.k = float(mixer.yaw_moment_per_thrust_m)
        self.lo = float(mixer.output_range[0])
        self.span = float(mixer.output_range[1]) - self.lo

    def thrusts(self, outputs: Sequence[float]) -> Optional[tuple]:
        """Four raw motor outputs -> four thrusts (N), or None if they are not four throttles."""
        if len(outputs) < 4:
            return None
        lo, span, r, fm = self.lo, self.span, self.r, self.f_max
        out = []
        for i in range(4):
            s = (outputs[i] - lo) / span
            if not (-OUTPUT_TOLERANCE <= s <= 1.0 + OUTPUT_TOLERANCE):   # NaN fails too
                return None
            s = 0.0 if s < 0.0 else 1.0 if s > 1.0 else s
            w = (1.0 - r) * s + r
            out.append(fm * w * w)
        return tuple(out)

    def torque(self, outputs: Sequence[float]) -> Optional[tuple]:
        """Four raw motor outputs -> applied (roll, pitch, yaw) torque (N m), or None."""
        f = self.thrusts(outputs)
        return None if f is None else self.torque_of(f)

    def torque_of(self, f: Sequence[float]) -> tuple:
        """Four motor thrusts (N) -> applied (roll, pitch, yaw) torque (N m)."""
        f1, f2, f3, f4 = f
        return (self.arm * (f2 + f3 - f1 - f4), self.arm * (f1 + f3 - f2 - f4),
                self.k * (f1 + f2 - f3 - f4))


def is_fresh(outputs_t_s: float, sample_t_s: float, period_s: float) -> bool:
    """The outputs belong to this state sample's tick: within half a loop period of it."""
    return math.isfinite(outputs_t_s) and abs(outputs_t_s - sample_t_s) <= 0.5 * period_s + 1e-6
