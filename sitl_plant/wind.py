"""Wind: a steady mean wind plus seeded Dryden-type turbulence (pure, no clock).

Turbulence intensities and length scales are MIL-F-8785C's low-altitude model (also in
MIL-HDBK-1797), from the wind speed at 20 ft W20 and the height h (ft, >= 10 ft):
    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,
    L_w = h,            L_u = L_v = h / (0.177 + 0.000823 h)^1.2.
Each NED axis is a first-order Gauss-Markov process with correlation time L/V (the Dryden
longitudinal form H(s) = sigma sqrt(2L/(pi V)) / (1 + (L/V) s); the lateral and vertical
components use the same first-order form, a simplification of their second-order filters),
discretised exactly: x <- a x + sigma sqrt(1 - a^2) n, a = exp(-V h_s / L). Taylor's frozen
turbulence needs an advection speed V: the mean wind speed, at least MIN_ADVECTION_M_S (a
hovering vehicle in calm air still sees the gusts change). Horizontal axes are isotropic
(sigma_u = sigma_v, L_u = L_v), so N and E are used directly. The process starts in its
stationary distribution. Defaults and validation: scenario.py (``wind:``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .sensors import NormalBlocks

FT_M = 0.3048
MIN_HEIGHT_FT = 10.0          # MIL-F-8785C low-altitude model: 10 ft <= h <= 1000 ft
MIN_ADVECTION_M_S = 1.0       # decided: Taylor advection speed floor for a hovering vehicle


@dataclass(frozen=True)
class WindConfig:
    mean_ned_m_s: tuple           # steady wind (air mass velocity), m/s NED
    turbulence_w20_m_s: float     # W20: wind speed at 20 ft setting the turbulence, m/s (0 = none)
    turbulence_height_m: float    # h for the length scales and intensities, m
    seed: int                     # with Vehicle(seed=...) picks the turbulence stream

    @property
    def active(self) -> bool:
        return self.turbulence_w20_m_s > 0.0 or any(v != 0.0 for v in self.mean_ned_m_s)


def dryden_low_altitude(w20_m_s: float, height_m: float) -> tuple:
    """(sigma_horizontal, sigma_vertical) m/s and (L_horizontal, L_vertical) m, MIL-F-8785C."""
    h_ft = max(height_m / FT_M, MIN_HEIGHT_FT)
    k = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * w20_m_s
    return sigma_w / k ** 0.4, sigma_w, h_ft / k ** 1.2 * FT_M, h_ft * FT_M


class Wind:
    """Air mass velocity (m/s NED) over time: ``step(h_s)`` advances h_s seconds and returns it."""

    def __init__(self, config: WindConfig, seed: int = 0):
        self.config = config
        self.mean = tuple(float(v) for v in config.mean_ned_m_s)
        sh, sv, lh, lv = dryden_low_altitude(config.turbulence_w20_m_s, config.turbulence_height_m)
        self.sigma = (sh, sh, sv)
        self.length_m = (lh, lh, lv)
        self.advection_m_s = max(math.sqrt(sum(v * v for v in self.mean)), MIN_ADVECTION_M_S)
        self.turbulent = config.turbulence_w20_m_s > 0.0
        self._noise = NormalBlocks([int(seed), 2])     # its own stream, apart from the sensors'
        d = self._noise.draw
        self._gust = [s * d() for s in self.sigma] if self.turbulent else [0.0, 0.0, 0.0]
        self._h = None
        self._a = self._b = (0.0, 0.0, 0.0)

    @property
    def velocity_ned(self) -> tuple:
        g = self._gust
        m = self.mean
        return (m[0] + g[0], m[1] + g[1], m[2] + g[2])

    def step(self, h_s: float) -> tuple:
        if self.turbulent:
            if h_s != self._h:     # the substep is almost always the same: cache a, sigma sqrt(1-a^2)
                self._h = h_s
                self._a = tuple(math.exp(-self.advection_m_s * h_s / L) for L in self.length_m)
                self._b = tuple(s * math.sqrt(1.0 - a * a) for s, a in zip(self.sigma, self._a))
            d, g, a, b = self._noise.draw, self._gust, self._a, self._b
            g[0] = a[0] * g[0] + b[0] * d()
            g[1] = a[1] * g[1] + b[1] * d()
            g[2] = a[2] * g[2] + b[2] * d()
        return self.velocity_ned
