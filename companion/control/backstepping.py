"""Backstepping laws (Section 4, Eqs. 43-63; design notes §7). Pure functions.

Errors (Eqs. 50-51): e1 = x1 - x_d, e2 = e1' + k1 e1 with e1' = z2 - x_d'.

`eq60_law` is Eq. 60 as printed. Substituted into x2' = f + g0 u with f^ = f it gives
    e1'' - a e1' - c e1 = -(k3/k2) f,   a = (k3 - 1)/k2 - k1,   c = k1 k3/k2 - 2 k1^2
so -(k3/k2) f stays uncancelled and the loop is stable only when a < 0 and c < 0, i.e.
k1 k2 > k3 - 1 and k3 < 2 k1 k2. `closed_loop_poles` gives the roots of s^2 - a s - c.

`sound_law` is the textbook backstepping for the same errors (V = e1^2/2 + e2^2/2):
    u = (1/g0) (-f^ + x_d'' - e1 - k1 e1' - k2 e2)  =>  e2' = -e1 - k2 e2,
    V' = -k1 e1^2 - k2 e2^2, closed loop s^2 + (k1 + k2) s + (1 + k1 k2), stable for all k1, k2 > 0.
"""
from __future__ import annotations

import cmath


def eq60_characteristic(k1: float, k2: float, k3: float) -> tuple[float, float, float]:
    """Coefficients (1, -a, -c) of the Eq. 60 closed loop's characteristic polynomial in e1."""
    a = (k3 - 1.0) / k2 - k1
    c = k1 * k3 / k2 - 2.0 * k1 * k1
    return 1.0, -a, -c


def closed_loop_poles(k1: float, k2: float, k3: float) -> tuple[complex, complex]:
    """Poles (1/s) of the Eq. 60 loop x2' = f + g0 u with f^ = f, x_d constant."""
    _, b, c = eq60_characteristic(k1, k2, k3)
    r = cmath.sqrt(b * b - 4.0 * c)
    return (-b + r) / 2.0, (-b - r) / 2.0


def sound_closed_loop_poles(k1: float, k2: float) -> tuple[complex, complex]:
    """Poles (1/s) of the sound law's loop: roots of s^2 + (k1 + k2) s + (1 + k1 k2)."""
    b, c = k1 + k2, 1.0 + k1 * k2
    r = cmath.sqrt(b * b - 4.0 * c)
    return (-b + r) / 2.0, (-b - r) / 2.0


def check_eq60_gains(k1: float, k2: float, k3: float) -> None:
    """Raise ValueError (with the poles) unless k1, k2, k3 > 0 give a stable Eq. 60 loop."""
    if min(k1, k2, k3) <= 0:
        raise ValueError(f"backstepping gains must be > 0, got k1={k1}, k2={k2}, k3={k3}")
    poles = closed_loop_poles(k1, k2, k3)
    if max(p.real for p in poles) >= 0.0:
        raise ValueError(f"backstepping (Eq. 60) gains k1={k1}, k2={k2}, k3={k3} give an unstable "
                         f"closed loop, poles {poles[0]:.4g}, {poles[1]:.4g} (need k1*k2 > k3-1 and k3 < 2*k1*k2)")


def eq60_law(k1: float, k2: float, k3: float, g0: float,
             e1: float, e1_dot: float, f_hat: float) -> float:
    """Eq. 60: u = (1/g0)((k1/k2 - k1^2) e1 + (k3/k2 - 1/k2 - k1) e2 - (k3/k2 + 1) f^), torque N m."""
    e2 = e1_dot + k1 * e1
    return ((k1 / k2 - k1 * k1) * e1 + (k3 / k2 - 1.0 / k2 - k1) * e2 - (k3 / k2 + 1.0) * f_hat) / g0


def sound_law(k1: float, k2: float, g0: float, e1: float, e1_dot: float, f_hat: float,
              xd_ddot: float = 0.0) -> float:
    """Standard backstepping: u = (1/g0)(-f^ + x_d'' - e1 - k1 e1' - k2 e2), torque N m."""
    e2 = e1_dot + k1 * e1
    return (-f_hat + xd_ddot - e1 - k1 * e1_dot - k2 * e2) / g0
