"""IMU and attitude estimate as PX4 delivers them to a controller (pure: time passed in, no clock).

Per sample at time t (s), from the true rates (rad/s), specific force (m/s^2) and attitude:
- IMU delay: the sample taken at t - delay_s (the newest one at or before it) is what is seen;
- range: gyro clipped to +-gyro_range (PX4 IMUs: +-2000 deg/s), accel per axis to +-accel_range
  (+-16 g), after bias and noise (sensors.py adds those);
- low-pass, first order, exact for the sample interval: y += (1 - exp(-2 pi f_c dt))(u - y) at
  IMU_GYRO_CUTOFF / IMU_ACCEL_CUTOFF (PX4 sensors/vehicle_angular_velocity uses a second-order
  Butterworth at the same cutoff; the first order keeps the lag 1/(2 pi f_c) hand-checkable);
- attitude: a complementary filter integrates the unfiltered (delayed, clipped, noisy) gyro and
  is pulled to the aided reference (the delayed true attitude, standing for what accelerometer,
  magnetometer and GPS give EKF2) at rate 1/tau:
      q_hat' = 1/2 q_hat (x) (omega_gyro + e/tau),  e = 2 sign(w) vec(q_hat^-1 (x) q_ref).
  With an ideal gyro the estimate is the attitude delay_s ago (lag = delay_s); a gyro bias b
  leaves 2 sin(theta/2) = |b| tau; a rate r past the range r_max (one axis) leaves
  2 sin(theta/2) = (r - r_max) tau behind the delayed attitude.
"""
from __future__ import annotations

import math
from collections import deque


def lowpass_gain(cutoff_hz: float, dt: float) -> float:
    """Exact first-order discrete gain 1 - exp(-2 pi f_c dt) (1 when the cutoff is 0 = off)."""
    if cutoff_hz <= 0.0:
        return 1.0
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)


def clip(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


def quat_mul(a, b) -> tuple:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def quat_error_vector(q_hat, q_ref) -> tuple:
    """e = 2 sign(w) vec(q_hat^-1 (x) q_ref): body-frame rotation from q_hat to q_ref, rad
    (|e| = 2 sin(theta/2))."""
    w, x, y, z = quat_mul((q_hat[0], -q_hat[1], -q_hat[2], -q_hat[3]), q_ref)
    s = 2.0 if w >= 0.0 else -2.0
    return (s * x, s * y, s * z)


def integrate_quat(q, rate, dt: float) -> tuple:
    """q (x) exp(rate dt / 2), normalised (rate body-frame rad/s)."""
    wx, wy, wz = rate
    n = math.sqrt(wx * wx + wy * wy + wz * wz)
    if n * dt < 1e-12:
        return q
    h = 0.5 * n * dt
    s = math.sin(h) / n
    out = quat_mul(q, (math.cos(h), wx * s, wy * s, wz * s))
    m = math.sqrt(sum(c * c for c in out))
    return tuple(c / m for c in out)


class DelayLine:
    """Samples (t, value) held so that ``at(t)`` returns the newest one taken at or before t."""

    def __init__(self):
        self._buf: deque = deque()

    def push(self, t: float, value) -> None:
        self._buf.append((t, value))

    def at(self, t: float):
        buf = self._buf
        while len(buf) > 1 and buf[1][0] <= t + 1e-9:
            buf.popleft()
        return buf[0][1]


class AttitudeEstimator:
    """Delayed, clipped, low-passed IMU and a complementary attitude filter (module docstring).

    ``step(t, gyro, accel, quat_ref)``: gyro/accel already biased and noisy but not delayed or
    clipped; quat_ref the true attitude. -> (quat_hat, rates_filtered, accel_filtered)."""

    def __init__(self, delay_s: float, gyro_range_rad_s: float, accel_range_m_s2: float,
                 gyro_cutoff_hz: float, accel_cutoff_hz: float, time_constant_s: float):
        self.delay_s = float(delay_s)
        self.gyro_range, self.accel_range = float(gyro_range_rad_s), float(accel_range_m_s2)
        self.gyro_cutoff, self.accel_cutoff = float(gyro_cutoff_hz), float(accel_cutoff_hz)
        self.inv_tau = 1.0 / float(time_constant_s)
        self._line = DelayLine()
        self._t = None
        self.q_hat = None
        self.rates = (0.0, 0.0, 0.0)
        self.accel = (0.0, 0.0, 0.0)
        self._g, self._q_ref = (0.0, 0.0, 0.0), None     # the previous sample's gyro, reference

    def step(self, t: float, gyro, accel, quat_ref) -> tuple:
        self._line.push(t, (tuple(gyro), tuple(accel), tuple(quat_ref)))
        g, a, q_ref = self._line.at(t - self.delay_s)
        gr, ar = self.gyro_range, self.accel_range
        g = (clip(g[0], gr), clip(g[1], gr), clip(g[2], gr))
        a = (clip(a[0], ar), clip(a[1], ar), clip(a[2], ar))
        if self._t is None:             # first sample: start on the reference, filters settled
            self._t, self.q_hat, self.rates, self.accel = t, q_ref, g, a
            self._g, self._q_ref = g, q_ref
            return self.q_hat, self.rates, self.accel
        dt = t - self._t
        if dt <= 0.0:
            return self.q_hat, self.rates, self.accel
        self._t = t
        # over (t - dt, t]: the gyro's trapezoid, the correction from the interval's start (where
        # q_hat and the reference belong to the same time)
        e = quat_error_vector(self.q_hat, self._q_ref)
        k, gp = self.inv_tau, self._g
        self.q_hat = integrate_quat(self.q_hat, (0.5 * (gp[0] + g[0]) + k * e[0],
                                                 0.5 * (gp[1] + g[1]) + k * e[1],
                                                 0.5 * (gp[2] + g[2]) + k * e[2]), dt)
        self._g, self._q_ref = g, q_ref
        kg, ka = lowpass_gain(self.gyro_cutoff, dt), lowpass_gain(self.accel_cutoff, dt)
        r, f = self.rates, self.accel
        self.rates = tuple(y + kg * (u - y) for y, u in zip(r, g))
        self.accel = tuple(y + ka * (u - y) for y, u in zip(f, a))
        return self.q_hat, self.rates, self.accel
