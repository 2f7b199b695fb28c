"""Sensors: noisy, biased measurements of the true state (seeded, reproducible).

Channels: attitude (Euler angles, rad; the quaternion is rebuilt from the noisy angles), gyro
(rad/s), accel (specific force, m/s^2), pos (NED, m), vel (NED, m/s). Each has a white-noise
standard deviation and a constant bias, both 0 by default. Noise comes from a seeded numpy
Generator drawn in blocks of 4096 standard normals (measured: 3 draws 0.2 us, vs 2.0 us with
random.gauss and 1.3 us with Generator.normal(size=3); see bench/bench_plant.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .config_errors import as_int, as_number, check_keys, join, require_mapping
from .dynamics import VehicleState, euler_from_quat, quat_from_euler

CHANNELS = ("attitude_rad", "gyro_rad_s", "accel_m_s2", "pos_m", "vel_m_s")


@dataclass(frozen=True)
class SensorConfig:
    noise: Mapping[str, float] = field(default_factory=lambda: {c: 0.0 for c in CHANNELS})
    bias: Mapping[str, float] = field(default_factory=lambda: {c: 0.0 for c in CHANNELS})
    seed: int = 0

    @property
    def ideal(self) -> bool:
        return not any(self.noise.values()) and not any(self.bias.values())


def sensor_config_from_mapping(data: Any, path: str = "sensors") -> SensorConfig:
    """{noise: {channel: sigma}, bias: {channel: value}, seed: int}; missing channels are 0."""
    if data is None:
        return SensorConfig()
    data = require_mapping(data, path)
    check_keys(data, ("noise", "bias", "seed"), path)
    out = {}
    for part in ("noise", "bias"):
        sub = data.get(part) or {}
        sub = require_mapping(sub, join(path, part))
        check_keys(sub, CHANNELS, join(path, part))
        lo = 0.0 if part == "noise" else None
        out[part] = {c: as_number(sub.get(c, 0.0), join(join(path, part), c), lo) for c in CHANNELS}
    seed = as_int(data.get("seed", 0), join(path, "seed"), 0)
    return SensorConfig(out["noise"], out["bias"], seed)


@dataclass(frozen=True)
class Measurement:
    t: float
    quat: tuple
    roll: float
    pitch: float
    yaw: float
    rates_frd: tuple
    accel_frd: tuple
    pos_ned: tuple
    vel_ned: tuple


class NormalBlocks:
    """Standard normal draws from a seeded numpy Generator, produced BLOCK at a time."""

    BLOCK = 4096

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)
        self._buf: list = []

    def draw(self) -> float:
        if not self._buf:
            self._buf = self.rng.standard_normal(self.BLOCK).tolist()
        return self._buf.pop()


class Sensors:
    def __init__(self, config: SensorConfig, seed: int | None = None):
        self.config = config
        self.noise = NormalBlocks(config.seed if seed is None else seed)

    def _ch(self, name: str, values) -> tuple:
        s, b = self.config.noise[name], self.config.bias[name]
        if s == 0.0 and b == 0.0:
            return tuple(values)
        d = self.noise.draw
        return tuple(v + b + (s * d() if s else 0.0) for v in values)

    def measure(self, state: VehicleState) -> Measurement:
        roll, pitch, yaw = self._ch("attitude_rad", euler_from_quat(*state.quat))
        quat = (state.quat if self.config.noise["attitude_rad"] == 0.0
                and self.config.bias["attitude_rad"] == 0.0 else quat_from_euler(roll, pitch, yaw))
        return Measurement(state.t, tuple(quat), roll, pitch, yaw,
                           self._ch("gyro_rad_s", state.rates_frd),
                           self._ch("accel_m_s2", state.accel_frd),
                           self._ch("pos_m", state.pos_ned),
                           self._ch("vel_m_s", state.vel_ned))
