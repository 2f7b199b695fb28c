"""Sensors: noisy, biased measurements of the true state (seeded, reproducible).

Channels: attitude (Euler angles, rad; the quaternion is rebuilt from the noisy angles), gyro
(rad/s), accel (specific force, m/s^2), pos (NED, m), vel (NED, m/s). Each has a white-noise
standard deviation and a constant bias, both 0 by default. Noise comes from a seeded numpy
Generator drawn in blocks of 4096 standard normals (measured: 3 draws 0.2 us, vs 2.0 us with
random.gauss and 1.3 us with Generator.normal(size=3); see bench/bench_plant.py).

``model``: ``ideal`` = the above only (every channel the true value plus noise and bias, no lag);
``estimator`` = as PX4 hands them to a controller (estimator.py): gyro and accel delayed by the
IMU delay, clipped to their range, low-passed, and the attitude a complementary filter of the
delayed gyro (noise and bias included) pulled to the delayed true attitude with time constant
``attitude_time_constant_s``; the attitude channel's noise and bias then go on its Euler angles as
for ``ideal``. Position and velocity are the same in both. ``esc``: the ESC telemetry's white
noise (esc.py). The shipped defaults are scenario.DEFAULTS["sensors"]; the dataclass defaults
below are the ideal sensors (a SensorConfig built in code).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .config_errors import as_int, as_number, as_str, check_keys, join, require_mapping
from .dynamics import VehicleState, euler_from_quat, quat_from_euler
from .estimator import AttitudeEstimator

CHANNELS = ("attitude_rad", "gyro_rad_s", "accel_m_s2", "pos_m", "vel_m_s")
MODELS = ("estimator", "ideal")
IMU_KEYS = ("delay_s", "gyro_range_deg_s", "accel_range_g", "gyro_cutoff_hz", "accel_cutoff_hz")
ESC_KEYS = ("rpm", "voltage_v", "current_a")
STANDARD_GRAVITY = 9.80665       # m/s^2 per g of an accelerometer's range


@dataclass(frozen=True)
class ImuConfig:
    """IMU as the estimator model sees it (0 cutoff = no filter)."""

    delay_s: float = 0.0
    gyro_range_deg_s: float = math.inf
    accel_range_g: float = math.inf
    gyro_cutoff_hz: float = 0.0
    accel_cutoff_hz: float = 0.0


@dataclass(frozen=True)
class EscNoise:
    """White-noise sigmas of the ESC telemetry: rev/min, V, A."""

    rpm: float = 0.0
    voltage_v: float = 0.0
    current_a: float = 0.0


@dataclass(frozen=True)
class SensorConfig:
    noise: Mapping[str, float] = field(default_factory=lambda: {c: 0.0 for c in CHANNELS})
    bias: Mapping[str, float] = field(default_factory=lambda: {c: 0.0 for c in CHANNELS})
    seed: int = 0
    model: str = "ideal"
    imu: ImuConfig = field(default_factory=ImuConfig)
    attitude_time_constant_s: float = 1.0
    esc: EscNoise = field(default_factory=EscNoise)

    @property
    def ideal(self) -> bool:
        return not any(self.noise.values()) and not any(self.bias.values())


def _section(data, defaults, keys, path, cls, **ranges):
    """A sub-mapping (imu/esc) over its defaults, every number range-checked."""
    sub = require_mapping(data if data is not None else {}, path)
    check_keys(sub, keys, path)
    merged = {**dict(defaults or {}), **dict(sub)}
    return cls(**{k: as_number(merged[k], join(path, k), *ranges.get(k, (0.0,)))
                  for k in keys if k in merged})


def sensor_config_from_mapping(data: Any, path: str = "sensors",
                               defaults: Mapping | None = None) -> SensorConfig:
    """{model, noise: {channel: sigma}, bias: {channel: value}, seed, imu: {...},
    attitude_time_constant_s, esc: {...}}; missing channels are 0, other missing keys come from
    ``defaults`` (scenario.DEFAULTS["sensors"]) or, without them, the ideal sensor."""
    if data is None:
        data = {}
    data = require_mapping(data, path)
    check_keys(data, ("noise", "bias", "seed", "model", "imu", "attitude_time_constant_s", "esc"),
               path)
    dflt = dict(defaults or {})
    model = as_str(data.get("model", dflt.get("model", "ideal")), join(path, "model"), MODELS)
    imu = _section(data.get("imu"), dflt.get("imu"), IMU_KEYS, join(path, "imu"), ImuConfig,
                   delay_s=(0.0, 1.0), gyro_range_deg_s=(0.0, None, True),
                   accel_range_g=(0.0, None, True))
    esc = _section(data.get("esc"), dflt.get("esc"), ESC_KEYS, join(path, "esc"), EscNoise)
    tau = as_number(data.get("attitude_time_constant_s", dflt.get("attitude_time_constant_s", 1.0)),
                    join(path, "attitude_time_constant_s"), 0.0, lo_open=True)
    out = {}
    for part in ("noise", "bias"):
        sub = data.get(part) or {}
        sub = require_mapping(sub, join(path, part))
        check_keys(sub, CHANNELS, join(path, part))
        lo = 0.0 if part == "noise" else None
        out[part] = {c: as_number(sub.get(c, 0.0), join(join(path, part), c), lo) for c in CHANNELS}
    seed = as_int(data.get("seed", 0), join(path, "seed"), 0)
    return SensorConfig(out["noise"], out["bias"], seed, model, imu, tau, esc)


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
        imu = config.imu
        self.estimator = None if config.model == "ideal" else AttitudeEstimator(
            imu.delay_s, math.radians(imu.gyro_range_deg_s), imu.accel_range_g * STANDARD_GRAVITY,
            imu.gyro_cutoff_hz, imu.accel_cutoff_hz, config.attitude_time_constant_s)

    def _ch(self, name: str, values) -> tuple:
        s, b = self.config.noise[name], self.config.bias[name]
        if s == 0.0 and b == 0.0:
            return tuple(values)
        d = self.noise.draw
        return tuple(v + b + (s * d() if s else 0.0) for v in values)

    def measure(self, state: VehicleState) -> Measurement:
        if self.estimator is not None:
            return self._estimate(state)
        roll, pitch, yaw = self._ch("attitude_rad", euler_from_quat(*state.quat))
        quat = (state.quat if self.config.noise["attitude_rad"] == 0.0
                and self.config.bias["attitude_rad"] == 0.0 else quat_from_euler(roll, pitch, yaw))
        return Measurement(state.t, tuple(quat), roll, pitch, yaw,
                           self._ch("gyro_rad_s", state.rates_frd),
                           self._ch("accel_m_s2", state.accel_frd),
                           self._ch("pos_m", state.pos_ned),
                           self._ch("vel_m_s", state.vel_ned))

    def _estimate(self, state: VehicleState) -> Measurement:
        """The estimator model: noisy IMU through estimator.py, then the attitude channel."""
        gyro = self._ch("gyro_rad_s", state.rates_frd)
        accel = self._ch("accel_m_s2", state.accel_frd)
        q_hat, rates, acc = self.estimator.step(state.t, gyro, accel, state.quat)
        cfg = self.config
        if cfg.noise["attitude_rad"] == 0.0 and cfg.bias["attitude_rad"] == 0.0:
            roll, pitch, yaw = euler_from_quat(*q_hat)
        else:
            roll, pitch, yaw = self._ch("attitude_rad", euler_from_quat(*q_hat))
            q_hat = quat_from_euler(roll, pitch, yaw)
        return Measurement(state.t, tuple(q_hat), roll, pitch, yaw, rates, acc,
                           self._ch("pos_m", state.pos_ned), self._ch("vel_m_s", state.vel_ned))
