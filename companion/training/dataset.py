"""Training samples from flight logs: the network's inputs and its target, per axis, per step.

Two input sets (design notes §6; paper Section 5):
- 'project': what the controller's network sees, per axis: x_k = (angle, rate, z3, u_obs) at step
  k (AxisController.step: forward((angle, rate, z3, u_prev)); u_obs is the torque applied over
  the period before k). Scales: network.input_scale and the axis' torque_max (as the controller).
- 'paper': the paper's inputs, the attitude state and the four motor commands,
  x_k = (roll, pitch, yaw, p, q, r, m1..m4). The paper lists [phi psi theta phi' psi'] (no theta',
  one rate short); we take all three rates. Scales: input_scale[0] for angles, [1] for rates, 1
  for the 0..1 throttles. Needs the /motors channel.
Target: the generalised disturbance measured as the controller measures it online,
f_k+1 = LPF((r_k+1 - r_k)/dt - g0 u_obs_k+1) (first-order low-pass, network.deriv_cutoff_hz); for
the project set minus z3_k when network.fusion is 'residual' (the network then learns what the
observer misses, f - z3: exactly the pair the online update at step k+1 uses). The paper's
network estimates f itself (its inputs carry no z3), so its set takes f ('total').
Samples: steps with a /control/axes record for all three axes and in the air (the observer is
held at z3 = 0 exactly while on the ground); a gap in time (dt off its median by > 50 %) starts
a new run; the first SETTLE_S of each run are dropped while the filter settles.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.flightlog import FlightLogError

AXES = ("roll", "pitch", "yaw")
INPUT_SETS = ("project", "paper")
SETTLE_S = 0.1                         # filter settling dropped at a run's start, s
_STATE_FIELDS = ("euler.roll", "euler.pitch", "euler.yaw", "rates_frd.p", "rates_frd.q", "rates_frd.r")


class DatasetError(ValueError):
    """A log cannot give samples (no controller internals, no motors for the paper set...)."""


@dataclass
class LogSamples:
    """One log's aligned per-step arrays (N steps). Angles rad, rates rad/s, z3 rad/s^2, u N m."""
    name: str
    t: np.ndarray                       # (N,) s
    angle: np.ndarray                   # (N, 3) roll, pitch, yaw
    rate: np.ndarray                    # (N, 3) p, q, r
    z3: np.ndarray                      # (N, 3)
    u_obs: np.ndarray                   # (N, 3) torque applied over the period before the step
    motors: np.ndarray | None           # (N, 4) throttles 0..1, or None (channel absent or empty)


@dataclass
class Dataset:
    """Samples of one input set: X (N, 3 axes, d), y (N, 3), and where each sample comes from."""
    input_set: str
    X: np.ndarray
    y: np.ndarray
    t: np.ndarray                       # (N,) vehicle time of the sample's inputs, s
    log: np.ndarray                     # (N,) index into logs
    run: np.ndarray                     # (N,) contiguous run id (global)
    logs: list = field(default_factory=list)
    input_scale: np.ndarray = None      # (3, d) per axis
    target: str = "residual"

    def __len__(self) -> int:
        return len(self.y)


def _has_field(log, topic: str, axis: str, key: str) -> bool:
    for _, m in log.messages(topic):
        a = m.get(axis)
        if isinstance(a, dict):
            return key in a
    return False


def log_samples(log, name: str = "", motor_model=None) -> LogSamples:
    """Pull and align the arrays of one FlightLog (companion.flightlog.open_log).

    u_obs (the torque the observer was fed for the period before each step) is read from
    /control/axes when the log carries it; otherwise it is rebuilt as the loop rebuilds it:
    `motor_model` (control/applied_torque.MotorOutputModel) on the step's motor outputs, and the
    step before's saturated command u_sat where those are missing or not throttles."""
    name = name or str(log.path)
    st = log.arrays("/vehicle/state", _STATE_FIELDS)
    with_u_obs = _has_field(log, "/control/axes", "roll", "u_obs")
    keys = ("z3", "u_sat", "u_obs") if with_u_obs else ("z3", "u_sat")
    try:
        ax = log.arrays("/control/axes", [f"{a}.{k}" for a in AXES for k in keys])
    except FlightLogError as exc:
        raise DatasetError(f"{name}: no controller internals: {exc}") from None
    if len(ax["t"]) == 0:
        raise DatasetError(f"{name}: no /control/axes samples (px4 flight, or cut before take-off)")
    ts, ta = st["t"], ax["t"]
    common, i_s, i_a = np.intersect1d(ts, ta, assume_unique=False, return_indices=True)
    angle = np.column_stack([st[f][i_s] for f in _STATE_FIELDS[:3]])
    rate = np.column_stack([st[f][i_s] for f in _STATE_FIELDS[3:]])
    z3 = np.column_stack([ax[f"{a}.z3"][i_a] for a in AXES])
    motors = None
    if log.count("/motors"):
        mo = log.arrays("/motors", ["outputs"])
        out = mo["outputs"]
        if out.ndim == 2 and out.shape[1] >= 4:
            _, j_s, j_m = np.intersect1d(common, mo["t"], return_indices=True)
            m = np.full((len(common), 4), np.nan)
            m[j_s] = out[j_m, :4]
            motors = m
    u = np.column_stack([ax[f"{a}.u_obs"][i_a] for a in AXES]) if with_u_obs else None
    if u is None or np.all(np.isnan(u)):   # the protobuf log has the field, NaN when not given
        u_sat = np.column_stack([ax[f"{a}.u_sat"][i_a] for a in AXES])
        u = np.full_like(u_sat, np.nan)
        u[1:] = u_sat[:-1]
        if motors is not None and motor_model is not None:
            for k in range(len(u)):
                tau = motor_model.torque(motors[k])
                if tau is not None:
                    u[k] = tau
    return LogSamples(name, common, angle, rate, z3, u, motors)


def lowpass(x: np.ndarray, dt: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """Causal first-order low-pass, y_k = y_k-1 + a_k (x_k - y_k-1), a_k = dt_k/(dt_k + 1/(2 pi fc)),
    started at y_0 = x_0 (the controller's online filter, AxisController.step)."""
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    y = np.empty_like(x, dtype=float)
    acc = x[0]
    for k in range(len(x)):
        a = dt[k] / (dt[k] + tau)
        acc = acc + a * (x[k] - acc)
        y[k] = acc
    return y


def runs(t: np.ndarray, valid: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges of consecutive valid steps with regular spacing (a step whose dt
    is off the median by more than 50 % starts a new run)."""
    if len(t) < 2:
        return []
    dt = np.diff(t)
    med = float(np.median(dt))
    brk = np.zeros(len(t), dtype=bool)      # brk[k]: k does not continue k-1
    brk[0] = True
    brk[1:] = np.abs(dt - med) > 0.5 * med
    out, start = [], None
    for k in range(len(t)):
        if not valid[k] or brk[k]:
            if start is not None and k - start >= 2:
                out.append((start, k))
            start = k if valid[k] else None
        elif start is None:
            start = k
    if start is not None and len(t) - start >= 2:
        out.append((start, len(t)))
    return out


def axis_targets(s: LogSamples, g0: np.ndarray, cutoff_hz: float, residual: bool):
    """Per run: (index of the input step k (array), target (K, 3) for step k's inputs)."""
    finite = np.all(np.isfinite(s.angle) & np.isfinite(s.rate) & np.isfinite(s.z3) & np.isfinite(s.u_obs), axis=1)
    airborne = np.all(s.z3 != 0.0, axis=1)
    idx_all, tgt_all, run_all = [], [], []
    for r, (a, b) in enumerate(runs(s.t, finite & airborne)):
        t = s.t[a:b]
        dt = np.diff(t)
        f_raw = np.diff(s.rate[a:b], axis=0) / dt[:, None] - g0[None, :] * s.u_obs[a + 1:b]
        f = np.column_stack([lowpass(f_raw[:, i], dt, cutoff_hz) for i in range(3)])   # f at k+1
        target = f - s.z3[a:b - 1] if residual else f                              # for inputs at k
        k = np.arange(a, b - 1)
        keep = t[:-1] - t[0] >= SETTLE_S
        idx_all.append(k[keep])
        tgt_all.append(target[keep])
        run_all.append(np.full(int(keep.sum()), r))
    if not idx_all:
        return np.zeros(0, dtype=int), np.zeros((0, 3)), np.zeros(0, dtype=int)
    return np.concatenate(idx_all), np.concatenate(tgt_all), np.concatenate(run_all)


def inputs(s: LogSamples, idx: np.ndarray, input_set: str) -> np.ndarray:
    """(K, 3, d) network inputs of steps idx for each axis."""
    if input_set == "project":
        return np.stack([np.column_stack([s.angle[idx, i], s.rate[idx, i], s.z3[idx, i], s.u_obs[idx, i]])
                         for i in range(3)], axis=1)
    if input_set == "paper":
        if s.motors is None:
            raise DatasetError(f"{s.name}: no /motors channel: the paper's input set needs the motor commands")
        x = np.column_stack([s.angle[idx], s.rate[idx], s.motors[idx]])
        return np.repeat(x[:, None, :], 3, axis=1)
    raise DatasetError(f"unknown input set {input_set!r} (choose {', '.join(INPUT_SETS)})")


def input_scale(input_set: str, angle_rate_z3_scale, torque_max_nm) -> np.ndarray:
    """(3, d) normalisation per axis (see module doc)."""
    a, r, z = angle_rate_z3_scale
    if input_set == "project":
        return np.array([[a, r, z, torque_max_nm[i]] for i in range(3)], dtype=float)
    return np.tile(np.array([a, a, a, r, r, r, 1.0, 1.0, 1.0, 1.0]), (3, 1))


def build_dataset(samples: list[LogSamples], input_set: str, g0, cutoff_hz: float,
                  residual: bool, angle_rate_z3_scale, torque_max_nm) -> Dataset:
    """All logs' samples of one input set, in log then time order (see module doc)."""
    Xs, ys, ts, ls, rs = [], [], [], [], []
    run0 = 0
    g0 = np.asarray(g0, dtype=float)
    for li, s in enumerate(samples):
        idx, tgt, run = axis_targets(s, g0, cutoff_hz, residual)
        if len(idx) == 0:
            continue
        X = inputs(s, idx, input_set)
        ok = np.all(np.isfinite(X), axis=(1, 2)) & np.all(np.isfinite(tgt), axis=1)
        Xs.append(X[ok]); ys.append(tgt[ok]); ts.append(s.t[idx][ok])
        ls.append(np.full(int(ok.sum()), li)); rs.append(run[ok] + run0)
        run0 += int(run.max()) + 1
    if not Xs or sum(len(y) for y in ys) == 0:
        raise DatasetError("no training samples in the logs (no airborne steps with controller internals)")
    return Dataset(input_set, np.concatenate(Xs), np.concatenate(ys), np.concatenate(ts),
                   np.concatenate(ls), np.concatenate(rs), [s.name for s in samples],
                   input_scale(input_set, angle_rate_z3_scale, torque_max_nm),
                   "residual" if residual else "total")
