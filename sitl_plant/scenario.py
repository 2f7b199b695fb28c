"""Scenario files (scenarios/*.yaml): initial state, liquid payload, fault schedule, sensors,
wind, and overrides of airframe.yaml keys (``airframe:``, e.g. a motor-lag sweep).

``DEFAULTS`` below is the ONE place for scenario defaults. A bad file raises ConfigError naming
the key path and the problem (unknown key, wrong type, out of range).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, List, Mapping

import yaml

from .airframe import Airframe, load_airframe
from .autopilot.params import params_from_mapping
from .config_errors import (ConfigError, located, yaml_error_location, as_int, as_number, as_str, as_vector,
                            check_keys, join, load_yaml, require_mapping)
from .faults import FaultEvent, parse_schedule
from .pilot import parse_pilot
from .plausibility import check_liquid
from .sensors import SensorConfig, sensor_config_from_mapping
from .wind import WindConfig

SCENARIO_DIR = Path(__file__).with_name("scenarios")

DEFAULTS = {
    "name": "unnamed",
    "description": "",
    "duration_s": 20.0,
    "initial": {"pos_ned": [0.0, 0.0, 0.0], "yaw_deg": 0.0},   # landed at the origin, yaw 0
    "payload": {
        "liquid_kg": 0.0,
        "spray_rate_kg_s": 0.0,
        "spray_start_s": 0.0,
        "tank": {
            "lx_m": 0.25, "ly_m": 0.25,          # footprint, m (decided: 10 L-class tank)
            "offset_frd_m": [0.0, 0.0, 0.15],    # tank centre below the CG, m (decided)
            "damping_ratio": 0.05,               # first-mode slosh damping (decided: water, no baffles)
        },
    },
    "faults": [],
    "pilot": [],                                # the RC pilot's arm / mode switches (sitl_plant/pilot.py)
    # no noise or bias unless the scenario says; the IMU and attitude estimate as PX4 hands
    # them to a controller (sensors.py, estimator.py; model: ideal = the true state, no lag)
    "sensors": {
        "seed": 0, "noise": {}, "bias": {},
        "model": "ideal",                # ideal until the companion copes with the estimator's lag (docs/plant.md "Sensors")
        "imu": {
            "delay_s": 0.004,            # IMU sample to estimate (decided: PX4 IMU_INTEG_RATE 200 Hz window + driver FIFO)
            "gyro_range_deg_s": 2000.0,  # +-2000 deg/s (PX4's IMU drivers' gyro range)
            "accel_range_g": 16.0,       # +-16 g (PX4's IMU drivers' accel range)
            "gyro_cutoff_hz": 40.0,      # PX4 IMU_GYRO_CUTOFF default
            "accel_cutoff_hz": 30.0,     # PX4 IMU_ACCEL_CUTOFF default
        },
        "attitude_time_constant_s": 0.5,  # pull of the aided reference on the gyro-integrated attitude (decided)
        "esc": {"rpm": 20.0, "voltage_v": 0.05, "current_a": 0.2},   # ESC telemetry noise sigmas (decided)
    },
    "autopilot": {},      # autopilot parameter overrides (autopilot/params.py), under --autopilot-params
    "wind": {                                   # calm unless the scenario says (sitl_plant/wind.py)
        "mean_ned_m_s": [0.0, 0.0, 0.0],        # steady wind, m/s NED (the air mass velocity)
        "turbulence_w20_m_s": 0.0,              # Dryden W20 (MIL-F-8785C): light 7.7, moderate 15.4 m/s
        "turbulence_height_m": 5.0,             # height for the Dryden scales, m (decided: spraying height)
        "seed": 0,
    },
    "airframe": {},                             # overrides of airframe.yaml keys (validated there)
    "plant_model": "full",                      # full: every physical term; paper: PAPER_PLANT below
}

# `plant_model: paper`: the paper's plant as printed (Hua et al., CMES 2024, Eqs. 1-3, Table 1) and
# the <= 1.13 mixer, i.e. every term beyond the paper switched off (docs/plant.md "The paper's
# model"). The scenario's own airframe:/sensors:/autopilot: entries still win over these.
PAPER_PLANT = {
    "airframe": {"motor_model": "first_order", "aerodynamics": False, "ground_contact": "rigid"},
    "sensors": {"model": "ideal"},
    "autopilot": {"SYS_CTRL_ALLOC": 0},
}
PLANT_MODELS = ("full", "paper")


@dataclass(frozen=True)
class Tank:
    lx_m: float
    ly_m: float
    offset_frd_m: tuple
    damping_ratio: float


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    initial_pos_ned: tuple
    initial_yaw_deg: float
    liquid_kg: float
    spray_rate_kg_s: float
    spray_start_s: float
    tank: Tank
    faults: List[FaultEvent] = field(default_factory=list)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    source: str = ""
    pilot: tuple = ()                           # PilotActions (sitl_plant/pilot.py)
    autopilot: Mapping = field(default_factory=dict)   # validated PX4 parameter overrides, name -> value
    wind: WindConfig | None = None              # None: calm (scenario_from_mapping always sets it)
    airframe: dict = field(default_factory=dict)   # airframe.yaml keys this scenario overrides
    plant_model: str = "full"                   # PLANT_MODELS: "paper" applied PAPER_PLANT

    def airframe_model(self, path=None) -> Airframe:
        """airframe.yaml (or ``path``) with this scenario's ``airframe:`` overrides applied."""
        return load_airframe(path, overrides=self.airframe)

    def liquid_at(self, t: float) -> float:
        """Liquid mass (kg) at time t with spraying (decreases linearly to 0)."""
        sprayed = self.spray_rate_kg_s * max(t - self.spray_start_s, 0.0)
        return max(self.liquid_kg - sprayed, 0.0)


def _merge(defaults: Mapping, data: Mapping, path: str) -> dict:
    """Defaults overlaid by data, recursively for mappings; unknown keys rejected."""
    data = require_mapping(data, path)
    check_keys(data, defaults.keys(), path)
    out = copy.deepcopy(dict(defaults))
    for k, v in data.items():
        if isinstance(defaults[k], dict) and k not in ("sensors", "autopilot", "airframe"):
            out[k] = _merge(defaults[k], v if v is not None else {}, join(path, k))
        else:
            out[k] = v
    return out


def _with_preset(data: Mapping) -> dict:
    """data with PAPER_PLANT under its own airframe/sensors/autopilot entries when it asks for it."""
    data = dict(require_mapping(data, ""))
    if as_str(data.get("plant_model", DEFAULTS["plant_model"]), "plant_model", PLANT_MODELS) == "paper":
        for section, preset in PAPER_PLANT.items():
            own = data.get(section)
            data[section] = {**preset, **require_mapping(own if own is not None else {}, section)}
    return data


def scenario_from_mapping(data: Any, source: str = "") -> Scenario:
    d = _merge(DEFAULTS, _with_preset(data if data is not None else {}), "")
    name = as_str(d["name"], "name")
    desc = as_str(d["description"], "description")
    duration = as_number(d["duration_s"], "duration_s", 0.0, 1e6, lo_open=True)
    init, pay, tank = d["initial"], d["payload"], d["payload"]["tank"]
    pos = as_vector(init["pos_ned"], "initial.pos_ned", 3, -1e6, 1e6)
    if pos[2] > 0.0:
        raise ConfigError("initial.pos_ned", f"z = {pos[2]} is below the ground (NED, ground z = 0)")
    yaw = as_number(init["yaw_deg"], "initial.yaw_deg", -360.0, 360.0)
    t = Tank(as_number(tank["lx_m"], "payload.tank.lx_m", 0.01, 5.0),
             as_number(tank["ly_m"], "payload.tank.ly_m", 0.01, 5.0),
             as_vector(tank["offset_frd_m"], "payload.tank.offset_frd_m", 3, -2.0, 2.0),
             as_number(tank["damping_ratio"], "payload.tank.damping_ratio", 0.0, 1.0, lo_open=True))
    faults = parse_schedule(d["faults"], "faults")
    autopilot = dict(require_mapping(d["autopilot"] if d["autopilot"] is not None else {}, "autopilot"))
    params_from_mapping(autopilot, "autopilot")   # validated here: the error names autopilot.KEY
    w = d["wind"]
    wind = WindConfig(as_vector(w["mean_ned_m_s"], "wind.mean_ned_m_s", 3, -50.0, 50.0),
                      as_number(w["turbulence_w20_m_s"], "wind.turbulence_w20_m_s", 0.0, 50.0),
                      as_number(w["turbulence_height_m"], "wind.turbulence_height_m", 0.0, 300.0),
                      as_int(w["seed"], "wind.seed", 0))
    overrides = dict(require_mapping(d["airframe"] if d["airframe"] is not None else {}, "airframe"))
    af = load_airframe(overrides=overrides)      # validated now: a bad key fails at load, named airframe.<key>
    check_liquid(af, as_number(pay["liquid_kg"], "payload.liquid_kg", 0.0, 1000.0))   # a load it can lift
    return Scenario(
        name=name, description=desc, duration_s=duration, initial_pos_ned=pos,
        initial_yaw_deg=yaw,
        liquid_kg=as_number(pay["liquid_kg"], "payload.liquid_kg", 0.0, 1000.0),
        spray_rate_kg_s=as_number(pay["spray_rate_kg_s"], "payload.spray_rate_kg_s", 0.0, 100.0),
        spray_start_s=as_number(pay["spray_start_s"], "payload.spray_start_s", 0.0),
        tank=t, faults=faults,
        sensors=sensor_config_from_mapping(d["sensors"], "sensors", DEFAULTS["sensors"]),
        source=source, pilot=parse_pilot(d["pilot"]), autopilot=autopilot, wind=wind, airframe=overrides,
        plant_model=d["plant_model"])


def default_scenario() -> Scenario:
    """No load, no faults, landed at the origin (all DEFAULTS)."""
    return scenario_from_mapping({})


def scenario_names() -> List[str]:
    """Names of the shipped scenarios (file stems in sitl_plant/scenarios/)."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name ('scenario1') or any YAML file path."""
    p = Path(name_or_path)
    if not p.suffix and not p.exists():
        p = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not p.is_file():
        raise ConfigError(str(name_or_path),
                          f"no such scenario file (shipped: {', '.join(scenario_names())})")
    text = p.read_text()
    try:
        data = load_yaml(text)
    except yaml.YAMLError as e:
        err = ConfigError(str(p), f"not valid YAML: {str(e).splitlines()[0]}")
        loc = yaml_error_location(e)
        if loc is not None:
            err = ConfigError("", f"not valid YAML: {loc[2]}")
            err.where = f"{p}:{loc[0]}:{loc[1]}"
        err.details = str(e)
        raise err from None
    try:
        return scenario_from_mapping(data, source=str(p))
    except ConfigError as e:
        err = located(p, text, ConfigError(e.key, e.problem))
        if err.where is None:
            err = ConfigError(f"{p.name}: {e.key}", e.problem)
        raise err from None


def vary_initial(sc: Scenario, seed: int, offset_m: float, yaw_deg: float) -> Scenario:
    """The scenario with its start moved by a seeded draw: a horizontal offset uniform over the
    disc of radius offset_m (m) and a yaw offset uniform in [-yaw_deg, yaw_deg] (deg), both 0 when
    the spread is 0. The height stays the scenario's (landed). Its own stream (seed, 1), so the
    same seed gives the same start whatever the sensor noise draws."""
    if not (math.isfinite(offset_m) and offset_m >= 0.0 and math.isfinite(yaw_deg) and yaw_deg >= 0.0):
        raise ValueError(f"start spread must be finite and >= 0, got {offset_m!r} m, {yaw_deg!r} deg")
    if offset_m == 0.0 and yaw_deg == 0.0:
        return sc
    import numpy as np
    u_r, u_a, u_y = np.random.default_rng([int(seed), 1]).random(3)
    r, a = offset_m * math.sqrt(u_r), 2.0 * math.pi * u_a       # uniform over the disc
    x, y, z = sc.initial_pos_ned
    yaw = sc.initial_yaw_deg + yaw_deg * (2.0 * u_y - 1.0)
    return replace(sc, initial_pos_ned=(x + r * math.cos(a), y + r * math.sin(a), z),
                   initial_yaw_deg=yaw)


def with_sensor_noise(sc: Scenario, noise: Mapping[str, float]) -> Scenario:
    """The scenario with these white-noise sigmas (channel -> sigma, sensors.CHANNELS) replacing
    its own for the channels given; its biases and seed are kept. ConfigError names a bad one."""
    s = sc.sensors
    merged = {**dict(s.noise), **dict(noise)}
    checked = sensor_config_from_mapping({"noise": merged}, "--sensor-noise")
    return replace(sc, sensors=replace(s, noise=checked.noise))
