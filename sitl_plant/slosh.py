"""Liquid load: bounded equivalent-mechanical (spring-mass) slosh model, pure functions.

Replaces the paper's Eqs. 5-12 (whose Eq. 10 term xdd*t^2/2 grows without bound in absolute time)
by the first sloshing mode of a rectangular tank (Abramson 1966; Ibrahim 2005), per horizontal
body axis with tank length l (x uses l_x, y uses l_y), fill height h = m_L/(rho l_x l_y):

    omega_s^2 = (pi g / l) tanh(pi h / l)                 slosh natural frequency, rad^2/s^2
    m1 / m_L  = (8 l / (pi^3 h)) tanh(pi h / l)           sloshing mass; m0 = m_L - m1 moves rigidly
    delta'' + 2 zeta omega_s delta' + omega_s^2 delta = -a_sf        (a_sf: specific force at the tank)

A steady specific force a gives delta = -a/omega_s^2; with the equivalent pendulum length
L_p = g/omega_s^2 the liquid tilts by tan(theta) = |delta|/L_p = a/g, the paper's static tilt
(Eqs. 9-10 at equilibrium). |delta| is clamped to the tank half-width with a damped bounce.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

WATER_DENSITY_KG_M3 = 1000.0
MIN_LIQUID_KG = 1e-3          # below this the load is treated as empty (no slosh)
WALL_RESTITUTION = 0.3        # velocity kept (reversed) when the slosh mass hits a wall


@dataclass(frozen=True)
class SloshMode:
    """First slosh mode along one body axis."""

    omega_rad_s: float     # natural frequency omega_s, rad/s
    mass_kg: float         # sloshing mass m1, kg
    limit_m: float         # |delta| bound: tank half-length along this axis, m


@dataclass(frozen=True)
class SloshParams:
    liquid_kg: float
    fill_height_m: float
    x: SloshMode
    y: SloshMode
    damping_ratio: float

    @property
    def active(self) -> bool:
        return self.liquid_kg >= MIN_LIQUID_KG


def fill_height(liquid_kg: float, lx_m: float, ly_m: float,
                density_kg_m3: float = WATER_DENSITY_KG_M3) -> float:
    """h = m_L/(rho l_x l_y), m."""
    return liquid_kg / (density_kg_m3 * lx_m * ly_m)


def mode(liquid_kg: float, length_m: float, height_m: float, g: float) -> SloshMode:
    """First rectangular-tank mode along an axis of tank length ``length_m``."""
    if liquid_kg < MIN_LIQUID_KG or height_m <= 0.0:
        return SloshMode(0.0, 0.0, 0.5 * length_m)
    th = math.tanh(math.pi * height_m / length_m)
    omega = math.sqrt(math.pi * g / length_m * th)
    ratio = 8.0 * length_m / (math.pi ** 3 * height_m) * th
    return SloshMode(omega, min(ratio, 1.0) * liquid_kg, 0.5 * length_m)


def slosh_params(liquid_kg: float, lx_m: float, ly_m: float, g: float, damping_ratio: float,
                 density_kg_m3: float = WATER_DENSITY_KG_M3) -> SloshParams:
    h = fill_height(max(liquid_kg, 0.0), lx_m, ly_m, density_kg_m3)
    return SloshParams(max(liquid_kg, 0.0), h, mode(liquid_kg, lx_m, h, g),
                       mode(liquid_kg, ly_m, h, g), damping_ratio)


def slosh_accel(delta_m: float, rate_m_s: float, omega: float, zeta: float,
                specific_force: float) -> float:
    """delta'' = -2 zeta omega delta' - omega^2 delta - a_sf, m/s^2."""
    return -2.0 * zeta * omega * rate_m_s - omega * omega * delta_m - specific_force


def static_displacement(specific_force: float, omega: float) -> float:
    """Equilibrium delta under a steady specific force: -a_sf/omega^2, m."""
    return -specific_force / (omega * omega)


def pendulum_length(omega: float, g: float) -> float:
    """Equivalent pendulum length g/omega_s^2, m."""
    return g / (omega * omega)


def surface_tilt(delta_m: float, omega: float, g: float) -> float:
    """Liquid surface tilt angle (rad) implied by displacement delta: atan(delta / L_p)."""
    return math.atan2(abs(delta_m), pendulum_length(omega, g))


def clamp_bounce(delta_m: float, rate_m_s: float, limit_m: float) -> tuple:
    """Keep |delta| <= limit; at the wall reverse the outward velocity with WALL_RESTITUTION.

    Non-finite input (never expected) resets to rest so the plant can never produce NaN.
    """
    if not (math.isfinite(delta_m) and math.isfinite(rate_m_s)):
        return 0.0, 0.0
    if delta_m > limit_m:
        return limit_m, (-WALL_RESTITUTION * rate_m_s if rate_m_s > 0.0 else rate_m_s)
    if delta_m < -limit_m:
        return -limit_m, (-WALL_RESTITUTION * rate_m_s if rate_m_s < 0.0 else rate_m_s)
    return delta_m, rate_m_s
