"""Companion configuration: YAML, validated at load, every default in companion/default.yaml.

`load_config(path, overrides)` reads the shipped default.yaml (the ONE place defaults live),
overlays the user's YAML and dotted-key overrides (from the CLI), and validates:
- structure and types against default.yaml itself (unknown keys rejected; a float key takes an
  int; a fixed-length vector keeps its length; NaN/inf rejected);
- ranges and choices of the shell's own sections (link, loop, output, controller, flight, log, health)
  by the RULES table below;
- the control core's sections (vehicle, attitude, network, position, mission) by building
  C's dataclasses (companion/control/params.py), whose own checks name the key;
- then physical plausibility (mass, thrust-to-weight, inertia, gains, speeds, timings) by the
  BOUNDS table of companion/config_bounds.py.
Every problem is a ConfigError "key.path: problem".
"""
from __future__ import annotations

import copy
import math
import re
import dataclasses
import functools
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Mapping

import yaml

from companion import settings as S
from companion.control import params as P
from companion.config_bounds import out_of_bounds
from companion.control.excitation import ExcitationParams, excitation_from_config
from companion.flight_tick import TickParams
from companion.link_connection import LinkError, parse_connection
from mavwire.signing import SigningKeyError, parse_key

CONTROLLERS = ("frbfnn-adrc", "adrc", "nneso-adrc", "px4")
LOOP_MODES = ("lockstep", "realtime")
OUTPUT_MODES = ("torque", "attitude", "rates")
AUTONOMY = ("always", "sitl", "never")
MISSIONS = ("paper", "hover-step")
ON_START_IN_AIR = ("land", "hold")
CORE_SECTIONS = ("vehicle", "attitude", "network", "position", "mission")
SECRET_KEYS = ("link.signing_key",)     # never echoed in an error, redacted in to_yaml()
# string settings whose default is a string but that also take null (network.model_file: null
# flies untrained)
NULLABLE_STRING_KEYS = ("network.model_file",)
REDACTED = "<redacted>"
_HEX_RUN = re.compile(r"[0-9A-Fa-f]{8,}")     # key-like runs, scrubbed from parser quotes (which elide)


class ConfigError(ValueError):
    """Invalid configuration. `key` is the dotted key path, `problem` the reason."""

    def __init__(self, key: str, problem: str):
        self.key = key
        self.problem = problem
        self.where: str | None = None      # 'FILE:LINE:COL' when the key is found in the file
        self.details: str = ""             # the YAML parser's full message (--verbose)
        super().__init__(f"{key}: {problem}" if key else problem)


def yaml_location(text: str, key_path: str) -> tuple | None:
    """(line, column), 1-based, of dotted key path 'a.b[2].c' in YAML text (a mapping entry's
    key, a list element's value), or None if the path is not in the text."""
    try:
        node = yaml.compose(text)
    except yaml.YAMLError:
        return None
    mark = None
    for part in (p for p in re.split(r"\.|\[(\d+)\]", key_path) if p):
        if isinstance(node, yaml.MappingNode):
            hit = [(k, v) for k, v in node.value if getattr(k, "value", None) == part]
            if not hit:
                return None
            mark, node = hit[-1][0].start_mark, hit[-1][1]
        elif isinstance(node, yaml.SequenceNode) and part.isdigit() and int(part) < len(node.value):
            node = node.value[int(part)]
            mark = node.start_mark
        else:
            return None
    return (mark.line + 1, mark.column + 1) if mark is not None else None


# ----------------------------------------------------------------------------- YAML
class _Yaml12Loader(yaml.SafeLoader):
    """SafeLoader that also reads a float without a dot, `1e12`, `5E-3`, as a number, as YAML 1.2
    does (PyYAML's YAML 1.1 resolver takes it for a string: `mass_kg: 1e12` was "must be a number")."""


_Yaml12Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                                    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
                                    list("-+0123456789"))


def parse_yaml(text: str):
    """YAML text as Python data (safe: plain types only); raises yaml.YAMLError."""
    return yaml.load(text, Loader=_Yaml12Loader)


# ----------------------------------------------------------------------------- defaults
def default_text() -> str:
    """The shipped default.yaml, verbatim."""
    return resources.files("companion").joinpath("default.yaml").read_text(encoding="utf-8")


def defaults() -> dict:
    """default.yaml parsed (a fresh copy each call)."""
    return parse_yaml(default_text())


# ----------------------------------------------------------------------------- structure/type checks
def _join(path: str, key) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def _type_name(v) -> str:
    return "null" if v is None else type(v).__name__


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _coerce(value, default, path: str):
    """Check `value` against the default's type/shape; return the (coerced) value."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(path, f"must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if not (isinstance(value, int) and not isinstance(value, bool)):
            raise ConfigError(path, f"must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if not _is_number(value):
            raise ConfigError(path, f"must be a number, got {_type_name(value)} {value!r}")
        if not math.isfinite(value):
            raise ConfigError(path, f"must be finite, got {value!r}")
        return float(value)
    if isinstance(default, str) and path not in NULLABLE_STRING_KEYS:
        if not isinstance(value, str):
            raise ConfigError(path, f"must be a string, got {_type_name(value)} {value!r}")
        return value
    if default is None or path in NULLABLE_STRING_KEYS:  # optional path/name: null or a string
        if value is not None and not isinstance(value, str) and path in SECRET_KEYS:
            raise ConfigError(path, f"must be a quoted string (64 hex digits or @FILE) or null, "
                                    f"got {_type_name(value)}")
        if value is not None and not isinstance(value, str):
            raise ConfigError(path, f"must be a string or null, got {_type_name(value)} {value!r}")
        return value
    if isinstance(default, list):
        if not isinstance(value, list):
            raise ConfigError(path, f"must be a list, got {_type_name(value)} {value!r}")
        if default and all(_is_number(d) for d in default):  # fixed-length numeric vector
            if len(value) != len(default):
                raise ConfigError(path, f"must be a list of {len(default)} numbers, got {len(value)}")
            return [_coerce(v, default[i], _join(path, i)) for i, v in enumerate(value)]
        if not value:
            raise ConfigError(path, "must not be empty")
        proto = default[0] if default else value[0]
        return [_coerce(v, proto, _join(path, i)) for i, v in enumerate(value)]
    if isinstance(default, dict):
        if not isinstance(value, Mapping):
            raise ConfigError(path, f"must be a mapping, got {_type_name(value)} {value!r}")
        out = {}
        for k, v in value.items():
            if k not in default:
                known = ", ".join(map(str, default))
                raise ConfigError(_join(path, k), f"unknown key (known here: {known})")
            out[k] = _coerce(v, default[k], _join(path, k))
        for k, d in default.items():
            if k not in out:
                out[k] = copy.deepcopy(d)
        return out
    raise ConfigError(path, f"unsupported default type {type(default).__name__}")  # pragma: no cover


# ----------------------------------------------------------------------------- value rules (shell sections)
def _gt0(v):
    return None if v > 0 else f"must be > 0, got {v!r}"


def _ge0(v):
    return None if v >= 0 else f"must be >= 0, got {v!r}"


def _whole_ms_period(v):
    """loop.rate_hz: the wire stamps state samples in whole milliseconds (ATTITUDE time_boot_ms),
    so a period that is not a whole number of ms gives dt jitter (400 Hz: 2, 3, 2, 3 ms) and,
    above 1 kHz, two samples with one stamp (lockstep would accept the previous setpoint)."""
    if not 1.0 <= v <= 1000.0:
        return f"must be in [1, 1000] Hz, got {v!r}"
    n = 1000.0 / v
    if abs(n - round(n)) > 1e-4 * n:        # 333.33 passes for 1000/3
        lo, hi = math.floor(n), math.ceil(n)
        return (f"must be 1000/N Hz for a whole N (samples are stamped in whole ms); {v:g} Hz is a "
                f"{n:g} ms period: use {1000.0 / lo:.6g} or {1000.0 / hi:.6g} Hz")
    return None


def _one_of(choices):
    def check(v):
        return None if v in choices else f"must be one of {', '.join(choices)}, got {v!r}"
    return check


def _between(lo, hi):
    def check(v):
        return None if lo <= v <= hi else f"must be in [{lo}, {hi}], got {v!r}"
    return check


def _connection(v):
    try:
        parse_connection(v)
    except LinkError as exc:
        return str(exc)
    return None


def _nonempty(v):
    return None if v.strip() else "must not be empty"


def _signing_key(v):
    if v is None:
        return None
    try:
        parse_key(v)
    except SigningKeyError as exc:
        return str(exc)
    return None


RULES: dict[str, Callable[[Any], str | None]] = {
    "link.connection": _connection,
    "link.system_id": _between(1, 255),
    "link.component_id": _between(1, 255),
    "link.target_system": _between(1, 255),
    "link.target_component": _between(0, 255),
    "link.heartbeat_hz": _gt0,
    "link.command_timeout_s": _gt0,
    "link.command_retries": _between(0, 100),
    "link.connect_timeout_s": _gt0,
    "link.sample_timeout_s": _gt0,
    "link.link_loss_s": _gt0,
    "link.max_sample_age_s": _gt0,
    "link.input_limits.max_angle_rad": _between(3.14159266, 10.0),
    "link.input_limits.max_rate_rad_s": _gt0,
    "link.input_limits.max_position_m": _gt0,
    "link.input_limits.max_speed_m_s": _gt0,
    "link.input_limits.max_time_jump_s": _gt0,
    "link.offboard_prestream_s": _ge0,
    "link.stream_rate_hz": _ge0,
    "link.signing_key": _signing_key,
    "link.signing_state": lambda v: None if v is None else _nonempty(v),
    "loop.rate_hz": _whole_ms_period,
    "loop.mode": _one_of(LOOP_MODES),
    "loop.spin_s": _between(0.0, 0.01),
    "loop.lockstep_spin_s": _between(0.0, 0.01),
    "loop.deadline_fraction": _gt0,
    "loop.headroom_check_s": _between(0.0, 10.0),
    "output.mode": _one_of(OUTPUT_MODES),
    "output.rate_loop_tau_s[0]": _between(0.001, 10.0),
    "output.rate_loop_tau_s[1]": _between(0.001, 10.0),
    "output.rate_loop_tau_s[2]": _between(0.001, 10.0),
    "output.rate_max_rad_s[0]": _gt0,
    "output.rate_max_rad_s[1]": _gt0,
    "output.rate_max_rad_s[2]": _gt0,
    "controller.name": _one_of(CONTROLLERS),
    "flight.mission": _one_of(MISSIONS),
    "flight.autonomous": _one_of(AUTONOMY),
    "flight.duration_s": _ge0,
    "flight.disarm_timeout_s": _gt0,
    "flight.on_start_in_air": _one_of(ON_START_IN_AIR),
    "flight.hover_step.altitude_m": _gt0,
    "flight.hover_step.hold_s": _ge0,
    "flight.hover_step.speed_mps": _gt0,
    "log.dir": _nonempty,
    "log.flush_interval_s": _gt0,
    "log.max_mb": _ge0,
    "log.rotation.max_total_mb": _ge0,
    "log.rotation.max_age_days": _ge0,
    "log.rotation.min_free_mb": _ge0,
    "log.rotation.keep_newest": _between(1, 100000),
    "health.period_s": _between(0.001, 10.0),
    "health.deadline_miss_fraction": _between(0.0, 0.999),
    "health.window_s": _gt0,
    "health.clear_s": _ge0,
    "evaluate.seeds": _between(1, 100000),
    "evaluate.workers": _between(0, 4096),
    "evaluate.out_dir": _nonempty,
    "evaluate.start_spread_m": _between(0.0, 10.0),
    "evaluate.start_spread_yaw_deg": _between(0.0, 180.0),
    "evaluate.trace_hz": _between(0.1, 1000.0),
    "evaluate.envelope.alpha_step": _between(0.01, 1.0),
    "evaluate.envelope.fault_t_s": _ge0,
}


def _get(data: Mapping, dotted: str):
    node = data
    for part in dotted.split("."):
        part, _, index = part.partition("[")
        node = node[part]
        if index:                      # 'key[2]': an element of a list
            node = node[int(index.rstrip("]"))]
    return node


def _apply_rules(data: Mapping) -> None:
    for key, check in RULES.items():
        problem = check(_get(data, key))
        if problem:
            raise ConfigError(key, problem)


# ----------------------------------------------------------------------------- the config object
@dataclass(frozen=True)
class CompanionConfig:
    """Validated configuration: `data` is the merged nested dict, `source` the user file or None.
    Each section is also built ONCE into its typed, frozen dataclass (companion/settings.py for the
    shell's sections, companion/control/params.py for the core's): the shells read those."""
    data: dict
    source: str | None = None
    user_text: str = ""
    overrides: dict = field(default_factory=dict)
    link: S.LinkSettings = field(init=False, repr=False, compare=False)
    loop: S.LoopSettings = field(init=False, repr=False, compare=False)
    output: S.OutputSettings = field(init=False, repr=False, compare=False)
    flight: S.FlightSettings = field(init=False, repr=False, compare=False)
    log: S.LogSettings = field(init=False, repr=False, compare=False)
    health: S.HealthSettings = field(init=False, repr=False, compare=False)
    evaluate: S.EvaluateSettings = field(init=False, repr=False, compare=False)
    control: P.ControlParams = field(init=False, repr=False, compare=False)
    excitation: ExcitationParams = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        d, typed = self.data, {}
        for name, cls in SHELL_SECTIONS.items():
            typed[name] = build_settings(cls, d[name], name)
        typed["control"] = _build_control_params(d)    # the core's own range checks, as ConfigError
        try:
            typed["excitation"] = excitation_from_config(d["excitation"])
        except ValueError as exc:
            raise _as_config_error(exc, "excitation") from None
        for name, value in typed.items():
            object.__setattr__(self, name, value)      # frozen: set once, here
        bad = out_of_bounds(self.get)                  # plausibility, after types and signs
        if bad is not None:
            raise ConfigError(*bad)

    def get(self, dotted: str):
        """A value by dotted key, e.g. cfg.get('loop.rate_hz')."""
        try:
            return _get(self.data, dotted)
        except (KeyError, TypeError):
            raise KeyError(dotted) from None

    def section(self, name: str) -> dict:
        return self.data[name]

    def to_yaml(self) -> str:
        """The effective (merged) configuration as YAML, for the flight log's metadata; secrets
        (SECRET_KEYS: the signing key) are replaced by REDACTED."""
        data = copy.deepcopy(self.data)
        for dotted in SECRET_KEYS:
            *parents, last = dotted.split(".")
            node = _get(data, ".".join(parents)) if parents else data
            if node.get(last) is not None:
                node[last] = REDACTED
        return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)

    def signing_key(self) -> bytes | None:
        """link.signing_key resolved to its 32 bytes (reads @FILE), or None: signing off."""
        text = self.link.signing_key
        if text is None:
            return None
        try:
            return parse_key(text)
        except SigningKeyError as exc:
            raise ConfigError("link.signing_key", str(exc)) from None

    def signing_state_path(self) -> Path:
        """The companion's signing state file: link.signing_state, or signing-state.json in
        log.dir (mavwire/signing_state.py)."""
        p = self.link.signing_state
        return Path(p) if p else Path(self.log.dir) / "signing-state.json"

    @property
    def controller(self) -> str:
        return self.data["controller"]["name"]

    @property
    def output_mode(self) -> str:
        return self.output.mode

    @property
    def rate_loop(self):
        """(tau_s, rate_max_rad_s) per-axis triples in rates mode, else None (make_attitude_controller)."""
        o = self.output
        return (o.rate_loop_tau_s, o.rate_max_rad_s) if o.mode == "rates" else None

    def autonomous(self, sitl: bool) -> bool:
        """Does the companion arm and select OFFBOARD itself? (flight.autonomous; sitl: under
        `companion sitl`). If not, the pilot does, and the companion hands over (loop.PilotWatch)."""
        a = self.flight.autonomous
        return a == "always" or (a == "sitl" and sitl)


def _set_dotted(tree: dict, dotted: str, value) -> None:
    parts = dotted.split(".")
    node = tree
    for p in parts[:-1]:
        nxt = node.get(p)
        if not isinstance(nxt, dict):
            nxt = node[p] = {}
        node = nxt
    node[parts[-1]] = value


def _merge(base: dict, top: Mapping) -> dict:
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def parse_config(user: Mapping | None, overrides: Mapping[str, Any] | None = None,
                 source: str | None = None, user_text: str = "") -> CompanionConfig:
    """Validate a user mapping (+ dotted overrides) over the defaults. Raises ConfigError."""
    if user is None:
        user = {}
    if not isinstance(user, Mapping):
        raise ConfigError("<root>", f"config must be a mapping of sections, got {_type_name(user)}")
    for k in user:
        if not isinstance(k, str):
            raise ConfigError(str(k), "keys must be strings")
    tree = dict(user)
    over_tree: dict = {}
    for dotted, value in (overrides or {}).items():
        _set_dotted(over_tree, dotted, value)
    merged_user = _merge(tree, over_tree)
    data = _coerce(merged_user, defaults(), "")
    # px4 means the autopilot's own attitude loop: attitude output only.
    user_output = _merge(dict(user.get("output") or {}) if isinstance(user.get("output"), Mapping)
                         else {}, over_tree.get("output", {}))
    if data["controller"]["name"] == "px4":
        if user_output.get("mode") in ("torque", "rates"):
            raise ConfigError("output.mode", f"controller px4 has no {user_output['mode']} output "
                                             f"(the autopilot flies its own attitude loop); use attitude")
        data["output"]["mode"] = "attitude"
    elif data["output"]["mode"] == "attitude":
        # SET_ATTITUDE_TARGET carries only the position loop's attitude: the autopilot's own
        # attitude PID flies it and our law's torque is never sent, so the run would be px4
        # labelled as ours. Refused rather than relabelled (docs/companion.md).
        raise ConfigError("output.mode", f"attitude output is flown by the autopilot's own attitude "
                                         f"loop, not by {data['controller']['name']}; use torque "
                                         f"(PX4 <= 1.13) or rates output, or controller px4 for "
                                         f"the autopilot's loop")
    _apply_rules(data)
    return CompanionConfig(data=data, source=source, user_text=user_text,
                           overrides=dict(overrides or {}))      # builds the typed sections


def load_config(path: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None) -> CompanionConfig:
    """Load default.yaml, overlay the YAML file at `path` (optional) and dotted `overrides`."""
    user, text, source = {}, "", None
    if path is not None:
        p = Path(path)
        source = str(p)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError("", f"cannot read config file {p}: {exc.strerror or exc}") from None
        try:
            user = parse_yaml(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            err = ConfigError("", f"{p} is not valid YAML: {str(exc).splitlines()[0]}")
            if mark is not None:
                err = ConfigError("", f"not valid YAML: {getattr(exc, 'problem', None) or exc}")
                err.where = f"{p}:{mark.line + 1}:{mark.column + 1}"
            err.details = _HEX_RUN.sub(REDACTED, str(exc))   # the parser quotes lines: no key
            raise err from None
    try:
        return parse_config(user, overrides, source=source, user_text=text)
    except ConfigError as exc:
        loc = yaml_location(text, exc.key) if text and exc.key else None
        if loc is not None:
            exc.where = f"{p}:{loc[0]}:{loc[1]}"
        raise


# ----------------------------------------------------------------------------- control-core dataclasses
def _tuplify(v):
    if isinstance(v, list):
        return tuple(_tuplify(x) for x in v)
    return v


def _make(cls, section: Mapping, key: str, what: str = "the control core's parameters"):
    kwargs = {k: (_tuplify(v) if not isinstance(v, Mapping) else v) for k, v in section.items()}
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise _as_config_error(exc, key) from None
    except TypeError as exc:  # a key default.yaml has that the dataclass does not (or vice versa)
        raise ConfigError(key, f"does not match {what}: {exc}") from None


# the shell's sections and their typed settings (companion/settings.py)
SHELL_SECTIONS = {"link": S.LinkSettings, "loop": S.LoopSettings, "output": S.OutputSettings,
                  "flight": S.FlightSettings, "log": S.LogSettings, "health": S.HealthSettings,
                  "evaluate": S.EvaluateSettings}


@functools.cache
def _field_types(cls) -> dict:
    return typing.get_type_hints(cls)


def build_settings(cls, section: Mapping, key: str):
    """The frozen dataclass `cls` from a validated config section: a field typed as a dataclass
    is built from its sub-mapping (recursively), lists become tuples."""
    hints = _field_types(cls)
    sub = {k: build_settings(hints[k], v, f"{key}.{k}")
           for k, v in section.items() if isinstance(v, Mapping) and dataclasses.is_dataclass(hints.get(k))}
    return _make(cls, {**section, **sub}, key, f"the shell's settings ({cls.__name__})")


def build_control_params(cfg: CompanionConfig) -> P.ControlParams:
    """C's ControlParams (companion/control/params.py) of `cfg`: built once, at load."""
    return cfg.control


def _build_control_params(d: Mapping) -> P.ControlParams:
    """C's ControlParams from the core sections of the validated tree `d`."""
    make = _make

    att = d["attitude"]
    attitude = make(P.AttitudeParams, {
        **att,
        "ladrc": make(P.LadrcParams, att["ladrc"], "attitude.ladrc"),
        "backstepping": make(P.BacksteppingParams, att["backstepping"], "attitude.backstepping"),
    }, "attitude")
    veh = d["vehicle"]
    vehicle = make(P.VehicleParams, {**veh, "mixer": make(P.MixerParams, veh["mixer"], "vehicle.mixer")},
                   "vehicle")
    return P.ControlParams(
        vehicle=vehicle,
        attitude=attitude,
        network=make(P.NetworkParams, d["network"], "network"),
        position=make(P.PositionParams, d["position"], "position"),
        mission=make(P.MissionParams, d["mission"], "mission"),
    )


def _as_config_error(exc: ValueError, fallback_key: str) -> ConfigError:
    """C's ValueError "config key 'a.b': problem" → ConfigError('a.b', 'problem')."""
    msg = str(exc)
    prefix = "config key '"
    if msg.startswith(prefix) and "': " in msg:
        key, _, problem = msg[len(prefix):].partition("': ")
        return ConfigError(key, problem)
    return ConfigError(fallback_key, msg)


# ----------------------------------------------------------------------------- the loop's parameters
@dataclass(frozen=True)
class LoopParams:
    """What the control loop's shell (companion/loop.py) and its offboard sequence read of the
    configuration; `tick` is what the pure tick reads (companion/flight_tick.py)."""
    tick: TickParams
    lockstep: bool                 # loop.mode == lockstep: the plant waits for our setpoints
    deadline_fraction: float       # loop.deadline_fraction: compute time over this share of the period is a miss
    sample_timeout_s: float        # link.sample_timeout_s: realtime, no sample this long (wall s): "link stalled"
    link_loss_s: float             # link.link_loss_s: nothing from the autopilot this long (wall s): link lost
    offboard_prestream_s: float    # link.offboard_prestream_s: setpoints streamed before OFFBOARD (vehicle s)
    command_timeout_s: float       # link.command_timeout_s: COMMAND_ACK wait before a resend (vehicle s)
    command_retries: int           # link.command_retries: resends after the first try
    disarm_timeout_s: float        # flight.disarm_timeout_s: wait for "landed" after the mission (vehicle s)


def build_loop_params(cfg: CompanionConfig) -> LoopParams:
    """LoopParams from the typed sections `cfg` built once at load (no second read of the tree)."""
    link, loop, flight = cfg.link, cfg.loop, cfg.flight
    tick = TickParams(rate_hz=float(loop.rate_hz), max_sample_age_s=float(link.max_sample_age_s),
                      duration_s=float(flight.duration_s), output_mode=cfg.output.mode,
                      observer_input=cfg.control.attitude.observer_input, excitation=cfg.excitation,
                      on_start_in_air=flight.on_start_in_air)
    return LoopParams(
        tick=tick, lockstep=loop.mode == "lockstep",
        deadline_fraction=float(loop.deadline_fraction),
        sample_timeout_s=float(link.sample_timeout_s), link_loss_s=float(link.link_loss_s),
        offboard_prestream_s=float(link.offboard_prestream_s),
        command_timeout_s=float(link.command_timeout_s), command_retries=int(link.command_retries),
        disarm_timeout_s=float(flight.disarm_timeout_s))
