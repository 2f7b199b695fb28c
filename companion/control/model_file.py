"""Network model file: JSON holding one RBF network per axis plus its provenance.

Shape (format_version 1):
{
  "format_version": 1,
  "kernel": "gaussian" | "cosine", "kappa": float,
  "inputs": ["angle_rad", "rate_rad_s", "z3_rad_s2", "torque_nm"],
  "axes": {"roll"|"pitch"|"yaw": {"centres": [[4 floats] x m], "width": float,
            "input_scale": [4 floats > 0], "weights": [m floats], "bias": float}},   (at least one axis)
  "update": {"q", "step", "step_frac", "nu", "negative_weights", "weight_floor"}  (settings used in training),
  "provenance": {"source_logs": [str], "dates": [str], "sample_count": int, ...}
}
Centres are in normalised input units (input / input_scale). A bad file raises ModelFileError naming
the file and the offending key. The controller takes structure and weights from the file and the
update settings from its own config (the controller name decides q).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from .frbfnn import RbfNetwork

FORMAT_VERSION = 1
INPUTS = ("angle_rad", "rate_rad_s", "z3_rad_s2", "torque_nm")
AXIS_NAMES = ("roll", "pitch", "yaw")
# The shipped models (companion collect + companion train, README "Training"): network.model_file
# 'default' means the one trained with the controller's own rule.
_MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
SHIPPED_MODELS = {"frbfnn": _MODELS_DIR / "frbfnn_default.json", "rbfnn": _MODELS_DIR / "rbfnn_default.json"}
DEFAULT_MODEL = "default"


def resolve_model_file(value, controller: str, output_mode: str = "torque"):
    """network.model_file as a path: None (untrained) stays None; 'default' is the shipped model
    of the controller's rule (frbfnn-adrc: FRBFNN, nneso-adrc: classical RBFNN) in torque mode,
    and untrained (None) in rates mode, whose network input u is a body rate, not the torque the
    shipped models were trained on; anything else is the path itself."""
    if value is None or controller not in ("frbfnn-adrc", "nneso-adrc"):
        return None
    if value == DEFAULT_MODEL and output_mode == "rates":
        return None
    if value == DEFAULT_MODEL:
        return str(SHIPPED_MODELS["frbfnn" if controller == "frbfnn-adrc" else "rbfnn"])
    return value


class ModelFileError(ValueError):
    pass


@dataclass(frozen=True)
class AxisModel:
    centres: tuple
    width: float
    input_scale: tuple
    weights: tuple
    bias: float


@dataclass(frozen=True)
class NetworkModel:
    kernel: str
    kappa: float
    axes: Mapping[str, AxisModel]
    update: Mapping[str, object]
    provenance: Mapping[str, object]

    def network(self, axis: str, **update) -> RbfNetwork:
        """An RbfNetwork for `axis` with the stored weights; update settings from `update` (or the file's)."""
        if axis not in self.axes:
            raise ModelFileError(f"model has no network for axis '{axis}' (has {sorted(self.axes)})")
        a = self.axes[axis]
        upd = dict(self.update)
        upd.update(update)
        return RbfNetwork(a.centres, a.input_scale, a.width, kernel=self.kernel, kappa=self.kappa,
                          weights=a.weights, bias=a.bias, **upd)


def save_model(path: str, networks: Mapping[str, RbfNetwork], provenance: Mapping[str, object]) -> None:
    """Write networks (axis name -> RbfNetwork, same kernel) and provenance to a JSON model file."""
    data = model_bytes(networks, provenance)
    with open(path, "wb") as f:
        f.write(data)


def model_bytes(networks: Mapping[str, RbfNetwork], provenance: Mapping[str, object]) -> bytes:
    """The model file's content (UTF-8 JSON) for networks and provenance, e.g. to attach to a log."""
    if not networks:
        raise ModelFileError("no networks to save")
    nets = list(networks.values())
    first = nets[0]
    if any(n.kernel != first.kernel or n.kappa != first.kappa for n in nets):
        raise ModelFileError("all networks in one file must share kernel and kappa")
    for k in ("source_logs", "dates", "sample_count"):
        if k not in provenance:
            raise ModelFileError(f"provenance needs '{k}'")
    doc = {
        "format_version": FORMAT_VERSION,
        "kernel": first.kernel,
        "kappa": first.kappa,
        "inputs": list(INPUTS),
        "axes": {name: {"centres": [list(c) for c in n.centres], "width": n.width,
                        "input_scale": n.input_scale, "weights": list(n.weights), "bias": n.bias}
                 for name, n in networks.items()},
        "update": {"q": first.q, "step": first.step, "step_frac": first.step_frac, "nu": first.nu,
                   "negative_weights": first.negative_weights, "weight_floor": first.weight_floor},
        "provenance": dict(provenance),
    }
    try:
        return json.dumps(doc, indent=1, allow_nan=False).encode("utf-8")
    except ValueError as e:   # a diverged network (NaN/inf weight) must not produce a bad file
        raise ModelFileError(f"network is not finite: {e}") from None


def _num(path, key, v, positive=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        raise ModelFileError(f"{path}: '{key}' must be a finite number{' > 0' if positive else ''}, got {v!r}")
    return float(v)


def _nums(path, key, v, n=None, positive=False):
    if not isinstance(v, list) or (n is not None and len(v) != n):
        raise ModelFileError(f"{path}: '{key}' must be a list of {n if n is not None else ''} numbers, got {v!r}")
    return tuple(_num(path, f"{key}[{i}]", x, positive) for i, x in enumerate(v))


def load_model(path: str) -> NetworkModel:
    """Read and validate a model file; raises ModelFileError with the key on any problem."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except OSError as e:
        raise ModelFileError(f"{path}: cannot read model file: {e}") from None
    except json.JSONDecodeError as e:
        raise ModelFileError(f"{path}: not valid JSON: {e}") from None
    if not isinstance(doc, dict):
        raise ModelFileError(f"{path}: top level must be a JSON object")
    if doc.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(f"{path}: 'format_version' must be {FORMAT_VERSION}, got {doc.get('format_version')!r}")
    for k in ("kernel", "kappa", "axes", "update", "provenance"):
        if k not in doc:
            raise ModelFileError(f"{path}: missing key '{k}'")
    if doc["kernel"] not in ("gaussian", "cosine"):
        raise ModelFileError(f"{path}: 'kernel' must be gaussian or cosine, got {doc['kernel']!r}")
    kappa = _num(path, "kappa", doc["kappa"], positive=True)
    if doc.get("inputs", list(INPUTS)) != list(INPUTS):
        raise ModelFileError(f"{path}: 'inputs' must be {list(INPUTS)}, got {doc.get('inputs')!r}")
    axes_doc = doc["axes"]
    if not isinstance(axes_doc, dict) or not axes_doc:
        raise ModelFileError(f"{path}: 'axes' must be a non-empty object keyed by {list(AXIS_NAMES)}")
    axes = {}
    for name, a in axes_doc.items():
        if name not in AXIS_NAMES:
            raise ModelFileError(f"{path}: unknown axis 'axes.{name}'")
        p = f"axes.{name}"
        if not isinstance(a, dict):
            raise ModelFileError(f"{path}: '{p}' must be an object")
        for k in ("centres", "width", "input_scale", "weights", "bias"):
            if k not in a:
                raise ModelFileError(f"{path}: missing key '{p}.{k}'")
        if not isinstance(a["centres"], list) or not a["centres"]:
            raise ModelFileError(f"{path}: '{p}.centres' must be a non-empty list")
        centres = tuple(_nums(path, f"{p}.centres[{i}]", c, len(INPUTS)) for i, c in enumerate(a["centres"]))
        weights = _nums(path, f"{p}.weights", a["weights"], len(centres))
        axes[name] = AxisModel(centres, _num(path, f"{p}.width", a["width"], positive=True),
                               _nums(path, f"{p}.input_scale", a["input_scale"], len(INPUTS), positive=True),
                               weights, _num(path, f"{p}.bias", a["bias"]))
    upd = doc["update"]
    if not isinstance(upd, dict):
        raise ModelFileError(f"{path}: 'update' must be an object")
    update = {}
    for k in ("q", "step", "step_frac", "nu", "weight_floor"):
        if k not in upd:
            raise ModelFileError(f"{path}: missing key 'update.{k}'")
        update[k] = _num(path, f"update.{k}", upd[k])
    if upd.get("negative_weights") not in ("real-part", "abs", "sign"):
        raise ModelFileError(f"{path}: 'update.negative_weights' must be real-part, abs or sign")
    update["negative_weights"] = upd["negative_weights"]
    prov = doc["provenance"]
    if not isinstance(prov, dict):
        raise ModelFileError(f"{path}: 'provenance' must be an object")
    for k in ("source_logs", "dates", "sample_count"):
        if k not in prov:
            raise ModelFileError(f"{path}: missing key 'provenance.{k}'")
    return NetworkModel(doc["kernel"], kappa, axes, update, prov)
