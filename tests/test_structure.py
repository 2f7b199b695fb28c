"""The companion's import structure (bench/structure.py's analysis of the source): no import
circles, no arrow from a lower floor to a higher one, every module on a floor, and project
imports inside functions only in the CLI's sub-command dispatch."""
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("structure", ROOT / "bench" / "structure.py")
structure = sys.modules["structure"] = importlib.util.module_from_spec(_spec)   # bench/ is no package
_spec.loader.exec_module(structure)

# modules whose in-function imports another branch of issue 18 removes (the tick, the link split);
# empty this once they are merged
PENDING_REWORK = ()     # files still to rework (none left)


@pytest.fixture(scope="module")
def measured():
    return structure.analyse(ROOT)


def test_no_import_circles(measured):
    assert measured.circles == []


def test_no_arrow_from_a_lower_floor_to_a_higher_one(measured):
    assert measured.upward == []


def test_every_module_has_a_floor(measured):
    assert measured.unplaced == []


def test_project_imports_inside_functions_only_in_the_cli_dispatch(measured):
    assert [i for i in measured.inner_outside_dispatch if str(i[0]) not in PENDING_REWORK] == []


def test_the_analysis_sees_circles_and_upward_arrows(tmp_path):
    """Against a made-up package: a circle through an in-function import counts only in the
    full graph, a module-level one in both; a low module importing a high one is an upward arrow."""
    pkg = tmp_path / "companion"
    (pkg / "control").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "control" / "__init__.py").write_text("from companion.flight import x\n")       # up
    (pkg / "flight.py").write_text("from companion import benchmark\nx = 1\n")
    (pkg / "benchmark.py").write_text("import companion.flight\n")                         # circle
    (pkg / "config.py").write_text("def f():\n    from companion.link import y\n")          # inner
    (pkg / "link.py").write_text("from companion.config import f\ny = 2\n")
    (pkg / "odd.py").write_text("")
    s = structure.analyse(tmp_path)
    assert s.circles == [["companion.benchmark", "companion.flight"]]
    assert s.circles_with_inner == [["companion.benchmark", "companion.flight"],
                                    ["companion.config", "companion.link"]]
    assert s.upward == [("companion.control", "companion.flight", 0, 2)]
    assert s.unplaced == ["companion.odd"]
    assert [(str(p), line, t) for p, line, t in s.inner_imports] == [("companion/config.py", 2, "companion.link")]
