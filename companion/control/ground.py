"""Ground contact at take-off as the controller sees it: on the ground from the mission start
until lift-off. Pure, plain floats, no clock.

While the vehicle stands on its legs the ground holds it level and still, so an observer or an
integrator that keeps running integrates an error no torque can correct: z3 settles at -g0 u and
the law winds up to full-scale torque (docs/control.md, "Take-off"). The flight loop therefore
holds the attitude observers, the networks and the horizontal position integrators at the
measured state while `on_ground`, and starts them from the measured state at lift-off, as PX4
holds its rate integrators while landed.

Lift-off is declared at the first of:
- the vehicle is more than liftoff_height_m above the point where the mission started;
- it climbs faster than liftoff_climb_mps (NED vz < -liftoff_climb_mps);
- without a position (NaN: an autopilot with no position estimate), the autopilot no longer
  reports MAV_LANDED_STATE_ON_GROUND (its land detector).
The land detector alone does not release the hold while a position is known: it clears on
thrust, before the legs leave the ground (measured: cleared at 0.18 s of mission time, the
vehicle left the ground at 1.55 s), and an observer released then integrates the legs' reaction;
with a trained network acting on that state the take-off failed (docs/control.md "Take-off"). They must hold for liftoff_confirm_s of vehicle time in a row: with
real sensor noise (2 cm 1-sigma on position, as the seeded campaigns fly) a single sample is
past 5 cm often enough that a one-sample test released the hold within the first second on the
legs (measured: "lift-off" at mission time 0.64 s of a take-off at 3.2 s, and the observers
then wound up on the ground). Sustained for 0.1 s, a false release needs 25-100 noisy samples in
a row past 2.5 sigma; a real lift-off is seen 0.1 s later (about 1 cm of extra climb).

There is no hold at touchdown. A landing vehicle with a motor fault touches down while its
observer carries the fault's torque; light on its legs, the land detector flickers, and a hold
at each touchdown threw that estimate away mid-landing (measured on scenario 2: roll excursions
of 0.7 deg in the last 0.6 s before the mission ended). The mission ends at the ground anyway,
and its end commands zero torque and thrust.
"""
from __future__ import annotations

LIFTOFF_HEIGHT_M = 0.05      # above the mission's start point, m
LIFTOFF_CLIMB_MPS = 0.2      # upward speed, m/s
LIFTOFF_CONFIRM_S = 0.1      # the kinematic tests must hold this long (vehicle time), s


class GroundContact:
    """on_ground: True from construction (the mission starts on the ground) until lift-off."""

    __slots__ = ("start_down_m", "on_ground", "liftoff_height_m", "liftoff_climb_mps",
                 "liftoff_confirm_s", "_since_s")

    def __init__(self, start_down_m: float = 0.0, liftoff_height_m: float = LIFTOFF_HEIGHT_M,
                 liftoff_climb_mps: float = LIFTOFF_CLIMB_MPS, liftoff_confirm_s: float = 0.0):
        """liftoff_confirm_s: how long (s of the t_s given to update) the kinematic tests must
        hold; 0 releases at the first sample past them. The flight loop gives LIFTOFF_CONFIRM_S."""
        self.start_down_m = float(start_down_m)
        self.liftoff_height_m = liftoff_height_m
        self.liftoff_climb_mps = liftoff_climb_mps
        self.liftoff_confirm_s = liftoff_confirm_s
        self.on_ground = True
        self._since_s = None         # t_s of the first sample of the current run past the tests

    def update(self, landed_flag, down_m: float, vel_down_mps: float, t_s: float = 0.0) -> bool:
        """One sample: the autopilot's landed flag (True on the ground, False in the air, None
        when it has not said: an autopilot that sends no EXTENDED_SYS_STATE), NED z (m), vz
        (m/s) and its vehicle time t_s (s). -> on_ground after this sample (once False, it
        stays False)."""
        if self.on_ground:
            if landed_flag is False and (down_m != down_m or vel_down_mps != vel_down_mps):
                self.on_ground = False           # no position: the land detector decides
                return False
            height = self.start_down_m - down_m
            # NaN position or velocity compares False: only the landed flag can release then
            if height > self.liftoff_height_m or vel_down_mps < -self.liftoff_climb_mps:
                if self._since_s is None:
                    self._since_s = t_s
                if t_s - self._since_s >= self.liftoff_confirm_s:
                    self.on_ground = False
            else:
                self._since_s = None
        return self.on_ground
