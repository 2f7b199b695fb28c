"""Plausibility bounds of the companion's configuration: the range a real multirotor's number lies in.

The type and sign checks (config.py RULES, control/params.py) refuse what cannot be computed (NaN,
a negative mass). These refuse what computes but cannot fly: `vehicle.mass_kg: 1e12`, a
thrust-to-weight ratio of 1e9, a zero velocity gain, an observer faster than the loop samples, a
reference faster than the position loop lets the vehicle go. One row per bound in BOUNDS: the key,
the range, its unit and where the range comes from; docs/configuration.md is the same table.

A row may bound a quantity derived from the key (`derived`: thrust-to-weight, radius of gyration,
observer bandwidth) and take its limits from other keys (a callable of `get`); the error always
names the key a user changes, and a message names every other key it reads, so one line says what
to fix: `vehicle.thrust_max_n: thrust-to-weight ... = 3.8e+09 must be in [1.25, 10] (...), got 1e+12`.
Rows are checked in order, after the type and sign checks: a row may rely on the keys above it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

Get = Callable[[str], Any]                   # dotted key -> validated value (CompanionConfig.get)
Limit = Union[float, Callable[[Get], float]]

# PX4's MPC_THR_HOVER range, 0.1..0.8 of full thrust (mc_pos_control/mc_pos_control_params.c):
# hover at 80 % .. 10 % of full thrust is a thrust-to-weight ratio of 1.25 .. 10
THRUST_TO_WEIGHT = (1.25, 10.0)
SAMPLES_PER_PERIOD = 10.0     # a pole's frequency at most a tenth of the loop's sample rate


@dataclass(frozen=True)
class Bound:
    """`key` (an element of a list as 'key[i]'), or `derived` = (label, f(get, value)) of it, must
    lie in [lo, hi] (open ends on request), in `unit`; `why`: where the range comes from."""
    key: str
    lo: Limit
    hi: Limit
    unit: str
    why: str
    derived: Optional[tuple] = None
    open_lo: bool = False
    open_hi: bool = False

    def limits(self, get: Get) -> tuple:
        return tuple(float(x(get)) if callable(x) else float(x) for x in (self.lo, self.hi))

    def problem(self, get: Get) -> Optional[str]:
        """None when the value is inside, else the one-line problem (without the key)."""
        v = get(self.key)
        x = v if self.derived is None else self.derived[1](get, v)
        lo, hi = self.limits(get)
        if (lo < x if self.open_lo else lo <= x) and (x < hi if self.open_hi else x <= hi):
            return None
        unit = f" {self.unit}" if self.unit else ""
        what = "" if self.derived is None else f"{self.derived[0]} = {x:.4g}{unit} "
        got = format(v, ".6g") if isinstance(v, float) else repr(v)
        return f"{what}must be in {self.range_text(get)}{unit} ({self.why}), got {got}"

    def range_text(self, get: Get) -> str:
        lo, hi = self.limits(get)
        return f"{'(' if self.open_lo else '['}{lo:.4g}, {hi:.4g}{')' if self.open_hi else ']'}"


def _each(key: str, n: int, **kw) -> tuple:
    """One Bound per element key[0..n-1] of a list key."""
    return tuple(Bound(f"{key}[{i}]", **kw) for i in range(n))


# ---- derived quantities and limits read from other keys
def _weight_n(get: Get) -> float:
    return (get("vehicle.mass_kg") + get("vehicle.payload_kg")) * get("vehicle.gravity_mps2")


def _thrust_to_weight(get: Get, thrust_n: float) -> float:
    return thrust_n / _weight_n(get)


def _arm(get: Get) -> float:
    return get("vehicle.mixer.arm_m")


def _gyration_radius(get: Get, j: float) -> float:
    return math.sqrt(j / get("vehicle.mass_kg"))


def _half_inertia_sum(get: Get) -> float:
    return 0.5 * sum(get("vehicle.inertia_kgm2"))


def _eso_bandwidth(get: Get, settle_s: float) -> float:
    return get("attitude.ladrc.k_eso") * 6.0 / settle_s        # |s_ESO| = k_eso * 6/T_settle (Eqs. 26-27)


def _max_pole_rad_s(get: Get) -> float:
    return 2.0 * math.pi * get("loop.rate_hz") / SAMPLES_PER_PERIOD


_VEL_Z = "at most position.vel_max_z_mps: a faster reference than the position loop allows is not followed"
_VEL_XY = "at most position.vel_max_xy_mps: a faster reference than the position loop allows is not followed"

BOUNDS: tuple = (
    # ---- the airframe (vehicle:)
    Bound("vehicle.mass_kg", 0.02, 1000.0, "kg", "a 27 g Crazyflie 2.1 to a 600 kg passenger multirotor"),
    Bound("vehicle.gravity_mps2", 9.7, 10.0, "m/s^2",
          "Earth's surface, 9.78 at the equator to 9.83 at the poles, or the round 10"),
    Bound("vehicle.mixer.arm_m", 0.02, 3.5, "m",
          "l = d/sqrt(2) for a motor-to-centre distance d of 0.03 m (Crazyflie) to 5 m"),
    Bound("vehicle.mixer.yaw_moment_per_thrust_m", 0.001, 0.5, "m",
          "k = C_m/c_T = (C_P/C_T) D/(2 pi) for C_P/C_T 0.3..0.8 and propellers of 0.05..2 m"),
    Bound("vehicle.thrust_max_n", *THRUST_TO_WEIGHT, "",
          "hover at 80 % to 10 % of full thrust, PX4's MPC_THR_HOVER range 0.1..0.8",
          derived=("thrust-to-weight vehicle.thrust_max_n/((vehicle.mass_kg + vehicle.payload_kg)"
                   "*vehicle.gravity_mps2)", _thrust_to_weight)),
    *_each("vehicle.inertia_kgm2", 3, lo=lambda g: 0.1 * math.sqrt(2.0) * _arm(g),
           hi=lambda g: (math.sqrt(2.0) + 1.0) * _arm(g), unit="m",
           why="0.1 d .. d + l with d = sqrt(2) vehicle.mixer.arm_m: at least 1 % of the mass at the motors, "
               "all of it inside the rotor discs (radius <= l)",
           derived=("radius of gyration sqrt(J/vehicle.mass_kg)", _gyration_radius)),
    *_each("vehicle.inertia_kgm2", 3, lo=0.0, hi=_half_inertia_sum, unit="kg m^2",
           why="the principal moments of a rigid body obey J_i <= J_j + J_k"),
    *_each("vehicle.torque_max_nm", 2, lo=lambda g: 0.25 * _arm(g) * g("vehicle.thrust_max_n"),
           hi=lambda g: _arm(g) * g("vehicle.thrust_max_n"), unit="N m",
           why="0.5..2 x 2 l F_max = vehicle.mixer.arm_m*vehicle.thrust_max_n/2: two motors full, two off"),
    Bound("vehicle.torque_max_nm[2]", 0.0, lambda g: 0.5 * g("vehicle.mixer.yaw_moment_per_thrust_m")
          * g("vehicle.thrust_max_n"), "N m", open_lo=True,
          why="at most the rotors' 2 k F_max = vehicle.mixer.yaw_moment_per_thrust_m*vehicle.thrust_max_n/2"),
    # ---- the attitude law (attitude:)
    *_each("attitude.ladrc.settle_time_s", 3, lo=0.05, hi=20.0, unit="s",
           why="closed-loop pole 6/T_settle of 0.3..120 rad/s, the span of multirotor attitude loops"),
    Bound("attitude.ladrc.k_eso", 1.0, 20.0, "",
          "the paper's 3..10; below 1 the observer is slower than the loop it feeds"),
    *_each("attitude.ladrc.settle_time_s", 3, lo=0.0, hi=_max_pole_rad_s, unit="rad/s",
           why="2 pi loop.rate_hz/10: an observer pole at most a tenth of the sample rate",
           derived=("ESO bandwidth attitude.ladrc.k_eso*6/settle_time_s", _eso_bandwidth)),
    *(b for k in ("k1", "k2") for b in _each(
        f"attitude.backstepping.{k}", 3, lo=0.0, hi=_max_pole_rad_s, unit="1/s", open_lo=True,
        why="2 pi loop.rate_hz/10: a gain (a pole, 1/s) at most a tenth of the sample rate")),
    Bound("network.deriv_cutoff_hz", 0.0, lambda g: 0.5 * g("loop.rate_hz"), "Hz", open_lo=True, open_hi=True,
          why="below the Nyquist frequency loop.rate_hz/2"),
    *_each("output.rate_max_rad_s", 3, lo=0.0, hi=math.radians(1800.0), unit="rad/s", open_lo=True,
           why="PX4 MC_ROLLRATE_MAX, MC_PITCHRATE_MAX, MC_YAWRATE_MAX <= 1800 deg/s (mc_att_control_params.c)"),
    # ---- the position loop (position:), PX4's own ranges (mc_pos_control/*_params.c)
    Bound("position.kp_pos[0]", 0.1, 2.0, "1/s", "PX4 MPC_XY_P <= 2; 0 would not hold the position"),
    Bound("position.kp_pos[1]", 0.1, 1.5, "1/s", "PX4 MPC_Z_P 0.1..1.5"),
    Bound("position.kp_vel[0]", 1.2, 5.0, "1/s", "PX4 MPC_XY_VEL_P_ACC 1.2..5; 0 leaves the velocity undamped"),
    Bound("position.kp_vel[1]", 2.0, 15.0, "1/s", "PX4 MPC_Z_VEL_P_ACC 2..15; 0 drops the vehicle"),
    Bound("position.ki_vel[0]", 0.0, 60.0, "1/s^2", "PX4 MPC_XY_VEL_I_ACC 0..60"),
    Bound("position.ki_vel[1]", 0.2, 3.0, "1/s^2", "PX4 MPC_Z_VEL_I_ACC 0.2..3: it absorbs the payload"),
    Bound("position.vel_max_xy_mps", 0.1, 20.0, "m/s", "PX4 MPC_XY_VEL_MAX <= 20"),
    Bound("position.vel_max_z_mps", 0.5, 4.0, "m/s",
          "PX4 MPC_Z_VEL_MAX_DN 0.5..4 (MPC_Z_VEL_MAX_UP 0.5..8): one limit both ways"),
    Bound("position.accel_max_xy_mps2", 2.0, 15.0, "m/s^2", "PX4 MPC_ACC_HOR 2..15"),
    Bound("position.tilt_max_rad", 0.349, 1.553, "rad", "PX4 MPC_TILTMAX_AIR 20..89 deg"),
    Bound("position.integ_max_xy_mps2", 0.0, lambda g: g("vehicle.gravity_mps2"), "m/s^2", open_lo=True,
          why="at most vehicle.gravity_mps2: more is a thrust error larger than the weight"),
    Bound("position.integ_max_z_mps2", 0.0, lambda g: g("vehicle.gravity_mps2"), "m/s^2", open_lo=True,
          why="at most vehicle.gravity_mps2: more is a thrust error larger than the weight"),
    Bound("position.thrust_max_n", _weight_n, lambda g: g("vehicle.thrust_max_n"), "N", open_lo=True,
          why="above the hover thrust (vehicle.mass_kg + vehicle.payload_kg)*vehicle.gravity_mps2, "
              "at most vehicle.thrust_max_n"),
    Bound("position.thrust_min_n", 0.0, _weight_n, "N", open_lo=True, open_hi=True,
          why="above 0: zero thrust has no attitude authority (PX4 MPC_THR_MIN >= 0.05); below the "
              "hover thrust (vehicle.mass_kg + vehicle.payload_kg)*vehicle.gravity_mps2 to descend"),
    # ---- missions (mission:, flight.hover_step:)
    Bound("mission.takeoff_speed_mps", 0.0, lambda g: g("position.vel_max_z_mps"), "m/s", _VEL_Z, open_lo=True),
    Bound("mission.land_speed_mps", 0.0, lambda g: g("position.vel_max_z_mps"), "m/s", _VEL_Z, open_lo=True),
    Bound("mission.cruise_speed_mps", 0.0, lambda g: g("position.vel_max_xy_mps"), "m/s", _VEL_XY, open_lo=True),
    Bound("flight.hover_step.speed_mps", 0.0, 20.0, "m/s", open_lo=True,
          why="PX4's MPC_XY_VEL_MAX range ends at 20 m/s; a faster reference than position.vel_max_* "
              "is flown at that limit, and a step that ends in the air lands on to touchdown"),
    Bound("flight.hover_step.altitude_m", 0.5, 120.0, "m",
          "clear of the ground; 120 m (400 ft) is the usual legal ceiling"),
    # ---- timing (link:)
    Bound("link.max_sample_age_s", lambda g: 2.0 / g("loop.rate_hz"), 1.0, "s",
          "at least two periods 2/loop.rate_hz, or every sample is stale; a state 1 s old is none to fly on"),
)


def out_of_bounds(get: Get) -> Optional[tuple]:
    """(key, problem) of the first row of BOUNDS the configuration read by `get` breaks, or None."""
    for bound in BOUNDS:
        problem = bound.problem(get)
        if problem:
            return bound.key, problem
    return None
