"""The systemd unit shipped with the package (companion/service/companion.service) and
`companion service install [--user] [--force]`, which writes it.

A system unit goes to /etc/systemd/system, a user unit (`--user`) to ~/.config/systemd/user;
an existing unit is never replaced without `force`. The unit runs `companion fly` with this
interpreter (the venv the package is installed in), logs to the unit's LogsDirectory
(%L/companion: /var/log/companion, or ~/.local/state/log/companion for a user unit).
"""
from __future__ import annotations

import getpass
import os
import sys
from importlib import resources
from pathlib import Path

UNIT_NAME = "companion.service"
WATCHDOG_S = 3          # WatchdogSec: the loop feeds it every 1.5 s (companion/service/notify.py)
LOG_DIR = "%L/companion"  # the unit's LogsDirectory=companion (%L: /var/log or $XDG_STATE_HOME/log)

# a system unit: run as the installing user (the serial device needs the dialout group), at a
# raised priority, with the file system read-only but for the log directory
SYSTEM_LINES = """\
User={user}
SupplementaryGroups=dialout
Nice=-10
NoNewPrivileges=yes
ProtectSystem=strict
ProtectHome=read-only
PrivateTmp=yes
"""


class InstallError(Exception):
    """Refused install (the unit exists, a directory is not writable): one line for the user."""


def template() -> str:
    return resources.files("companion.service").joinpath(UNIT_NAME).read_text(encoding="utf-8")


def quote_arg(arg: str) -> str:
    """One ExecStart argument as systemd reads it: % and $ doubled (no specifier or variable is
    expanded from user input), quoted if it holds white space or quotes."""
    a = str(arg).replace("%", "%%").replace("$", "$$")
    if any(c.isspace() for c in a) or '"' in a or "'" in a or "\\" in a or not a:
        a = '"' + a.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return a


def fly_command(connect: str | None = None, config: str | None = None,
                python: str | None = None) -> list[str]:
    """`companion fly` as the unit runs it (absolute paths)."""
    cmd = [python or sys.executable, "-m", "companion", "fly"]
    if connect:
        cmd += ["--connect", connect]
    if config:
        cmd += ["--config", str(Path(config).resolve())]
    return cmd


def render_unit(command: list[str], user_unit: bool, run_as: str | None = None) -> str:
    """The unit text for `command` (argv; --log-dir is added)."""
    exec_start = " ".join([quote_arg(a) for a in command] + ["--log-dir", LOG_DIR])
    system_lines = "" if user_unit else SYSTEM_LINES.format(user=run_as or install_user())
    return template().format(exec_start=exec_start, watchdog_s=WATCHDOG_S,
                             system_lines=system_lines,
                             wanted_by="default.target" if user_unit else "multi-user.target")


def install_user() -> str:
    """The user a system unit runs as: the one who ran sudo, else the current user."""
    return os.environ.get("SUDO_USER") or getpass.getuser()


def unit_dir(user_unit: bool, env=None) -> Path:
    env = os.environ if env is None else env
    if not user_unit:
        return Path("/etc/systemd/system")
    base = env.get("XDG_CONFIG_HOME") or str(Path(env.get("HOME", "~")).expanduser() / ".config")
    return Path(base) / "systemd" / "user"


def install_unit(text: str, directory: Path, force: bool = False) -> Path:
    """Write the unit as directory/companion.service; InstallError if it exists and not force."""
    path = Path(directory) / UNIT_NAME
    if path.exists() and not force:
        raise InstallError(f"{path} exists; not overwritten (give --force to replace it)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{UNIT_NAME}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        raise InstallError(f"cannot write {path}: {exc.strerror or exc}"
                           + (" (a system unit needs root: sudo, or --user)" if isinstance(exc, PermissionError)
                              else "")) from None
    return path


def next_steps(user_unit: bool) -> str:
    ctl = "systemctl --user" if user_unit else "sudo systemctl"
    return (f"then: {ctl} daemon-reload && {ctl} enable --now companion\n"
            f"      journalctl {'--user ' if user_unit else ''}-u companion -f     (its health reports)")
