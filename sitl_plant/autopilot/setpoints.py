"""Validation and clamping of incoming offboard setpoints (nothing bad ever reaches a motor).

Rule: a NaN/inf in any USED field rejects the whole setpoint (returns None); a finite value out of
range is clamped and counted. Ignored fields (per type_mask) are not inspected.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

# ATTITUDE_TARGET_TYPEMASK bits
IGNORE_ROLL_RATE, IGNORE_PITCH_RATE, IGNORE_YAW_RATE = 1, 2, 4
THRUST_BODY_SET, IGNORE_THROTTLE, IGNORE_ATTITUDE = 32, 64, 128


@dataclass(frozen=True)
class ActuatorSetpoint:
    """Normalised roll, pitch, yaw in [-1, 1], thrust in [0, 1]; stamp_ms = sample time it answers."""

    roll: float
    pitch: float
    yaw: float
    thrust: float
    stamp_ms: int


@dataclass(frozen=True)
class AttitudeSetpoint:
    """q_sp (unit, or None = hold current attitude), body rates rad/s (None = not commanded),
    thrust in [0, 1] (None = keep the last thrust)."""

    q: tuple | None
    rates: tuple | None          # (p, q, r); an ignored axis is None inside the tuple
    thrust: float | None
    stamp_ms: int


def _clamp(x: float, lo: float, hi: float) -> tuple[float, bool]:
    if x < lo:
        return lo, True
    if x > hi:
        return hi, True
    return x, False


def _finite(*xs) -> bool:
    try:
        return all(math.isfinite(float(x)) for x in xs)
    except (TypeError, ValueError):
        return False


def validate_actuator_controls(controls, stamp_ms: int) -> tuple[ActuatorSetpoint | None, bool]:
    """SET_ACTUATOR_CONTROL_TARGET controls[0..3] = roll, pitch, yaw, thrust -> (setpoint|None, clamped)."""
    if controls is None or len(controls) < 4 or not _finite(*controls[:4]):
        return None, False
    r, c1 = _clamp(float(controls[0]), -1.0, 1.0)
    p, c2 = _clamp(float(controls[1]), -1.0, 1.0)
    y, c3 = _clamp(float(controls[2]), -1.0, 1.0)
    t, c4 = _clamp(float(controls[3]), 0.0, 1.0)
    return ActuatorSetpoint(r, p, y, t, int(stamp_ms)), (c1 or c2 or c3 or c4)


def validate_attitude_target(type_mask: int, q, body_rates, thrust: float, stamp_ms: int,
                             rate_max: tuple) -> tuple[AttitudeSetpoint | None, bool]:
    """SET_ATTITUDE_TARGET fields -> (setpoint|None, clamped). Rates clamped to +-rate_max (rad/s)."""
    clamped = False
    q_out = None
    if not type_mask & IGNORE_ATTITUDE:
        if q is None or len(q) != 4 or not _finite(*q):
            return None, False
        n = math.sqrt(sum(float(v) * float(v) for v in q))
        if n < 1e-6:
            return None, False
        if abs(n - 1.0) > 1e-3:
            clamped = True
        q_out = tuple(float(v) / n for v in q)
    rates = []
    for i, bit in enumerate((IGNORE_ROLL_RATE, IGNORE_PITCH_RATE, IGNORE_YAW_RATE)):
        if type_mask & bit:
            rates.append(None)
            continue
        v = body_rates[i]
        if not _finite(v):
            return None, False
        v, c = _clamp(float(v), -rate_max[i], rate_max[i])
        clamped |= c
        rates.append(v)
    rates_out = None if all(r is None for r in rates) else tuple(rates)
    thrust_out = None
    if not type_mask & IGNORE_THROTTLE:
        if not _finite(thrust):
            return None, False
        thrust_out, c = _clamp(float(thrust), 0.0, 1.0)
        clamped |= c
    if q_out is None and rates_out is None and thrust_out is None:
        return None, False
    return AttitudeSetpoint(q_out, rates_out, thrust_out, int(stamp_ms)), clamped
