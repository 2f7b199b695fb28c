"""Airframe parameters (paper Table 1) and the numbers derived from them.

Loaded from ``airframe.yaml`` (the one place for the defaults). Derived values are computed here:
c_T = K/(C_R+omega_b)^2, k = C_m/c_T, l = d/sqrt(2), omega_max = C_R + omega_b, F_max = K.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

import yaml

from .config_errors import (ConfigError, as_bool, as_number, as_str, as_vector, check_keys,
                            load_yaml, require_mapping)
from .plausibility import check_airframe

DEFAULT_AIRFRAME_PATH = Path(__file__).with_name("airframe.yaml")

# PX4 quad X == paper Eq. 1: (sign of x, sign of y, spin) per motor 1..4; spin +1 = CCW seen from
# above (its drag torque yaws the body positive in FRD), -1 = CW.
MOTOR_LAYOUT = ((+1, +1, +1), (-1, -1, +1), (+1, -1, -1), (-1, +1, -1))

MOTOR_MODELS = ("torque_limited", "first_order")   # first_order = Table 1's lag as printed

_KEYS = {
    "mass_kg": dict(lo=0.0, lo_open=True),
    "gravity_m_s2": dict(lo=0.0, lo_open=True),
    "arm_length_m": dict(lo=0.0, lo_open=True),
    "drag_torque_coeff": dict(lo=0.0),
    "motor_gain_rad_s": dict(lo=0.0, lo_open=True),
    "motor_idle_rad_s": dict(lo=0.0),
    "motor_time_constant_s": dict(lo=0.0, lo_open=True),
    "rotor_inertia_kg_m2": dict(lo=0.0),
    "yaw_torque_limit_nm": dict(lo=0.0, lo_open=True),
    "max_thrust_n": dict(lo=0.0, lo_open=True),
    "max_step_s": dict(lo=0.0, lo_open=True, hi=0.01),
    "motor_torque_limit_nm": dict(lo=0.0, lo_open=True),
    "motor_brake_torque_nm": dict(lo=0.0),
    "rotor_radius_m": dict(lo=0.0, lo_open=True),
    "rotor_h_force_ratio": dict(lo=0.0),
    "rotor_solidity_lift_slope": dict(lo=0.0),
    "air_density_kg_m3": dict(lo=0.0, lo_open=True),
    # ESC telemetry (esc.py)
    "esc_motor_kv_rpm_per_v": dict(lo=0.0, lo_open=True),
    "esc_winding_resistance_ohm": dict(lo=0.0),
    "esc_no_load_current_a": dict(lo=0.0),
    "battery_voltage_v": dict(lo=0.0, lo_open=True),
    "battery_resistance_ohm": dict(lo=0.0),
    # ground contact (ground_contact.py)
    "landing_gear_half_track_m": dict(lo=0.0, lo_open=True),
    "landing_gear_height_m": dict(lo=0.0, lo_open=True),
    "leg_stiffness_n_m": dict(lo=0.0, lo_open=True),
    "leg_damping_n_s_m": dict(lo=0.0),
    "ground_friction_coeff": dict(lo=0.0),
    "hard_landing_speed_m_s": dict(lo=0.0, lo_open=True),
}
GROUND_CONTACT_MODELS = ("spring_damper", "rigid")


@dataclass(frozen=True)
class Airframe:
    """Table 1 parameters (SI). See airframe.yaml for meaning and source of each."""

    mass_kg: float
    gravity_m_s2: float
    inertia_kg_m2: tuple          # (Jxx, Jyy, Jzz), kg m^2
    arm_length_m: float           # d, m
    drag_torque_coeff: float      # C_m, N m/(rad/s)^2
    motor_gain_rad_s: float       # C_R, rad/s
    motor_idle_rad_s: float       # omega_b, rad/s
    motor_time_constant_s: float  # T_m, s
    rotor_inertia_kg_m2: float    # J_m, kg m^2
    yaw_torque_limit_nm: float    # k_y, N m
    max_thrust_n: float           # K, N (one motor, full throttle)
    max_step_s: float             # RK4 substep limit, s
    rotor_reaction_torque: bool   # -J_m dOmega_g/dt about body z (False: Eq. 2 as printed)
    motor_model: str                      # MOTOR_MODELS (docs/plant.md "Motors")
    motor_torque_limit_nm: float          # Q_max: largest driving shaft torque, N m
    motor_brake_torque_nm: float          # Q_brake: largest braking shaft torque, N m
    aerodynamics: bool                    # rotor H-force, body drag, rotor yaw damping (aerodynamics.py)
    rotor_radius_m: float                 # R: propeller radius, m
    rotor_h_force_ratio: float            # kappa: in-plane rotor force / thrust per advance ratio V/(omega R)
    rotor_solidity_lift_slope: float      # sigma*a: blade solidity x lift-curve slope, 1/rad (heave damping)
    body_drag_area_m2: tuple              # C_D*A along body x, y, z, m^2
    air_density_kg_m3: float              # rho, kg/m^3
    esc_motor_kv_rpm_per_v: float      # KV, rev/min per V (K_t = 60/(2 pi KV)), esc.py
    esc_winding_resistance_ohm: float  # R_w, ohm
    esc_no_load_current_a: float       # I_0 per ESC, A
    battery_voltage_v: float           # V_0, open-circuit pack voltage, V
    battery_resistance_ohm: float      # R_b, pack internal resistance, ohm
    ground_contact: str                # spring_damper | rigid (rest_on_ground, the paper's stop)
    landing_gear_half_track_m: float   # legs at (+-a, +-a, h) FRD, m
    landing_gear_height_m: float       # h: contact points below the CG, m
    leg_stiffness_n_m: float           # k per leg, N/m
    leg_damping_n_s_m: float           # c per leg, N s/m
    ground_friction_coeff: float       # mu, Coulomb
    hard_landing_speed_m_s: float      # touchdown sink speed reported as a hard landing, m/s

    # ---- derived (computed, never typed) ----
    @property
    def omega_max_rad_s(self) -> float:
        """Steady speed at full throttle C_R + omega_b, rad/s; the motor's speed ceiling."""
        return self.motor_gain_rad_s + self.motor_idle_rad_s

    @property
    def thrust_coeff(self) -> float:
        """c_T = K/(C_R+omega_b)^2, N/(rad/s)^2."""
        return self.max_thrust_n / self.omega_max_rad_s ** 2

    @property
    def yaw_moment_per_thrust_m(self) -> float:
        """k = C_m/c_T: rotor drag torque per newton of thrust, m (Eq. 1 u4 = k(F1+F2-F3-F4))."""
        return self.drag_torque_coeff / self.thrust_coeff

    @property
    def moment_arm_m(self) -> float:
        """l = d/sqrt(2): roll/pitch arm of each motor in an X frame, m."""
        return self.arm_length_m / math.sqrt(2.0)

    @property
    def idle_thrust_n(self) -> float:
        """Thrust of an armed motor at sigma = 0, N."""
        return self.thrust_coeff * self.motor_idle_rad_s ** 2

    @property
    def roll_pitch_torque_max_nm(self) -> float:
        """2 l F_max: two motors full, two off, N m."""
        return 2.0 * self.moment_arm_m * self.max_thrust_n

    @property
    def yaw_torque_physical_max_nm(self) -> float:
        """2 k F_max: what the rotors can physically produce in yaw, N m."""
        return 2.0 * self.yaw_moment_per_thrust_m * self.max_thrust_n

    @property
    def rotor_drag_coeff(self) -> float:
        """c_H = kappa c_T / R: in-plane rotor force per rotor = -c_H omega v_perp, N/((rad/s)(m/s))
        (H = kappa T mu with mu = v/(omega R), T = c_T omega^2)."""
        return self.rotor_h_force_ratio * self.thrust_coeff / self.rotor_radius_m

    @property
    def rotor_heave_coeff(self) -> float:
        """c_V: axial rotor force per rotor = -c_V omega v_axial, N/((rad/s)(m/s)): the hover heave
        damping of blade-element momentum theory, Z_w = 2 rho A Omega R sigma a lambda0/(16 lambda0 +
        sigma a) per rotor (Padfield, Helicopter Flight Dynamics, 3.2), lambda0 = sqrt(c_T/(2 rho A))/R
        the hover inflow ratio (the same at any omega), A = pi R^2."""
        rho, big_r, sa = self.air_density_kg_m3, self.rotor_radius_m, self.rotor_solidity_lift_slope
        area = math.pi * big_r * big_r
        lam = math.sqrt(self.thrust_coeff / (2.0 * rho * area)) / big_r
        return 2.0 * rho * area * big_r * sa * lam / (16.0 * lam + sa)

    @property
    def torque_limited(self) -> bool:
        """True when the motor speed loop is bounded by the shaft torque limits."""
        return self.motor_model == "torque_limited"

    @property
    def max_drag_torque_nm(self) -> float:
        """C_m omega_max^2: shaft torque needed to hold full speed, N m."""
        return self.drag_torque_coeff * self.omega_max_rad_s ** 2

    def motor_position_frd(self, i: int) -> tuple:
        """Motor i (1..4) position (x, y, 0) in FRD, m."""
        sx, sy, _ = MOTOR_LAYOUT[i - 1]
        l = self.moment_arm_m
        return (sx * l, sy * l, 0.0)

    def hover_speed_rad_s(self, total_mass_kg: float) -> float:
        """Motor speed for balanced hover of total_mass_kg, rad/s."""
        return math.sqrt(total_mass_kg * self.gravity_m_s2 / 4.0 / self.thrust_coeff)

    def hover_throttle(self, total_mass_kg: float) -> float:
        """Throttle sigma for balanced hover (inverse of the steady-state curve), may exceed 1."""
        return (self.hover_speed_rad_s(total_mass_kg) - self.motor_idle_rad_s) / self.motor_gain_rad_s

    def thrust_to_weight(self, total_mass_kg: float) -> float:
        return 4.0 * self.max_thrust_n / (total_mass_kg * self.gravity_m_s2)


def airframe_from_mapping(data: Any, path: str = "airframe") -> Airframe:
    """Validate a mapping (all keys required, see airframe.yaml) and build an Airframe."""
    data = require_mapping(data, path)
    keys = list(_KEYS) + ["inertia_kg_m2", "rotor_reaction_torque", "motor_model", "aerodynamics",
                          "body_drag_area_m2", "ground_contact"]
    check_keys(data, keys, path, required=keys)
    vals = {k: as_number(data[k], f"{path}.{k}", **rng) for k, rng in _KEYS.items()}
    vals["inertia_kg_m2"] = as_vector(data["inertia_kg_m2"], f"{path}.inertia_kg_m2", 3, lo=1e-9)
    vals["body_drag_area_m2"] = as_vector(data["body_drag_area_m2"], f"{path}.body_drag_area_m2",
                                          3, lo=0.0)
    for k in ("rotor_reaction_torque", "aerodynamics"):
        vals[k] = as_bool(data[k], f"{path}.{k}")
    vals["motor_model"] = as_str(data["motor_model"], f"{path}.motor_model", MOTOR_MODELS)
    vals["ground_contact"] = as_str(data["ground_contact"], f"{path}.ground_contact",
                                    GROUND_CONTACT_MODELS)
    af = Airframe(**vals)
    if af.torque_limited:
        # the limits must let the motor reach and hold omega_max, and the rotor must have inertia
        if not af.motor_torque_limit_nm > af.max_drag_torque_nm:
            raise ConfigError(f"{path}.motor_torque_limit_nm",
                              f"{af.motor_torque_limit_nm!r} N m cannot hold full speed: the rotor "
                              f"drag torque C_m*omega_max^2 is {af.max_drag_torque_nm:.4g} N m")
        if not af.rotor_inertia_kg_m2 > 0.0:
            raise ConfigError(f"{path}.rotor_inertia_kg_m2",
                              "must be > 0 with motor_model: torque_limited")
    return af


def load_airframe(path: str | Path | None = None, overrides: Mapping | None = None) -> Airframe:
    """Load airframe.yaml (or ``path``); ``overrides`` replaces individual keys (validated too, and
    the result checked for plausibility: plausibility.check_airframe)."""
    p = Path(path) if path is not None else DEFAULT_AIRFRAME_PATH
    try:
        data = load_yaml(p.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(str(p), f"not valid YAML: {e}") from None
    data = dict(require_mapping(data, str(p)))
    if overrides:
        for k in overrides:
            if k not in data:
                raise ConfigError(f"airframe.{k}", "unknown key")
        data.update(overrides)
    af = airframe_from_mapping(data)
    check_airframe(af)                  # plausibility (plausibility.py): a real multirotor's ranges
    return af


def with_changes(af: Airframe, **changes) -> Airframe:
    """A copy with some fields changed (for tests and what-if reports)."""
    return replace(af, **changes)
