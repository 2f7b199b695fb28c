"""Helpers of the CLI tests: ``run_main`` (a ``main(argv)`` in-process, its exit code and
output), and the user-facing table of a command line: every option of every (sub)command with its flags,
default, type, choices, metavar and help text, as plain JSON-able rows. The CLI tests compare it
with tests/data/<prog>_options.json, the reviewed interface (what --help shows and what each
option does without it); an intended change to an option rewrites that file:

    python tests/cli_table.py          # rewrites both files; review the diff before committing
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
from pathlib import Path

DATA = Path(__file__).with_name("data")


def run_main(main, argv) -> tuple:
    """main(argv) -> (exit code, stdout text, stderr text); argparse's SystemExit is the code."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:
            code = e.code
    return code, out.getvalue(), err.getvalue()


def _name(f):
    return None if f is None else getattr(f, "__name__", repr(f))


def option_table(parser: argparse.ArgumentParser, command: str = "") -> list[dict]:
    rows = [{"command": command, "prog": parser.prog, "description": parser.description,
             "epilog": parser.epilog}]
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            rows.append({"command": command, "subcommands": a.dest, "metavar": a.metavar,
                         "required": a.required,
                         "help": {c.dest: c.help for c in a._choices_actions}})
            for name, sub in a.choices.items():
                rows += option_table(sub, f"{command} {name}".strip())
            continue
        if isinstance(a, argparse._HelpAction):
            continue
        rows.append({"command": command, "flags": list(a.option_strings), "dest": a.dest,
                     "action": type(a).__name__, "default": repr(a.default), "type": _name(a.type),
                     "choices": list(a.choices) if a.choices is not None else None,
                     "metavar": a.metavar, "nargs": a.nargs, "required": a.required,
                     "help": a.help})
    for g in parser._mutually_exclusive_groups:
        rows.append({"command": command, "exclusive": [x.dest for x in g._group_actions],
                     "required": g.required})
    return rows


def expected(prog: str) -> list[dict]:
    return json.loads((DATA / f"{prog}_options.json").read_text())


def _write(prog: str, parser) -> None:
    rows = ",\n ".join(json.dumps(r) for r in option_table(parser))
    (DATA / f"{prog}_options.json").write_text(f"[{rows}]\n")


if __name__ == "__main__":
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from companion.cli import build_parser as companion_parser
    from sitl_plant.cli import build_parser as plant_parser
    _write("companion", companion_parser())
    _write("sitl-plant", plant_parser())
