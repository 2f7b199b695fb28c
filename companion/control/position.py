"""Position loop: NED position P -> velocity PI -> acceleration -> thrust vector -> (roll_d, pitch_d), thrust N.

Pure, plain floats. NED world, z down; thrust acts along -z_body. With the commanded acceleration a
(m/s^2, NED) the thrust vector is T = m (a - g e_z); its direction gives the body z axis
b3 = -T/|T|, and the collective thrust is |T| (this is the tilt compensation m(g - a_z)/cos(tilt)).
For yaw psi, b3 rotated into the heading frame is (cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta))
(ZYX Euler), so phi = asin(-b3'_y), theta = atan2(b3'_x, b3'_z).
The velocity integrators (with conditional anti-windup) absorb the mass error: liquid load, drain.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from .attitude import AttitudeSetpoint
from .params import ControlParams


class PositionDiag(NamedTuple):
    vel_sp_ned: tuple   # m/s
    acc_sp_ned: tuple   # m/s^2 (after limits)
    integ_ned: tuple    # m/s^2


def _lim(x: float, m: float) -> float:
    return m if x > m else -m if x < -m else x


class PositionController:
    """cfg: ControlParams (uses .vehicle and .position)."""

    def __init__(self, cfg: ControlParams):
        self.v = cfg.vehicle
        self.p = cfg.position
        self.mass_kg = self.v.mass_kg + self.v.payload_kg
        self.reset()

    def reset(self) -> None:
        self.ix = self.iy = self.iz = 0.0
        self.diag = PositionDiag((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def step(self, pos_ned: Sequence[float], vel_ned: Sequence[float], yaw: float, ref,
             dt: float, on_ground: bool = False) -> tuple[AttitudeSetpoint, float]:
        """ref: (pos_ned, vel_ned, yaw, phase) (mission.Reference). Returns (attitude setpoint, thrust N).

        on_ground (control/ground.py): the horizontal integrators are held at zero, since the
        ground stops any horizontal correction. The vertical one keeps integrating: it is what
        lifts an unexpected payload off (bounded by integ_max_z, conditional anti-windup)."""
        p, g = self.p, self.v.gravity_mps2
        rp, rv, yaw_d = ref[0], ref[1], ref[2]
        kpx, kpz = p.kp_pos
        # P on position + velocity feed-forward, limited (horizontal norm, vertical)
        vx = rv[0] + kpx * (rp[0] - pos_ned[0])
        vy = rv[1] + kpx * (rp[1] - pos_ned[1])
        vz = _lim(rv[2] + kpz * (rp[2] - pos_ned[2]), p.vel_max_z_mps)
        h = math.hypot(vx, vy)
        if h > p.vel_max_xy_mps:
            s = p.vel_max_xy_mps / h
            vx, vy = vx * s, vy * s
        # velocity PI
        kvx, kvz = p.kp_vel
        kix, kiz = p.ki_vel
        ex, ey, ez = vx - vel_ned[0], vy - vel_ned[1], vz - vel_ned[2]
        ax = kvx * ex + self.ix
        ay = kvx * ey + self.iy
        az = kvz * ez + self.iz
        # horizontal acceleration limit: accel_max and the tilt limit for the current vertical demand
        fz = g - az                                   # upward specific force needed, m/s^2
        if fz < 0.1 * g:
            fz = 0.1 * g
        amax = min(p.accel_max_xy_mps2, fz * math.tan(p.tilt_max_rad))
        ah = math.hypot(ax, ay)
        sat_xy = ah > amax
        if sat_xy:
            s = amax / ah
            ax, ay = ax * s, ay * s
        tz = self.mass_kg * fz                        # upward thrust component, N
        tx, ty = self.mass_kg * ax, self.mass_kg * ay
        thrust = math.sqrt(tx * tx + ty * ty + tz * tz)
        sat_z = thrust > p.thrust_max_n or thrust < p.thrust_min_n
        thrust = min(max(thrust, p.thrust_min_n), p.thrust_max_n)
        # conditional integration (anti-windup): freeze when saturated and the error pushes further
        if on_ground:
            self.ix = self.iy = 0.0
        elif not (sat_xy and (ex * ax + ey * ay) > 0.0):
            self.ix = _lim(self.ix + kix * ex * dt, p.integ_max_xy_mps2)
            self.iy = _lim(self.iy + kix * ey * dt, p.integ_max_xy_mps2)
        if not (sat_z and ((thrust >= p.thrust_max_n and ez < 0.0) or (thrust <= p.thrust_min_n and ez > 0.0))):
            self.iz = _lim(self.iz + kiz * ez * dt, p.integ_max_z_mps2)
        # body z axis b3 = -T/|T| = (-tx, -ty, tz)/n in NED (tz is upward), rotated by -yaw
        n = math.sqrt(tx * tx + ty * ty + tz * tz)
        bx, by, bz = -tx / n, -ty / n, tz / n
        c, s = math.cos(yaw), math.sin(yaw)
        hx, hy = c * bx + s * by, -s * bx + c * by
        roll_d = math.asin(max(-1.0, min(1.0, -hy)))
        pitch_d = math.atan2(hx, bz)
        self.diag = PositionDiag((vx, vy, vz), (ax, ay, az), (self.ix, self.iy, self.iz))
        return AttitudeSetpoint(roll_d, pitch_d, yaw_d), thrust
