"""Fly the paper's scenarios with the networks untrained (network.model_file null) and loaded from
the shipped trained models (model_file default), frbfnn-adrc and nneso-adrc, lockstep at the
config's rate; one line per flight, then the table. Decides network.model_file's default
(docs/results-training.md).

    python bench/trained_vs_untrained.py [--scenario scenario3 ...] [--controller frbfnn-adrc ...]
"""
from __future__ import annotations

import argparse
import io
import sys
import tempfile

from companion.config import load_config
from companion.analysis import results_table
from companion.flight import fly_sitl


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", action="append", default=None)
    ap.add_argument("--controller", action="append", default=None)
    ap.add_argument("--log-dir", default=None)
    a = ap.parse_args(argv)
    scenarios = a.scenario or ["scenario1", "scenario2", "scenario3"]
    controllers = a.controller or ["frbfnn-adrc", "nneso-adrc"]
    log_dir = a.log_dir or tempfile.mkdtemp(prefix="trained-vs-untrained-")
    rows = []
    for sc in scenarios:
        for ctl in controllers:
            for model in (None, "default"):
                cfg = load_config(None, {"controller.name": ctl, "network.model_file": model,
                                         "log.dir": log_dir, "loop.mode": "lockstep"})
                r = fly_sitl(cfg, sc, out=io.StringIO(), err=io.StringIO())
                m = dict(r.metrics, controller=f"{ctl}{'+trained' if model else ''}")
                rows.append(m)
                print(f"{sc} {m['controller']}: exit {r.exit_code}, {r.end_reason}, rms roll "
                      f"{m.get('rms_roll_err_deg', float('nan')):.3f} pitch {m.get('rms_pitch_err_deg', float('nan')):.3f} "
                      f"deg, max roll {m.get('max_roll_err_deg', float('nan')):.2f} pitch "
                      f"{m.get('max_pitch_err_deg', float('nan')):.2f} deg", flush=True)
    print(results_table(rows))
    print(f"logs: {log_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
