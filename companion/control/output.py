"""Saturation and normalisation of the commands to the autopilot's ranges (docs/architecture.md).

Torque (N m) -> normalised roll/pitch/yaw in [-1, 1] by torque_max per axis; collective thrust (N)
-> [0, 1] by thrust_max. The SATURATED physical torque is what the observers must see (anti-windup).
The autopilot's mixer may still shed yaw when the motors saturate; the companion cannot see that
from here, so the per-axis box limit is the best available estimate of the applied torque.
"""
from __future__ import annotations

import math
from typing import Sequence


def clamp(x: float, lo: float, hi: float) -> float:
    """x limited to [lo, hi]; NaN maps to 0 clamped (a NaN must never reach the wire)."""
    if x != x:
        x = 0.0
    return lo if x < lo else hi if x > hi else x


class TorqueOutput:
    """Per-axis torque limit. torque_max_nm: (roll, pitch, yaw) N m == normalised 1.0."""

    __slots__ = ("torque_max_nm",)

    def __init__(self, torque_max_nm: Sequence[float]):
        self.torque_max_nm = tuple(float(v) for v in torque_max_nm)

    def saturate(self, axis: int, torque_nm: float) -> float:
        """Torque of one axis limited to +-torque_max (N m)."""
        m = self.torque_max_nm[axis]
        return clamp(torque_nm, -m, m)

    def normalise(self, torque_nm: Sequence[float]) -> tuple[float, float, float]:
        """(roll, pitch, yaw) N m -> normalised controls in [-1, 1]."""
        m = self.torque_max_nm
        return (clamp(torque_nm[0] / m[0], -1.0, 1.0), clamp(torque_nm[1] / m[1], -1.0, 1.0),
                clamp(torque_nm[2] / m[2], -1.0, 1.0))


def normalise_thrust(thrust_n: float, thrust_max_n: float) -> float:
    """Collective thrust N -> normalised [0, 1] (1.0 == thrust_max_n)."""
    return clamp(thrust_n / thrust_max_n, 0.0, 1.0)


def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles (rad) -> quaternion [w, x, y, z], body -> world (Hamilton), for SET_ATTITUDE_TARGET."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def attitude_target(roll_d: float, pitch_d: float, yaw_d: float, thrust_n: float,
                    thrust_max_n: float) -> tuple[tuple[float, float, float, float], float]:
    """Attitude-mode output: (quaternion [w, x, y, z], normalised thrust [0, 1])."""
    return euler_to_quat(roll_d, pitch_d, yaw_d), normalise_thrust(thrust_n, thrust_max_n)
