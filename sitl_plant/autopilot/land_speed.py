"""AUTO.LAND / failsafe descent speed near the ground, as PX4's FlightTaskAuto::_prepareLandSetpoints
(src/modules/flight_mode_manager/tasks/Auto/FlightTaskAuto.cpp):

    v = interpolate(d_ground, MPC_LAND_ALT2, MPC_LAND_ALT1, MPC_LAND_SPEED, MPC_Z_VEL_MAX_DN)
    v = MPC_LAND_CRWL   if a distance sensor is valid and d_bottom <= MPC_LAND_ALT3

math::interpolate clamps: MPC_LAND_SPEED at or below ALT2, MPC_Z_VEL_MAX_DN at or above ALT1,
linear between. d_ground is FlightTask::_evaluateDistanceToGround
(tasks/FlightTask/FlightTask.cpp): the distance sensor's d_bottom when valid, else the height
above home, else -z. Defaults (PX4's stock values) are in params.py: mc_pos_control's
multicopter_takeoff_land_params.c (ALT1 10 m, ALT2 5 m, ALT3 1 m, LAND_SPEED 0.7 m/s, LAND_CRWL
0.3 m/s) and multicopter_position_control_limits_params.c (Z_VEL_MAX_DN 1.5 m/s). Down positive, m/s.
"""
from __future__ import annotations

import math


def interpolate(x: float, x_low: float, x_high: float, y_low: float, y_high: float) -> float:
    """PX4 math::interpolate: y_low at or below x_low, y_high at or above x_high, linear between."""
    if x <= x_low:
        return y_low
    if x >= x_high:
        return y_high
    return y_low + (x - x_low) / (x_high - x_low) * (y_high - y_low)


def distance_to_ground(z_ned: float, home_z_ned: float | None, dist_bottom_m: float | None) -> float:
    """FlightTask::_evaluateDistanceToGround: the distance sensor's reading when valid (finite),
    else the height above home, else -z (m)."""
    if dist_bottom_m is not None and math.isfinite(dist_bottom_m):
        return dist_bottom_m
    if home_z_ned is not None:
        return -(z_ned - home_z_ned)
    return -z_ned


def land_speed(params, z_ned: float, home_z_ned: float | None = None,
               dist_bottom_m: float | None = None) -> float:
    """Descent speed setpoint (m/s, down positive) at this height; params: AutopilotParams."""
    p = params
    d = distance_to_ground(z_ned, home_z_ned, dist_bottom_m)
    v = interpolate(d, p.MPC_LAND_ALT2, p.MPC_LAND_ALT1, p.MPC_LAND_SPEED, p.MPC_Z_VEL_MAX_DN)
    if dist_bottom_m is not None and math.isfinite(dist_bottom_m) and dist_bottom_m <= p.MPC_LAND_ALT3:
        v = p.MPC_LAND_CRWL
    return v
