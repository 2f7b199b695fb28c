"""Per-vehicle attitude controller: three axes, each an ESO + a law + an optional network.

Axis model (Eq. 18): x1 = Euler angle (roll, pitch, yaw; rad), x2 = body rate (p, q, r; rad/s)
read as x1', u = body torque (N m), g0 = 1/J_axis. The yaw error is wrapped to +-pi.
Rates mode (rate_loop_tau_s > 0, control/rate_loop_model.py): u = commanded body rate (rad/s),
g0 = 1/tau, the observer models the autopilot's rate loop as a lag and the law gets f^ - g0 z2.
Controller names: 'adrc' (ESO only), 'nneso-adrc' (network, classical gradient q = 1),
'frbfnn-adrc' (network, mixed fractional gradient), 'px4' (None: the autopilot's own loops).

Fusion of the network output gamma into the disturbance estimate (design notes §6):
    'residual'  f^ = z3 + gamma        network learns f - z3
    'blend'     f^ = l z3 + (1-l) gamma network learns f
    'off'       f^ = z3
Online target: f_meas = LPF(dr/dt - g0 u_applied) with the configured cutoff; the update at step k
uses the activations of step k-1's forward pass (the period the target describes). |gamma| is
clamped to gamma_limit so a diverging network can never inject more than that into f^.
Self-guard: a non-finite network output, or a weight or bias beyond weight_limit, switches that
axis to the plain observer estimate (f^ = z3) for the rest of the flight; `network_fault` says why
and `AttitudeController.take_network_faults()` hands the new ones to the shell (which logs them).
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional

from .backstepping import check_eq60_gains, eq60_law, sound_law
from .eso import DiscreteEso, RateEso
from .frbfnn import RbfNetwork, default_centres
from .ladrc import bandwidth_tuning, ladrc_law
from .model_file import load_model, resolve_model_file
from .output import TorqueOutput
from .params import ControlParams, NetworkParams
from .rate_loop_model import RateLoopEso, RateLoopRateEso

AXES = ("roll", "pitch", "yaw")
CONTROLLERS = ("adrc", "nneso-adrc", "frbfnn-adrc", "px4")


class AxisState3(NamedTuple):
    """Measured attitude: Euler angles (rad) and body rates FRD (rad/s)."""
    roll: float
    pitch: float
    yaw: float
    p: float
    q: float
    r: float


class AttitudeSetpoint(NamedTuple):
    roll_d: float
    pitch_d: float
    yaw_d: float


class AxisDiag(NamedTuple):
    z1: float       # angle estimate, rad
    z2: float       # rate estimate, rad/s
    z3: float       # ESO disturbance estimate, rad/s^2
    nn: float       # network output gamma (clamped), rad/s^2 (0 without network)
    f_hat: float    # disturbance estimate used by the law, rad/s^2
    u_unsat: float  # law output before saturation, N m
    u_obs: float    # torque the observer was fed for the last period, N m (applied or own command)


class AttitudeCommand(NamedTuple):
    torque_nm: tuple    # saturated (roll, pitch, yaw) torque, N m
    diag: tuple         # AxisDiag per axis


_new_tuple = tuple.__new__    # NamedTuple(...) without its Python-level __new__ (hot path)


class AxisController:
    """One axis: discrete ESO + law (+ network). Plain floats."""

    def __init__(self, g0: float, settle_time_s: float, k_eso: float, torque_max_nm: float,
                 law: str = "ladrc", bs_gains: tuple = (1.0, 1.0, 1.0),
                 network: Optional[RbfNetwork] = None, fusion: str = "off", blend_lambda: float = 0.5,
                 online: bool = False, deriv_cutoff_hz: float = 20.0, gamma_limit: float = 1.0,
                 wrap: bool = False, period_s: float = 0.004, observer: str = "angle",
                 weight_limit: float = 1000.0, rate_loop_tau_s: float = 0.0):
        # Keyword defaults are conveniences for tests/bench only; make_attitude_controller passes all.
        self.g0 = g0
        self.tuning = bandwidth_tuning(settle_time_s, k_eso)
        self._kp, self._kd = self.tuning.kp, self.tuning.kd
        if observer not in ("angle", "rate"):
            raise ValueError(f"unknown observer {observer!r}")
        if rate_loop_tau_s > 0.0:   # rates mode: u is a body rate, g0 = 1/tau, known term -g0 x2
            g0 = self.g0 = 1.0 / rate_loop_tau_s
            cls = RateLoopRateEso if observer == "rate" else RateLoopEso
        else:
            cls = RateEso if observer == "rate" else DiscreteEso
        self.lag = g0 if rate_loop_tau_s > 0.0 else 0.0   # coefficient of the known -x2 term
        self.eso = cls(g0, self.tuning.s_eso, period_s, wrap=wrap)
        self.torque_max_nm = torque_max_nm
        if law not in ("ladrc", "backstepping", "backstepping-sound"):
            raise ValueError(f"unknown law {law!r}")
        if law == "backstepping":
            check_eq60_gains(*bs_gains)
        self.law = law
        self.k1, self.k2, self.k3 = bs_gains
        self.network = network if fusion != "off" else None
        self.fusion = fusion
        self._residual = fusion == "residual"
        self._lpf_dt = 0.0              # dt of the cached online-target LPF coefficient _lpf_a
        self._lpf_a = 0.0
        self.blend_lambda = blend_lambda
        self.online = online and self.network is not None
        self.cutoff_hz = deriv_cutoff_hz
        self.gamma_limit = gamma_limit
        self.weight_limit = weight_limit
        self.network_fault = ""        # why the network was switched off ('' while it is in use)
        self.wrap = wrap
        self.reset()

    def reset(self) -> None:
        self.eso.reset()
        self.u_applied = 0.0
        self.z3_start = 0.0            # z3 of the first step in the air (control/handover.py)
        self._started = False
        self._rate_prev = 0.0
        self._f_filt = 0.0
        self._z3_prev = 0.0
        self._gamma_raw = 0.0

    def set_applied(self, torque_nm: float) -> None:
        """The torque actually applied over the last period (N m), when the autopilot reports it
        (control/applied_torque.py): the observer's next predict uses it instead of this axis'
        own box-saturated command. NaN is ignored."""
        if torque_nm == torque_nm:
            self.u_applied = torque_nm

    def step(self, angle: float, rate: float, angle_d: float, dt: float,
             on_ground: bool = False) -> tuple[float, AxisDiag]:
        """One control period: returns (saturated torque N m, diagnostics).

        on_ground: the ground holds the vehicle (control/ground.py). The observer is held at the
        measured state (z1 = angle, z2 = rate, z3 = 0) and the network neither adapts nor acts,
        so nothing integrates an error the ground keeps; the law acts on the measured state
        only (a bounded PD torque). The first step after it starts from the measured state."""
        eso = self.eso
        if dt != eso.period_s:
            eso.set_period(dt)
        if on_ground or not self._started:
            eso.reset(angle, rate, 0.0 if on_ground else self.z3_start)
            self.z3_start = 0.0
            self._rate_prev = rate
            self._f_filt = self._z3_prev = self._gamma_raw = 0.0
            self._started = not on_ground
        else:
            eso.update(angle, self.u_applied, rate)
        z1, z2, z3 = eso.z1, eso.z2, eso.z3
        u_prev = self.u_applied
        gamma = 0.0
        net = self.network
        if net is not None and self._started and not self.network_fault:
            if self.online:
                if dt != self._lpf_dt:                  # the LPF coefficient, recomputed only when dt changes
                    self._lpf_dt = dt
                    self._lpf_a = dt / (dt + 1.0 / (2.0 * math.pi * self.cutoff_hz))
                f_raw = (rate - self._rate_prev) / dt - self.g0 * u_prev + self.lag * self._rate_prev
                self._f_filt += self._lpf_a * (f_raw - self._f_filt)
                target = self._f_filt - self._z3_prev if self._residual else self._f_filt
                g = net.adapt_forward(target - self._gamma_raw, (angle, rate, z3, u_prev))
                w_lo, w_hi = net.w_lo, net.w_hi         # min(w), max(w), found by the same pass
            else:
                g = net.forward((angle, rate, z3, u_prev))
                w_lo, w_hi = min(net.weights), max(net.weights)
            wl = self.weight_limit
            if not (-1e300 < g < 1e300) or not (-wl <= net.bias <= wl and -wl <= w_lo and w_hi <= wl):
                w = net.weights
                self.network_fault = (f"network output {g!r}" if not -1e300 < g < 1e300 else
                                      f"network weights beyond {wl:g} (bias {net.bias:.3g}, "
                                      f"range {min(w):.3g}..{max(w):.3g})")
                self._gamma_raw = 0.0
                f_hat = z3
            else:
                self._gamma_raw = g
                lim = self.gamma_limit
                gamma = lim if g > lim else -lim if g < -lim else g
                f_hat = z3 + gamma if self._residual else \
                    self.blend_lambda * z3 + (1.0 - self.blend_lambda) * gamma
        else:
            f_hat = z3
        self._rate_prev = rate
        self._z3_prev = z3
        err = angle_d - z1                          # x_d - z1
        if self.wrap:
            err = (err + math.pi) % (2.0 * math.pi) - math.pi
        # rates mode: the rate loop's own -x2/tau is a known term, not a disturbance
        f_law = f_hat - self.lag * z2 if self.lag else f_hat
        if self.law == "ladrc":
            u = ladrc_law(self._kp, self._kd, self.g0, err, z2, f_law)   # Eq. 30
        elif self.law == "backstepping":
            u = eq60_law(self.k1, self.k2, self.k3, self.g0, -err, z2, f_law)
        else:
            u = sound_law(self.k1, self.k2, self.g0, -err, z2, f_law)
        m = self.torque_max_nm
        if u != u:
            u = 0.0
        u_sat = m if u > m else -m if u < -m else u
        self.u_applied = u_sat                      # the observer sees the saturated u
        return u_sat, _new_tuple(AxisDiag, (z1, z2, z3, gamma, f_hat, u, u_prev))   # AxisDiag(...), C-fast


class AttitudeController:
    """Three AxisControllers (roll, pitch, yaw). `step` returns an AttitudeCommand."""

    def __init__(self, name: str, axes: tuple, torque_output: TorqueOutput):
        self.name = name
        self.axes = axes
        self.output = torque_output
        self._faults_reported = [False, False, False]

    def take_network_faults(self) -> list:
        """[(axis name, reason)] of the axes whose network switched off since the last call."""
        out = []
        for i, a in enumerate(self.axes):
            if a.network_fault and not self._faults_reported[i]:
                self._faults_reported[i] = True
                out.append((AXES[i], a.network_fault))
        return out

    def reset(self) -> None:
        for a in self.axes:
            a.reset()

    def set_applied_torque(self, torque_nm) -> None:
        """(roll, pitch, yaw) torque the mixer applied over the last period, N m (AxisController.set_applied)."""
        r, p, y = self.axes
        r.set_applied(torque_nm[0])
        p.set_applied(torque_nm[1])
        y.set_applied(torque_nm[2])

    def step(self, att: AxisState3, sp: AttitudeSetpoint, dt: float,
             on_ground: bool = False) -> AttitudeCommand:
        """on_ground: hold every axis' observer and network at the measured state (AxisController.step)."""
        r, p, y = self.axes
        ur, dr = r.step(att[0], att[3], sp[0], dt, on_ground)
        up, dp = p.step(att[1], att[4], sp[1], dt, on_ground)
        uy, dy = y.step(att[2], att[5], sp[2], dt, on_ground)
        return _new_tuple(AttitudeCommand, ((ur, up, uy), (dr, dp, dy)))

    def normalised(self, cmd: AttitudeCommand) -> tuple[float, float, float]:
        """Normalised roll, pitch, yaw controls in [-1, 1] for SET_ACTUATOR_CONTROL_TARGET."""
        return self.output.normalise(cmd.torque_nm)


def _network_for(name: str, axis: int, cfg: ControlParams, model=None,
                 u_scale: float | None = None) -> RbfNetwork:
    n: NetworkParams = cfg.network
    if name == "nneso-adrc":
        upd = dict(q=1.0, step=n.classical_step, step_frac=0.0, nu=1.0)
    else:
        upd = dict(q=n.q, step=n.step, step_frac=n.step_frac, nu=n.nu)
    upd.update(negative_weights=n.negative_weights, weight_floor=n.weight_floor)
    if model is not None:
        return model.network(AXES[axis], **upd)
    u_max = cfg.vehicle.torque_max_nm[axis] if u_scale is None else u_scale   # rates mode: rate_max
    scale = (n.input_scale[0], n.input_scale[1], n.input_scale[2], u_max)
    return RbfNetwork(default_centres(n.neurons, 4), scale, n.width, kernel=n.kernel, kappa=n.kappa, **upd)


def make_attitude_controller(name: str, cfg: ControlParams, period_s: float = 0.004,
                             rate_loop=None) -> Optional[AttitudeController]:
    """Build the named controller from config. 'px4' -> None (the autopilot's own attitude loop).

    rate_loop: None (torque mode) or (tau_s, rate_max_rad_s), per-axis triples, for rates mode
    (control/rate_loop_model.py): u is then a body rate limited to +-rate_max.

    period_s is only the initial ESO period; the gains follow the dt passed to step().
    """
    if name not in CONTROLLERS:
        raise ValueError(f"unknown attitude controller {name!r}; choose one of {list(CONTROLLERS)}")
    if name == "px4":
        return None
    v, a, n = cfg.vehicle, cfg.attitude, cfg.network
    use_net = name != "adrc"
    if use_net and n.fusion == "off":
        raise ValueError(f"controller {name!r} needs network.fusion 'residual' or 'blend', got 'off'")
    model = None
    model_path = resolve_model_file(n.model_file, name, "torque" if rate_loop is None else "rates")
    if use_net and model_path and rate_loop is not None:
        raise ValueError("network.model_file holds a network trained on torque (its u input is "
                         "N m); rates mode starts from an untrained network (model_file: null "
                         "or default)")
    if use_net and model_path:
        model = load_model(model_path)
    axes = []
    for i in range(3):
        bs = (a.backstepping.k1[i], a.backstepping.k2[i], a.backstepping.k3[i])
        try:
            u_max = v.torque_max_nm[i] if rate_loop is None else rate_loop[1][i]
            ax = AxisController(
                g0=1.0 / v.inertia_kgm2[i], settle_time_s=a.ladrc.settle_time_s[i], k_eso=a.ladrc.k_eso,
                torque_max_nm=u_max, law=a.law, bs_gains=bs,
                network=_network_for(name, i, cfg, model, None if rate_loop is None else u_max)
                if use_net else None,
                fusion=n.fusion if use_net else "off", blend_lambda=n.blend_lambda, online=n.online,
                deriv_cutoff_hz=n.deriv_cutoff_hz, gamma_limit=n.gamma_limit, wrap=(i == 2),
                period_s=period_s, observer=a.ladrc.observer, weight_limit=n.weight_limit,
                rate_loop_tau_s=0.0 if rate_loop is None else rate_loop[0][i])
        except ValueError as e:
            raise ValueError(f"{AXES[i]} axis: {e}") from None
        axes.append(ax)
    return AttitudeController(name, tuple(axes), TorqueOutput(v.torque_max_nm))
