"""Take-off metrics of one flight log: when the vehicle left the ground, how level it was, and
how much torque was commanded while it was still on the ground (ground windup, docs/control.md).

Definitions (mission time = vehicle time since the first setpoint outside the ``idle`` phase):
- lift-off: the first state sample after the mission start whose height above the start point
  exceeds LIFTOFF_HEIGHT_M;
- tilt at lift-off: the tilt at that sample, and the largest tilt over the next
  LIFTOFF_WINDOW_S (a torque wound up on the ground shows there as a flip). The log holds the
  measured attitude; a known attitude-sensor bias (SITL scenarios) can be taken out first;
- ground torque: the largest |roll| and |pitch| torque commanded between the mission start and
  lift-off (N m), from ``/command``.
Pure functions on arrays plus the thin ``takeoff_metrics(log)``.
"""
from __future__ import annotations

import math

import numpy as np

LIFTOFF_HEIGHT_M = 0.05
LIFTOFF_WINDOW_S = 0.5


def tilt_from_euler_deg(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Tilt of body z from world z (deg) for ZYX Euler angles: cos(tilt) = cos(roll) cos(pitch)."""
    c = np.cos(np.asarray(roll, dtype=float)) * np.cos(np.asarray(pitch, dtype=float))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def liftoff_index(t: np.ndarray, z_ned: np.ndarray, t_start: float,
                  height_m: float = LIFTOFF_HEIGHT_M):
    """Index of the first sample at or after t_start that is height_m above the start, or None."""
    t = np.asarray(t, dtype=float)
    z = np.asarray(z_ned, dtype=float)
    after = np.flatnonzero(t >= t_start)
    if after.size == 0:
        return None
    z0 = z[after[0]]
    up = after[(z0 - z[after]) > height_m]
    return int(up[0]) if up.size else None


def takeoff_metrics(log, attitude_bias_rad: float = 0.0) -> dict:
    """{mission_start_s, liftoff_s (mission time, NaN if it never lifted off), liftoff_tilt_deg,
    liftoff_max_tilt_deg (over LIFTOFF_WINDOW_S), ground_torque_nm (max |roll|, |pitch| before
    lift-off), liftoff_drift_m (horizontal distance moved between mission start and lift-off)}.
    attitude_bias_rad: a bias known to be in the measured roll and pitch, removed before the tilt."""
    nan = math.nan
    out = {"mission_start_s": nan, "liftoff_s": nan, "liftoff_tilt_deg": nan,
           "liftoff_max_tilt_deg": nan, "ground_torque_nm": nan, "liftoff_drift_m": nan}
    sp = log.arrays("/setpoint", ["phase"])
    active = np.flatnonzero(~np.isin(np.asarray(sp["phase"], dtype=object), ["idle"]))
    if active.size == 0:
        return out
    t0 = float(sp["t"][active[0]])
    out["mission_start_s"] = t0
    st = log.arrays("/vehicle/state", ["euler.roll", "euler.pitch", "pos_ned.x", "pos_ned.y",
                                       "pos_ned.z"])
    k = liftoff_index(st["t"], st["pos_ned.z"], t0)
    t_lift = math.inf
    if k is not None:
        t_lift = float(st["t"][k])
        out["liftoff_s"] = t_lift - t0
        tilt = tilt_from_euler_deg(st["euler.roll"] - attitude_bias_rad,
                                   st["euler.pitch"] - attitude_bias_rad)
        out["liftoff_tilt_deg"] = float(tilt[k])
        win = (st["t"] >= t_lift) & (st["t"] <= t_lift + LIFTOFF_WINDOW_S)
        out["liftoff_max_tilt_deg"] = float(np.max(tilt[win]))
        k0 = int(np.flatnonzero(st["t"] >= t0)[0])
        out["liftoff_drift_m"] = float(math.hypot(st["pos_ned.x"][k] - st["pos_ned.x"][k0],
                                                  st["pos_ned.y"][k] - st["pos_ned.y"][k0]))
    cmd = log.arrays("/command", ["torque_nm.roll", "torque_nm.pitch"])
    ground = (cmd["t"] >= t0) & (cmd["t"] < t_lift)
    if np.any(ground):
        out["ground_torque_nm"] = float(np.nanmax(np.maximum(np.abs(cmd["torque_nm.roll"][ground]),
                                                             np.abs(cmd["torque_nm.pitch"][ground]))))
    return out
