"""Plausibility of an airframe and its load: the range a real multirotor's number lies in.

airframe.py's key table refuses what cannot be computed (NaN, a negative mass); these refuse
what computes but is no multirotor: `mass_kg: 1e12`, a thrust-to-weight ratio of 1e9, a body
whose inertia no rigid body has, rotors that overlap or whose tips pass Mach 0.9, a motor lag
the RK4 step cannot integrate, a liquid load the rotors cannot lift. load_airframe applies them
to every airframe the plant flies (airframe.yaml with a scenario's `airframe:` overrides);
airframe_from_mapping alone, for hand-written test bodies, checks types and signs only.
Each check is one line; docs/configuration.md "The plant" is the same table.
"""
from __future__ import annotations

import math

from .config_errors import within

# hover at 80 % .. 10 % of full thrust: PX4's MPC_THR_HOVER range 0.1..0.8
# (src/modules/mc_pos_control/mc_pos_control_params.c)
THRUST_TO_WEIGHT = (1.25, 10.0)
SPEED_OF_SOUND_M_S = 343.0      # ISA sea level, 20 degC
RK4_STABILITY = 2.785           # RK4 is stable for a real pole lambda while |lambda| h <= 2.785


def check_airframe(af, path: str = "airframe") -> None:
    """ConfigError naming the first implausible key of Airframe `af` (see the module doc)."""
    m, d, big_r, l = af.mass_kg, af.arm_length_m, af.rotor_radius_m, af.moment_arm_m
    within(f"{path}.mass_kg", m, 0.02, 1000.0, "kg", "a 27 g Crazyflie 2.1 to a 600 kg passenger multirotor")
    within(f"{path}.gravity_m_s2", af.gravity_m_s2, 9.7, 10.0, "m/s^2",
           "Earth's surface, 9.78 at the equator to 9.83 at the poles, or the round 10")
    within(f"{path}.arm_length_m", d, 0.03, 5.0, "m", "motor to centre: 0.046 m on a Crazyflie to 5 m")
    within(f"{path}.rotor_radius_m", big_r, 0.01, l, "m",
           "at most arm_length_m/sqrt(2): neighbouring rotors, sqrt(2) arm_length_m apart, must not overlap")
    for i, j in enumerate(af.inertia_kg_m2):
        within(f"{path}.inertia_kg_m2[{i}]", j, 0.1 * d, d + big_r, "m",
               "0.1 arm_length_m .. arm_length_m + rotor_radius_m: at least 1 % of the mass at the motors, "
               "all of it inside the rotor discs", derived=("radius of gyration sqrt(J/mass_kg)", math.sqrt(j / m)))
    total = sum(af.inertia_kg_m2)
    for i, j in enumerate(af.inertia_kg_m2):
        within(f"{path}.inertia_kg_m2[{i}]", j, 0.0, total - j, "kg m^2",
               "the principal moments of a rigid body obey J_i <= J_j + J_k")
    within(f"{path}.max_thrust_n", af.max_thrust_n, *THRUST_TO_WEIGHT, "",
           "hover at 80 % to 10 % of full thrust, PX4's MPC_THR_HOVER range 0.1..0.8",
           derived=("thrust-to-weight 4 max_thrust_n/(mass_kg gravity_m_s2)", af.thrust_to_weight(m)))
    within(f"{path}.motor_gain_rad_s", af.motor_gain_rad_s, 0.0, 0.9 * SPEED_OF_SOUND_M_S, "m/s",
           "blade tips below Mach 0.9", open_lo=True,
           derived=("tip speed (motor_gain_rad_s + motor_idle_rad_s) rotor_radius_m", af.omega_max_rad_s * big_r))
    within(f"{path}.motor_time_constant_s", af.motor_time_constant_s, 0.002, 1.0, "s",
           "2 ms, below any propeller's spin-up (tens of ms), to 1 s: a slower motor holds no attitude")
    within(f"{path}.motor_time_constant_s", af.motor_time_constant_s, af.max_step_s / RK4_STABILITY, math.inf,
           "s", "at least max_step_s/2.785: the RK4 step's stability limit for the motor's pole -1/T_m")


def check_liquid(af, liquid_kg: float, path: str = "payload.liquid_kg") -> None:
    """ConfigError when the four rotors at full thrust cannot lift the airframe and `liquid_kg`."""
    lift_kg = 4.0 * af.max_thrust_n / af.gravity_m_s2 - af.mass_kg
    within(path, liquid_kg, 0.0, lift_kg, "kg",
           "below what the rotors lift: 4 airframe.max_thrust_n/airframe.gravity_m_s2 - airframe.mass_kg",
           open_hi=True)
