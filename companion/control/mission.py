"""Time-parametrised mission reference: take-off, waypoint path, landing (design notes §8).

The take-off climbs vertically from home (the vehicle's position when the mission starts:
`from_home`) to the first waypoint's height, then flies to the first waypoint if home is not
below it. Each segment is a minimum-jerk move s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (tau = t/T), whose peak
speed is 1.875 d/T; T is chosen so the peak equals the configured speed. A hold of hold_s follows the
take-off and every waypoint.
The landing slows near the ground as PX4's AUTO.LAND does (FlightTaskAuto::_prepareLandSetpoints:
MPC_LAND_SPEED, then MPC_LAND_CRWL below MPC_LAND_ALT3), in two moves straight down:
  - from the last waypoint to land_crawl_height_m above home, arriving at land_crawl_speed_mps:
    the quintic with zero acceleration at both ends, zero speed at the start and v_c at the end,
    s(tau) = (10 - 4n) tau^3 + (-15 + 7n) tau^4 + (6 - 3n) tau^5, n = v_c T/d (n = 0: minimum jerk),
    T = 1.875 d / land_speed_mps (its peak speed stays below land_speed_mps);
  - the crawl at land_crawl_speed_mps, constant, on down to land_below_home_m below home, so a
    ground lower than home (baro drift) is still reached; the touchdown ends the landing.
A last waypoint lower than land_crawl_height_m starts the crawl at half its height.
reference(t) -> Reference(pos_ned, vel_ned, yaw, phase), phase in {takeoff, path, land, done}.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from .params import MissionParams

PHASES = ("takeoff", "path", "land", "done")
_PEAK = 1.875      # peak / mean speed of a minimum-jerk move
START_TOLERANCE_M = 0.01   # a start this close (horizontally) to the first waypoint takes off onto it


class Reference(NamedTuple):
    pos_ned: tuple      # m
    vel_ned: tuple      # m/s (feed-forward)
    yaw: float          # rad
    phase: str


class _Segment(NamedTuple):
    t0: float
    duration: float     # move time (s); hold follows
    hold: float
    start: tuple
    end: tuple
    phase: str
    end_speed_n: float = 0.0    # n = v_end T / d: the quintic's normalised end speed (0: minimum jerk)
    linear: bool = False        # constant speed d/T (the crawl)


def _quintic(tau: float, n: float) -> tuple:
    """(s, ds/dtau) of the rest-to-speed-n quintic of the module docstring."""
    a3, a4, a5 = 10.0 - 4.0 * n, -15.0 + 7.0 * n, 6.0 - 3.0 * n
    return (a3 * tau ** 3 + a4 * tau ** 4 + a5 * tau ** 5,
            3.0 * a3 * tau ** 2 + 4.0 * a4 * tau ** 3 + 5.0 * a5 * tau ** 4)


class Mission:
    """cfg: MissionParams (or ControlParams, whose .mission is used)."""

    def __init__(self, cfg, home_ned: Sequence[float] = (0.0, 0.0, 0.0)):
        m: MissionParams = getattr(cfg, "mission", cfg)
        self.cfg = m
        self.yaw = m.yaw_rad
        wps = [tuple(float(v) for v in w) for w in m.waypoints_ned]
        home = tuple(float(v) for v in home_ned)
        first = wps[0]
        segs = []
        t = 0.0

        def add(a, b, speed, hold, phase):
            nonlocal t
            d = math.dist(a, b)
            dur = _PEAK * d / speed if d > 0 else 0.0
            segs.append(_Segment(t, dur, hold, a, b, phase))
            t += dur + hold

        # take off vertically from where the vehicle stands, then fly to the first waypoint at
        # its height (both "takeoff"): a tilt demanded on the ground is a torque the legs resist
        above = (home[0], home[1], first[2])
        if math.dist(home[:2], first[:2]) > START_TOLERANCE_M:
            add(home, above, m.takeoff_speed_mps, 0.0, "takeoff")
            add(above, first, m.cruise_speed_mps, m.hold_s, "takeoff")
        else:
            add((first[0], first[1], home[2]), first, m.takeoff_speed_mps, m.hold_s, "takeoff")
        for a, b in zip(wps, wps[1:]):
            add(a, b, m.cruise_speed_mps, m.hold_s, "path")
        # the landing (module docstring): to the crawl height, arriving at the crawl speed; the crawl
        last = wps[-1]
        height = home[2] - last[2]
        crawl_h = m.land_crawl_height_m if height > m.land_crawl_height_m else 0.5 * height
        vc = m.land_crawl_speed_mps
        if height > 0.0:
            gate = (last[0], last[1], home[2] - crawl_h)
            d = height - crawl_h
            dur = _PEAK * d / m.land_speed_mps
            segs.append(_Segment(t, dur, 0.0, last, gate, "land", vc * dur / d))
            t += dur
        else:
            gate = last
        bottom = (last[0], last[1], home[2] + m.land_below_home_m)
        dur = (bottom[2] - gate[2]) / vc
        segs.append(_Segment(t, dur, 0.0, gate, bottom, "land", linear=True))
        t += dur
        self.segments = tuple(segs)
        self.duration_s = t

    def from_home(self, home_ned: Sequence[float]) -> "Mission":
        """The same mission flown from home_ned (NED m): where the vehicle stands at the start."""
        return Mission(self.cfg, home_ned)

    @classmethod
    def hover_step(cls, altitude_m: float = 2.0, step_ned: Sequence[float] = (1.0, 0.0, 0.0),
                   hold_s: float = 3.0, speed_mps: float = 1.0, yaw_rad: float = 0.0,
                   land=(0.3, 1.0, 0.5)) -> "Mission":
        """Short test flight (~15 s with the defaults): take off to altitude, hover, move by step_ned, land.
        land: (crawl speed m/s, crawl height m, below home m) of the landing (the paper mission's
        in `named`); the crawl is never faster than speed_mps."""
        a = (0.0, 0.0, -altitude_m)
        b = (step_ned[0], step_ned[1], -altitude_m + step_ned[2])
        return cls(MissionParams(waypoints_ned=(a, b), takeoff_speed_mps=speed_mps, cruise_speed_mps=speed_mps,
                                 land_speed_mps=speed_mps, hold_s=hold_s, yaw_rad=yaw_rad,
                                 land_crawl_speed_mps=min(land[0], speed_mps), land_crawl_height_m=land[1],
                                 land_below_home_m=land[2]))

    @classmethod
    def named(cls, name: str, params, hover_step=None) -> "Mission":
        """The mission config `flight.mission` names: "paper" flies params.mission (design notes
        §8), "hover-step" the short test flight `hover_step` describes (altitude_m, step_ned,
        hold_s, speed_mps: companion/settings.py HoverStepSettings), yawed as params.mission."""
        if name == "hover-step":
            h = hover_step
            pm = params.mission
            return cls.hover_step(altitude_m=h.altitude_m, step_ned=tuple(h.step_ned), hold_s=h.hold_s,
                                  speed_mps=h.speed_mps, yaw_rad=pm.yaw_rad,
                                  land=(pm.land_crawl_speed_mps, pm.land_crawl_height_m, pm.land_below_home_m))
        return cls(params)

    def reference(self, t: float) -> Reference:
        """Reference at mission time t (s, 0 = start of take-off)."""
        if t < 0.0:
            t = 0.0
        for s in self.segments:
            if t < s.t0 + s.duration + s.hold:
                tau = (t - s.t0) / s.duration if s.duration > 0 else 1.0
                if tau >= 1.0:
                    return Reference(s.end, (0.0, 0.0, 0.0), self.yaw, s.phase)
                pos, vel = (tau, 1.0) if s.linear else _quintic(tau, s.end_speed_n)
                vel /= s.duration
                a, b = s.start, s.end
                return Reference(tuple(a[i] + (b[i] - a[i]) * pos for i in range(3)),
                                 tuple((b[i] - a[i]) * vel for i in range(3)), self.yaw, s.phase)
        end = self.segments[-1].end
        return Reference(end, (0.0, 0.0, 0.0), self.yaw, "done")

    def phase_times(self) -> dict:
        """Start time (s) of each phase: takeoff, path, land, done."""
        out = {}
        for s in self.segments:
            out.setdefault(s.phase, s.t0)
        out["done"] = self.duration_s
        return out
