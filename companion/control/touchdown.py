"""Touchdown: is the vehicle down, so that zero thrust and a disarm are safe? Pure, plain floats,
no clock (the caller gives the sample's vehicle time).

Down needs the autopilot and the companion to agree, sustained for confirm_s of vehicle time:
- the autopilot's land detector: EXTENDED_SYS_STATE landed_state ON_GROUND (landed_flag True;
  None, an autopilot that sends no EXTENDED_SYS_STATE, leaves the decision to the rest);
- the companion's own ground contact (`ground_contact`): no vertical movement, |vz| <=
  STILL_MPS, and, where the ground height is known (the mission started on the ground), not
  more than NEAR_GROUND_M above it (below is allowed: a landing lower than the start);
- thrust well under hover: the collective thrust at most PX4's low-thrust threshold,
  thrust_min + LOW_THRUST_FRACTION (hover - thrust_min) (MulticopterLandDetector::_has_low_thrust,
  PX4-Autopilot src/modules/land_detector/MulticopterLandDetector.cpp, LNDMC_LOW_T_THR 0.3).
Thrust is what tells a vehicle resting on its legs from one hovering just above the ground:
the ground carries the weight only when the rotors do not.

A landing gets there by `Descent` (a continued descent at DESCENT_MPS from wherever the vehicle
is, not to a stored height) and, once in ground contact, `ContactRamp` (the thrust ramped down
over RAMP_S while the contact holds; a contact that breaks gives the position loop its thrust
back at once), as PX4 lowers thrust at ground contact before it declares landed. The ramp cannot
wait for the land detector: PX4's says ON_GROUND only after low thrust (its ground-contact and
maybe-landed stages need it), which in OFFBOARD is ours to give. So a descent that has stopped
(|vz| <= STILL_MPS near the known ground) for CONTACT_CONFIRM_S starts it too; a descent started
from a hover passes 0.25 m/s in 0.33 s (velocity loop gain 3 1/s toward 0.4 m/s).
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

STILL_MPS = 0.25            # |vz| of a vehicle at rest, m/s (PX4 LNDMC_Z_VEL_MAX is 0.5)
NEAR_GROUND_M = 0.3         # at most this far above the known ground, m
LOW_THRUST_FRACTION = 0.3   # PX4 LNDMC_LOW_T_THR: share of (hover - min) above thrust_min
CONFIRM_S = 0.2             # down sustained this long (vehicle s)
DESCENT_MPS = 0.4           # the continued descent's speed, m/s
RAMP_S = 1.0                # in ground contact, thrust ramps from its value at contact to 0 in this time, s
CONTACT_CONFIRM_S = 0.5     # a stopped descent is ground contact after this long, without the land detector (s)


def ground_contact(landed_flag, height_m, vel_down_mps: float) -> bool:
    """The land detector does not say airborne, the vehicle is still vertically and (height_m not
    None: the height above the known ground, m) near the ground. NaN velocity: no contact."""
    if landed_flag is False:
        return False
    if not abs(vel_down_mps) <= STILL_MPS:
        return False
    return height_m is None or height_m <= NEAR_GROUND_M


def low_thrust_n(hover_thrust_n: float, thrust_min_n: float) -> float:
    """PX4's low-thrust threshold in N: thrust_min + LOW_THRUST_FRACTION (hover - thrust_min)."""
    return thrust_min_n + LOW_THRUST_FRACTION * (hover_thrust_n - thrust_min_n)


def contact_thrust_cap(thrust_at_contact_n: float, contact_s: float) -> float:
    """The thrust allowed contact_s (s) into a ground contact: linear from its value at contact
    to 0 over RAMP_S."""
    left = 1.0 - contact_s / RAMP_S
    return thrust_at_contact_n * (left if left > 0.0 else 0.0)


class ContactRamp:
    """The landing's thrust in ground contact: the position loop's thrust, capped by
    contact_thrust_cap from the moment of contact, never below thrust_min_n. Contact: the
    kinematic ground contact, and either the land detector's ON_GROUND or CONTACT_CONFIRM_S of it."""

    __slots__ = ("thrust_min_n", "confirm_s", "_still_t", "_contact_t", "_contact_thrust_n")

    def __init__(self, thrust_min_n: float, confirm_s: float = CONTACT_CONFIRM_S):
        self.thrust_min_n = float(thrust_min_n)
        self.confirm_s = confirm_s
        self._still_t = self._contact_t = None      # vehicle times the stop and the contact began
        self._contact_thrust_n = 0.0

    def update(self, t_s: float, landed_flag, height_m, vel_down_mps: float, thrust_n: float) -> float:
        """One landing tick -> the thrust to command (N)."""
        if not ground_contact(None, height_m, vel_down_mps):
            self._still_t = self._contact_t = None
            return thrust_n
        if self._still_t is None:
            self._still_t = t_s
        if self._contact_t is None:
            if landed_flag is not True and t_s - self._still_t < self.confirm_s - 1e-9:
                return thrust_n
            self._contact_t, self._contact_thrust_n = t_s, thrust_n
        cap = contact_thrust_cap(self._contact_thrust_n, t_s - self._contact_t)
        return max(min(thrust_n, cap), self.thrust_min_n)


class Touchdown:
    """down = land detector AND ground contact AND low thrust, for confirm_s in a row.
    hover_thrust_n: m g of the vehicle as the companion knows it; thrust_min_n: the position
    loop's lower bound (position.thrust_min_n)."""

    __slots__ = ("low_thrust_n", "confirm_s", "down", "_since_s")

    def __init__(self, hover_thrust_n: float, thrust_min_n: float, confirm_s: float = CONFIRM_S):
        self.low_thrust_n = low_thrust_n(hover_thrust_n, thrust_min_n)
        self.confirm_s = confirm_s
        self.down = False
        self._since_s = None         # vehicle time the current run of "down now" began

    def update(self, t_s: float, landed_flag, height_m, vel_down_mps: float, thrust_n: float) -> bool:
        """One sample: landed_flag (True / False / None), height above the known ground (m, or
        None), NED vz (m/s), the collective thrust (N) -> down after this sample."""
        now = ground_contact(landed_flag, height_m, vel_down_mps) and thrust_n <= self.low_thrust_n
        if not now:
            self._since_s = None
            self.down = False
            return False
        if self._since_s is None:
            self._since_s = t_s
        self.down = t_s - self._since_s >= self.confirm_s - 1e-9   # ms stamps in float seconds
        return self.down


class DescentReference(NamedTuple):
    pos_ned: tuple      # m
    vel_ned: tuple      # m/s
    yaw: float          # rad
    phase: str


class Descent:
    """A landing that descends until touchdown is detected: the horizontal point held, down at
    speed_mps from the vehicle's own height (no position error in z: a pure descent rate, so no
    stored height can end it above the ground, and none below it can make it faster)."""

    def __init__(self, xy_ned: Sequence[float], yaw_rad: float, speed_mps: float = DESCENT_MPS):
        self.x, self.y = float(xy_ned[0]), float(xy_ned[1])
        self.yaw = float(yaw_rad)
        self.speed_mps = float(speed_mps)

    def reference(self, pos_ned: Sequence[float]) -> DescentReference:
        return DescentReference((self.x, self.y, float(pos_ned[2])), (0.0, 0.0, self.speed_mps),
                                self.yaw, "land")
