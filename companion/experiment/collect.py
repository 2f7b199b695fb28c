"""`companion collect`: fly the data-collection set (plan.py) in lockstep SITL, write a manifest.

    result = collect(out_dir, seed=1, base_cfg=load_config(None))
    out_dir/scenarios/<name>.yaml    the plant's scenario of each flight (payload, faults, noise)
    out_dir/logs/*.mcap              one flight log each
    out_dir/manifest.json            the set: seed, settings, per flight its spec, log, result

Each flight goes through companion.flight.fly_sitl (its own plant process, free UDP port) with
the plan's excitation and the collection mission in the config and `--seed` for the plant. A
failed flight is recorded in the manifest, not fatal: its log (if any) still holds data.
"""
from __future__ import annotations

import io
import json
import sys
import time
from pathlib import Path

import yaml

from companion.config import load_config, parse_config, parse_yaml
from companion.control import Mission
from companion.flight import EXIT_FLIGHT_FAILED, FlightResult, fly_sitl

from .plan import COLLECT_MISSION, COLLECT_RATE_HZ, FlightSpec, collection_plan

MANIFEST = "manifest.json"
MANIFEST_VERSION = 1
CONTROLLER = "adrc"    # the data must not depend on a network's state: the plain ESO observer flies
_KEEP_METRICS = ("in_control", "duration_s", "rms_roll_err_deg", "rms_pitch_err_deg",
                 "max_tilt_deg", "failed")


def _collect_config(base_cfg, spec: FlightSpec, log_dir: Path, rate_hz: float, controller: str):
    user = parse_yaml(base_cfg.user_text) if base_cfg.user_text else {}
    over = dict(base_cfg.overrides)
    over.update({"loop.mode": "lockstep", "loop.rate_hz": rate_hz, "controller.name": controller,
                 "log.dir": str(log_dir), "flight.mission": "paper", "flight.duration_s": 0.0})
    for k, v in COLLECT_MISSION.items():
        over[f"mission.{k}"] = v
    for k, v in spec.excitation.items():
        over[f"excitation.{k}"] = v
    return parse_config(user, over, source=base_cfg.source, user_text=base_cfg.user_text)


def path_window(cfg) -> tuple:
    """Mission times (s) a planned fault may fall in: the path phase, 2 s after its start to
    5 s before the landing (the whole path phase if that is shorter than 7 s)."""
    ph = Mission(cfg.control).phase_times()
    lo, hi = ph["path"] + 2.0, ph["land"] - 5.0
    return (lo, hi) if hi > lo else (ph["path"], ph["land"])     # a short mission: all its path


def collect(out_dir, seed: int = 1, base_cfg=None, rate_hz: float = COLLECT_RATE_HZ,
            controller: str = CONTROLLER, limit: int | None = None, progress=True,
            err=None) -> dict:
    """Fly the set into out_dir; returns the manifest (also written as out_dir/manifest.json).
    limit: fly only the first N flights of the plan (a quick look, tests)."""
    err = err if err is not None else sys.stderr
    base_cfg = base_cfg or load_config(None)
    out = Path(out_dir)
    (out / "scenarios").mkdir(parents=True, exist_ok=True)
    log_dir = out / "logs"
    probe = _collect_config(base_cfg, FlightSpec("probe", "normal", 0.0), log_dir, rate_hz, controller)
    window = path_window(probe)
    specs = collection_plan(seed, window)[:limit]
    mission_s = Mission(probe.control).duration_s
    manifest = {"format_version": MANIFEST_VERSION, "set": "default", "seed": seed,
                "rate_hz": rate_hz, "controller": controller, "mission": dict(COLLECT_MISSION),
                "fault_window_s": list(window), "mission_duration_s": round(mission_s, 3),
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "flights": []}
    from tqdm import tqdm
    bar = tqdm(specs, desc="collect", unit="flight", file=err, disable=not progress)
    for spec in bar:
        bar.set_postfix_str(spec.name)
        scen_path = out / "scenarios" / f"{spec.name}.yaml"
        scen_path.write_text(yaml.safe_dump(spec.scenario(mission_s + 15.0), sort_keys=False))
        cfg = _collect_config(base_cfg, spec, log_dir, rate_hz, controller)
        t0 = time.monotonic()
        try:
            res = fly_sitl(cfg, str(scen_path), plant_args=("--seed", str(spec.plant_seed)),
                           out=io.StringIO(), err=io.StringIO())
        except Exception as exc:   # one flight that cannot even start is recorded; the set goes on
            res = FlightResult(EXIT_FLIGHT_FAILED, f"not flown: {type(exc).__name__}: {exc}")
        entry = spec.to_dict()
        entry.update({"scenario_file": str(scen_path.relative_to(out)),
                      "log": str(Path(res.log_path).relative_to(out)) if res.log_path else None,
                      "exit_code": res.exit_code, "end_reason": res.end_reason,
                      "wall_s": round(time.monotonic() - t0, 2), "steps": res.steps,
                      "metrics": {k: res.metrics.get(k) for k in _KEEP_METRICS if k in res.metrics}})
        manifest["flights"].append(entry)
        if res.exit_code != 0:
            bar.write(f"collect: {spec.name}: {res.end_reason}, exit {res.exit_code}"
                      + (f" ({'; '.join(res.metrics.get('failed', []))})" if res.metrics.get("failed") else ""),
                      file=err)
        _write_manifest(out, manifest)
    bar.close()
    manifest["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    _write_manifest(out, manifest)
    return manifest


def _write_manifest(out: Path, manifest: dict) -> None:
    tmp = out / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=1, default=_json_default))
    tmp.replace(out / MANIFEST)


def _json_default(v):
    if isinstance(v, float) and v != v:
        return None
    if hasattr(v, "item"):
        return v.item()
    return str(v)


def manifest_logs(path) -> list[Path]:
    """The log files a manifest lists (flights that left one), absolute."""
    p = Path(path)
    doc = json.loads(p.read_text())
    return [p.parent / f["log"] for f in doc.get("flights", []) if f.get("log")]
