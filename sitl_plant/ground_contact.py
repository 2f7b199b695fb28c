"""Ground contact: a spring-damper with Coulomb friction at each leg (and rotor hub), pure floats.

Contact points in FRD: four legs at (+-a, +-a, h) below the CG and the four rotor hubs at the
motor positions (+-l, +-l, 0) (what a tipped vehicle lands on). Positions are the CG's, and
z = 0 still means standing on the ground: the ground is the world plane z = h - e_0 (e_0 the
static sink m g/(4k) of the mass at the start, which the vehicle takes off), so a level
vehicle's leg penetrates by p_z + e_0. Per point in contact
(penetration e > 0, world velocity v_c = v + R(w x r)):
    normal force    F_n = max(k e + c v_c,z, 0)              (up; no pull on the ground)
    friction        F_t = -mu F_n v_t/|v_t|, viscous below V_SLIP_M_S (regularised Coulomb)
Forces act at the contact points: sum F (world) and sum (R r) x F (world, then to body).
The vehicle adds the contact impulse over the step to the velocity and then integrates free
flight with RK4 from it (symplectic Euler for the contact: the position moves with the updated
velocity): stable for sqrt(4k/m) h << 2 (38.6 rad/s x 1 ms = 0.04), and at rest on the legs the
impulse balances gravity's. Level and resting on four legs:
    vertical mode  omega_n = sqrt(4k/m), damping ratio zeta = 4c/(2 sqrt(4 k m)),
    static sink    e = m g/(4 k) (the split step rests 2 c g h/(4 k) shallower: the damper sees
                   gravity's half-step velocity g h/2).
Tip-over: the CG passes over the line through two feet when the tilt exceeds atan(a/h), or a
rotor hub touches the ground.
"""
from __future__ import annotations

import math

from .dynamics import rotation_matrix

V_SLIP_M_S = 0.05          # friction is viscous below this slip speed (regularised Coulomb), m/s


class GroundContact:
    def __init__(self, airframe):
        af = airframe
        a, h = af.landing_gear_half_track_m, af.landing_gear_height_m
        self.legs = ((a, a, h), (-a, -a, h), (a, -a, h), (-a, a, h))
        self.hubs = tuple(af.motor_position_frd(i) for i in range(1, 5))
        self.points = self.legs + self.hubs
        self.ground_z = h          # world z of the ground plane, m (the vehicle takes off the start's sink)
        self.reach = max(math.sqrt(px * px + py * py + pz * pz) for px, py, pz in self.points)
        self.k, self.c = af.leg_stiffness_n_m, af.leg_damping_n_s_m
        self.mu = af.ground_friction_coeff
        self.tip_angle_rad = math.atan2(a, h)
        # last step's result (read by the vehicle: landed, accelerometer, events); a point
        # touches when it penetrates, whether or not the spring-damper pushes (it never pulls)
        self.legs_down = 0
        self.hub_down = False
        self.force_body = (0.0, 0.0, 0.0)

    def near(self, pz: float) -> bool:
        """Could any point touch the ground at this CG height? (cheap test for the hot path)"""
        return pz > self.ground_z - self.reach

    def static_sink_m(self, mass_kg: float, g: float, step_s: float) -> float:
        """A level vehicle's rest penetration on four legs, m: m g/(4 k), less the damper's share
        of gravity's half-step velocity in the split step, 2 c g h/(4 k) (O(h), 1 % at 1 ms)."""
        return (mass_kg * g - 2.0 * self.c * g * step_s) / (4.0 * self.k)

    def apply(self, x, dt: float, mass: float, jinv) -> bool:
        """Add the contact impulse over dt (s) to x's velocity and body rates (mutates x; x is the
        flat dynamics state). -> True if any point touches."""
        px, py, pz, vx, vy, vz, qw, qx, qy, qz, p, q, r = x[0:13]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_matrix(qw, qx, qy, qz)
        k, c, mu, zg = self.k, self.c, self.mu, self.ground_z
        fx = fy = fz = tx = ty = tz = 0.0
        legs = 0
        hub = False
        for i, (bx, by, bz) in enumerate(self.points):
            dz = r20 * bx + r21 * by + r22 * bz
            e = pz + dz - zg
            if e <= 0.0:
                continue
            dx = r00 * bx + r01 * by + r02 * bz
            dy = r10 * bx + r11 * by + r12 * bz
            # w x r in body, then to world, plus the CG velocity
            cx, cy, cz = q * bz - r * by, r * bx - p * bz, p * by - q * bx
            ux = vx + r00 * cx + r01 * cy + r02 * cz
            uy = vy + r10 * cx + r11 * cy + r12 * cz
            uz = vz + r20 * cx + r21 * cy + r22 * cz
            if i < 4:            # touching (geometrically), even while the damper has let go
                legs += 1
            else:
                hub = True
            fn = k * e + c * uz
            if fn <= 0.0:
                continue
            s = math.sqrt(ux * ux + uy * uy)
            g = mu * fn / (s if s > V_SLIP_M_S else V_SLIP_M_S)
            f0, f1, f2 = -g * ux, -g * uy, -fn
            fx += f0
            fy += f1
            fz += f2
            tx += dy * f2 - dz * f1
            ty += dz * f0 - dx * f2
            tz += dx * f1 - dy * f0
        self.legs_down, self.hub_down = legs, hub
        if not (legs or hub):
            self.force_body = (0.0, 0.0, 0.0)
            return False
        # world -> body (R^T) for the torque and for the accelerometer's share
        bfx = r00 * fx + r10 * fy + r20 * fz
        bfy = r01 * fx + r11 * fy + r21 * fz
        bfz = r02 * fx + r12 * fy + r22 * fz
        btx = r00 * tx + r10 * ty + r20 * tz
        bty = r01 * tx + r11 * ty + r21 * tz
        btz = r02 * tx + r12 * ty + r22 * tz
        self.force_body = (bfx, bfy, bfz)
        hm = dt / mass
        x[3] = vx + fx * hm
        x[4] = vy + fy * hm
        x[5] = vz + fz * hm
        i00, i01, i02, i10, i11, i12, i20, i21, i22 = jinv
        x[10] = p + dt * (i00 * btx + i01 * bty + i02 * btz)
        x[11] = q + dt * (i10 * btx + i11 * bty + i12 * btz)
        x[12] = r + dt * (i20 * btx + i21 * bty + i22 * btz)
        return True


def tilt_rad(qw: float, qx: float, qy: float, qz: float) -> float:
    """Angle between body z and world z (0 = level), rad."""
    c = 1.0 - 2.0 * (qx * qx + qy * qy)
    return math.acos(1.0 if c > 1.0 else (-1.0 if c < -1.0 else c))
