"""PX4 >= 1.14 control allocation for rotors: effectiveness matrix, normalised pseudo-inverse,
sequential desaturation (MC_AIRMODE), output clipping, motor removal (CA_FAILURE_MODE).

Followed line by line from PX4-Autopilot src/modules/control_allocator/:
- ActuatorEffectiveness/ActuatorEffectivenessRotors.cpp, computeEffectivenessMatrix: rotor i at r_i
  (FRD, m), unit axis a_i ((0, 0, -1) = thrust up), CT_i (N at actuator 1), KM_i (m, + for CCW):
      B[0:3, i] = CT_i (r_i x a_i) - CT_i KM_i a_i        (N m per unit actuator)
      B[3:6, i] = CT_i a_i                                  (N per unit actuator)
- ControlAllocator.cpp, update_effectiveness_matrix_if_needed: a failed motor's column is zeroed,
  then every row whose entries are all <= 0.05 is zeroed; the normalisation scale is recomputed
  only on a configuration update, NOT when a motor is removed.
- ControlAllocation/ControlAllocationPseudoInverse.cpp: M = pinv(B) (matrix::geninv);
  updateControlAllocationMatrixScale: roll and pitch columns share s = sqrt(max(|M_r|^2, |M_p|^2)/(n/2)),
  yaw s = max(M_y), thrust s = mean over rotors of |M_i[3:6]|; normalizeControlAllocationMatrix
  divides each column by its s and zeroes entries below 1e-3.
- ControlAllocation/ControlAllocationSequentialDesaturation.cpp: allocate, desaturateActuators,
  computeDesaturationGain (skips |v_i| < 0.2), mixAirmodeDisabled/RP/RPY, mixYaw (the upper bound
  raised by 15 % of the range while yaw is desaturated: the minimum yaw margin).
- ControlAllocation/ControlAllocation.cpp, clipActuatorSetpoint: then every method clips to [min, max].
Controls are PX4's c = (roll, pitch, yaw, thrust_x, thrust_y, thrust_z) with thrust_z < 0 upwards;
actuators are motor thrust fractions u_i in [0, 1] (F_i = u_i CT_i, linear as with THR_MDL_FAC).
Hot path in plain floats over the 4 used axes (x/y thrust rows are zero for upward rotors).
"""
from __future__ import annotations

import math

import numpy as np

from .mixer import _clip, thrust_to_throttle

ROLL, PITCH, YAW, THRUST_Z = 0, 1, 2, 5
MINIMUM_YAW_MARGIN = 0.15        # mixYaw: fraction of the range yaw may use above the top, PX4 hard-coded
WEAK_EFFECTIVENESS = 0.2         # computeDesaturationGain: entries below this are not used to desaturate
WEAK_ROW = 0.05                  # ControlAllocator: a row with all |B| <= this is zeroed
SMALL_MIX = 1e-3                 # normalizeControlAllocationMatrix: mix entries below this set to 0
FLT_EPSILON = 1.1920929e-07      # C's FLT_EPSILON, PX4's "is zero" test


def rotor_effectiveness(rotors) -> list:
    """6 x n effectiveness B from rotors [(position (3), axis (3), ct, km)], ActuatorEffectivenessRotors."""
    n = len(rotors)
    b = [[0.0] * n for _ in range(6)]
    for i, (r, axis, ct, km) in enumerate(rotors):
        norm = math.sqrt(sum(a * a for a in axis))
        if norm <= FLT_EPSILON or abs(ct) < FLT_EPSILON:   # bad axis / no thrust: rotor ignored
            continue
        a = [v / norm for v in axis]
        cross = (r[1] * a[2] - r[2] * a[1], r[2] * a[0] - r[0] * a[2], r[0] * a[1] - r[1] * a[0])
        for j in range(3):
            b[j][i] = ct * cross[j] - ct * km * a[j]
            b[j + 3][i] = ct * a[j]
    return b


def allocation_scale(mix) -> list:
    """Six column scales of the raw pseudo-inverse mix (n x 6), updateControlAllocationMatrixScale."""
    n = len(mix)
    col = lambda j: [row[j] for row in mix]
    rp = math.sqrt(max(sum(v * v for v in col(ROLL)), sum(v * v for v in col(PITCH))) / (n / 2.0))
    yaw = max(col(YAW))
    norms = [math.sqrt(row[3] ** 2 + row[4] ** 2 + row[5] ** 2) for row in mix]
    nonzero = sum(1 for v in norms if v > FLT_EPSILON)
    thrust = sum(norms) / nonzero if nonzero else 1.0
    return [rp, rp, yaw, thrust, thrust, thrust]


def normalised_mix(b, scale) -> list:
    """pinv(B) with each column divided by its scale, entries < 1e-3 zeroed (n x 6)."""
    out = []
    for row in raw_mix(b):
        r = []
        for j, v in enumerate(row):
            s = scale[j]
            v = v / s if s > FLT_EPSILON else v
            r.append(0.0 if abs(v) < SMALL_MIX else v)
        out.append(r)
    return out


def raw_mix(b) -> list:
    """Moore-Penrose pseudo-inverse of B (n x 6), what matrix::geninv returns."""
    return np.linalg.pinv(np.array(b, dtype=float)).tolist()


def desaturation_gain(vec, sp, lo, hi) -> float:
    """computeDesaturationGain: k_min + k_max over the saturated actuators (0 if none)."""
    if min(sp) >= max(lo) and max(sp) <= min(hi):   # nothing saturated: the loop below would give 0
        return 0.0
    k_min = k_max = 0.0
    for v, s, a, b in zip(vec, sp, lo, hi):
        if abs(v) < WEAK_EFFECTIVENESS:
            continue
        if s < a:
            k = (a - s) / v
            k_min, k_max = min(k_min, k), max(k_max, k)
        if s > b:
            k = (b - s) / v
            k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


def desaturate(sp, vec, lo, hi, increase_only=False) -> float:
    """desaturateActuators in place: a full step, then half the remaining gain. Returns the gain used
    (increase_only: a negative first gain is refused, 0)."""
    g = desaturation_gain(vec, sp, lo, hi)
    if g == 0.0 or (increase_only and g < 0.0):    # nothing saturated (sp unchanged: the second gain is 0)
        return 0.0
    for i, v in enumerate(vec):
        sp[i] += g * v
    g2 = 0.5 * desaturation_gain(vec, sp, lo, hi)
    for i, v in enumerate(vec):
        sp[i] += g2 * v
    return g + g2


class ControlAllocator:
    """PX4's allocator for n rotors. method: 0 pseudo-inverse + clipping, 1 sequential desaturation
    (CA_METHOD; 2 = auto = 1 for a multirotor); airmode: MC_AIRMODE 0 disabled, 1 roll/pitch, 2 all."""

    def __init__(self, rotors, method: int = 1, airmode: int = 0, module: bool = True):
        """module False: the bare algorithm as PX4's *Test.cpp drive it (no weak-row zeroing, the
        normalisation scale left at 1: setEffectivenessMatrix(..., update_normalization_scale=false))."""
        self.rotors = list(rotors)
        self.n = len(self.rotors)
        self.method, self.airmode, self.module = int(method), int(airmode), module
        self.lo = [0.0] * self.n
        self.hi = [1.0] * self.n
        self._lo_all, self._hi_all = max(self.lo), min(self.hi)
        self.hi_yaw = [b + (b - a) * MINIMUM_YAW_MARGIN for a, b in zip(self.lo, self.hi)]   # mixYaw
        self.effectiveness = self._conditioned(rotor_effectiveness(self.rotors))
        self.scale = allocation_scale(raw_mix(self.effectiveness)) if module else [1.0] * 6
        self.failed_mask = 0
        self._set_mix(self.effectiveness)

    def _set_mix(self, b) -> None:
        self.mix = normalised_mix(b, self.scale)
        self._cols = [[row[j] for row in self.mix] for j in (ROLL, PITCH, YAW, THRUST_Z)]

    def remove_motors(self, mask: int) -> None:
        """ControlAllocator: zero the flagged motors' columns (bit i = motor i+1), recompute the mix
        with the healthy normalisation; mask 0 restores all motors."""
        self.failed_mask = int(mask)
        b = rotor_effectiveness(self.rotors)
        for i in range(self.n):
            if mask >> i & 1:
                for row in b:
                    row[i] = 0.0
        self._set_mix(self._conditioned(b))

    def _conditioned(self, b) -> list:
        if not self.module:
            return b
        return [row if any(abs(v) > WEAK_ROW for v in row) else [0.0] * len(row) for row in b]

    def unit_control(self, axis: int) -> float:
        """What control 1.0 on this axis gives with every motor healthy, N m (or N): (B M)[axis, axis]."""
        healthy = normalised_mix(self.effectiveness, self.scale)
        return sum(self.effectiveness[axis][i] * healthy[i][axis] for i in range(self.n))

    def allocate(self, roll: float, pitch: float, yaw: float, thrust_z: float) -> list:
        """PX4 normalised controls (thrust_z < 0 up) -> actuator setpoints u in [lo, hi]."""
        cr, cp, cy, cz = self._cols
        lo, hi = self.lo, self.hi
        rpz = [cr[i] * roll + cp[i] * pitch + cz[i] * thrust_z for i in range(self.n)]
        if self.method == 0:
            sp = [v + cy[i] * yaw for i, v in enumerate(rpz)]
        elif self.airmode == 2:                       # mixAirmodeRPY
            sp = [v + cy[i] * yaw for i, v in enumerate(rpz)]
            desaturate(sp, cz, lo, hi)
            desaturate(sp, cy, lo, hi)
        else:
            sp = [v + cy[i] * yaw for i, v in enumerate(rpz)]
            if (self._lo_all <= min(rpz) and max(rpz) <= self._hi_all and self._lo_all <= min(sp)
                    and max(sp) <= self._hi_all):
                return sp    # neither the mix without yaw nor with it saturates: every step below is a no-op
            sp = rpz
            if self.airmode == 1:                     # mixAirmodeRP
                desaturate(sp, cz, lo, hi)
            else:                                     # mixAirmodeDisabled: only reduce thrust
                desaturate(sp, cz, lo, hi, increase_only=True)
                desaturate(sp, cr, lo, hi)
                desaturate(sp, cp, lo, hi)
            for i in range(self.n):                   # mixYaw
                sp[i] += cy[i] * yaw
            desaturate(sp, cy, lo, self.hi_yaw)
            desaturate(sp, cz, lo, hi, increase_only=True)
        return [lo[i] if sp[i] < lo[i] else hi[i] if sp[i] > hi[i] else sp[i] for i in range(self.n)]


def airframe_rotors(airframe) -> list:
    """The airframe's rotors as PX4 sees them: MOTOR_LAYOUT positions, axis up, CT = F_max (N),
    KM = +-k = C_m/c_T (m, + for CCW), i.e. the CA_ROTORx_* parameters of this vehicle."""
    from ..airframe import MOTOR_LAYOUT
    ct, k = float(airframe.max_thrust_n), float(airframe.yaw_moment_per_thrust_m)
    return [(airframe.motor_position_frd(i + 1), (0.0, 0.0, -1.0), ct, k * spin)
            for i, (_, _, spin) in enumerate(MOTOR_LAYOUT)]


class RotorAllocation:
    """The flight controller's PX4 >= 1.14 output stage: wire controls -> PX4 controls -> allocator ->
    motor thrusts (N) -> throttles. torque_units 'contract' (default) keeps docs/architecture.md's
    meaning of roll/pitch 1.0 = 2 l F_max and yaw 1.0 = k_y; 'px4' takes the wire as PX4's own
    normalised torque (roll/pitch 1.0 = 2 sqrt2 l F_max, yaw 1.0 = 4 k F_max for this quad X)."""

    def __init__(self, airframe, method: int = 1, airmode: int = 0, torque_units: str = "contract"):
        self.alloc = ControlAllocator(airframe_rotors(airframe), method, airmode)
        self.f_max_n = float(airframe.max_thrust_n)
        self.c_t = float(airframe.thrust_coeff)
        self.gain_rad_s = float(airframe.motor_gain_rad_s)
        self.idle_rad_s = float(airframe.motor_idle_rad_s)
        if torque_units == "px4":
            self.wire_to_px4 = (1.0, 1.0, 1.0, 1.0)
        else:
            wire = (float(airframe.roll_pitch_torque_max_nm), float(airframe.roll_pitch_torque_max_nm),
                    float(airframe.yaw_torque_limit_nm), 4.0 * self.f_max_n)
            unit = [self.alloc.unit_control(a) for a in (ROLL, PITCH, YAW, THRUST_Z)]
            self.wire_to_px4 = tuple(w / u for w, u in zip(wire, unit))
        self.last_actuator = [0.0] * self.alloc.n

    def motor_thrusts(self, roll: float, pitch: float, yaw: float, thrust: float) -> list:
        """Wire demand (clipped to its range; NaN -> 0) -> motor thrusts in [0, F_max], N; a removed
        motor gets 0 N (PX4 publishes NAN for it: output disarmed)."""
        sr, sp, sy, sz = self.wire_to_px4
        u = self.alloc.allocate(_clip(roll, -1.0, 1.0) * sr, _clip(pitch, -1.0, 1.0) * sp,
                                _clip(yaw, -1.0, 1.0) * sy, -_clip(thrust, 0.0, 1.0) * sz)
        mask = self.alloc.failed_mask
        if mask:
            u = [0.0 if mask >> i & 1 else v for i, v in enumerate(u)]
        self.last_actuator = u
        return [v * self.f_max_n for v in u]

    def mix(self, roll: float, pitch: float, yaw: float, thrust: float) -> list:
        """Wire demand -> 4 throttles sigma in [0, 1] (motor order 1..4)."""
        return [thrust_to_throttle(f, self.c_t, self.idle_rad_s, self.gain_rad_s)
                for f in self.motor_thrusts(roll, pitch, yaw, thrust)]
