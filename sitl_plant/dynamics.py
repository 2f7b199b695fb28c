"""6-DOF rigid-body quadrotor with motor lag and liquid slosh: pure core in plain floats.

World NED (z down, ground at z = 0), body FRD, quaternion [w, x, y, z] body -> world (Hamilton).
State is a flat list of 21 floats (see the index constants). Position and velocity are those of
the airframe reference point O (its CG, where the IMU and GPS sit). Equations (paper numbering):
- thrust F_i = c_T omega_i^2 along -z_body, with Eq. 14 loss of effectiveness alpha_i F_i + tau_i;
- torques (Eq. 1): tau_roll = l(F2+F3-F1-F4), tau_pitch = l(F1+F3-F2-F4),
  tau_yaw = C_m(w1^2+w2^2-w3^2-w4^2) (CCW rotors 1, 2 push the body CW = +yaw in FRD);
- rotors' momentum h = J_m Omega_g e_z, Omega_g = -w1-w2+w3+w4: gyroscopic -w x h (Eq. 2's
  -q J_m Omega_g roll, +p J_m Omega_g pitch) and, unless airframe.rotor_reaction_torque is
  false (Eq. 2 as printed), the spin-up reaction -J_m dOmega_g/dt about z;
- motor lag omega' = (omega_ss - omega)/T_m, held at 0 past the clip [0, omega_max]; with
  airframe.motor_model torque_limited the shaft torque J_m omega' + C_m omega^2 is held inside
  [-Q_brake, Q_max] (motors.torque_limited_rate), so the reaction torque is the physical one;
- aerodynamics (airframe.aerodynamics; aerodynamics.py): rotor H-force, body drag and the yaw
  damping moment, a force at O in the rotor plane plus a yaw moment, in air moving at wind_ned;
- no liquid: J w' = tau - w x (J w) (Eq. 2 by Newton-Euler), v' = R f + g e_z, f = thrust/m
  (Eq. 3); f is the specific force at O, what the accelerometer reads;
- liquid (slosh.py modes): Newton-Euler of the whole system written at O. Bodies: airframe
  (m, J) at O, rigid liquid m0 = m_L - m1x - m1y at r_t, slosh masses m1x at r_t + dx e_x and
  m1y at r_t + dy e_y on springs w_s^2 (damping zeta) along body x, y. With s_i their positions,
  u_i their velocities relative to the body, b_i = w x (w x s_i) + 2 w x u_i, unknowns f (at O),
  alpha = w', dx'', dy'':
      sum m_i (f + alpha x s_i + b_i + e_i d_i'') = thrust
      sum m_i s_i x (f + alpha x s_i + b_i + e_i d_i'') + J alpha + w x J w = tau
      f_x + (alpha x s_x)_x + b_x,x + dx'' = -w_s^2 dx - 2 zeta w_s dx'   (likewise y)
  Uniform gravity cancels in terms of f. Solved per call in closed form (see derivative).
Liquid inertia at delta = 0 is the point mass m_L at r_t (parallel axis, full 3x3 J).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Sequence

from .aerodynamics import aero_constants, aero_loads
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


def rotation_matrix(qw: float, qx: float, qy: float, qz: float) -> tuple:
    """Body -> world rotation R of a unit quaternion, row-major 9-tuple (derivative inlines it)."""
    return (1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
            2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx),
            2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))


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
    accel_frd: tuple         # specific force at the airframe point O (what its accelerometer reads)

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
        self.torque_limited = airframe.torque_limited
        self.q_max = airframe.motor_torque_limit_nm
        self.q_brake = airframe.motor_brake_torque_nm
        self.inv_jm = 1.0 / self.j_m if self.j_m > 0.0 else 0.0
        self.aero = bool(airframe.aerodynamics)
        self._aero_k = aero_constants(airframe)
        self.wind_ned = (0.0, 0.0, 0.0)           # air mass velocity, m/s NED (Vehicle sets it)
        self.g = airframe.gravity_m_s2
        self.f_max = airframe.max_thrust_n
        self.tank_offset = tuple(float(v) for v in tank_offset_frd_m)
        self.tank_size = tuple(float(v) for v in tank_size_m)
        self.damping_ratio = float(damping_ratio)
        self.loe_alpha = [1.0, 1.0, 1.0, 1.0]     # Eq. 14 per motor (faults.py keeps them in sync)
        self.loe_offset_n = [0.0, 0.0, 0.0, 0.0]
        self.drag_scale = None    # per-motor rotor drag factor (propeller fault), None = all 1
        self.last_specific_force = (0.0, 0.0, -self.g)
        self.set_liquid(liquid_kg)

    def set_liquid(self, liquid_kg: float) -> None:
        """Recompute mass, inertia and slosh mode for a new liquid mass (spray draining)."""
        self.liquid_kg = max(float(liquid_kg), 0.0)
        self.mass = self.af.mass_kg + self.liquid_kg
        self.J = tank_inertia(self.af.inertia_kg_m2, self.liquid_kg, self.tank_offset)
        self.Jinv = inverse3(self.J)
        self.set_slosh(slosh_params(self.liquid_kg, self.tank_size[0], self.tank_size[1],
                                    self.g, self.damping_ratio))

    def set_slosh(self, sp: SloshParams) -> None:
        """Use these slosh modes (set_liquid computes them from the tank) and precompute the
        load-dependent constants of the coupled solve in ``derivative``."""
        self.slosh = sp
        act = sp.active
        m1x = sp.x.mass_kg if act else 0.0
        m1y = sp.y.mass_kg if act else 0.0
        wx, wy = (sp.x.omega_rad_s, sp.y.omega_rad_s) if act else (0.0, 0.0)
        rx, ry, rz = self.tank_offset
        mL, M = self.liquid_kg, self.mass
        J = self.J
        a01, a10 = (mL - m1x) * rz, -(mL - m1y) * rz     # constant entries of the coupling block
        # rigid liquid m0 = m_L - m1x - m1y at r_t; slosh masses at r_t + dx e_x, r_t + dy e_y
        self._k = (mL, m1x, m1y, wx * wx, wy * wy, 2.0 * sp.damping_ratio * wx,
                   2.0 * sp.damping_ratio * wy, rx, ry, rz, mL * rx, mL * ry, mL * rz,
                   1.0 / (M - m1x), 1.0 / (M - m1y), 1.0 / M,
                   a01, a10,
                   # J about the reference point at delta = 0 minus the slosh masses' k k^T
                   # (k_x = r x e_x = (0, rz, -ry), k_y = r x e_y = (-rz, 0, rx)); the constant
                   # parts of the Schur complement -d1 a10^2, -d0 a01^2 folded in
                   J[0] - m1y * rz * rz - a10 * a10 / (M - m1y),
                   J[4] - m1x * rz * rz - a01 * a01 / (M - m1x),
                   J[8] - m1x * ry * ry - m1y * rx * rx,
                   J[1], J[2] + m1y * rz * rx, J[5] + m1x * rz * ry,
                   J[0], J[4], J[8], J[1], J[2], J[5])

    # ------------------------------------------------------------------ core
    def motor_thrusts(self, w1: float, w2: float, w3: float, w4: float) -> tuple:
        """Per-motor thrust (N) with Eq. 14 applied, limited to [0, F_max]."""
        ct, fm, a, b = self.c_t, self.f_max, self.loe_alpha, self.loe_offset_n
        out = []
        for i, w in enumerate((w1, w2, w3, w4)):
            f = a[i] * ct * w * w + b[i]
            out.append(0.0 if f < 0.0 else (fm if f > fm else f))
        return tuple(out)

    def derivative(self, x: Sequence[float], wss: Sequence[float], loads=None) -> List[float]:
        """dx/dt for state x with motor steady speeds wss (rad/s, faults already applied);
        ``loads``: the aerodynamic loads to use (aerodynamics.aero_loads), computed from x if None."""
        (px, py, pz, vx, vy, vz, qw, qx, qy, qz, p, q, r,
         w1, w2, w3, w4, dx, dy, dvx, dvy) = x
        # motor_thrusts inlined (hot path): Eq. 14 alpha F + tau, limited to [0, F_max]
        ct, fm = self.c_t, self.f_max
        a1, a2, a3, a4 = self.loe_alpha
        o1, o2, o3, o4 = self.loe_offset_n
        F1 = a1 * ct * w1 * w1 + o1
        F2 = a2 * ct * w2 * w2 + o2
        F3 = a3 * ct * w3 * w3 + o3
        F4 = a4 * ct * w4 * w4 + o4
        if not (0.0 <= F1 <= fm and 0.0 <= F2 <= fm and 0.0 <= F3 <= fm and 0.0 <= F4 <= fm):
            F1, F2, F3, F4 = self.motor_thrusts(w1, w2, w3, w4)
        thrust = F1 + F2 + F3 + F4
        l = self.l
        tx = l * (F2 + F3 - F1 - F4)                                      # Eq. 1 u2
        ty = l * (F1 + F3 - F2 - F4)                                      # Eq. 1 u3
        # motor lag; no speed change past the clip at [0, omega_max] (rk4_step limits omega there)
        inv_tm, wmax = self.inv_tm, self.wmax
        dw1, dw2, dw3, dw4 = ((wss[0] - w1) * inv_tm, (wss[1] - w2) * inv_tm,
                              (wss[2] - w3) * inv_tm, (wss[3] - w4) * inv_tm)
        if self.torque_limited:     # shaft torque J_m omega' + C_m omega^2 in [-Q_brake, Q_max]
            jm, cm, qm, qb = self.j_m, self.c_m, self.q_max, -self.q_brake
            d1, d2, d3, d4 = cm * w1 * w1, cm * w2 * w2, cm * w3 * w3, cm * w4 * w4
            ds = self.drag_scale
            if ds is not None:     # propeller fault: a broken rotor drags less (faults.py)
                d1, d2, d3, d4 = d1 * ds[0], d2 * ds[1], d3 * ds[2], d4 * ds[3]
            tz = d1 + d2 - d3 - d4                                        # Eq. 1 u4
            s1, s2, s3, s4 = jm * dw1 + d1, jm * dw2 + d2, jm * dw3 + d3, jm * dw4 + d4
            if not (qb <= s1 <= qm and qb <= s2 <= qm and qb <= s3 <= qm and qb <= s4 <= qm):
                ij = self.inv_jm
                dw1 = ((qm if s1 > qm else (qb if s1 < qb else s1)) - d1) * ij
                dw2 = ((qm if s2 > qm else (qb if s2 < qb else s2)) - d2) * ij
                dw3 = ((qm if s3 > qm else (qb if s3 < qb else s3)) - d3) * ij
                dw4 = ((qm if s4 > qm else (qb if s4 < qb else s4)) - d4) * ij
        else:
            ds = self.drag_scale
            if ds is None:
                tz = self.c_m * (w1 * w1 + w2 * w2 - w3 * w3 - w4 * w4)   # Eq. 1 u4
            else:                  # propeller fault: a broken rotor drags less (faults.py)
                tz = self.c_m * (ds[0] * w1 * w1 + ds[1] * w2 * w2 - ds[2] * w3 * w3 - ds[3] * w4 * w4)
        if not (0.0 < w1 < wmax and 0.0 < w2 < wmax and 0.0 < w3 < wmax and 0.0 < w4 < wmax):
            dw1, dw2, dw3, dw4 = (_clip_rate(w1, dw1, wmax), _clip_rate(w2, dw2, wmax),
                                  _clip_rate(w3, dw3, wmax), _clip_rate(w4, dw4, wmax))
        H = self.j_m * (-w1 - w2 + w3 + w4)                               # J_m Omega_g
        tx -= q * H                                                       # Eq. 2 roll term
        ty += p * H                                                       # Eq. 2 pitch term
        if self.rotor_reaction:     # -dh/dt of the rotors' momentum h = J_m Omega_g e_z
            tz -= self.j_m * (-dw1 - dw2 + dw3 + dw4)
        aero = self.aero
        if aero:                    # aerodynamics.py; rk4_step holds them over its step
            fax, fay, faz, mza = aero_loads(x, self.wind_ned, self._aero_k) if loads is None else loads
            tz += mza
        ddx = ddy = 0.0
        if self.liquid_kg <= 0.0:
            # airframe alone, reference point = CG: J w' = tau - w x (J w) (Eq. 2), f = thrust/m
            J00, J01, J02, J10, J11, J12, J20, J21, J22 = self.J
            hx = J00 * p + J01 * q + J02 * r
            hy = J10 * p + J11 * q + J12 * r
            hz = J20 * p + J21 * q + J22 * r
            tx -= q * hz - r * hy
            ty -= r * hx - p * hz
            tz -= p * hy - q * hx
            i00, i01, i02, i10, i11, i12, i20, i21, i22 = self.Jinv
            dp = i00 * tx + i01 * ty + i02 * tz
            dq = i10 * tx + i11 * ty + i12 * tz
            dr = i20 * tx + i21 * ty + i22 * tz
            if aero:
                ax, ay, az = fax / self.mass, fay / self.mass, (faz - thrust) / self.mass
            else:
                ax = ay = 0.0
                az = -thrust / self.mass
        else:
            # Newton-Euler of the whole system (airframe, rigid liquid, two slosh masses) written
            # at the airframe reference point O. Unknowns: specific force f at O (body), alpha,
            # slosh accelerations. Gravity is uniform, so it drops out in terms of f.
            #   sum m_i (f + alpha x s_i + b_i + e_i dd_i) = thrust            (linear)
            #   sum s_i x m_i (...) + J_a alpha + w x J_a w = tau               (angular at O)
            #   f_x + (alpha x s)_x + b_x + ddx = -ws^2 dx - 2 zeta ws dvx       (each slosh mass)
            # b_i = w x (w x s_i) + 2 w x u_i. ddx, ddy are eliminated analytically (one scalar
            # per axis), f by the diagonal block, leaving a symmetric 3x3 Schur system for alpha.
            (mL, m1x, m1y, wx2, wy2, cx, cy, rx, ry, rz, mrx, mry, mrz, d0, d1, d2, a01, a10,
             b00, b11, b22, b01, b02, b12, j00, j11, j22, j01, j02, j12) = self._k
            Sx, Sy, Sz = mrx + m1x * dx, mry + m1y * dy, mrz     # first mass moment about O
            sx1, sy1 = rx + dx, ry + dy                          # slosh masses' moving coords
            Ux, Uy = m1x * dvx, m1y * dvy                        # their relative momentum
            # inertia about O of everything at the current delta
            ex, ey = m1x * dx, m1y * dy
            jdx, jdy = ey * (2.0 * ry + dy), ex * (2.0 * rx + dx)
            Jxx = j00 + jdx
            Jyy = j11 + jdy
            Jzz = j22 + jdx + jdy
            Jxy = j01 - ex * ry - ey * rx
            Jxz = j02 - ex * rz
            Jyz = j12 - ey * rz
            hx = Jxx * p + Jxy * q + Jxz * r
            hy = Jxy * p + Jyy * q + Jyz * r
            hz = Jxz * p + Jyz * q + Jzz * r
            w2 = p * p + q * q + r * r
            # slosh generalised forces: spring, damper, centrifugal along the mass's axis
            Qx = -wx2 * dx - cx * dvx - (p * (p * sx1 + q * ry + r * rz) - w2 * sx1)
            Qy = -wy2 * dy - cy * dvy - (q * (p * rx + q * sy1 + r * rz) - w2 * sy1)
            # angular right-hand side: tau - w x (J_O w) - Coriolis moment - k Q
            g1, g2 = 2.0 * Ux, 2.0 * Uy
            t0 = tx - (q * hz - r * hy) + g1 * (q * ry + r * rz) - g2 * p * sy1 + m1y * Qy * rz
            t1 = ty - (r * hx - p * hz) - g1 * q * sx1 + g2 * (p * rx + r * rz) - m1x * Qx * rz
            t2 = (tz - (p * hy - q * hx) - g1 * r * sx1 - g2 * r * sy1
                  + m1x * Qx * ry - m1y * Qy * rx)
            # linear right-hand side: thrust - w x (w x S) - 2 w x U - m1 Q e
            cSx, cSy, cSz = q * Sz - r * Sy, r * Sx - p * Sz, p * Sy - q * Sx
            e0 = d0 * (-(q * cSz - r * cSy) + 2.0 * r * Uy - m1x * Qx)
            e1 = d1 * (-(r * cSx - p * cSz) - 2.0 * r * Ux - m1y * Qy)
            e2 = d2 * (-thrust - (p * cSy - q * cSx) - 2.0 * (p * Uy - q * Ux))
            if aero:                # external aerodynamic force at O joins the thrust
                e0 += d0 * fax
                e1 += d1 * fay
                e2 += d2 * faz
            # coupling block (f rows, alpha columns); diagonal is zero
            a02, a12, a20, a21 = m1x * ry - Sy, Sx - m1y * rx, Sy, -Sx
            K00 = b00 + jdx - d2 * a20 * a20
            K11 = b11 + jdy - d2 * a21 * a21
            K22 = b22 + jdx + jdy - d0 * a02 * a02 - d1 * a12 * a12
            K01 = Jxy - d2 * a20 * a21
            K02 = b02 - ex * rz - d1 * a10 * a12
            K12 = b12 - ey * rz - d0 * a01 * a02
            h0 = t0 - a10 * e1 - a20 * e2
            h1 = t1 - a01 * e0 - a21 * e2
            h2 = t2 - a02 * e0 - a12 * e1
            c00 = K11 * K22 - K12 * K12
            c01 = K02 * K12 - K01 * K22
            c02 = K01 * K12 - K02 * K11
            c11 = K00 * K22 - K02 * K02
            c12 = K01 * K02 - K00 * K12
            c22 = K00 * K11 - K01 * K01
            inv = 1.0 / (K00 * c00 + K01 * c01 + K02 * c02)
            dp = (c00 * h0 + c01 * h1 + c02 * h2) * inv
            dq = (c01 * h0 + c11 * h1 + c12 * h2) * inv
            dr = (c02 * h0 + c12 * h1 + c22 * h2) * inv
            ax = e0 - d0 * (a01 * dq + a02 * dr)
            ay = e1 - d1 * (a10 * dp + a12 * dr)
            az = e2 - d2 * (a20 * dp + a21 * dq)
            if self.slosh.active:
                ddx = Qx - ax - (rz * dq - ry * dr)
                ddy = Qy - ay - (rx * dr - rz * dp)
        self.last_specific_force = (ax, ay, az)
        # body -> world rotation of the specific force at O, plus gravity (Eq. 3)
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
        """One classical RK4 step of length h (s), the aerodynamic loads held at their start value;
        renormalises the quaternion, bounds slosh."""
        f = self.derivative
        h2, h3, h6 = 0.5 * h, h / 3.0, h / 6.0
        # aerodynamic loads held over the step (their time constants are seconds, h <= 1 ms)
        ld = aero_loads(x, self.wind_ned, self._aero_k) if self.aero else None
        k1 = f(x, wss, ld)
        x2 = [a + h2 * b for a, b in zip(x, k1)]
        k2 = f(x2, wss, ld)
        x3 = [a + h2 * b for a, b in zip(x, k2)]
        k3 = f(x3, wss, ld)
        x4 = [a + h * b for a, b in zip(x, k3)]
        k4 = f(x4, wss, ld)
        y = [a + h6 * (b1 + b4) + h3 * (b2 + b3) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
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
