"""Seeded campaigns: scenarios x controllers x seeds, flown in parallel, resumable.

    plan = campaign_plan(cfg, config_file=None, overrides={...})     # FlightSpec per flight
    result = run_campaign(plan, out_dir, workers=2)                  # or ray_address="HOST:PORT"

Each flight is `companion.flight.fly_sitl` (its own plant process on a free port, lockstep) in a
worker: a process of a local pool (concurrent.futures, spawn) or a Ray task. The worker reads
the log back (companion.analysis.metrics.scan_flight, with a downsampled trace for the figures)
and returns a record; the driver writes it to OUT/flights/<hash>.json. The hash covers everything
that decides the flight: the companion config (less `log` and `evaluate`, and less `network` for
adrc and px4), the scenario (and the bytes of a scenario file), the seed, the plant options and
the bytes of the model file (network controllers only): trained and untrained campaigns in one
--out share their adrc and px4 flights. A rerun
skips every flight whose record and log exist for its hash, and reads the metrics of a log left
without a record (a campaign killed after the flight) or whose record holds the metrics of an
older METRICS_VERSION. A flight that could not be flown (no
heartbeat, plant died, an exception) is recorded with `error`, reported, and flown again on the
next run; a flight that lost control is a result, not an error.
"""
from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import socket
import sys
import time
import traceback
from pathlib import Path

from companion.analysis.metrics import scan_flight
from companion.config import load_config
from companion.control.model_file import resolve_model_file
from companion.flight import fly_sitl

NO_NETWORK = ("adrc", "px4")           # controllers that fly without the network
METRICS_VERSION = 2     # bump when companion.analysis.metrics changes: records are re-read from their logs
RECORD_VERSION = 1       # bump when a record's contents change meaning: old records are reflown


@dataclasses.dataclass(frozen=True)
class FlightSpec:
    """One flight of a campaign. `overrides`: dotted config keys (flight.mission, ...)."""
    scenario: str
    controller: str
    seed: int
    overrides: tuple = ()            # ((dotted key, value), ...) in a stable order
    config_file: str | None = None
    plant_args: tuple = ()
    trace_hz: float = 50.0
    group: str = "campaign"          # "campaign" or "envelope" (which table it belongs to)
    case: tuple = ()                 # envelope: (motors, alpha, payload_kg)

    def config(self, log_dir=None):
        ov = dict(self.overrides)
        ov.update({"controller.name": self.controller, "loop.mode": "lockstep",
                   # flights share the cores (two at a time on two): blocking waits and the reader
                   # thread's hand-over; spinning and own reads made them 1.4-1.9x slower (docs/mavlink.md)
                   "loop.lockstep_spin_s": 0.0})
        if self.controller == "px4":
            ov["output.mode"] = "attitude"
        if log_dir is not None:
            ov["log.dir"] = str(log_dir)
        return load_config(self.config_file, ov)


def _file_digest(path) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "missing"


def flight_hash(spec: FlightSpec) -> str:
    """12 hex digits of SHA-256 over everything that decides the flight."""
    import yaml
    cfg = spec.config()
    data = {k: v for k, v in cfg.data.items() if k not in ("log", "evaluate")}
    # how lockstep waits (spin or block) changes the speed of a flight, never its numbers
    data["loop"] = {k: v for k, v in data["loop"].items() if k != "lockstep_spin_s"}
    model = resolve_model_file(cfg.control.network.model_file, spec.controller, cfg.output_mode)   # 'default': the shipped file
    if spec.controller in NO_NETWORK:      # their flights do not depend on the network settings
        data.pop("network", None)
        model = None
    scen = Path(spec.scenario)
    ident = {"version": RECORD_VERSION, "config": yaml.safe_dump(data, sort_keys=True),
             "scenario": spec.scenario,
             "scenario_file": _file_digest(scen) if scen.suffix in (".yaml", ".yml") else None,
             "seed": spec.seed, "plant_args": list(spec.plant_args),
             "model_file": _file_digest(model) if model else None, "trace_hz": spec.trace_hz}
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]


def plant_args_for(cfg, seed: int) -> tuple:
    """The `sitl-plant run` options a seed sets: sensor noise and the start spread."""
    ev = cfg.evaluate
    noise = ",".join(f"{k}={v:g}" for k, v in dataclasses.asdict(ev.sensor_noise).items())
    return ("--seed", str(seed), "--sensor-noise", noise,
            "--start-spread-m", f"{ev.start_spread_m:g}",
            "--start-spread-yaw-deg", f"{ev.start_spread_yaw_deg:g}")


def campaign_plan(cfg, *, config_file=None, overrides=None, scenarios=None, controllers=None,
                  seeds=None) -> list:
    """FlightSpecs for scenarios x controllers x seeds 0..N-1 (config `evaluate` by default)."""
    ev = cfg.evaluate
    ov = tuple(sorted((overrides or {}).items()))
    out = []
    for sc in scenarios or ev.scenarios:
        for ctl in controllers or ev.controllers:
            for seed in range(seeds or ev.seeds):
                out.append(FlightSpec(sc, ctl, seed, ov, config_file, plant_args_for(cfg, seed),
                                      ev.trace_hz))
    return out


# ----------------------------------------------------------------------------- one flight (worker)
def _scalar(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _clean(m: dict) -> dict:
    """Metrics as JSON: NaN -> null, events and the path left out."""
    out = {}
    for k, v in m.items():
        if k in ("events", "path"):
            continue
        if isinstance(v, float):
            v = _scalar(v)
        elif isinstance(v, list) and k == "fault_windows":
            v = [{kk: _scalar(vv) for kk, vv in w.items()} for w in v]
        out[k] = v
    return out


def evaluate_log(log_path, trace_hz: float) -> tuple:
    """(metrics without the trace, trace) of one flight log, JSON-ready."""
    m = scan_flight(log_path, trace_hz=trace_hz)[0]
    trace = m.pop("trace", None)
    return _clean(m), trace


def fly_flight(job: dict) -> dict:
    """Fly one FlightSpec (job: {"spec": asdict, "hash", "log_dir", "log": existing log or None})
    and return its record. Never raises: a flight that cannot be flown is a record with `error`."""
    spec = FlightSpec(**{k: tuple(tuple(x) if isinstance(x, list) else x for x in v)
                         if isinstance(v, list) else v for k, v in job["spec"].items()})
    rec = {"version": RECORD_VERSION, "metrics_version": METRICS_VERSION, "hash": job["hash"],
           "spec": job["spec"],
           "scenario": spec.scenario, "controller": spec.controller, "seed": spec.seed,
           "group": spec.group, "case": list(spec.case), "error": None, "host": os.uname().nodename}
    out, err = io.StringIO(), io.StringIO()
    t0 = time.monotonic()
    try:
        log = job.get("log")
        res = None
        if log is None:
            cfg = spec.config(log_dir=job["log_dir"])
            res = fly_sitl(cfg, spec.scenario, plant_args=list(spec.plant_args), out=out, err=err)
            rec.update(exit_code=res.exit_code, end_reason=res.end_reason, steps=res.steps,
                       vehicle_s=res.vehicle_s, plant_died=res.plant_died, takeover=res.takeover)
            log = res.log_path
            if log is None or not Path(log).exists():
                rec["error"] = f"not flown: {res.end_reason}"
        if rec["error"] is None and res is not None and res.metrics.get("results_from") == "loop":
            # the log stopped early (disk full, log.max_mb): the loop's own record, no trace
            rec["metrics"], rec["trace"] = _clean(res.metrics), None
        elif rec["error"] is None:
            rec["metrics"], rec["trace"] = evaluate_log(log, spec.trace_hz)
        if rec["error"] is None:
            rec["log_path"] = str(log)
            rec.setdefault("end_reason", rec["metrics"].get("end_reason"))
            rec["in_control"] = bool(rec["metrics"].get("in_control"))
    except Exception as exc:        # a failed flight is reported, never fatal to the campaign
        rec["error"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc()[-4000:]
    rec["wall_s"] = time.monotonic() - t0
    rec["output"] = (out.getvalue()[-2000:] + err.getvalue()[-2000:]).strip()
    return rec


# ----------------------------------------------------------------------------- the campaign (driver)
@dataclasses.dataclass
class CampaignResult:
    records: list                    # one per spec, in plan order (flown, resumed or failed)
    flown: int = 0                   # flown by this run
    resumed: int = 0                 # records of earlier runs (same hash, log still there)
    read_back: int = 0               # logs of earlier runs left without a record: metrics read
    wall_s: float = 0.0

    @property
    def failures(self) -> list:
        return [r for r in self.records if r.get("error")]


def _record_path(out_dir: Path, h: str) -> Path:
    return out_dir / "flights" / f"{h}.json"


def _load_done(out_dir: Path, h: str):
    """The record of a finished flight with this hash whose log still exists, else None."""
    p = _record_path(out_dir, h)
    try:
        rec = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if rec.get("version") != RECORD_VERSION or rec.get("error") or rec.get("hash") != h:
        return None
    log = rec.get("log_path")
    if rec.get("host") == os.uname().nodename and (not log or not Path(log).exists()):
        return None                  # its log is gone here: fly it again
    return rec


def _write_record(out_dir: Path, rec: dict) -> dict:
    """Store the record; return it as read back (JSON types), the same whether fresh or resumed."""
    p = _record_path(out_dir, rec["hash"])
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(".json.tmp")
    text = json.dumps(rec, allow_nan=False)
    tmp.write_text(text)
    os.replace(tmp, p)               # a killed campaign never leaves half a record
    return json.loads(text)


def default_workers() -> int:
    return os.cpu_count() or 1


def _outcome(rec: dict) -> str:
    if rec.get("error"):
        return f"FAILED ({rec['error']})"
    m = rec.get("metrics", {})
    if rec.get("in_control"):
        return "in control"
    why = ", ".join(m.get("loss_of_control") or []) or "; ".join(m.get("failed") or [])
    return f"lost control ({why or rec.get('end_reason')})"


def run_campaign(plan: list, out_dir, *, workers: int | None = None, ray_address: str | None = None,
                 progress: bool = True, stream=None) -> CampaignResult:
    """Fly every FlightSpec not already done (by hash) and return all records in plan order.
    Local pool of `workers` processes (default os.cpu_count()), or Ray tasks on the cluster at
    `ray_address` ("local": a throwaway local Ray instance). A line per finished flight and a
    progress bar with ETA go to `stream` (stderr)."""
    from tqdm import tqdm
    stream = stream if stream is not None else sys.stderr
    out_dir = Path(out_dir).resolve()
    (out_dir / "flights").mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    hashes = [flight_hash(s) for s in plan]
    records: dict = {}
    jobs = []
    for spec, h in zip(plan, hashes):
        if h in records or any(j["hash"] == h for j in jobs):
            continue                 # the same flight twice in one plan: fly it once
        done = _load_done(out_dir, h)
        if done is not None and done.get("metrics_version") == METRICS_VERSION:
            records[h] = done
            continue
        log_dir = out_dir / "logs" / h
        logs = sorted(log_dir.glob("*.mcap")) if log_dir.is_dir() else []
        if done is not None and not logs:    # older metrics, log on another node: keep them
            records[h] = done
            continue
        jobs.append({"spec": dataclasses.asdict(spec), "hash": h, "log_dir": str(log_dir),
                     "log": str(logs[-1]) if logs else None})
    resumed = len(records)
    bar = tqdm(total=len(jobs), unit="flight", desc="evaluate", file=stream, disable=not progress,
               dynamic_ncols=True, smoothing=0.1)
    if resumed:
        tqdm.write(f"evaluate: {resumed} flights already in {out_dir} (same config hash): not "
                   f"flown again", file=stream)

    def finished(rec):
        rec = _write_record(out_dir, rec)
        records[rec["hash"]] = rec
        case = f" {rec['case']}" if rec.get("case") else ""
        tqdm.write(f"{rec['scenario']} {rec['controller']} seed {rec['seed']}{case}: "
                   f"{_outcome(rec)}, {rec.get('wall_s', 0):.1f} s wall", file=stream)
        bar.update(1)

    try:
        if not jobs:
            pass
        elif ray_address:
            _run_ray(jobs, ray_address, finished)
        else:
            _run_local(jobs, workers or default_workers(), finished)
    finally:
        bar.close()
    read_back = sum(1 for j in jobs if j["log"] is not None)
    return CampaignResult([records[h] for h in hashes if h in records], len(jobs) - read_back,
                          resumed, read_back, time.monotonic() - t0)


def _error_record(job: dict, text: str) -> dict:
    s = job["spec"]
    return {"version": RECORD_VERSION, "hash": job["hash"], "spec": s, "scenario": s["scenario"],
            "controller": s["controller"], "seed": s["seed"], "group": s["group"],
            "case": list(s["case"]), "error": text, "wall_s": 0.0}


def _run_local(jobs: list, workers: int, finished) -> None:
    import concurrent.futures as cf
    import multiprocessing
    # spawn: a fresh interpreter per worker, no threads or sockets inherited from the driver
    with cf.ProcessPoolExecutor(max_workers=max(1, workers),
                                mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(fly_flight, j): j for j in jobs}
        try:
            for fut in cf.as_completed(futures):
                try:
                    rec = fut.result()
                except Exception as exc:          # the worker process itself died
                    rec = _error_record(futures[fut], f"worker failed: {type(exc).__name__}: {exc}")
                finished(rec)
        except KeyboardInterrupt:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def ray_unreachable(address: str, timeout_s: float = 3.0) -> str | None:
    """Why a Ray cluster at HOST:PORT (or ray://HOST:PORT) cannot be there: nothing accepts a TCP
    connection on it within timeout_s (ray.init would retry for minutes). None if something
    answers, or for "local" / "auto" (Ray decides those)."""
    if address in ("local", "auto"):
        return None
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        return f"--ray {address!r}: expected HOST:PORT, ray://HOST:PORT, local or auto"
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        return (f"no Ray cluster at {address} ({exc.strerror or exc}): start one with "
                f"`ray start --head` or use --ray local")
    return None


def _run_ray(jobs: list, address: str, finished) -> None:
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs Ray: pip install -e '.[cluster]'") from None
    started = not ray.is_initialized()
    if started:
        kwargs = {"include_dashboard": False, "log_to_driver": False}
        if address == "local":
            ray.init(address="local", **kwargs)
        else:
            ray.init(address=address, **kwargs)
    try:
        # one CPU per flight (plant and companion alternate in lockstep); no retries: a failed
        # flight is a record, and a rerun of the campaign flies it again
        task = ray.remote(num_cpus=1, max_retries=0)(fly_flight)
        pending = {task.remote(j): j for j in jobs}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                job = pending.pop(ref)
                try:
                    rec = ray.get(ref)
                except Exception as exc:          # the task or its node died
                    rec = _error_record(job, f"ray task failed: {type(exc).__name__}: {exc}")
                finished(rec)
    finally:
        if started:
            ray.shutdown()
