"""The companion's structure, measured from its source (ast; nothing is imported or run).

    python bench/structure.py            # the figures
    python bench/structure.py --edges    # ... and every upward arrow / circle / in-function import

Prints: import circles (strongly connected modules of the module-level import graph), upward
arrows (an import from a lower floor to a higher one, FLOORS below), project imports made inside
functions (allowed: the CLI's sub-command dispatch in cli.py; optional extras such as matplotlib,
tqdm and Ray are not project imports), functions over 60 lines in loop.py, link*.py and flight.py,
`cfg.get(...)` / `.section(...)` lookups outside config.py, and line counts.
tests/test_structure.py runs `analyse()` and asserts 0 circles and 0 upward arrows.
"""
from __future__ import annotations

import argparse
import ast
import fnmatch
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "companion"

# Floors, lowest first: a module may import its own floor or lower, never higher. A pattern
# (fnmatch) names a module or a package and all its modules; the longest matching pattern
# decides. A module no pattern matches is reported as unplaced (give it a floor here).
FLOORS = (
    ("low: pure cores, data formats and the wire codec", (
        "companion.vehicle_state", "companion.control", "companion.flightlog", "companion.settings",
        "companion.setpoint",
        "companion.mav", "companion.health", "companion.offboard_sequence", "companion.models",
        "companion.status_line", "companion.config_bounds", "companion.flight_summary")),
    ("middle: the link, the loop and their configuration", (
        "companion.link*", "companion.loop*", "companion.flight_tick", "companion.*sequencer*",
        "companion.config", "companion.service")),
    ("high: flights, campaigns, log analysis, training and the CLI", (
        "companion", "companion.flight", "companion.benchmark", "companion.analysis",
        "companion.evaluation", "companion.experiment", "companion.training", "companion.cli",
        "companion.__main__")),
)
LONG_FUNCTION_LINES = 60
LONG_FUNCTION_FILES = ("companion/loop.py", "companion/link*.py", "companion/flight.py")
DISPATCH_FILES = ("companion/cli.py",)      # sub-command dispatch: imports inside its functions


@dataclass
class Structure:
    modules: dict = field(default_factory=dict)           # module -> Path
    edges: set = field(default_factory=set)               # (importer, imported), module level
    inner_imports: list = field(default_factory=list)     # (path, line, imported), inside functions
    circles: list = field(default_factory=list)           # [sorted module names], size >= 2
    circles_with_inner: list = field(default_factory=list)  # ... counting in-function imports too
    upward: list = field(default_factory=list)            # (importer, imported, floor, floor)
    unplaced: list = field(default_factory=list)
    long_functions: list = field(default_factory=list)    # (path, name, lines)
    cfg_lookups: list = field(default_factory=list)       # (path, line, text)
    lines: dict = field(default_factory=dict)             # path -> line count

    @property
    def inner_outside_dispatch(self) -> list:
        return [i for i in self.inner_imports if str(i[0]) not in DISPATCH_FILES]


def floor_of(module: str):
    """The floor of a module (0 lowest), None if no pattern places it. The package `companion`
    itself is placed by its exact name only: it is no catch-all."""
    best = None
    for level, (_, patterns) in enumerate(FLOORS):
        for p in patterns:
            hit = fnmatch.fnmatchcase(module, p) or (p != PACKAGE and fnmatch.fnmatchcase(module, p + ".*"))
            if hit and (best is None or len(p) > best[1]):
                best = (level, len(p))
    return None if best is None else best[0]


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _resolve(node: ast.ImportFrom, module: str, is_package: bool) -> list[str]:
    """Absolute names an ImportFrom reaches (the module, or its sub-modules when named)."""
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[:len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    return [target] + [f"{target}.{a.name}" for a in node.names]


def _imports(tree, module: str, is_package: bool, known: set):
    """(module-level targets, [(line, target)] inside functions), project modules only."""
    top, inner = set(), []

    def visit(node, in_function: bool):
        for child in ast.iter_child_nodes(node):
            fn = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            names = []
            if isinstance(child, ast.Import):
                names = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom):
                names = _resolve(child, module, is_package)
            hits = [n for n in names if n in known]
            if hits:
                # the deepest names: `from companion.control import params` reaches control.params
                deepest = [n for n in hits if not any(o.startswith(n + ".") for o in hits)]
                for n in deepest:
                    if fn:
                        inner.append((child.lineno, n))
                    else:
                        top.add(n)
            visit(child, fn)

    visit(tree, False)
    return top, inner


def _circles(nodes, edges) -> list:
    """Strongly connected components of size >= 2 (Tarjan, iterative)."""
    graph = {n: sorted(b for a, b in edges if a == n) for n in nodes}
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    for root in sorted(nodes):
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        x = stack.pop()
                        on.discard(x)
                        comp.append(x)
                        if x == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif w not in index:
                index[w] = low[w] = counter[0]
                counter[0] += 1
                stack.append(w)
                on.add(w)
                work.append((w, iter(graph[w])))
            elif w in on:
                low[v] = min(low[v], index[w])
    return sorted(out)


def _is_cfg_lookup(node) -> bool:
    """cfg.get("...") / config.get("...") / X.section("...") with a string key."""
    if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
        return False
    if not (node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
        return False
    owner = node.func.value
    name = owner.attr if isinstance(owner, ast.Attribute) else getattr(owner, "id", "")
    if node.func.attr == "section":
        return True
    return node.func.attr == "get" and name in ("cfg", "config", "base_cfg", "probe")


def analyse(root: Path = ROOT) -> Structure:
    s = Structure()
    files = sorted((root / PACKAGE).rglob("*.py"))
    for p in files:
        s.modules[module_name(p, root)] = p
    known = set(s.modules)
    trees = {}
    for mod, p in s.modules.items():
        text = p.read_text(encoding="utf-8")
        rel = p.relative_to(root)
        s.lines[str(rel)] = text.count("\n")
        tree = trees[mod] = ast.parse(text, str(p))
        top, inner = _imports(tree, mod, p.name == "__init__.py", known)
        s.edges |= {(mod, t) for t in top if t != mod}
        s.inner_imports += [(rel, line, t) for line, t in inner]
        if str(rel) != f"{PACKAGE}/config.py":
            s.cfg_lookups += [(rel, n.lineno, ast.unparse(n)) for n in ast.walk(tree) if _is_cfg_lookup(n)]
        if any(rel.match(g) for g in LONG_FUNCTION_FILES):
            for n in ast.walk(tree):
                if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    length = n.end_lineno - n.lineno + 1
                    if length > LONG_FUNCTION_LINES:
                        s.long_functions.append((rel, n.name, length))
    s.circles = _circles(known, s.edges)
    s.circles_with_inner = _circles(known, s.edges | {(module_name(root / p, root), t)
                                                      for p, _, t in s.inner_imports})
    for a, b in sorted(s.edges):
        fa, fb = floor_of(a), floor_of(b)
        if fa is not None and fb is not None and fb > fa:
            s.upward.append((a, b, fa, fb))
    s.unplaced = sorted(m for m in known if floor_of(m) is None)
    return s


def report(s: Structure, edges: bool = False) -> str:
    out = [f"modules: {len(s.modules)} in {PACKAGE}/, {sum(s.lines.values())} lines; "
           f"module-level project imports: {len(s.edges)}",
           f"import circles: {len(s.circles)}"]
    out += [f"  circle: {' <-> '.join(c)}" for c in s.circles]
    out.append(f"import circles counting the imports inside functions: {len(s.circles_with_inner)}")
    out += [f"  circle: {' <-> '.join(c)}" for c in s.circles_with_inner]
    out.append(f"upward arrows (a lower floor importing a higher one): {len(s.upward)}")
    if edges or len(s.upward) <= 10:
        out += [f"  {a} (floor {fa}) -> {b} (floor {fb})" for a, b, fa, fb in s.upward]
    inner = s.inner_outside_dispatch
    out.append(f"project imports inside functions: {len(s.inner_imports)} "
               f"({len(s.inner_imports) - len(inner)} in the CLI's dispatch, {len(inner)} elsewhere)")
    if edges:
        out += [f"  {p}:{line} imports {t}" for p, line, t in inner]
    else:
        by_file: dict = {}
        for p, _, _ in inner:
            by_file[str(p)] = by_file.get(str(p), 0) + 1
        out += [f"  {p}: {n}" for p, n in sorted(by_file.items())]
    out.append(f"functions over {LONG_FUNCTION_LINES} lines in {', '.join(LONG_FUNCTION_FILES)}: "
               f"{len(s.long_functions)}")
    out += [f"  {p}: {name} ({n} lines)" for p, name, n in s.long_functions]
    out.append(f"cfg.get(...)/.section(...) outside {PACKAGE}/config.py: {len(s.cfg_lookups)}")
    by_file = {}
    for p, _, _ in s.cfg_lookups:
        by_file[str(p)] = by_file.get(str(p), 0) + 1
    out += [f"  {p}: {n}" for p, n in sorted(by_file.items())]
    if s.unplaced:
        out.append(f"modules on no floor (add them to FLOORS): {', '.join(s.unplaced)}")
    out.append("floors: " + "; ".join(f"{i} {name}" for i, (name, _) in enumerate(FLOORS)))
    out.append("lines: " + ", ".join(f"{p} {n}" for p, n in sorted(s.lines.items(), key=lambda kv: -kv[1])[:8]))
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--edges", action="store_true", help="list every upward arrow and in-function import")
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout to measure (default: this one)")
    args = ap.parse_args(argv)
    print(report(analyse(args.root.resolve()), edges=args.edges))
    return 0


if __name__ == "__main__":
    sys.exit(main())
