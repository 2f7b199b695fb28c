"""The shipped systemd unit: `systemd-analyze verify` passes on what `companion service install`
writes (system and user unit), install refuses to overwrite without --force, and ExecStart
arguments are escaped so user input expands no specifier."""
import os
import shutil
import subprocess
import sys

import pytest

from companion.cli import main
from companion.service.unit import fly_command, quote_arg, render_unit

SYSTEMD_ANALYZE = shutil.which("systemd-analyze") or (
    "/usr/bin/systemd-analyze" if os.path.exists("/usr/bin/systemd-analyze") else None)
needs_analyze = pytest.mark.skipif(SYSTEMD_ANALYZE is None, reason="systemd-analyze is not installed")


def verify(path, user: bool, tmp_path):
    env = dict(os.environ)
    if user:   # the user manager's runtime directory, so verify runs without a login session
        rt = tmp_path / "runtime"
        rt.mkdir(mode=0o700, exist_ok=True)
        env["XDG_RUNTIME_DIR"] = str(rt)
    p = subprocess.run([SYSTEMD_ANALYZE] + (["--user"] if user else []) + ["verify", str(path)],
                       capture_output=True, text=True, env=env, timeout=60)
    # verify exits 0 on directives it ignores; those print a line naming the file: none allowed
    complaints = [ln for ln in (p.stdout + p.stderr).splitlines() if "companion" in ln]
    return p.returncode, complaints


@needs_analyze
@pytest.mark.parametrize("user", [False, True], ids=["system", "user"])
def test_installed_unit_passes_systemd_analyze_verify(tmp_path, user):
    d = tmp_path / "units"
    assert main(["service", "install", "--unit-dir", str(d), "--connect", "/dev/ttyTHS1,921600"]
                + (["--user"] if user else [])) == 0
    text = (d / "companion.service").read_text()
    for line in ("Type=notify", "WatchdogSec=3", "Restart=always", "LogsDirectory=companion",
                 "RestartPreventExitStatus=2"):
        assert line in text.splitlines()
    assert f"ExecStart={sys.executable} -m companion fly --connect /dev/ttyTHS1,921600 --log-dir %L/companion" in text
    assert ("User=" in text) is (not user)
    code, complaints = verify(d / "companion.service", user, tmp_path)
    assert code == 0 and complaints == [], complaints


@needs_analyze
def test_verify_catches_a_broken_unit(tmp_path):
    """The check above can fail: a bad value is reported though verify exits 0."""
    d = tmp_path / "units"
    d.mkdir()
    text = render_unit(fly_command(), user_unit=False).replace("WatchdogSec=3", "WatchdogSec=three")
    (d / "companion.service").write_text(text)
    code, complaints = verify(d / "companion.service", False, tmp_path)
    assert any("WatchdogSec" in c or "sec value" in c for c in complaints), complaints


def test_install_refuses_to_overwrite_without_force(tmp_path, capsys):
    d = tmp_path / "units"
    assert main(["service", "install", "--unit-dir", str(d)]) == 0
    unit = d / "companion.service"
    unit.write_text("# the operator's edited unit\n")
    assert main(["service", "install", "--unit-dir", str(d), "--connect", "/dev/ttyTHS1"]) == 2
    err = capsys.readouterr().err
    assert "exists; not overwritten (give --force to replace it)" in err and err.count("\n") == 1
    assert unit.read_text() == "# the operator's edited unit\n"          # untouched
    assert main(["service", "install", "--unit-dir", str(d), "--connect", "/dev/ttyTHS1", "--force"]) == 0
    assert "--connect /dev/ttyTHS1 " in unit.read_text()


def test_install_checks_connection_and_config_before_writing(tmp_path, capsys):
    d = tmp_path / "units"
    assert main(["service", "install", "--unit-dir", str(d), "--connect", "/dev/ttyTHS1,92160"]) == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("loop:\n  rate_hz: -1\n")
    assert main(["service", "install", "--unit-dir", str(d), "--config", str(bad)]) == 2
    assert "loop.rate_hz" in capsys.readouterr().err
    assert not (d / "companion.service").exists()


def test_install_refuses_a_config_that_would_fly_on_its_own_after_each_restart(tmp_path, capsys):
    d = tmp_path / "units"
    auto = tmp_path / "auto.yaml"
    auto.write_text("flight:\n  autonomous: always\n")
    assert main(["service", "install", "--unit-dir", str(d), "--config", str(auto)]) == 2
    assert "flight.autonomous is 'always'" in capsys.readouterr().err
    assert not (d / "companion.service").exists()
    pilot = tmp_path / "pilot.yaml"
    pilot.write_text("flight:\n  autonomous: never\n")
    assert main(["service", "install", "--unit-dir", str(d), "--config", str(pilot)]) == 0
    assert (d / "companion.service").exists()


@pytest.mark.parametrize("arg, quoted", [
    ("/dev/ttyTHS1,921600", "/dev/ttyTHS1,921600"),
    ("/home/pilot/my config.yaml", '"/home/pilot/my config.yaml"'),
    ("/x/100%/$HOME", "/x/100%%/$$HOME"),
    ('a"b', '"a\\"b"'), ("", '""')])
def test_exec_start_arguments_are_escaped(arg, quoted):
    assert quote_arg(arg) == quoted
