"""The autopilot's parameters (PX4 names, SI units unless the PX4 name says deg): the ONE place for
their defaults, plus an optional YAML override file validated at load (errors name the key).

YAML: a flat mapping of any subset of ``PARAM_NAMES``, e.g. ``{COM_OF_LOSS_T: 0.5, MC_ROLL_P: 5}``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from ..config_errors import ConfigError, as_number, check_keys, load_yaml, require_mapping, yaml_error_location
from .attitude_control import AttitudeGains


@dataclass(frozen=True)
class AutopilotParams:
    COM_OF_LOSS_T: float = 1.0       # offboard loss timeout, s
    COM_DISARM_LAND: float = 2.0     # auto-disarm this long after landing, s
    MPC_LAND_SPEED: float = 0.7      # failsafe / AUTO.LAND descent speed, m/s
    MPC_TILTMAX_AIR: float = 20.0    # loiter tilt limit, deg
    # output stage (docs/plant.md "Control allocation"); PX4 names and defaults
    SYS_CTRL_ALLOC: int = 1          # 1: PX4 >= 1.14 control allocation; 0: the <= 1.13 mixer (QuadXMixer)
    CA_METHOD: int = 2               # 0 pseudo-inverse + clipping, 1 sequential desaturation, 2 auto (= 1)
    MC_AIRMODE: int = 0              # 0 disabled, 1 roll/pitch, 2 roll/pitch/yaw
    CA_FAILURE_MODE: int = 0         # 0 ignore, 1 remove the first motor the failure detector flags
    FD_ACT_EN: int = 1               # motor failure detection from ESC telemetry
    FD_ACT_MOT_THR: float = 0.2      # undercurrent checked only above this motor command (0..1)
    FD_ACT_MOT_C2T: float = 2.0      # undercurrent: current below this * command, A
    FD_ACT_MOT_TOUT: float = 100.0   # for longer than this, ms
    SIM_TORQUE_NORM: int = 0         # not PX4: wire torque units, 0 docs/architecture.md's, 1 PX4's own
    gains: AttitudeGains = field(default_factory=AttitudeGains)

    def param_table(self) -> list[tuple[str, float]]:
        """(name, value) pairs reported by PARAM_VALUE (all REAL32), in PARAM_NAMES order."""
        return [(n, _get(self, n)) for n in PARAM_NAMES]


# name -> (attribute, axis index or None, (lo, hi), scale from the PX4 unit to the stored one)
_SPEC = {
    "COM_OF_LOSS_T": ("COM_OF_LOSS_T", None, (0.1, 60.0), 1.0),
    "COM_DISARM_LAND": ("COM_DISARM_LAND", None, (0.0, 60.0), 1.0),
    "MPC_LAND_SPEED": ("MPC_LAND_SPEED", None, (0.1, 5.0), 1.0),
    "MPC_TILTMAX_AIR": ("MPC_TILTMAX_AIR", None, (1.0, 60.0), 1.0),
    "SYS_CTRL_ALLOC": ("SYS_CTRL_ALLOC", None, (0, 1), 1.0),
    "CA_METHOD": ("CA_METHOD", None, (0, 2), 1.0),
    "MC_AIRMODE": ("MC_AIRMODE", None, (0, 2), 1.0),
    "CA_FAILURE_MODE": ("CA_FAILURE_MODE", None, (0, 1), 1.0),
    "FD_ACT_EN": ("FD_ACT_EN", None, (0, 1), 1.0),
    "FD_ACT_MOT_THR": ("FD_ACT_MOT_THR", None, (0.0, 1.0), 1.0),
    "FD_ACT_MOT_C2T": ("FD_ACT_MOT_C2T", None, (0.0, 50.0), 1.0),
    "FD_ACT_MOT_TOUT": ("FD_ACT_MOT_TOUT", None, (10, 10000), 1.0),
    "SIM_TORQUE_NORM": ("SIM_TORQUE_NORM", None, (0, 1), 1.0),
    "MC_ROLL_P": ("att_p", 0, (0.0, 20.0), 1.0),
    "MC_PITCH_P": ("att_p", 1, (0.0, 20.0), 1.0),
    "MC_YAW_P": ("att_p", 2, (0.0, 20.0), 1.0),
    "MC_YAW_WEIGHT": ("yaw_weight", None, (0.0, 1.0), 1.0),
    "MC_ROLLRATE_P": ("rate_p", 0, (0.0, 10.0), 1.0),
    "MC_ROLLRATE_I": ("rate_i", 0, (0.0, 10.0), 1.0),
    "MC_ROLLRATE_D": ("rate_d", 0, (0.0, 1.0), 1.0),
    "MC_PITCHRATE_P": ("rate_p", 1, (0.0, 10.0), 1.0),
    "MC_PITCHRATE_I": ("rate_i", 1, (0.0, 10.0), 1.0),
    "MC_PITCHRATE_D": ("rate_d", 1, (0.0, 1.0), 1.0),
    "MC_YAWRATE_P": ("rate_p", 2, (0.0, 10.0), 1.0),
    "MC_YAWRATE_I": ("rate_i", 2, (0.0, 10.0), 1.0),
    "MC_ROLLRATE_MAX": ("rate_max", 0, (1.0, 1800.0), math.pi / 180.0),    # deg/s on the wire
    "MC_PITCHRATE_MAX": ("rate_max", 1, (1.0, 1800.0), math.pi / 180.0),
    "MC_YAWRATE_MAX": ("rate_max", 2, (1.0, 1800.0), math.pi / 180.0),
}
PARAM_NAMES = tuple(_SPEC)
INTEGER_PARAMS = frozenset(("SYS_CTRL_ALLOC", "CA_METHOD", "MC_AIRMODE", "CA_FAILURE_MODE", "FD_ACT_EN",
                            "FD_ACT_MOT_TOUT", "SIM_TORQUE_NORM"))   # INT32 in PX4: whole numbers only


def _get(p: AutopilotParams, name: str) -> float:
    attr, axis, _, scale = _SPEC[name]
    obj = p if hasattr(p, attr) else p.gains
    v = getattr(obj, attr)
    return float(v if axis is None else v[axis]) / scale


def params_from_mapping(data: Any, path: str = "autopilot") -> AutopilotParams:
    """Defaults with the mapping's values applied (each checked for type and range)."""
    data = require_mapping(data if data is not None else {}, path)
    check_keys(data, PARAM_NAMES, path)
    top, gains = {}, {}
    for name, value in data.items():
        attr, axis, (lo, hi), scale = _SPEC[name]
        v = as_number(value, f"{path}.{name}", lo, hi) * scale
        if name in INTEGER_PARAMS:
            if not v.is_integer():
                raise ConfigError(f"{path}.{name}", f"must be a whole number, got {value!r}")
            v = int(v)
        if hasattr(AutopilotParams, attr):
            top[attr] = v
        elif axis is None:
            gains[attr] = v
        else:
            cur = list(gains.get(attr, getattr(AttitudeGains(), attr)))
            cur[axis] = v
            gains[attr] = tuple(cur)
    return replace(AutopilotParams(), gains=replace(AttitudeGains(), **gains), **top)


def load_autopilot_params(path: str | Path | None, base: Any = None) -> AutopilotParams:
    """None -> defaults; else a YAML file of overrides (ConfigError names the bad key). base: overrides
    applied first (a scenario's ``autopilot:`` section); the file's values win over them."""
    base = dict(base or {})
    if path is None:
        return params_from_mapping(base)
    p = Path(path)
    try:
        text = p.read_text()
        data = load_yaml(text)
    except OSError as e:
        raise ConfigError(str(p), f"cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise ConfigError(str(p), f"not a text file: {e.reason}") from None
    except yaml.YAMLError as e:   # one line (FILE:LINE:COL when known); --verbose shows it all
        loc = yaml_error_location(e)
        err = ConfigError(str(p), f"not valid YAML: {str(e).splitlines()[0]}")
        if loc is not None:
            err = ConfigError("", f"not valid YAML: {loc[2]}")
            err.where = f"{p}:{loc[0]}:{loc[1]}"
        err.details = str(e)
        raise err from None
    data = require_mapping(data if data is not None else {}, str(p))
    params_from_mapping(data, str(p))           # the file's own errors name the file
    return params_from_mapping({**base, **data}, str(p))
