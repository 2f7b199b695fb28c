"""Built-in vertical-speed loop and position hold (AUTO.LOITER / land / failsafe descent). NED, SI.

Vertical: a_d = K_v (vz_sp - vz) + I (down positive); collective thrust (normalised 0..1)
  T = hover_thrust (1 - a_d/g) / (cos(roll) cos(pitch)).
hover_thrust (normalised, m g / (4 F_max)) plays the role of PX4's hover-thrust estimate.
Position hold: v_sp = K_p (p_sp - p) (limited), a_sp = K_vxy (v_sp - v), tilt from a_sp in the
heading frame: pitch = -atan(a_fwd/g), roll = atan(a_right/g), limited to tilt_max.
"""
from __future__ import annotations

import math

from .quaternion import from_euler, to_euler

G = 9.80665


class VerticalSpeedController:
    """k_v, k_i: PX4's stock MPC_Z_VEL_P_ACC 4 and MPC_Z_VEL_I_ACC 2 (mc_pos_control_params.c)."""

    def __init__(self, k_v: float = 4.0, k_i: float = 2.0, int_lim_m_s2: float = 3.0,
                 thrust_min: float = 0.05, thrust_max: float = 0.95):
        self.k_v, self.k_i, self.int_lim = k_v, k_i, int_lim_m_s2
        self.thrust_min, self.thrust_max = thrust_min, thrust_max
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def step(self, vz_sp: float, vz: float, hover_thrust: float, roll: float, pitch: float, dt: float) -> float:
        e = vz_sp - vz
        self.integral = max(-self.int_lim, min(self.int_lim, self.integral + self.k_i * e * dt))
        a_down = self.k_v * e + self.integral
        tilt = max(0.5, math.cos(roll) * math.cos(pitch))
        t = hover_thrust * (1.0 - a_down / G) / tilt
        return max(self.thrust_min, min(self.thrust_max, t))


class PositionHold:
    """Hold a NED position and yaw: -> (q_sp, thrust)."""

    def __init__(self, k_p: float = 1.0, k_v: float = 2.0, v_max_xy: float = 2.0, v_max_z: float = 1.0,
                 tilt_max_rad: float = math.radians(20.0)):
        self.k_p, self.k_v, self.v_max_xy, self.v_max_z = k_p, k_v, v_max_xy, v_max_z
        self.tilt_max = tilt_max_rad
        self.vz = VerticalSpeedController()
        self.target = None  # (n, e, d, yaw)

    def reset(self, pos_ned, yaw: float) -> None:
        self.target = (pos_ned[0], pos_ned[1], pos_ned[2], yaw)
        self.vz.reset()

    def step(self, q, pos_ned, vel_ned, hover_thrust: float, dt: float, vz_sp: float | None = None):
        """vz_sp: a vertical speed setpoint (m/s, down) instead of holding the height (AUTO.LAND:
        FlightTaskAuto's land keeps the xy position and sets only the vertical speed)."""
        roll, pitch, yaw = to_euler(q)
        if self.target is None:
            self.reset(pos_ned, yaw)
        tn, te, td, tyaw = self.target
        vn = _lim(self.k_p * (tn - pos_ned[0]), self.v_max_xy)
        ve = _lim(self.k_p * (te - pos_ned[1]), self.v_max_xy)
        vd = _lim(self.k_p * (td - pos_ned[2]), self.v_max_z) if vz_sp is None else vz_sp
        an, ae = self.k_v * (vn - vel_ned[0]), self.k_v * (ve - vel_ned[1])
        c, s = math.cos(yaw), math.sin(yaw)
        a_fwd, a_right = c * an + s * ae, -s * an + c * ae
        pitch_sp = _lim(-math.atan2(a_fwd, G), self.tilt_max)
        roll_sp = _lim(math.atan2(a_right, G), self.tilt_max)
        thrust = self.vz.step(vd, vel_ned[2], hover_thrust, roll, pitch, dt)
        return from_euler(roll_sp, pitch_sp, tyaw), thrust


def _lim(x: float, m: float) -> float:
    return m if x > m else -m if x < -m else x
