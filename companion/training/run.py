"""`companion train LOGS... --out DIR`: data sets from the logs, the side-by-side training, the
model files and the report. The thin shell around dataset.py, split.py, train.py and report.py.

Trained side by side, per input set ('project' and 'paper', dataset.py), on the same split:
  frbfnn@0.01  the FRBFNN at the paper's settings: 10 neurons, h = h_nu = 0.01, q and nu from
               the config (the paper gives no value for either);
  rbfnn@0.01   the classical RBFNN (q = 1) at the same settings;
  frbfnn@h / rbfnn@h for each h of the sweep; each kind's best step is the one with the lowest
  final training MSE relative to the target's variance, averaged over the axes (the test set is
  not used to choose).
Model files (project input set only: the controller's network takes those inputs) for each
kind at its best step: DIR/frbfnn.json and DIR/rbfnn.json, with provenance.
"""
from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from companion.control.applied_torque import MotorOutputModel
from companion.control.frbfnn import RbfNetwork, default_centres
from companion.control.model_file import SHIPPED_MODELS, save_model
from companion.experiment.collect import manifest_logs
from companion.flightlog import FlightLogError, open_log

from .dataset import INPUT_SETS, DatasetError, build_dataset, log_samples
from .report import write_report
from .split import TEST_PER_GROUP, TRAIN_PER_GROUP, split_by_segment
from .train import NetworkBank, activations, frbfnn_rule, rbfnn_rule, segment_order

PAPER_STEP = 0.01
SWEEP_STEPS = (0.001, 0.003, 0.03, 0.1, 0.3)
DEFAULT_EPOCHS = 8
SEGMENT_S = 1.0
KINDS = ("frbfnn", "rbfnn")


class TrainingInputError(ValueError):
    """Bad input to `companion train` (no logs, unreadable log, no samples): one line."""


def find_logs(paths) -> list[Path]:
    """Log files from LOG arguments: .mcap files, directories (their *.mcap, sorted), or a
    collect manifest.json (the logs it lists)."""
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            out.extend(sorted(p.glob("*.mcap")) or sorted(p.glob("logs/*.mcap")))
        elif p.suffix == ".json":
            try:
                out.extend(manifest_logs(p))
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise TrainingInputError(f"{p}: not a collect manifest: {exc}") from None
        elif p.is_file():
            out.append(p)
        else:
            raise TrainingInputError(f"{p}: no such file or directory")
    if not out:
        raise TrainingInputError("no .mcap logs found in " + ", ".join(map(str, paths)))
    return out


def rules(cfg_network, sweep=SWEEP_STEPS):
    steps = sorted(set(sweep) | {PAPER_STEP})
    q, nu = cfg_network.q, cfg_network.nu
    return [frbfnn_rule(h, q, nu) for h in steps] + [rbfnn_rule(h) for h in steps]


def train_input_set(ds, cfg, epochs: int, seed: int, sweep=SWEEP_STEPS, progress=True, err=None):
    """Train every rule on one Dataset; returns (result dict, bank, phi, split masks)."""
    from tqdm import tqdm
    n = cfg.control.network
    d = ds.X.shape[2]
    centres = np.array(default_centres(n.neurons, d))
    phi = activations(ds.X, centres, ds.input_scale, n.width, n.kernel, n.kappa)
    train, test, seg = split_by_segment(ds.t, ds.run, SEGMENT_S, seed)
    rs = rules(n, sweep)
    bank = NetworkBank(rs, 3, n.neurons, n.negative_weights, n.weight_floor)
    ptr, ytr, pte, yte = phi[train], ds.y[train], phi[test], ds.y[test]
    seg_tr = seg[train]
    rng = np.random.default_rng(seed)
    curves = {"train": [bank.mse(ptr, ytr)], "test": [bank.mse(pte, yte)]}   # epoch 0: untrained
    i_f, i_r = rs.index(frbfnn_rule(PAPER_STEP, n.q, n.nu)), rs.index(rbfnn_rule(PAPER_STEP))
    bar = tqdm(range(epochs), desc=f"train {ds.input_set}", unit="epoch", file=err or sys.stderr,
               disable=not progress)
    for _ in bar:
        bank.epoch(ptr, ytr, segment_order(seg_tr, rng))
        curves["train"].append(bank.mse(ptr, ytr))
        curves["test"].append(bank.mse(pte, yte))
        tr, te = curves["train"][-1].sum(1), curves["test"][-1].sum(1)
        bar.set_postfix_str(f"frbfnn@{PAPER_STEP:g} train {tr[i_f]:.4g} test {te[i_f]:.4g} | "
                            f"rbfnn@{PAPER_STEP:g} train {tr[i_r]:.4g} test {te[i_r]:.4g}")
    bar.close()
    # relative MSE (MSE / target variance, mean over the axes): yaw's larger numbers do not decide
    final_train = (curves["train"][-1] / np.maximum(np.var(ytr, axis=0), 1e-12)).mean(1)
    best = {}
    for kind in KINDS:
        idx = [i for i, r in enumerate(rs) if r.kind == kind and np.isfinite(final_train[i])]
        best[kind] = rs[min(idx, key=lambda i: final_train[i])].name if idx else None
    n_seg = int(seg.max()) + 1
    res = {
        "input_set": ds.input_set, "target": ds.target, "inputs": int(d),
        "samples": {"train": int(train.sum()), "test": int(test.sum())},
        "segments": {"train": int(len(np.unique(seg[train]))), "test": int(len(np.unique(seg[test]))),
                     "total": n_seg, "segment_s": SEGMENT_S},
        "target_variance": {"train": _finite_or_none(np.var(ytr, axis=0)),
                            "test": _finite_or_none(np.var(yte, axis=0))},
        "epochs": epochs,
        "variants": {r.name: {"kind": r.kind, "q": r.q, "step": r.step, "step_frac": r.step_frac, "nu": r.nu,
                              "train_mse": [_finite_or_none(c[i]) for c in curves["train"]],
                              "test_mse": [_finite_or_none(c[i]) for c in curves["test"]]}
                     for i, r in enumerate(rs)},
        "paper": {"frbfnn": rs[i_f].name, "rbfnn": rs[i_r].name},
        "best": best,
    }
    return res, bank, phi, (train, test, seg)


def _finite_or_none(x):
    return [None if not np.isfinite(v) else float(v) for v in x]


def train_command(paths, out_dir, cfg, epochs=None, seed: int = 0, install: bool = False,
                  sweep=SWEEP_STEPS, progress=True, err=None) -> str:
    """Everything `companion train` does; returns the summary text it prints."""
    epochs = epochs or DEFAULT_EPOCHS
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = cfg.control
    v, n = params.vehicle, params.network
    motor_model = MotorOutputModel(v.mixer, v.thrust_max_n / 4.0)
    logs = find_logs(paths)
    samples, skipped = [], []
    for p in logs:
        try:
            samples.append(log_samples(open_log(p), p.name, motor_model))
        except (FlightLogError, DatasetError) as exc:
            skipped.append(f"{p.name}: {exc}")
    if not samples:
        raise TrainingInputError("no usable log: " + "; ".join(skipped))
    g0 = 1.0 / np.array(v.inertia_kgm2)
    results, lines = {}, []
    for input_set in INPUT_SETS:
        try:
            residual = input_set == "project" and n.fusion == "residual"     # dataset.py: target
            ds = build_dataset(samples, input_set, g0, n.deriv_cutoff_hz, residual,
                               n.input_scale, v.torque_max_nm)
        except DatasetError as exc:
            if input_set == "project":
                raise TrainingInputError(str(exc)) from None
            lines.append(f"{input_set} input set skipped: {exc}")
            continue
        res, bank, phi, split = train_input_set(ds, cfg, epochs, seed, sweep, progress, err)
        results[input_set] = (res, bank, phi, split, ds)
    doc = {"command": "companion train " + " ".join(map(str, paths)) + f" --out {out_dir} --epochs {epochs}"
                      f" --seed {seed}",
           "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "logs": [s.name for s in samples],
           "skipped_logs": skipped, "split": f"{TRAIN_PER_GROUP}:{TEST_PER_GROUP} by {SEGMENT_S:g} s segment, "
                                             f"seed {seed}",
           "neurons": n.neurons, "width": n.width, "kernel": n.kernel,
           "negative_weights": n.negative_weights, "weight_floor": n.weight_floor,
           "input_sets": {k: r[0] for k, r in results.items()}}
    figures = write_report(out, doc, {k: r for k, r in results.items()})
    (out / "training.json").write_text(json.dumps(doc, indent=1, allow_nan=False))
    # model files: project input set, each kind at its best step
    res, bank, _, (train, test, _), ds = results["project"]
    centres = default_centres(n.neurons, 4)
    written = []
    for kind in KINDS:
        name = res["best"][kind]
        if name is None:
            lines.append(f"{kind}: every step diverged, no model file")
            continue
        i = [r.name for r in bank.rules].index(name)
        r = bank.rules[i]
        nets = {ax: RbfNetwork(centres, ds.input_scale[a].tolist(), n.width, kernel=n.kernel,
                               kappa=n.kappa, weights=bank.W[i, a].tolist(), bias=float(bank.b[i, a]),
                               **r.as_update(n.negative_weights, n.weight_floor))
                for a, ax in enumerate(("roll", "pitch", "yaw"))}
        var = res["variants"][name]
        prov = {"source_logs": doc["logs"], "dates": [doc["date"]], "sample_count": int(len(ds)),
                "origin": f"companion train (offline), {kind} at step {r.step:g} (best of the sweep)",
                "command": doc["command"], "split": doc["split"],
                "samples": res["samples"], "segments": res["segments"], "epochs": epochs,
                "input_set": "project", "target": ds.target,
                "settings": {"neurons": n.neurons, "width": n.width, **r.as_update(n.negative_weights, n.weight_floor)},
                "mse": {"train": var["train_mse"][-1], "test": var["test_mse"][-1],
                        "axes": ["roll", "pitch", "yaw"]}}
        path = out / f"{kind}.json"
        save_model(str(path), nets, prov)
        written.append(path)
        if install:
            shutil.copyfile(path, SHIPPED_MODELS[kind])
            lines.append(f"installed {path} -> {SHIPPED_MODELS[kind]}")
    lines[:0] = [summary_table(doc)]
    lines.append("figures: " + ", ".join(str(f) for f in figures))
    lines.append(f"report: {out / 'training.json'}; models: " + ", ".join(map(str, written)))
    if skipped:
        lines.append("skipped logs: " + "; ".join(skipped))
    return "\n".join(lines)


def summary_table(doc) -> str:
    """Final train/test MSE per input set and variant (paper step and each kind's best)."""
    rows = ["input set  network          role       train MSE (roll, pitch, yaw)       test MSE (roll, pitch, yaw)",
            "-" * 100]
    for iset, res in doc["input_sets"].items():
        shown = [res["paper"]["frbfnn"], res["paper"]["rbfnn"]] + [b for b in res["best"].values() if b]
        for name in dict.fromkeys(shown):
            v = res["variants"][name]
            tag = "paper" if name in res["paper"].values() else "best"
            if name in res["best"].values() and tag == "paper":
                tag = "paper=best"
            f = lambda xs: ", ".join("diverged" if x is None else f"{x:.4g}" for x in xs)
            rows.append(f"{iset:<10} {name:<16} {tag:<10} {f(v['train_mse'][-1]):<34} {f(v['test_mse'][-1])}")
    return "\n".join(rows)
