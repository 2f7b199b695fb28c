"""Attitude excitation for data collection: doublets or chirps added to the attitude setpoint.

The paper trains its networks on flight data (Section 5); a mission flown level spans little of
the network's input space (angle, rate, z3, u), so data-collection flights add a known signal on
top of the position loop's attitude setpoint. Pure functions of mission time t (s); rad out.

Kinds (`ExcitationParams.kind`):
- 'none'     nothing added (the default: normal flights are not excited)
- 'doublet'  every `period_s`: +A for `pulse_s`, then -A for `pulse_s`, per axis; axis i's doublet
             starts i*period_s/3 into each period, so roll, pitch and yaw are excited one at a time
- 'chirp'    A sin(2 pi (f0 tau + (f1 - f0) tau^2 / (2 sweep_s))), tau = time into the sweep
             (the sweep repeats every `sweep_s`); axis i runs its sweep i*sweep_s/3 later
Nothing is added before `start_s` (mission time) or outside the phases the loop allows (`path`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

KINDS = ("none", "doublet", "chirp")


@dataclass(frozen=True)
class ExcitationParams:
    """YAML `excitation:`; every default lives in companion/default.yaml."""
    kind: str                    # none | doublet | chirp
    amplitude_rad: tuple         # (roll, pitch, yaw) amplitude, rad
    start_s: float               # mission time the excitation starts, s
    period_s: float              # doublet: one doublet per axis every period_s, s
    pulse_s: float               # doublet: length of each sign, s
    f0_hz: float                 # chirp: start frequency, Hz
    f1_hz: float                 # chirp: end frequency, Hz
    sweep_s: float               # chirp: length of one sweep, s

    def __post_init__(self):
        def bad(key, problem):
            return ValueError(f"config key 'excitation.{key}': {problem}")
        if self.kind not in KINDS:
            raise bad("kind", f"must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if len(self.amplitude_rad) != 3 or any(not (0.0 <= a <= 0.35) for a in self.amplitude_rad):
            raise bad("amplitude_rad", f"must be 3 amplitudes in [0, 0.35] rad, got {self.amplitude_rad!r}")
        if not self.start_s >= 0.0:
            raise bad("start_s", f"must be >= 0, got {self.start_s!r}")
        for k in ("period_s", "pulse_s", "f0_hz", "f1_hz", "sweep_s"):
            if not getattr(self, k) > 0.0:
                raise bad(k, f"must be > 0, got {getattr(self, k)!r}")
        if 2.0 * self.pulse_s > self.period_s / 3.0:
            raise bad("pulse_s", f"a doublet (2 x {self.pulse_s} s) must fit a third of period_s "
                                 f"({self.period_s} s), one axis at a time")


def doublet(t: float, pulse_s: float) -> float:
    """Unit doublet at t (s from its start): +1 in [0, pulse_s), -1 in [pulse_s, 2 pulse_s), else 0."""
    if t < 0.0 or t >= 2.0 * pulse_s:
        return 0.0
    return 1.0 if t < pulse_s else -1.0


def chirp(tau: float, f0_hz: float, f1_hz: float, sweep_s: float) -> float:
    """Unit linear chirp at tau (s into the sweep, 0 <= tau < sweep_s): sin(2 pi phi(tau))."""
    phi = f0_hz * tau + (f1_hz - f0_hz) * tau * tau / (2.0 * sweep_s)
    return math.sin(2.0 * math.pi * phi)


def excitation_rad(t: float, p: ExcitationParams) -> tuple:
    """(roll, pitch, yaw) to add to the attitude setpoint at mission time t (s), rad."""
    if p.kind == "none" or t < p.start_s:
        return (0.0, 0.0, 0.0)
    s = t - p.start_s
    out = []
    for i, a in enumerate(p.amplitude_rad):
        if a == 0.0:
            out.append(0.0)
        elif p.kind == "doublet":
            out.append(a * doublet(math.fmod(s, p.period_s) - i * p.period_s / 3.0, p.pulse_s))
        else:
            lag = i * p.sweep_s / 3.0
            out.append(0.0 if s < lag else a * chirp(math.fmod(s - lag, p.sweep_s), p.f0_hz, p.f1_hz, p.sweep_s))
    return tuple(out)


def excitation_from_config(section) -> ExcitationParams:
    """ExcitationParams from the config's `excitation` mapping (ValueError names the key)."""
    d = dict(section)
    d["amplitude_rad"] = tuple(d["amplitude_rad"])
    return ExcitationParams(**d)
