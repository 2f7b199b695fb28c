"""Two programs, one wire: `companion` and `sitl_plant` never import each other, what both need of
the wire lives once in `mavwire` (which imports neither, and no pymavlink module: each program
forces MAVLink 2 before pymavlink's first import), and no module of one program is a copy of a
module of the other (the same code apart from its docstring)."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROGRAMS = ("companion", "sitl_plant")


def modules(package):
    return sorted((ROOT / package).rglob("*.py"))


def imported_tops(path):
    """Top-level package names `path` imports (relative imports: its own package)."""
    tops = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            tops |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            tops.add(node.module.split(".")[0])
    return tops


def code_without_docstring(path):
    body = ast.parse(path.read_text()).body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]
    return ast.dump(ast.Module(body=body, type_ignores=[]))


@pytest.mark.parametrize("package, forbidden", [("companion", {"sitl_plant"}), ("sitl_plant", {"companion"}),
                                                ("mavwire", {"companion", "sitl_plant", "pymavlink"})])
def test_who_imports_whom(package, forbidden):
    bad = {str(p.relative_to(ROOT)): sorted(imported_tops(p) & forbidden) for p in modules(package)}
    assert {p: t for p, t in bad.items() if t} == {}


def test_both_programs_use_the_one_wire_package():
    users = {pkg for pkg in PROGRAMS if any("mavwire" in imported_tops(p) for p in modules(pkg))}
    assert users == set(PROGRAMS)


def test_no_module_of_one_program_is_a_copy_of_one_of_the_other():
    def code(package):
        out = {}
        for p in modules(package):
            c = code_without_docstring(p)
            if c != ast.dump(ast.Module(body=[], type_ignores=[])):     # empty __init__.py
                out.setdefault(c, []).append(str(p.relative_to(ROOT)))
        return out
    companion, plant = code("companion"), code("sitl_plant")
    assert [companion[c] + plant[c] for c in set(companion) & set(plant)] == []
