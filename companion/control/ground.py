"""Ground contact at take-off as the controller sees it: on the ground from the mission start
until lift-off. Pure, plain floats, no clock.

While the vehicle stands on its legs the ground holds it level and still, so an observer or an
integrator that keeps running integrates an error no torque can correct: z3 settles at -g0 u and
the law winds up to full-scale torque (docs/control.md, "Take-off"). The flight loop therefore
holds the attitude observers, the networks and the horizontal position integrators at the
measured state while `on_ground`, and starts them from the measured state at lift-off, as PX4
holds its rate integrators while landed.

Lift-off is declared at the first of:
- the autopilot no longer reports MAV_LANDED_STATE_ON_GROUND (its land detector);
- the vehicle is more than liftoff_height_m above the point where the mission started;
- it climbs faster than liftoff_climb_mps (NED vz < -liftoff_climb_mps).
The kinematic tests do not wait for the autopilot's land detector, which arrives at the
EXTENDED_SYS_STATE rate.

There is no hold at touchdown. A landing vehicle with a motor fault touches down while its
observer carries the fault's torque; light on its legs, the land detector flickers, and a hold
at each touchdown threw that estimate away mid-landing (measured on scenario 2: roll excursions
of 0.7 deg in the last 0.6 s before the mission ended). The mission ends at the ground anyway,
and its end commands zero torque and thrust.
"""
from __future__ import annotations

LIFTOFF_HEIGHT_M = 0.05      # above the mission's start point, m
LIFTOFF_CLIMB_MPS = 0.2      # upward speed, m/s


class GroundContact:
    """on_ground: True from construction (the mission starts on the ground) until lift-off."""

    __slots__ = ("start_down_m", "on_ground", "liftoff_height_m", "liftoff_climb_mps")

    def __init__(self, start_down_m: float = 0.0, liftoff_height_m: float = LIFTOFF_HEIGHT_M,
                 liftoff_climb_mps: float = LIFTOFF_CLIMB_MPS):
        self.start_down_m = float(start_down_m)
        self.liftoff_height_m = liftoff_height_m
        self.liftoff_climb_mps = liftoff_climb_mps
        self.on_ground = True

    def update(self, landed_flag, down_m: float, vel_down_mps: float) -> bool:
        """One sample: the autopilot's landed flag (True on the ground, False in the air, None
        when it has not said: an autopilot that sends no EXTENDED_SYS_STATE), NED z (m) and
        vz (m/s). -> on_ground after this sample (once False, it stays False)."""
        if self.on_ground:
            height = self.start_down_m - down_m
            # NaN position or velocity compares False: only the landed flag can release then
            if (landed_flag is False or height > self.liftoff_height_m
                    or vel_down_mps < -self.liftoff_climb_mps):
                self.on_ground = False
        return self.on_ground
