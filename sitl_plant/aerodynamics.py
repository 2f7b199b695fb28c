"""Aerodynamic loads on the airframe (airframe aerodynamics: true): pure, plain floats.

- Rotor H-force and induced drag, per rotor, in the rotor plane: -c_H omega_i (v_air + w x r_i)_perp
  (Martin & Salaun, ICRA 2010, "The true role of accelerometer feedback in quadrotor control";
  the same term as PX4's Gazebo motor model, PX4-SITL_gazebo-classic src/gazebo_motor_model.cpp
  `air_drag`), with the rotor's own velocity w x r_i = r (-y_i, x_i) from the yaw rate.
  c_H = kappa c_T / R (airframe.rotor_drag_coeff).
- Rotor heave damping along the rotor axis, per rotor: -c_V omega_i v_z (a climbing rotor sees more
  inflow and loses thrust; blade-element momentum theory at hover, airframe.rotor_heave_coeff).
- Body drag -1/2 rho C_D A |v_b| v_b per body axis (C_D A = airframe.body_drag_area_m2).
- Yaw moment: that of the H-forces about O, -c_H sum omega_i (x_i v_y - y_i v_x + d^2 r), and the
  rotors' profile torque at their air-relative speed omega_i -+ r, C_m (omega_i -+ r)^2, linearised:
  -2 C_m omega_i r per rotor. Together they damp the yaw rate.
Forces act at O in the rotor plane (z = 0), so they have no roll/pitch moment about O.
Derivation and constants: docs/plant.md "Aerodynamics".
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple


class AeroConstants(NamedTuple):
    c_h: float           # rotor in-plane force per (rad/s)(m/s), N/((rad/s)(m/s))
    c_v: float           # rotor axial (heave) force per (rad/s)(m/s), N/((rad/s)(m/s))
    arm_m: float         # l: x and y of each rotor (X frame), m
    kx: float            # 1/2 rho C_D A along body x, kg/m
    ky: float
    kz: float
    yaw_damping: float   # c_H d^2 + 2 C_m (d^2 = 2 l^2): yaw moment per (rad/s of r)(rad/s of omega), N m s/rad^2


def aero_constants(airframe) -> AeroConstants:
    """The constants aero_loads needs, from an Airframe."""
    af = airframe
    half_rho = 0.5 * af.air_density_kg_m3
    l = af.moment_arm_m
    kx, ky, kz = (half_rho * a for a in af.body_drag_area_m2)
    return AeroConstants(af.rotor_drag_coeff, af.rotor_heave_coeff, l, kx, ky, kz,
                         af.rotor_drag_coeff * 2.0 * l * l + 2.0 * af.drag_torque_coeff)


def aero_loads(x: Sequence[float], wind_ned: Sequence[float], k: AeroConstants) -> tuple:
    """(F_x, F_y, F_z) body-axis force at O, N, and the yaw moment M_z, N m, for the flat state x
    (dynamics.py layout: velocity 3..5, quaternion 6..9, r 12, motor speeds 13..16) in air moving
    at wind_ned (m/s NED)."""
    _, _, _, vx, vy, vz, qw, qx, qy, qz, _, _, r, w1, w2, w3, w4 = x[:17]
    ch, cv, l, kx, ky, kz, yaw_damping = k
    ux, uy, uz = vx - wind_ned[0], vy - wind_ned[1], vz - wind_ned[2]
    # air-relative velocity of O in body axes: v_b = R^T u = u - 2 q_w (q_v x u) + 2 q_v x (q_v x u)
    cx, cy, cz = qy * uz - qz * uy, qz * ux - qx * uz, qx * uy - qy * ux
    bx = ux + 2.0 * (qy * cz - qz * cy - qw * cx)
    by = uy + 2.0 * (qz * cx - qx * cz - qw * cy)
    bz = uz + 2.0 * (qx * cy - qy * cx - qw * cz)
    ws = w1 + w2 + w3 + w4
    sx = l * (w1 - w2 + w3 - w4)          # sum omega_i x_i (airframe.MOTOR_LAYOUT signs)
    sy = l * (w1 - w2 - w3 + w4)          # sum omega_i y_i
    fx = -ch * (ws * bx - r * sy) - kx * abs(bx) * bx
    fy = -ch * (ws * by + r * sx) - ky * abs(by) * by
    fz = -cv * ws * bz - kz * abs(bz) * bz
    mz = -ch * (sx * by - sy * bx) - yaw_damping * ws * r
    return fx, fy, fz, mz
