"""Offboard-loss detection (PX4 COM_OF_LOSS_T) and the "hold level and descend to land" behaviour.

Signal rules (PX4 commander / offboard docs): OFFBOARD may be entered only while setpoints stream at
>= 2 Hz (the last two arrived <= 0.5 s apart and the newest is <= 0.5 s old); the signal is LOST
once the newest setpoint is older than offboard_loss_timeout_s. Times are the plant's simulated s.
"""
from __future__ import annotations

import math

from .position_control import VerticalSpeedController
from .quaternion import from_euler, to_euler

MIN_STREAM_PERIOD_S = 0.5  # >= 2 Hz


class OffboardSignal:
    """Tracks arrival times of valid offboard setpoints (simulated time, s)."""

    def __init__(self, loss_timeout_s: float = 1.0):
        self.loss_timeout_s = float(loss_timeout_s)
        self.last_t = None
        self.prev_t = None

    def received(self, t: float) -> None:
        self.prev_t, self.last_t = self.last_t, float(t)

    def streaming(self, t: float) -> bool:
        """True when a >= 2 Hz stream is present (required to enter OFFBOARD or arm in it)."""
        return (self.last_t is not None and self.prev_t is not None
                and t - self.last_t <= MIN_STREAM_PERIOD_S
                and self.last_t - self.prev_t <= MIN_STREAM_PERIOD_S)

    def lost(self, t: float) -> bool:
        """True when no setpoint for more than loss_timeout_s (never received also counts)."""
        return self.last_t is None or t - self.last_t > self.loss_timeout_s

    def age(self, t: float) -> float:
        return math.inf if self.last_t is None else t - self.last_t


class LevelDescent:
    """Failsafe / AUTO.LAND: roll = pitch = 0, yaw held, vertical speed loop at descent_speed_m_s."""

    def __init__(self, descent_speed_m_s: float = 0.7, vz: VerticalSpeedController | None = None):
        self.descent_speed_m_s = float(descent_speed_m_s)
        self.vz = vz or VerticalSpeedController()
        self.yaw_hold = None

    def reset(self, yaw: float) -> None:
        self.yaw_hold = yaw
        self.vz.reset()

    def step(self, q, vel_ned, hover_thrust: float, dt: float):
        """-> (q_sp, thrust 0..1): level attitude at the held yaw, thrust for descent at v_land."""
        roll, pitch, yaw = to_euler(q)
        if self.yaw_hold is None:
            self.yaw_hold = yaw
        thrust = self.vz.step(self.descent_speed_m_s, vel_ned[2], hover_thrust, roll, pitch, dt)
        return from_euler(0.0, 0.0, self.yaw_hold), thrust
