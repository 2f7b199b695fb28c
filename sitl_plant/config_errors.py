"""ConfigError and small validators for YAML config: every error names the key path.

Shared by the plant's config loaders (airframe, scenarios, sensors). A message always reads
``"<key.path>: <problem>"`` so a user can find the bad line in the file.
"""
from __future__ import annotations

import functools
import math
from typing import Any, Iterable, Mapping


class ConfigError(ValueError):
    """A config file or mapping is invalid. ``key`` is the dotted key path, ``problem`` the reason."""

    def __init__(self, key: str, problem: str):
        self.key = key
        self.problem = problem
        self.where: str | None = None      # 'FILE:LINE:COL' when known (cli prints it first)
        self.details: str = ""             # the parser's full message (--verbose)
        super().__init__(f"{key}: {problem}" if key else problem)


def join(path: str, key: Any) -> str:
    """Dotted key path: join('faults', 0) -> 'faults[0]', join('a', 'b') -> 'a.b'."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def require_mapping(obj: Any, path: str) -> Mapping:
    if not isinstance(obj, Mapping):
        raise ConfigError(path or "<root>", f"expected a mapping, got {type(obj).__name__}")
    return obj


def check_keys(mapping: Mapping, allowed: Iterable[str], path: str,
               required: Iterable[str] = ()) -> None:
    """Reject unknown keys and report missing required ones."""
    allowed = set(allowed)
    for k in mapping:
        if not isinstance(k, str):
            raise ConfigError(join(path, str(k)), "keys must be strings")
        if k not in allowed:
            raise ConfigError(join(path, k), f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for k in required:
        if k not in mapping:
            raise ConfigError(join(path, k), "required key is missing")


def as_number(value: Any, path: str, lo: float | None = None, hi: float | None = None,
              lo_open: bool = False, hi_open: bool = False) -> float:
    """A finite real number (bool rejected) inside [lo, hi] (open ends on request)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, f"expected a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(path, f"must be finite, got {v!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ConfigError(path, f"{v!r} out of range: must be {'>' if lo_open else '>='} {lo!r}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise ConfigError(path, f"{v!r} out of range: must be {'<' if hi_open else '<='} {hi!r}")
    return v


def as_vector(value: Any, path: str, n: int, lo: float | None = None,
              hi: float | None = None) -> tuple:
    """A list of exactly n finite numbers."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(path, f"expected a list of {n} numbers, got {type(value).__name__}")
    if len(value) != n:
        raise ConfigError(path, f"expected {n} numbers, got {len(value)}")
    return tuple(as_number(v, join(path, i), lo, hi) for i, v in enumerate(value))


def as_bool(value: Any, path: str) -> bool:
    """A YAML boolean (true/false); numbers and strings are rejected."""
    if not isinstance(value, bool):
        raise ConfigError(path, f"expected true or false, got {type(value).__name__} {value!r}")
    return value


def as_str(value: Any, path: str, choices: Iterable[str] | None = None) -> str:
    if not isinstance(value, str):
        raise ConfigError(path, f"expected a string, got {type(value).__name__}")
    if choices is not None:
        choices = tuple(choices)
        if value not in choices:
            raise ConfigError(path, f"{value!r} is not one of {', '.join(choices)}")
    return value


def as_int(value: Any, path: str, lo: int | None = None, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(path, f"expected an integer, got {type(value).__name__} {value!r}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(path, f"{value} out of range [{lo}, {hi}]")
    return value


def yaml_location(text: str, key_path: str) -> tuple | None:
    """(line, column), 1-based, of the value at dotted key path 'a.b[2].c' in YAML text (the
    key's own position for a mapping entry), or None if the path is not in the text."""
    import re

    import yaml
    try:
        node = yaml.compose(text)
    except yaml.YAMLError:
        return None
    parts = [p for p in re.split(r"\.|\[(\d+)\]", key_path) if p]
    mark = node.start_mark if node is not None else None
    for part in parts:
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if getattr(k, "value", None) == part:
                    node, mark = v, k.start_mark
                    break
            else:
                return None
        elif isinstance(node, yaml.SequenceNode) and part.isdigit() and int(part) < len(node.value):
            node = node.value[int(part)]
            mark = node.start_mark
        else:
            return None
    return (mark.line + 1, mark.column + 1) if mark is not None else None


def yaml_error_location(exc) -> tuple | None:
    """(line, column, one-line problem) of a yaml parser error, or None."""
    mark = getattr(exc, "problem_mark", None)
    if mark is None:
        return None
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return mark.line + 1, mark.column + 1, problem


def located(path, text: str, exc: "ConfigError") -> "ConfigError":
    """The ConfigError with `where` = 'FILE:LINE:COL' when its key is found in the file."""
    loc = yaml_location(text, exc.key) if exc.key else None
    if loc is not None:
        exc.where = f"{path}:{loc[0]}:{loc[1]}"
    return exc


def within(path: str, value: float, lo: float, hi: float, unit: str, why: str,
           derived: tuple | None = None, open_lo: bool = False, open_hi: bool = False) -> None:
    """Plausibility: raise ConfigError(path, "must be in [lo, hi] unit (why), got value") when the
    value, or the quantity `derived` = (label, number) computed from it, is outside [lo, hi]
    (open ends on request). `why` says where the range comes from."""
    x = value if derived is None else derived[1]
    if (lo < x if open_lo else lo <= x) and (x < hi if open_hi else x <= hi):
        return
    u = f" {unit}" if unit else ""
    rng = f"{'(' if open_lo else '['}{lo:.4g}, {hi:.4g}{')' if open_hi else ']'}"
    what = "" if derived is None else f"{derived[0]} = {x:.4g}{u} "
    raise ConfigError(path, f"{what}must be in {rng}{u} ({why}), got {value:.6g}")


@functools.cache
def _yaml12_loader():
    """yaml.SafeLoader that also resolves a float without a dot (yaml imported lazily, as above)."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass
    Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
                                 list("-+0123456789"))
    return Loader


def load_yaml(text: str):
    """YAML text as plain Python data (safe loader) that also reads a float without a dot, `1e12`,
    as a number, as YAML 1.2 does (PyYAML's 1.1 resolver makes it the string '1e12')."""
    import yaml
    return yaml.load(text, Loader=_yaml12_loader())
