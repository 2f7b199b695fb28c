"""Actuator faults per motor: Eq. 13 on the motor speed, Eq. 14 on the thrust, plus off/stuck.

Kinds (``KINDS``):
- ``gain``  b* in (0, 1]: omega_ss = b*·C_R·sigma + omega_b + c            (Eq. 13, gain fault)
- ``bias``  fraction of C_R in [-1, 1], SIGN EXPLICIT: c = bias·C_R rad/s  (Eq. 13, additive fault)
- ``loe``   alpha in [0, 1] (+ optional ``offset_n`` tau, N): F_F = alpha·F + tau   (Eq. 14 on thrust)
- ``propeller`` fraction of the propeller left in [0, 1] (a broken blade): thrust AND rotor drag
            torque scaled by it (blade-element: both grow with blade area), so the ESC, still turning
            the commanded speed, draws less current: alpha of Eq. 14 set to it, drag scale d = it
            (a later ``loe`` replaces alpha on thrust only, the drag stays the broken propeller's)
- ``off``   motor stopped: omega_ss = 0
- ``stuck`` omega_ss frozen at its value when the fault happens, or at the nominal speed of a given
            throttle ``magnitude`` in [0, 1]
- ``clear`` back to healthy
gain, bias and loe compose (a later gain replaces the earlier gain, and so on); off/stuck override
the speed. The speed is always limited to [0, omega_max] and thrust to [0, F_max].
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, List, Optional, Sequence

from .config_errors import (ConfigError, as_int, as_number, as_str, check_keys, join,
                            require_mapping)

KINDS = ("gain", "bias", "loe", "propeller", "off", "stuck", "clear")


@dataclass
class MotorFault:
    """Fault state of one motor (healthy by default)."""

    gain: float = 1.0            # b* in (0, 1]
    bias_rad_s: float = 0.0      # c, rad/s
    loe_alpha: float = 1.0       # alpha of Eq. 14 on thrust
    loe_offset_n: float = 0.0    # tau of Eq. 14 on thrust, N
    off: bool = False
    stuck_rad_s: Optional[float] = None   # frozen omega_ss, rad/s
    drag_scale: float = 1.0      # rotor drag torque factor (propeller fault), esc.py / dynamics

    @property
    def healthy(self) -> bool:
        return (self.gain == 1.0 and self.bias_rad_s == 0.0 and self.loe_alpha == 1.0
                and self.loe_offset_n == 0.0 and not self.off and self.stuck_rad_s is None
                and self.drag_scale == 1.0)

    def steady_speed(self, sigma: float, gain_rad_s: float, idle_rad_s: float,
                     omega_max: float) -> float:
        """Eq. 13: omega_ss = b*·C_R·sigma + omega_b + c, limited to [0, omega_max], rad/s."""
        if self.off:
            return 0.0
        if self.stuck_rad_s is not None:
            w = self.stuck_rad_s
        else:
            w = self.gain * gain_rad_s * sigma + idle_rad_s + self.bias_rad_s
        return 0.0 if w < 0.0 else (omega_max if w > omega_max else w)

    def max_thrust(self, gain_rad_s: float, idle_rad_s: float, omega_max: float,
                   thrust_coeff: float, max_n: float) -> float:
        """Largest thrust this motor can give with its faults (at sigma = 1), N."""
        w = self.steady_speed(1.0, gain_rad_s, idle_rad_s, omega_max)
        return self.thrust(thrust_coeff * w * w, max_n)

    def thrust(self, nominal_n: float, max_n: float) -> float:
        """Eq. 14 on one motor's thrust: alpha·F + tau, limited to [0, F_max], N."""
        f = self.loe_alpha * nominal_n + self.loe_offset_n
        return 0.0 if f < 0.0 else (max_n if f > max_n else f)


@dataclass(frozen=True)
class FaultEvent:
    """One schedule entry: at t_s, apply ``kind`` with ``magnitude`` to ``motors`` (1..4)."""

    t_s: float
    motors: tuple
    kind: str
    magnitude: Optional[float] = None
    offset_n: float = 0.0


def validate_event(kind: str, magnitude: Optional[float], offset_n: float, path: str,
                   max_thrust_n: float = 1e9) -> None:
    """Range checks per kind (raise ConfigError naming path)."""
    mpath = join(path, "magnitude")
    if kind in ("gain", "bias", "loe", "propeller") and magnitude is None:
        raise ConfigError(mpath, f"required for kind {kind!r}")
    if kind == "gain":
        as_number(magnitude, mpath, 0.0, 1.0, lo_open=True)
    elif kind == "bias":
        as_number(magnitude, mpath, -1.0, 1.0)
    elif kind == "loe":
        as_number(magnitude, mpath, 0.0, 1.0)
        as_number(offset_n, join(path, "offset_n"), -max_thrust_n, max_thrust_n)
    elif kind == "propeller":
        as_number(magnitude, mpath, 0.0, 1.0)
    elif kind == "stuck":
        if magnitude is not None:
            as_number(magnitude, mpath, 0.0, 1.0)
    elif kind in ("off", "clear"):
        if magnitude is not None:
            raise ConfigError(mpath, f"kind {kind!r} takes no magnitude")
    if kind != "loe" and offset_n != 0.0:
        raise ConfigError(join(path, "offset_n"), "only kind 'loe' takes offset_n")


def parse_schedule(entries: Any, path: str = "faults") -> List[FaultEvent]:
    """Validate a YAML fault list ({t, motors, kind, magnitude[, offset_n]}) and sort it by time."""
    if entries is None:
        return []
    if not isinstance(entries, list):
        raise ConfigError(path, f"expected a list of fault entries, got {type(entries).__name__}")
    events = []
    for i, e in enumerate(entries):
        p = join(path, i)
        e = require_mapping(e, p)
        check_keys(e, ("t", "motors", "kind", "magnitude", "offset_n"), p,
                   required=("t", "motors", "kind"))
        t = as_number(e["t"], join(p, "t"), 0.0)
        kind = as_str(e["kind"], join(p, "kind"), KINDS)
        motors = e["motors"]
        if isinstance(motors, int) and not isinstance(motors, bool):
            motors = [motors]
        if not isinstance(motors, list) or not motors:
            raise ConfigError(join(p, "motors"), "expected a non-empty list of motor numbers 1..4")
        ms = tuple(as_int(m, join(join(p, "motors"), j), 1, 4) for j, m in enumerate(motors))
        if len(set(ms)) != len(ms):
            raise ConfigError(join(p, "motors"), f"duplicate motor in {list(ms)}")
        mag = e.get("magnitude")
        if mag is not None:
            mag = as_number(mag, join(p, "magnitude"))
        off_n = as_number(e.get("offset_n", 0.0), join(p, "offset_n"))
        validate_event(kind, mag, off_n, p)
        events.append(FaultEvent(t, ms, kind, mag, off_n))
    events.sort(key=lambda ev: ev.t_s)  # stable: same-time entries keep file order
    return events


def apply_fault(fault: MotorFault, kind: str, magnitude: Optional[float], offset_n: float,
                gain_rad_s: float, idle_rad_s: float, current_ss_rad_s: float) -> None:
    """Mutate one motor's fault state. ``current_ss_rad_s`` is its omega_ss now (for 'stuck')."""
    if kind == "gain":
        fault.gain = float(magnitude)
    elif kind == "bias":
        fault.bias_rad_s = float(magnitude) * gain_rad_s
    elif kind == "loe":
        fault.loe_alpha = float(magnitude)
        fault.loe_offset_n = float(offset_n)
    elif kind == "propeller":
        fault.loe_alpha = fault.drag_scale = float(magnitude)
        fault.loe_offset_n = 0.0
    elif kind == "off":
        fault.off = True
    elif kind == "stuck":
        fault.stuck_rad_s = (current_ss_rad_s if magnitude is None
                             else gain_rad_s * float(magnitude) + idle_rad_s)
    elif kind == "clear":
        fault.__init__()
    else:
        raise ValueError(f"unknown fault kind {kind!r}; kinds: {', '.join(KINDS)}")


class FaultSet:
    """Four motors' fault states, a time-sorted schedule, and runtime injection.

    The plant calls ``due(t)`` each substep; events with t_s <= t are returned once, in order.
    """

    def __init__(self, schedule: Iterable[FaultEvent] = ()):
        self.schedule: List[FaultEvent] = sorted(schedule, key=lambda ev: ev.t_s)
        self.motors: List[MotorFault] = [MotorFault() for _ in range(4)]
        self.history: List[tuple] = []   # (t, motor, kind, magnitude) as applied
        self._next = 0

    def due(self, t: float) -> List[FaultEvent]:
        out = []
        while self._next < len(self.schedule) and self.schedule[self._next].t_s <= t:
            out.append(self.schedule[self._next])
            self._next += 1
        return out

    @property
    def next_event_time(self) -> float:
        return self.schedule[self._next].t_s if self._next < len(self.schedule) else math.inf

    def __getitem__(self, motor: int) -> MotorFault:
        """Fault state of motor 1..4."""
        return self.motors[motor - 1]


def phases(events: Sequence[FaultEvent], duration_s: float) -> List[tuple]:
    """Time ranges between fault events: [(t_start, t_end, [events active at t_start]), ...]."""
    times = sorted({0.0} | {ev.t_s for ev in events if ev.t_s < duration_s})
    out = []
    for i, t0 in enumerate(times):
        t1 = times[i + 1] if i + 1 < len(times) else duration_s
        out.append((t0, t1, [ev for ev in events if ev.t_s <= t0]))
    return out
