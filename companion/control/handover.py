"""Hand-over with the pilot (flight.autonomous: the pilot arms and selects OFFBOARD on the RC).

While the pilot flies, the companion streams setpoints that track the current state, so that the
autopilot's required offboard stream is live and the first setpoint flown after the switch equals
what the vehicle is already doing. At the switch to OFFBOARD everything starts from the measured
state (the ground-hold idea of control/ground.py, applied in the air):
- the attitude observers at the measured angle and rate, and z3 at the disturbance the measured
  applied torque was holding: steady, J x2' = u + d = 0, so f = g0 d = -g0 u_applied (torque mode;
  in rates mode the autopilot's rate integrator holds it, z3 starts at 0);
- the position loop's vertical integrator so that its first thrust equals the measured one;
- the reference: the mission from where the vehicle stands if it is on the ground, else a hold at
  the point of the switch (`HoldHere`), until the pilot takes back.
Pure, plain floats.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence


class HoldReference(NamedTuple):
    pos_ned: tuple
    vel_ned: tuple
    yaw: float
    phase: str


class HoldHere:
    """A mission that holds pos_ned (NED m) at yaw (rad) for ever (phase 'hold')."""

    duration_s = math.inf

    def __init__(self, pos_ned: Sequence[float], yaw_rad: float):
        self._ref = HoldReference(tuple(float(v) for v in pos_ned), (0.0, 0.0, 0.0), float(yaw_rad), "hold")

    def reference(self, t: float) -> HoldReference:
        return self._ref

    def from_home(self, home_ned):
        return self


def vertical_integrator_for(thrust_n: float, cos_tilt: float, vel_down_mps: float, mass_kg: float,
                            gravity_mps2: float, kp_vel_z: float, integ_max_z: float) -> float:
    """The position loop's vertical integrator (m/s^2) that makes its first thrust the measured
    one, for a hold reference (velocity setpoint 0, so the error is -vz): the loop commands
    az = kp_vel_z (0 - vz) + iz and an upward force m (g - az), which must equal the measured
    thrust's vertical part thrust cos(tilt). Clamped to +-integ_max_z like the loop's own."""
    iz = gravity_mps2 - kp_vel_z * (-vel_down_mps) - thrust_n * cos_tilt / mass_kg
    return integ_max_z if iz > integ_max_z else -integ_max_z if iz < -integ_max_z else iz
