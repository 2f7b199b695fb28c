"""PX4-style cascaded attitude control: quaternion-error P -> body-rate PID (normalised torque).

Attitude (PX4 AttitudeControl): roll/pitch first via the reduced attitude (tilt only), yaw blended
in with weight yaw_w; q_e = q^-1 q_d, rate_sp = 2 sign(w_e) vec(q_e) .* K_att, limited to rate_max.
Rate (PX4 RateControl): u = K_P e + I - K_D d(omega)/dt + K_FF omega_sp, e = omega_sp - omega,
integral with PX4's large-error attenuation and anti-windup (no integration further into saturation,
clamped to int_lim). Output: normalised roll/pitch/yaw in [-1, 1] (docs/architecture.md).
Gains are tuned for this airframe (J 2.28/2.28/3.857 kg m^2, 1.0 = 125.6 N m roll/pitch, 4 N m yaw):
rate-loop crossover ~ 14 rad/s roll/pitch (motor lag T_m = 0.02 s), attitude ~ 4.5 rad/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .quaternion import dcm_z, from_two_vectors, qcanonical, qconj, qmul


@dataclass(frozen=True)
class AttitudeGains:
    """PX4 MC_* parameters (per axis roll, pitch, yaw). Rates rad/s, outputs normalised torque."""

    att_p: tuple = (4.5, 4.5, 1.5)              # MC_ROLL_P, MC_PITCH_P, MC_YAW_P, 1/s
    yaw_weight: float = 0.4                      # MC_YAW_WEIGHT
    rate_max: tuple = (1.5, 1.5, 0.8)           # MC_*RATE_MAX, rad/s
    rate_p: tuple = (0.25, 0.25, 1.2)            # MC_*RATE_P, per rad/s
    rate_i: tuple = (0.25, 0.25, 0.3)            # MC_*RATE_I, per rad
    rate_d: tuple = (0.004, 0.004, 0.0)          # MC_*RATE_D, per rad/s^2
    rate_ff: tuple = (0.0, 0.0, 0.0)             # MC_*RATE_FF
    int_lim: tuple = (0.3, 0.3, 0.3)             # MC_*R_INT_LIM, normalised torque
    dgyro_cutoff_hz: float = 30.0                # IMU_DGYRO_CUTOFF, derivative low-pass, Hz


def attitude_rate_setpoint(q, q_sp, g: AttitudeGains, yaw_rate_ff: float = 0.0):
    """PX4 attitude P on the quaternion error -> body rate setpoint (p, q, r) rad/s."""
    e_z, e_z_d = dcm_z(q), dcm_z(q_sp)
    qd_red = from_two_vectors(e_z, e_z_d)
    if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
        qd_red = q_sp  # 180 deg tilt error: the reduced attitude is ill-defined
    else:
        qd_red = qmul(qd_red, q)  # world-frame reduced desired attitude
    q_mix = qcanonical(qmul(qconj(qd_red), q_sp))
    w = min(1.0, max(-1.0, q_mix[0]))
    z = min(1.0, max(-1.0, q_mix[3]))
    yw = g.yaw_weight
    qd = qmul(qd_red, (math.cos(yw * math.acos(w)), 0.0, 0.0, math.sin(yw * math.asin(z))))
    qe = qcanonical(qmul(qconj(q), qd))
    out = []
    for i in range(3):
        r = 2.0 * qe[i + 1] * g.att_p[i]
        if i == 2:
            r += yaw_rate_ff
        lim = g.rate_max[i]
        out.append(lim if r > lim else -lim if r < -lim else r)
    return tuple(out)


class RateController:
    """Body-rate PID with anti-windup; plain floats, no clock (dt passed in)."""

    def __init__(self, gains: AttitudeGains):
        self.g = gains
        self.integral = [0.0, 0.0, 0.0]
        self._rate_prev = None
        self._accel_f = [0.0, 0.0, 0.0]
        self.last_output = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.integral = [0.0, 0.0, 0.0]
        self._rate_prev = None
        self._accel_f = [0.0, 0.0, 0.0]

    def step(self, rate, rate_sp, dt: float, landed: bool = False):
        """rate, rate_sp: (p, q, r) rad/s -> normalised torque (roll, pitch, yaw) in [-1, 1].
        landed: the integrators hold (PX4 RateControl::update integrates only when not landed,
        with MulticopterRateControl passing maybe_landed || landed)."""
        g = self.g
        if self._rate_prev is None or dt <= 0.0:
            accel = (0.0, 0.0, 0.0)
        else:
            a = dt / (dt + 1.0 / (2.0 * math.pi * g.dgyro_cutoff_hz))
            for i in range(3):
                raw = (rate[i] - self._rate_prev[i]) / dt
                self._accel_f[i] += a * (raw - self._accel_f[i])
            accel = self._accel_f
        self._rate_prev = (rate[0], rate[1], rate[2])
        out = []
        for i in range(3):
            e = rate_sp[i] - rate[i]
            u = g.rate_p[i] * e + self.integral[i] - g.rate_d[i] * accel[i] + g.rate_ff[i] * rate_sp[i]
            u_sat = 1.0 if u > 1.0 else -1.0 if u < -1.0 else u
            # anti-windup: stop integrating into saturation; attenuate for large errors (PX4)
            if not landed and not ((u >= 1.0 and e > 0.0) or (u <= -1.0 and e < 0.0)):
                f = e / math.radians(400.0)
                f = max(0.0, 1.0 - f * f)
                lim = g.int_lim[i]
                v = self.integral[i] + f * g.rate_i[i] * e * dt
                self.integral[i] = lim if v > lim else -lim if v < -lim else v
            out.append(u_sat)
        self.last_output = tuple(out)
        return self.last_output


class AttitudeController:
    """Cascade: attitude quaternion setpoint (or direct rate setpoint) -> normalised torque."""

    def __init__(self, gains: AttitudeGains | None = None):
        self.gains = gains or AttitudeGains()
        self.rate = RateController(self.gains)
        self.last_rate_sp = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.rate.reset()

    def step_attitude(self, q, rates, q_sp, dt: float, yaw_rate_ff: float = 0.0, landed: bool = False):
        self.last_rate_sp = attitude_rate_setpoint(q, q_sp, self.gains, yaw_rate_ff)
        return self.rate.step(rates, self.last_rate_sp, dt, landed)

    def step_rates(self, rates, rate_sp, dt: float, landed: bool = False):
        self.last_rate_sp = tuple(rate_sp)
        return self.rate.step(rates, rate_sp, dt, landed)
