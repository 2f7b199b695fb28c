"""Configuration dataclasses of the control core.

The shell (companion/config.py) builds these from YAML; every default value lives in
companion/default.yaml, so NO field here has a default. Each dataclass validates itself in
``__post_init__`` and raises ``ValueError`` naming the bad key (dotted YAML path).

Units: SI. Per-axis tuples are ordered (roll, pitch, yaw).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

Triple = Tuple[float, float, float]

LAWS = ("ladrc", "backstepping", "backstepping-sound")
OBSERVERS = ("angle", "rate")
OBSERVER_INPUTS = ("motors", "command")
KERNELS = ("gaussian", "cosine")
NEGATIVE_WEIGHTS = ("real-part", "abs", "sign")
FUSIONS = ("residual", "blend", "off")


def _bad(key: str, msg: str) -> ValueError:
    return ValueError(f"config key '{key}': {msg}")


def _positive(key: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise _bad(key, f"must be a finite number > 0, got {value!r}")


def _finite(key: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise _bad(key, f"must be a finite number, got {value!r}")


def _triple_positive(key: str, value) -> None:
    if not (isinstance(value, (tuple, list)) and len(value) == 3):
        raise _bad(key, f"must be a list of 3 numbers (roll, pitch, yaw), got {value!r}")
    for i, v in enumerate(value):
        _positive(f"{key}[{i}]", v)


def _choice(key: str, value: str, choices) -> None:
    if value not in choices:
        raise _bad(key, f"must be one of {list(choices)}, got {value!r}")


@dataclass(frozen=True)
class MixerParams:
    """YAML ``vehicle.mixer:``. The autopilot's mixer geometry and motor curve, to rebuild the
    applied torque from its motor outputs (control/applied_torque.py)."""
    arm_m: float                    # l: roll/pitch moment arm of each motor, m (X frame: d/sqrt(2))
    yaw_moment_per_thrust_m: float  # k = C_m/c_T: yaw torque per newton of thrust, m
    idle_speed_fraction: float      # r = w_b/(C_R + w_b): motor speed at throttle 0 / at throttle 1
    output_range: Tuple[float, float]   # ACTUATOR_OUTPUT_STATUS value at throttle 0 and 1

    def __post_init__(self):
        _positive("vehicle.mixer.arm_m", self.arm_m)
        _positive("vehicle.mixer.yaw_moment_per_thrust_m", self.yaw_moment_per_thrust_m)
        _finite("vehicle.mixer.idle_speed_fraction", self.idle_speed_fraction)
        if not 0.0 <= self.idle_speed_fraction < 1.0:
            raise _bad("vehicle.mixer.idle_speed_fraction", f"must be in [0, 1), got {self.idle_speed_fraction!r}")
        r = self.output_range
        if not (isinstance(r, (tuple, list)) and len(r) == 2):
            raise _bad("vehicle.mixer.output_range", f"must be [value at throttle 0, at throttle 1], got {r!r}")
        for i, v in enumerate(r):
            _finite(f"vehicle.mixer.output_range[{i}]", v)
        if not r[1] > r[0]:
            raise _bad("vehicle.mixer.output_range", f"throttle-1 value must exceed the throttle-0 one, got {r!r}")


@dataclass(frozen=True)
class VehicleParams:
    """YAML ``vehicle:``. Airframe numbers the companion holds itself (docs/architecture.md)."""
    mass_kg: float              # airframe + empty tank
    payload_kg: float           # expected payload at take-off (the thrust integrator absorbs the error)
    gravity_mps2: float
    inertia_kgm2: Triple        # J_xx, J_yy, J_zz; g0 = 1/J per axis
    torque_max_nm: Triple       # normalised roll/pitch/yaw 1.0 == this torque
    thrust_max_n: float         # normalised thrust 1.0 == this collective thrust
    mixer: MixerParams

    def __post_init__(self):
        _positive("vehicle.mass_kg", self.mass_kg)
        _finite("vehicle.payload_kg", self.payload_kg)
        if self.payload_kg < 0:
            raise _bad("vehicle.payload_kg", f"must be >= 0, got {self.payload_kg!r}")
        _positive("vehicle.gravity_mps2", self.gravity_mps2)
        _triple_positive("vehicle.inertia_kgm2", self.inertia_kgm2)
        _triple_positive("vehicle.torque_max_nm", self.torque_max_nm)
        _positive("vehicle.thrust_max_n", self.thrust_max_n)
        if not isinstance(self.mixer, MixerParams):
            raise _bad("vehicle.mixer", f"must be a mixer section, got {self.mixer!r}")


@dataclass(frozen=True)
class LadrcParams:
    """YAML ``attitude.ladrc:``. Bandwidth tuning, Eqs. 26-27."""
    settle_time_s: Triple       # T_settle per axis; s_CL = -6/T_settle
    k_eso: float                # s_ESO = k_eso * s_CL (paper: 3..10)
    observer: str               # 'angle' (paper: only x1 measured) | 'rate' (gyro-aided, eso.RateEso)

    def __post_init__(self):
        _triple_positive("attitude.ladrc.settle_time_s", self.settle_time_s)
        _positive("attitude.ladrc.k_eso", self.k_eso)
        _choice("attitude.ladrc.observer", self.observer, OBSERVERS)


@dataclass(frozen=True)
class BacksteppingParams:
    """YAML ``attitude.backstepping:``. Gains k1, k2, k3 > 0 per axis (Eq. 60; k3 unused by the sound law)."""
    k1: Triple
    k2: Triple
    k3: Triple

    def __post_init__(self):
        for name in ("k1", "k2", "k3"):
            _triple_positive(f"attitude.backstepping.{name}", getattr(self, name))


@dataclass(frozen=True)
class AttitudeParams:
    """YAML ``attitude:``."""
    law: str                    # 'ladrc' (Eq. 30, default) | 'backstepping' (Eq. 60) | 'backstepping-sound'
    ladrc: LadrcParams
    backstepping: BacksteppingParams
    observer_input: str         # 'motors': torque rebuilt from the autopilot's motor outputs | 'command'

    def __post_init__(self):
        _choice("attitude.law", self.law, LAWS)
        _choice("attitude.observer_input", self.observer_input, OBSERVER_INPUTS)


@dataclass(frozen=True)
class NetworkParams:
    """YAML ``network:``. RBF network and its fusion into the observer (Eqs. 31-42, design notes §6)."""
    neurons: int                # m
    kernel: str                 # 'gaussian' (Eq. 32) | 'cosine' (Eq. 33)
    width: float                # sigma of the Gaussian, in normalised input units
    kappa: float                # kappa of the cosine kernel
    input_scale: Triple         # normalisation of [angle rad, rate rad/s, z3 rad/s^2]; u is scaled by torque_max
    q: float                    # mix of classical (q) and fractional (1-q) gradient, frbfnn-adrc
    nu: float                   # fractional order, 0 < nu <= 1
    step: float                 # hbar: classical step of frbfnn-adrc
    step_frac: float            # hbar_nu: fractional step (Gamma(2-nu) folded in)
    classical_step: float       # hbar of nneso-adrc (q = 1), tuned separately for a fair comparison
    negative_weights: str       # 'real-part' | 'abs' | 'sign': how w^(1-nu) is read for w < 0
    weight_floor: float         # |w| floor inside w^(1-nu) so a pure fractional step can leave 0
    fusion: str                 # 'residual' (f^ = z3 + gamma) | 'blend' | 'off'
    blend_lambda: float         # blend: f^ = lambda z3 + (1 - lambda) gamma
    online: bool                # update every control step
    deriv_cutoff_hz: float      # low-pass cutoff of the rate derivative that builds the target f
    gamma_limit: float          # |gamma| bound, rad/s^2 (network can never add more than this)
    model_file: Optional[str]   # JSON model (model_file.py) or None: default centres, zero weights
    weight_limit: float         # |weight| or |bias| beyond this (or a non-finite output): the axis drops its network

    def __post_init__(self):
        if not (isinstance(self.neurons, int) and self.neurons >= 1):
            raise _bad("network.neurons", f"must be an integer >= 1, got {self.neurons!r}")
        _choice("network.kernel", self.kernel, KERNELS)
        _positive("network.width", self.width)
        _positive("network.kappa", self.kappa)
        _triple_positive("network.input_scale", self.input_scale)
        _finite("network.q", self.q)
        if not 0.0 <= self.q <= 1.0:
            raise _bad("network.q", f"must be in [0, 1], got {self.q!r}")
        _finite("network.nu", self.nu)
        if not 0.0 < self.nu <= 1.0:
            raise _bad("network.nu", f"must be in (0, 1], got {self.nu!r}")
        for k in ("step", "step_frac", "classical_step", "weight_floor"):
            v = getattr(self, k)
            _finite(f"network.{k}", v)
            if v < 0:
                raise _bad(f"network.{k}", f"must be >= 0, got {v!r}")
        _choice("network.negative_weights", self.negative_weights, NEGATIVE_WEIGHTS)
        _choice("network.fusion", self.fusion, FUSIONS)
        _finite("network.blend_lambda", self.blend_lambda)
        if not 0.0 <= self.blend_lambda <= 1.0:
            raise _bad("network.blend_lambda", f"must be in [0, 1], got {self.blend_lambda!r}")
        if not isinstance(self.online, bool):
            raise _bad("network.online", f"must be true or false, got {self.online!r}")
        _positive("network.deriv_cutoff_hz", self.deriv_cutoff_hz)
        _positive("network.gamma_limit", self.gamma_limit)
        _positive("network.weight_limit", self.weight_limit)
        if self.model_file is not None and not isinstance(self.model_file, str):
            raise _bad("network.model_file", f"must be a path string or null, got {self.model_file!r}")


@dataclass(frozen=True)
class PositionParams:
    """YAML ``position:``. NED position P -> velocity PI -> acceleration -> thrust vector."""
    kp_pos: Tuple[float, float]         # 1/s, (horizontal, vertical)
    kp_vel: Tuple[float, float]         # 1/s
    ki_vel: Tuple[float, float]         # 1/s^2
    vel_max_xy_mps: float
    vel_max_z_mps: float
    accel_max_xy_mps2: float
    integ_max_xy_mps2: float            # |integrator| bound, m/s^2
    integ_max_z_mps2: float             # large enough to absorb liquid mass / drain
    tilt_max_rad: float
    thrust_min_n: float
    thrust_max_n: float

    def __post_init__(self):
        for k in ("kp_pos", "kp_vel", "ki_vel"):
            v = getattr(self, k)
            if not (isinstance(v, (tuple, list)) and len(v) == 2):
                raise _bad(f"position.{k}", f"must be [horizontal, vertical], got {v!r}")
            for i, x in enumerate(v):
                _finite(f"position.{k}[{i}]", x)
                if x < 0:
                    raise _bad(f"position.{k}[{i}]", f"must be >= 0, got {x!r}")
        for k in ("vel_max_xy_mps", "vel_max_z_mps", "accel_max_xy_mps2", "integ_max_xy_mps2",
                  "integ_max_z_mps2", "thrust_max_n"):
            _positive(f"position.{k}", getattr(self, k))
        _positive("position.tilt_max_rad", self.tilt_max_rad)
        if self.tilt_max_rad >= math.pi / 2:
            raise _bad("position.tilt_max_rad", f"must be < pi/2, got {self.tilt_max_rad!r}")
        _finite("position.thrust_min_n", self.thrust_min_n)
        if not 0.0 <= self.thrust_min_n < self.thrust_max_n:
            raise _bad("position.thrust_min_n", "must be >= 0 and < position.thrust_max_n")


@dataclass(frozen=True)
class MissionParams:
    """YAML ``mission:``. Take-off to waypoints[0], fly the rest in order, land (design notes §8)."""
    waypoints_ned: Tuple[Triple, ...]   # m, NED; the first is the take-off point above home
    takeoff_speed_mps: float            # peak vertical speed of the take-off segment
    cruise_speed_mps: float             # peak speed of each path segment
    land_speed_mps: float               # peak vertical speed of the landing segment
    hold_s: float                       # hover time at each waypoint
    yaw_rad: float                      # yaw held throughout
    land_crawl_speed_mps: float         # the landing's speed below land_crawl_height_m (<= land_speed_mps)
    land_crawl_height_m: float          # height above home where the crawl starts
    land_below_home_m: float            # the crawl goes on this far below home (ground lower than home)

    def __post_init__(self):
        wps = self.waypoints_ned
        if not (isinstance(wps, (tuple, list)) and len(wps) >= 1):
            raise _bad("mission.waypoints_ned", "must be a non-empty list of [n, e, d]")
        for i, wp in enumerate(wps):
            if not (isinstance(wp, (tuple, list)) and len(wp) == 3):
                raise _bad(f"mission.waypoints_ned[{i}]", f"must be [n, e, d], got {wp!r}")
            for j, v in enumerate(wp):
                _finite(f"mission.waypoints_ned[{i}][{j}]", v)
            if wp[2] >= 0:
                raise _bad(f"mission.waypoints_ned[{i}]", "down must be < 0 (above ground)")
        for k in ("takeoff_speed_mps", "cruise_speed_mps", "land_speed_mps"):
            _positive(f"mission.{k}", getattr(self, k))
        _finite("mission.hold_s", self.hold_s)
        if self.hold_s < 0:
            raise _bad("mission.hold_s", f"must be >= 0, got {self.hold_s!r}")
        _finite("mission.yaw_rad", self.yaw_rad)
        _positive("mission.land_crawl_speed_mps", self.land_crawl_speed_mps)
        if self.land_crawl_speed_mps > self.land_speed_mps:
            raise _bad("mission.land_crawl_speed_mps", f"must be <= mission.land_speed_mps ({self.land_speed_mps!r}), "
                                                       f"got {self.land_crawl_speed_mps!r}")
        if self.land_crawl_speed_mps > 0.5:
            raise _bad("mission.land_crawl_speed_mps", f"must be <= 0.5 (the touchdown speed), "
                                                       f"got {self.land_crawl_speed_mps!r}")
        _positive("mission.land_crawl_height_m", self.land_crawl_height_m)
        _positive("mission.land_below_home_m", self.land_below_home_m)


@dataclass(frozen=True)
class ControlParams:
    """Everything the control core needs; D's config.py builds it from the YAML sections of the same names."""
    vehicle: VehicleParams
    attitude: AttitudeParams
    network: NetworkParams
    position: PositionParams
    mission: MissionParams
