"""Offboard-loss detection (PX4 COM_OF_LOSS_T) and the "hold level and descend to land" behaviour.

Signal rule, as PX4's commander has it (``OffboardChecks::checkAndReport`` in
HealthAndArmingChecks/checks/offboardCheck.cpp; ``Commander::offboard_control_update`` before it):
the offboard signal is PRESENT while the newest valid setpoint is younger than COM_OF_LOSS_T
(``now < last + COM_OF_LOSS_T``) and LOST otherwise. One setpoint is enough to make OFFBOARD
available (there is no "stream at 2 Hz first" check in the code; that is advice to clients, which
follows from the default 1 s timeout); only losing the signal waits COM_OF_LOSS_T. Times are the
plant's simulated s.
"""
from __future__ import annotations

import math

from .land_speed import land_speed
from .params import AutopilotParams
from .position_control import PositionHold, VerticalSpeedController
from .quaternion import from_euler, to_euler


class OffboardSignal:
    """Arrival time of the newest valid offboard setpoint (simulated time, s)."""

    def __init__(self, loss_timeout_s: float = 1.0):
        self.loss_timeout_s = float(loss_timeout_s)
        self.last_t = None

    def received(self, t: float) -> None:
        self.last_t = float(t)

    def present(self, t: float) -> bool:
        """True while the newest setpoint is younger than loss_timeout_s: OFFBOARD may be
        entered (and armed in) from the first valid setpoint on."""
        return self.last_t is not None and t - self.last_t < self.loss_timeout_s

    def lost(self, t: float) -> bool:
        """True when no setpoint for loss_timeout_s or more (never received also counts)."""
        return not self.present(t)

    def age(self, t: float) -> float:
        return math.inf if self.last_t is None else t - self.last_t


class LevelDescent:
    """Failsafe / AUTO.LAND: the vertical speed loop at the land speed of land_speed.py (PX4's
    MPC_LAND_* profile) for the height above the ground; yaw held; the horizontal position where
    the landing began held (PositionHold, as FlightTaskAuto's land position), or with no position
    (step's pos_ned None) roll = pitch = 0."""

    def __init__(self, params=None, vz: VerticalSpeedController | None = None):
        self.params = params if params is not None else AutopilotParams()
        self.vz = vz or VerticalSpeedController()
        self.hold = PositionHold(tilt_max_rad=math.radians(self.params.MPC_TILTMAX_AIR))
        self.hold.vz = self.vz
        self.yaw_hold = None
        self.last_speed_m_s = None      # the descent speed setpoint of the last step

    def reset(self, yaw: float, pos_ned=None) -> None:
        self.yaw_hold = yaw
        self.vz.reset()
        self.hold.target = None if pos_ned is None else (pos_ned[0], pos_ned[1], pos_ned[2], yaw)

    def step(self, q, vel_ned, hover_thrust: float, dt: float, pos_ned=None,
             home_z_ned: float | None = None, dist_bottom_m: float | None = None):
        """-> (q_sp, thrust 0..1) for the land speed at this height (pos_ned, home_z_ned NED m;
        dist_bottom_m the distance sensor's, None without one)."""
        roll, pitch, yaw = to_euler(q)
        if self.yaw_hold is None:
            self.yaw_hold = yaw
        z = 0.0 if pos_ned is None else pos_ned[2]
        v = land_speed(self.params, z, home_z_ned, dist_bottom_m)
        self.last_speed_m_s = v
        if pos_ned is not None:
            if self.hold.target is None:
                self.hold.target = (pos_ned[0], pos_ned[1], pos_ned[2], self.yaw_hold)
            return self.hold.step(q, pos_ned, vel_ned, hover_thrust, dt, vz_sp=v)
        thrust = self.vz.step(v, vel_ned[2], hover_thrust, roll, pitch, dt)
        return from_euler(0.0, 0.0, self.yaw_hold), thrust
