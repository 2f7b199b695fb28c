"""The pilot on the RC, scheduled by the scenario (`pilot:`), so a test can hand over as a pilot would.

Each entry acts once at simulated time t (s since the plant started):
    {t: 1.0, arm: true}          arm (false: disarm), the RC arming gesture
    {t: 1.1, mode: OFFBOARD}     the RC mode switch: OFFBOARD, POSCTL, ALTCTL, MANUAL, STABILIZED,
                                 ACRO, AUTO.LOITER, AUTO.LAND
PX4's commander treats an RC mode switch and an RC arm like MAV_CMD_DO_SET_MODE and
MAV_CMD_COMPONENT_ARM_DISARM: the same transition checks (OFFBOARD is refused without a live
offboard setpoint stream, arming needs the pre-arm checks), so both go through the flight
controller's request_mode / request_arm, and what it answers is said in a STATUSTEXT.
Pure: no I/O; the sim loop calls `due(t)` and applies the actions.
"""
from __future__ import annotations

from dataclasses import dataclass

from .autopilot import modes
from .config_errors import ConfigError, as_number, join

MODE_NAMES = {"OFFBOARD": modes.OFFBOARD, "POSCTL": modes.POSCTL, "AUTO.LAND": modes.AUTO_LAND,
              "AUTO.LOITER": modes.AUTO_LOITER, "ALTCTL": modes.FlightMode(modes.MAIN_ALTCTL),
              "MANUAL": modes.FlightMode(modes.MAIN_MANUAL),
              "STABILIZED": modes.FlightMode(modes.MAIN_STABILIZED),
              "ACRO": modes.FlightMode(modes.MAIN_ACRO)}


@dataclass(frozen=True)
class PilotAction:
    t: float
    kind: str            # 'arm' | 'mode'
    value: object        # bool (arm) | modes.FlightMode


def parse_pilot(entries, path: str = "pilot") -> tuple:
    """The scenario's `pilot:` list -> PilotActions sorted by time; ConfigError names the bad key."""
    if entries is None:
        return ()
    if not isinstance(entries, list):
        raise ConfigError(path, f"must be a list of {{t, arm | mode}} entries, got {type(entries).__name__}")
    out = []
    for i, e in enumerate(entries):
        p = f"{path}[{i}]"
        if not isinstance(e, dict) or set(e) not in ({"t", "arm"}, {"t", "mode"}):
            raise ConfigError(p, "must be {t: S, arm: true|false} or {t: S, mode: NAME}")
        t = as_number(e["t"], join(p, "t"), 0.0, 1e6)
        if "arm" in e:
            if not isinstance(e["arm"], bool):
                raise ConfigError(join(p, "arm"), f"must be true or false, got {e['arm']!r}")
            out.append(PilotAction(t, "arm", e["arm"]))
        else:
            name = e["mode"]
            if name not in MODE_NAMES:
                raise ConfigError(join(p, "mode"), f"must be one of {', '.join(MODE_NAMES)}, got {name!r}")
            out.append(PilotAction(t, "mode", MODE_NAMES[name]))
    return tuple(sorted(out, key=lambda a: a.t))


class PilotSchedule:
    """The actions not yet taken; `due(t)` hands over (and forgets) those whose time has come."""

    def __init__(self, actions=()):
        self._left = list(actions)

    def due(self, t: float) -> list:
        out = []
        while self._left and self._left[0].t <= t + 1e-9:
            out.append(self._left.pop(0))
        return out
