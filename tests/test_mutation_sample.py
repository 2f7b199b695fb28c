"""A small, fixed, seeded sample of mutants run by the normal suite (issue 12), so that a test
weakened later is caught by CI and not only by the next full mutation run.

bench/mutation.py runs mutmut on a copy of the project in a temporary directory (so a developer's
own ./mutants is not touched) for two flight-log modules whose unit tests take well under a
second, the sample fixed by the seed: every mutant must be killed. Skipped when mutmut is not
installed (it is in the `dev` extra). About half a minute on 2 cores.
"""
from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = {  # module -> the test files run against its mutants
    "companion/flightlog/ring.py": ["tests/test_flightlog_ring.py"],
    "companion/flightlog/tick_encoding.py": ["tests/test_flightlog_tick_encoding.py"],
}
MAX_MUTANTS, SEED = 12, 1

pytestmark = [pytest.mark.mutation,
              pytest.mark.skipif(importlib.util.find_spec("mutmut") is None, reason="mutmut not installed")]


@pytest.mark.parametrize("module", sorted(SAMPLE))
def test_a_seeded_sample_of_mutants_is_all_killed(module, tmp_path):
    work = tmp_path / "project"
    for name in ("companion", "sitl_plant", "mavwire", "tests", "bench", "docs"):
        shutil.copytree(ROOT / name, work / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "mutants"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, work / name)
    out = tmp_path / "sample.json"
    cmd = [sys.executable, str(work / "bench" / "mutation.py"), "--jobs", "1", "--module", module,
           "--max-mutants", str(MAX_MUTANTS), "--seed", str(SEED), "--json", str(out)]
    for t in SAMPLE[module]:
        cmd += ["--tests", t]
    p = subprocess.run(cmd, cwd=work, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    r = json.loads(out.read_text())["results"][0]
    assert "error" not in r, (p.stdout, (work / "mutants" / (Path(module).name + ".log")).read_text()[-3000:])
    assert r["total"] == MAX_MUTANTS, p.stdout
    assert r["killed"] == r["total"], p.stdout          # every survivor printed by the bench
