"""Motor model (Table 1 motor curve, first-order lag) as pure functions of plain floats.

Steady speed omega_ss = C_R*sigma + omega_b (sigma in [0, 1]), lag d(omega)/dt = (omega_ss - omega)/T_m,
thrust c_T*omega^2 (N), drag torque C_m*omega^2 (N m). Disarmed: omega_ss = 0 (motor off);
armed with sigma = 0: omega_ss = omega_b (idle). Faults (Eq. 13) are applied in faults.py.
Torque-limited speed loop (airframe motor_model: torque_limited): the shaft torque the lag asks
for, Q = J_m d(omega)/dt + C_m omega^2, is held inside [-Q_brake, Q_max] (docs/plant.md "Motors");
dynamics.py inlines ``torque_limited_rate``.
"""
from __future__ import annotations

import math


def clean_throttle(sigma: float) -> float:
    """Throttle clipped to [0, 1]; NaN (or anything non-numeric-finite) -> 0."""
    try:
        s = float(sigma)
    except (TypeError, ValueError):
        return 0.0
    if s != s:  # NaN
        return 0.0
    return 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)


def steady_speed(sigma: float, gain_rad_s: float, idle_rad_s: float) -> float:
    """omega_ss = C_R*sigma + omega_b, rad/s (Table 1 motor curve), sigma already clean."""
    return gain_rad_s * sigma + idle_rad_s


def throttle_for_speed(omega: float, gain_rad_s: float, idle_rad_s: float) -> float:
    """Inverse of the motor curve, unclipped: sigma = (omega - omega_b)/C_R."""
    return (omega - idle_rad_s) / gain_rad_s


def throttle_for_thrust(thrust_n: float, thrust_coeff: float, gain_rad_s: float,
                        idle_rad_s: float) -> float:
    """sigma = (sqrt(F/c_T) - omega_b)/C_R clipped to [0, 1] (docs/architecture.md mixer inverse)."""
    omega = math.sqrt(max(thrust_n, 0.0) / thrust_coeff)
    return clean_throttle((omega - idle_rad_s) / gain_rad_s)


def lag_rate(omega: float, omega_ss: float, time_constant_s: float) -> float:
    """d(omega)/dt of the first-order motor lag, rad/s^2."""
    return (omega_ss - omega) / time_constant_s


def shaft_torque(omega: float, domega_dt: float, rotor_inertia: float, drag_coeff: float) -> float:
    """Q = J_m d(omega)/dt + C_m omega^2: torque the motor puts on its rotor (and, reversed, on the
    airframe), N m."""
    return rotor_inertia * domega_dt + rotor_drag_torque(omega, drag_coeff)


def torque_limited_rate(omega: float, omega_ss: float, time_constant_s: float, rotor_inertia: float,
                        drag_coeff: float, torque_max_nm: float, brake_max_nm: float) -> float:
    """d(omega)/dt of the lag with its shaft torque held in [-brake_max, torque_max], rad/s^2."""
    drag = rotor_drag_torque(omega, drag_coeff)
    q = rotor_inertia * (omega_ss - omega) / time_constant_s + drag
    q = torque_max_nm if q > torque_max_nm else (-brake_max_nm if q < -brake_max_nm else q)
    return (q - drag) / rotor_inertia


def lag_exact(omega: float, omega_ss: float, time_constant_s: float, dt: float) -> float:
    """Exact solution of the lag over dt with omega_ss held (reference for tests)."""
    return omega_ss + (omega - omega_ss) * math.exp(-dt / time_constant_s)


def rotor_thrust(omega: float, thrust_coeff: float) -> float:
    """F = c_T*omega^2, N."""
    return thrust_coeff * omega * omega


def rotor_drag_torque(omega: float, drag_coeff: float) -> float:
    """|T_yaw| = C_m*omega^2, N m (sign from the spin direction, see dynamics.py)."""
    return drag_coeff * omega * omega
