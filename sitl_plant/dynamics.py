"""6-DOF rigid-body quadrotor with motor lag and liquid slosh: pure core in plain floats.

World NED (z down, ground at z = 0), body FRD, quaternion [w, x, y, z] body -> world (Hamilton).
State is a flat list of 21 floats (see the index constants). Equations (paper numbering):
- thrust F_i = c_T omega_i^2 along -z_body, with Eq. 14 loss of effectiveness alpha_i F_i + tau_i;
- torques (Eq. 1): tau_roll = l(F2+F3-F1-F4), tau_pitch = l(F1+F3-F2-F4),
  tau_yaw = C_m(w1^2+w2^2-w3^2-w4^2) (CCW rotors 1, 2 push the body CW = +yaw in FRD);
- Newton-Euler J w' = tau - w x (J w) + tau_gyro, tau_gyro = -w x (J_m Omega_g e_z),
  Omega_g = -w1-w2+w3+w4 -> roll -q J_m Omega_g, pitch +p J_m Omega_g (Eq. 2's rotor terms);
- translation (Eq. 3): v' = R a_sf + g e_z, a_sf = (thrust + liquid reaction)/m_total;
- motor lag omega' = (omega_ss - omega)/T_m; slosh per slosh.py, driven by the specific force at
  the tank, a_sf + alpha x r_t + w x (w x r_t) (alpha from the torques without the slosh reaction;
  the neglected loop term is O(m1 |r_t|^2 / J), ~3 % with 8 kg, see docs/plant.md).
Liquid: total mass m + m_L; its inertia as a point mass at r_t (parallel axis, full 3x3 J);
torque r_t x (-m_L a_sf) + delta x (-m1 a_sf) (displaced weight) + r_s x (-m1 delta'') (reaction).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Sequence

from .airframe import Airframe
from .slosh import SloshParams, clamp_bounce, slosh_params

# flat state layout
PX, PY, PZ, VX, VY, VZ, QW, QX, QY, QZ, P, Q, R = range(13)
W1, W2, W3, W4 = 13, 14, 15, 16
DX, DY, DVX, DVY = 17, 18, 19, 20
STATE_SIZE = 21

GROUND_LEVEL_TIME_S = 0.1   # time constant for levelling the attitude while resting on the legs


def quat_from_euler(roll: float, pitch: float, yaw: float) -> tuple:
    """ZYX Euler (rad) -> quaternion [w, x, y, z] body -> world."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def euler_from_quat(w: float, x: float, y: float, z: float) -> tuple:
    """Quaternion -> ZYX Euler (roll, pitch, yaw), rad."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


@dataclass(frozen=True)
class VehicleState:
    """Snapshot of the true state (SI, NED/FRD)."""

    t: float
    pos_ned: tuple
    vel_ned: tuple
    quat: tuple              # (w, x, y, z) body -> world
    rates_frd: tuple         # (p, q, r) rad/s
    omega_motor: tuple       # rad/s, motors 1..4
    slosh: tuple             # (delta_x, delta_y, rate_x, rate_y) m, m/s in FRD
    accel_frd: tuple         # specific force, m/s^2 (what an accelerometer at the CG reads)

    @property
    def euler(self) -> tuple:
        return euler_from_quat(*self.quat)

    @property
    def roll(self) -> float:
        return self.euler[0]

    @property
    def pitch(self) -> float:
        return self.euler[1]

    @property
    def yaw(self) -> float:
        return self.euler[2]


def initial_state(pos_ned: Sequence[float] = (0.0, 0.0, 0.0), yaw: float = 0.0) -> List[float]:
    """Level, at rest, motors stopped, liquid at rest."""
    x = [0.0] * STATE_SIZE
    x[PX], x[PY], x[PZ] = (float(v) for v in pos_ned)
    x[QW], x[QX], x[QY], x[QZ] = quat_from_euler(0.0, 0.0, yaw)
    return x


def _clip_rate(w: float, dw: float, wmax: float) -> float:
    """Motor acceleration with the speed held at the clip: 0 when pushing past [0, wmax]."""
    if (w >= wmax and dw > 0.0) or (w <= 0.0 and dw < 0.0):
        return 0.0
    return dw


def tank_inertia(J: Sequence[float], liquid_kg: float, r: Sequence[float]) -> tuple:
    """Airframe diag(J) plus a point mass m_L at r (parallel axis): full symmetric 3x3, row-major."""
    rx, ry, rz = r
    m = liquid_kg
    return (J[0] + m * (ry * ry + rz * rz), -m * rx * ry, -m * rx * rz,
            -m * rx * ry, J[1] + m * (rx * rx + rz * rz), -m * ry * rz,
            -m * rx * rz, -m * ry * rz, J[2] + m * (rx * rx + ry * ry))


def inverse3(a: Sequence[float]) -> tuple:
    """Inverse of a 3x3 row-major matrix (plain floats)."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = a
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = 1.0 / det
    return (c00 * inv, (a02 * a21 - a01 * a22) * inv, (a01 * a12 - a02 * a11) * inv,
            c01 * inv, (a00 * a22 - a02 * a20) * inv, (a02 * a10 - a00 * a12) * inv,
            c02 * inv, (a01 * a20 - a00 * a21) * inv, (a00 * a11 - a01 * a10) * inv)


class QuadrotorModel:
    """Equations of motion with the current load and actuator-effectiveness parameters.

    Pure: no clock, no I/O. ``derivative`` and ``rk4_step`` work on flat float lists.
    """

    def __init__(self, airframe: Airframe, tank_offset_frd_m: Sequence[float] = (0.0, 0.0, 0.0),
                 tank_size_m: Sequence[float] = (0.25, 0.25), damping_ratio: float = 0.05,
                 liquid_kg: float = 0.0):
        self.af = airframe
        self.c_t = airframe.thrust_coeff
        self.c_m = airframe.drag_torque_coeff
        self.l = airframe.moment_arm_m
        self.j_m = airframe.rotor_inertia_kg_m2
        self.t_m = airframe.motor_time_constant_s
        self.inv_tm = 1.0 / self.t_m
        self.wmax = airframe.omega_max_rad_s
        self.rotor_reaction = bool(airframe.rotor_reaction_torque)
        self.g = airframe.gravity_m_s2
        self.f_max = airframe.max_thrust_n
        self.tank_offset = tuple(float(v) for v in tank_offset_frd_m)
        self.tank_size = tuple(float(v) for v in tank_size_m)
        self.damping_ratio = float(damping_ratio)
        self.loe_alpha = [1.0, 1.0, 1.0, 1.0]     # Eq. 14 per motor (faults.py keeps them in sync)
        self.loe_offset_n = [0.0, 0.0, 0.0, 0.0]
        self.last_specific_force = (0.0, 0.0, -self.g)
        self.set_liquid(liquid_kg)

    def set_liquid(self, liquid_kg: float) -> None:
        """Recompute mass, inertia and slosh mode for a new liquid mass (spray draining)."""
        self.liquid_kg = max(float(liquid_kg), 0.0)
        self.mass = self.af.mass_kg + self.liquid_kg
        self.J = tank_inertia(self.af.inertia_kg_m2, self.liquid_kg, self.tank_offset)
        self.Jinv = inverse3(self.J)
        self.slosh: SloshParams = slosh_params(self.liquid_kg, self.tank_size[0], self.tank_size[1],
                                               self.g, self.damping_ratio)

    # ------------------------------------------------------------------ core
    def motor_thrusts(self, w1: float, w2: float, w3: float, w4: float) -> tuple:
        """Per-motor thrust (N) with Eq. 14 applied, limited to [0, F_max]."""
        ct, fm, a, b = self.c_t, self.f_max, self.loe_alpha, self.loe_offset_n
        out = []
        for i, w in enumerate((w1, w2, w3, w4)):
            f = a[i] * ct * w * w + b[i]
            out.append(0.0 if f < 0.0 else (fm if f > fm else f))
        return tuple(out)

    def derivative(self, x: Sequence[float], wss: Sequence[float]) -> List[float]:
        """dx/dt for state x with motor steady speeds wss (rad/s, faults already applied)."""
        (px, py, pz, vx, vy, vz, qw, qx, qy, qz, p, q, r,
         w1, w2, w3, w4, dx, dy, dvx, dvy) = x
        F1, F2, F3, F4 = self.motor_thrusts(w1, w2, w3, w4)
        thrust = F1 + F2 + F3 + F4
        l = self.l
        tx = l * (F2 + F3 - F1 - F4)                                      # Eq. 1 u2
        ty = l * (F1 + F3 - F2 - F4)                                      # Eq. 1 u3
        tz = self.c_m * (w1 * w1 + w2 * w2 - w3 * w3 - w4 * w4)           # Eq. 1 u4
        # motor lag; no speed change past the clip at [0, omega_max] (rk4_step limits omega there)
        inv_tm, wmax = self.inv_tm, self.wmax
        dw1, dw2, dw3, dw4 = ((wss[0] - w1) * inv_tm, (wss[1] - w2) * inv_tm,
                              (wss[2] - w3) * inv_tm, (wss[3] - w4) * inv_tm)
        if not (0.0 < w1 < wmax and 0.0 < w2 < wmax and 0.0 < w3 < wmax and 0.0 < w4 < wmax):
            dw1, dw2, dw3, dw4 = (_clip_rate(w1, dw1, wmax), _clip_rate(w2, dw2, wmax),
                                  _clip_rate(w3, dw3, wmax), _clip_rate(w4, dw4, wmax))
        H = self.j_m * (-w1 - w2 + w3 + w4)                               # J_m Omega_g
        if self.rotor_reaction:     # -dh/dt of the rotors' momentum h = J_m Omega_g e_z
            tz -= self.j_m * (-dw1 - dw2 + dw3 + dw4)
        tx -= q * H                                                       # Eq. 2 roll term
        ty += p * H                                                       # Eq. 2 pitch term
        J00, J01, J02, J10, J11, J12, J20, J21, J22 = self.J
        hx = J00 * p + J01 * q + J02 * r
        hy = J10 * p + J11 * q + J12 * r
        hz = J20 * p + J21 * q + J22 * r
        tx -= q * hz - r * hy                                             # -w x (J w)
        ty -= r * hx - p * hz
        tz -= p * hy - q * hx
        M = self.mass
        az = -thrust / M            # specific force from thrust, body z
        ax = ay = 0.0
        i00, i01, i02, i10, i11, i12, i20, i21, i22 = self.Jinv
        ddx = ddy = 0.0
        sp = self.slosh
        if sp.active:
            rx, ry, rz = self.tank_offset
            m1x, m1y = sp.x.mass_kg, sp.y.mass_kg
            wx, wy = sp.x.omega_rad_s, sp.y.omega_rad_s
            zeta = sp.damping_ratio
            # displaced weight under specific force (0, 0, az): r x (0, 0, f) = (ry f, -rx f, 0)
            f = -sp.liquid_kg * az
            tx += ry * f
            ty -= rx * f
            ty -= dx * (-m1x * az)
            tx += dy * (-m1y * az)
            # specific force at the tank: a_sf + alpha0 x r + w x (w x r)
            al_x = i00 * tx + i01 * ty + i02 * tz
            al_y = i10 * tx + i11 * ty + i12 * tz
            al_z = i20 * tx + i21 * ty + i22 * tz
            cx, cy, cz = q * rz - r * ry, r * rx - p * rz, p * ry - q * rx
            sx = (al_y * rz - al_z * ry) + (q * cz - r * cy)
            sy = (al_z * rx - al_x * rz) + (r * cx - p * cz)
            ddx = -2.0 * zeta * wx * dvx - wx * wx * dx - sx
            ddy = -2.0 * zeta * wy * dvy - wy * wy * dy - sy
            fx, fy = -m1x * ddx, -m1y * ddy        # reaction of the sloshing masses on the tank
            # torque of (fx,0,0) at (rx+dx, ry, rz) and of (0,fy,0) at (rx, ry+dy, rz)
            tx += -rz * fy
            ty += rz * fx
            tz += -ry * fx + rx * fy
            ax, ay = fx / M, fy / M
        dp = i00 * tx + i01 * ty + i02 * tz
        dq = i10 * tx + i11 * ty + i12 * tz
        dr = i20 * tx + i21 * ty + i22 * tz
        self.last_specific_force = (ax, ay, az)
        # body -> world rotation of the specific force, plus gravity (Eq. 3)
        r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
        r01 = 2.0 * (qx * qy - qw * qz)
        r02 = 2.0 * (qx * qz + qw * qy)
        r10 = 2.0 * (qx * qy + qw * qz)
        r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
        r12 = 2.0 * (qy * qz - qw * qx)
        r20 = 2.0 * (qx * qz - qw * qy)
        r21 = 2.0 * (qy * qz + qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        return [vx, vy, vz,
                r00 * ax + r01 * ay + r02 * az,
                r10 * ax + r11 * ay + r12 * az,
                r20 * ax + r21 * ay + r22 * az + self.g,
                0.5 * (-qx * p - qy * q - qz * r),
                0.5 * (qw * p + qy * r - qz * q),
                0.5 * (qw * q - qx * r + qz * p),
                0.5 * (qw * r + qx * q - qy * p),
                dp, dq, dr,
                dw1, dw2, dw3, dw4,
                dvx, dvy, ddx, ddy]

    def rk4_step(self, x: List[float], h: float, wss: Sequence[float]) -> List[float]:
        """One classical RK4 step of length h (s); renormalises the quaternion, bounds slosh."""
        f = self.derivative
        k1 = f(x, wss)
        x2 = [a + 0.5 * h * b for a, b in zip(x, k1)]
        k2 = f(x2, wss)
        x3 = [a + 0.5 * h * b for a, b in zip(x, k2)]
        k3 = f(x3, wss)
        x4 = [a + h * b for a, b in zip(x, k3)]
        k4 = f(x4, wss)
        h6 = h / 6.0
        y = [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        n = math.sqrt(y[QW] ** 2 + y[QX] ** 2 + y[QY] ** 2 + y[QZ] ** 2)
        y[QW] /= n
        y[QX] /= n
        y[QY] /= n
        y[QZ] /= n
        wmax = self.af.omega_max_rad_s
        for i in (W1, W2, W3, W4):
            y[i] = 0.0 if y[i] < 0.0 else (wmax if y[i] > wmax else y[i])
        sp = self.slosh
        if sp.active:
            y[DX], y[DVX] = clamp_bounce(y[DX], y[DVX], sp.x.limit_m)
            y[DY], y[DVY] = clamp_bounce(y[DY], y[DVY], sp.y.limit_m)
        else:
            y[DX] = y[DY] = y[DVX] = y[DVY] = 0.0
        return y

    def vertical_force_n(self, x: Sequence[float]) -> float:
        """Net world-z force (N, + down) from thrust and gravity; < 0 means lifting."""
        F = sum(self.motor_thrusts(x[W1], x[W2], x[W3], x[W4]))
        qx, qy = x[QX], x[QY]
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        return -F * r22 + self.mass * self.g


def rest_on_ground(x: List[float], h: float) -> None:
    """Vehicle sitting on its legs: z = 0, no velocity, no rates, attitude levelled gently
    (first order, time constant GROUND_LEVEL_TIME_S) keeping the yaw. Mutates x."""
    x[PZ] = 0.0
    x[VX] = x[VY] = x[VZ] = 0.0
    x[P] = x[Q] = x[R] = 0.0
    _, _, yaw = euler_from_quat(x[QW], x[QX], x[QY], x[QZ])
    lw, lx, ly, lz = quat_from_euler(0.0, 0.0, yaw)
    if lw * x[QW] + lx * x[QX] + ly * x[QY] + lz * x[QZ] < 0.0:
        lw, lx, ly, lz = -lw, -lx, -ly, -lz
    k = min(h / GROUND_LEVEL_TIME_S, 1.0)
    qw = x[QW] + k * (lw - x[QW])
    qx = x[QX] + k * (lx - x[QX])
    qy = x[QY] + k * (ly - x[QY])
    qz = x[QZ] + k * (lz - x[QZ])
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    x[QW], x[QX], x[QY], x[QZ] = qw / n, qx / n, qy / n, qz / n
