"""The command lines README.md and docs/*.md tell a user to run parse with the current CLIs
(argparse only, nothing is flown), and small CLI promises: --duration 0, the --help overview,
a plant that runs until stopped (either clock)."""
import contextlib
import io
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from netutil import free_port
from companion.cli import _overrides, build_parser as companion_parser
from companion.flight import scenario_label
from sitl_plant.cli import build_parser as plant_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PROGRAMS = {"companion": companion_parser, "sitl-plant": plant_parser,
            "python -m companion": companion_parser, "python -m sitl_plant": plant_parser}
# synopsis placeholders -> a value of the right kind
PLACEHOLDERS = {"S": "5", "R": "250", "N": "1", "PID": "1", "FILE": "my.yaml", "DIR": "logs",
                "LOG": "logs/x.mcap", "CONN": "udpin:0.0.0.0:14540", "PORT": "14540",
                "YAML": "ap.yaml", "SCENARIO": "scenario3", "HEX": "5a" * 32}
_START = re.compile(r"^(python -m companion|python -m sitl_plant|companion|sitl-plant)(\s|$)")


def _expand_synopsis(text: str) -> str:
    """'[--output torque|attitude]' -> '--output torque'; '[same flight options]' -> ''."""
    def group(m):
        inner = m.group(1).strip()
        return f" {inner} " if inner.startswith("-") else " "
    prev = None
    while prev != text:
        prev, text = text, re.sub(r"\[([^\[\]]*)\]", group, text)
    text = re.sub(r"(\S+)\|\S+", lambda m: m.group(1).split("|")[0], text)
    return text.replace("…", " ").replace("...", " ")


def doc_commands():
    """(file:line, command text) of every companion / sitl-plant command in the docs: lines of
    code blocks and inline code spans that start with the program's name."""
    found = []
    for doc in DOCS:
        fence = False
        lines = doc.read_text().splitlines()
        i = 0
        while i < len(lines):
            line, where = lines[i], f"{doc.relative_to(ROOT)}:{i + 1}"
            if line.lstrip().startswith("```"):
                fence = not fence
                i += 1
                continue
            if fence:
                text = line.split("  #")[0].strip().lstrip("$ ").strip()
                while text.endswith("\\") and i + 1 < len(lines):   # continued lines
                    i += 1
                    text = text[:-1] + " " + lines[i].split("  #")[0].strip()
                # a synopsis continued on indented lines ([--config FILE] ...)
                while (_START.match(text) and i + 1 < len(lines)
                       and lines[i + 1].startswith(" ") and lines[i + 1].strip().startswith("[")):
                    i += 1
                    text += " " + lines[i].strip()
                if _START.match(text):
                    found.append((where, text))
            else:   # prose names commands too: `companion review` (LOG said elsewhere) is
                # a name, but every option it shows must exist
                for span in re.findall(r"`([^`]+)`", line):
                    span = span.strip()
                    if _START.match(span) and " " in span and " | " not in span:
                        found.append((where + " (inline)", span))
            i += 1
    return found


def parse_error(text: str) -> str:
    """'' if the command parses with the current CLI, else argparse's message."""
    m = _START.match(text)
    argv = shlex.split(_expand_synopsis(text[m.end(1):]))
    argv = [PLACEHOLDERS.get(a, a) for a in argv]
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            PROGRAMS[m.group(1)]().parse_args(argv)
    except SystemExit as e:
        if e.code not in (0, None):
            return err.getvalue().strip().splitlines()[-1] if err.getvalue() else f"exit {e.code}"
    return ""


def test_the_checker_finds_commands_and_catches_a_bad_one():
    cmds = [c for _, c in doc_commands()]
    assert "companion sitl" in cmds and any(c.startswith("sitl-plant run") for c in cmds)
    assert len(cmds) > 20
    assert "invalid choice" in parse_error("sitl-plant --lockstep --rate-hz 250")
    assert parse_error("sitl-plant run --rate-hz 400")          # not 1000/N
    assert parse_error("companion sitl --no-such-option")
    assert parse_error("sitl-plant run --lockstep --rate-hz R") == ""


def test_every_documented_command_parses():
    bad = [f"{where}: {text}  ->  {err}" for where, text in doc_commands()
           if (err := parse_error(text))
           and not (where.endswith("(inline)") and "arguments are required" in err)]
    assert not bad, "\n".join(bad)


def test_duration_zero_is_the_whole_mission_as_in_the_config():
    args = companion_parser().parse_args(["sitl", "--duration", "0"])
    assert _overrides(args)["flight.duration_s"] == 0.0      # and it overrides a config's value
    assert "flight.duration_s" not in _overrides(companion_parser().parse_args(["sitl"]))
    with pytest.raises(SystemExit):
        with contextlib.redirect_stderr(io.StringIO()):
            companion_parser().parse_args(["sitl", "--duration", "-1"])


def test_model_file_option_of_a_flight():
    from companion.cli import UsageError, _load
    from companion.control.model_file import SHIPPED_MODELS
    load = lambda *a: _load(companion_parser().parse_args(["sitl", *a]), {}).get("network.model_file")
    assert load() == "default"                                  # the config's default
    assert load("--model-file", "none") is None and load("--model-file", "NONE") is None
    assert load("--model-file", "default") == "default"
    assert load("--model-file", str(SHIPPED_MODELS["rbfnn"])) == str(SHIPPED_MODELS["rbfnn"])
    with pytest.raises(UsageError, match="--model-file nope.json: no such file"):
        load("--model-file", "nope.json")


def test_help_is_an_overview_with_the_main_job():
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        companion_parser().parse_args(["--help"])
    text = out.getvalue()
    assert "companion-computer service" in text and "companion sitl " in text
    assert "start here" in text and "companion review" in text


def test_a_scenario_file_names_the_log_after_its_own_name(tmp_path):
    p = tmp_path / "some_file.yaml"
    p.write_text("name: windy_field\n")
    assert scenario_label(str(p)) == "windy_field"
    p.write_text("description: no name\n")
    assert scenario_label(str(p)) == "some_file"
    assert scenario_label("scenario3") == "scenario3"


@pytest.mark.parametrize("clock", ["--realtime", "--lockstep"])
def test_plant_runs_until_sigterm_past_the_scenario_duration(tmp_path, clock):
    """Both clocks run until stopped by default; the scenario's duration_s is no run limit.
    (Lockstep with no companion free-runs at real-time pace after --lockstep-start-timeout.)"""
    sc = tmp_path / "short.yaml"
    sc.write_text("name: short\nduration_s: 0.05\n")
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", str(sc), clock,
                              "--lockstep-timeout", "0.1", "--lockstep-start-timeout", "0.1", "--connect", f"udpout:127.0.0.1:{free_port()}"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        first = plant.stdout.readline()
        assert first.rstrip().endswith("until stopped"), first
        deadline = time.monotonic() + 1.5      # far past 0.05 simulated s at any speed
        while time.monotonic() < deadline and plant.poll() is None:
            time.sleep(0.05)
        assert plant.poll() is None, "the plant stopped by itself:\n" + plant.stdout.read()
        plant.send_signal(signal.SIGTERM)
        out, _ = plant.communicate(timeout=10)
    finally:
        if plant.poll() is None:
            plant.kill()
            plant.wait()
    assert plant.returncode == 0, out
    simulated = float(re.search(r"simulated ([0-9.]+) s", out).group(1))
    assert simulated > 0.05, out


def test_realtime_plant_runs_until_stopped(tmp_path):
    port = 14900 + (hash(str(tmp_path)) % 500)
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover",
                              "--realtime", "--connect", f"udpout:127.0.0.1:{port}"],
                             stdout=subprocess.PIPE, text=True)
    try:
        first = plant.stdout.readline()
        assert "realtime" in first and first.rstrip().endswith("until stopped"), first
    finally:
        plant.terminate()
        plant.wait(10)
    lock = subprocess.run([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover",
                           "--lockstep", "--duration", "0.01", "--lockstep-start-timeout", "0.1", "--connect",
                           f"udpout:127.0.0.1:{port}"], capture_output=True, text=True, timeout=30)
    assert "for 0.01 simulated s" in lock.stdout, lock.stdout + lock.stderr


class _Stream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


def test_status_line_on_a_terminal_only():
    from types import SimpleNamespace

    from companion.status_line import StatusLine
    loop = SimpleNamespace(last_sample=SimpleNamespace(t_s=12.5), t0=2.0, phase="path")
    tty = StatusLine(loop, _Stream(True))
    text = tty.text(now=tty._last[0] + 5.0)
    assert text.startswith("vehicle time   12.5 s, mission  10.5 s, phase path, ")
    assert text.endswith("2.50x real time")
    tty.show(text)
    assert tty.stream.getvalue() == "\r\033[K" + text        # rewritten in place
    pipe = StatusLine(loop, _Stream(False))
    pipe.start()
    pipe.show("x")
    pipe.stop()
    pipe.clear()
    assert pipe.stream.getvalue() == ""                      # silent when not a terminal
