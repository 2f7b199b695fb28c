"""Flight-log rotation: keep the log directory within a size, an age and a free-disk bound, so a
season of flights never fills the disk. Run by `companion fly` at start and after each flight.

`plan_rotation()` is the policy (pure: names, sizes and times in, names to delete out);
`rotate_logs()` applies it to a directory. Only our own files are ever candidates: a flight is
`<YYYYmmdd-HHMMSS>_<scenario>_<controller>[-N].mcap` (companion/flightlog/writer.py log_path) with
its `.plant.txt` beside it; anything else in the directory is neither counted nor touched.
Oldest flights go first; the `keep_newest` newest are never deleted, whatever the bounds say.
"""
from __future__ import annotations

import os
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

FLIGHT_FILE = re.compile(r"^(\d{8}-\d{6}_.+?)(\.mcap|\.plant\.txt)$")


@dataclass(frozen=True)
class RotationPolicy:
    """0 switches a bound off. Sizes in bytes, age in seconds."""
    max_total_bytes: int = 0         # all flights together at most this
    max_age_s: float = 0.0           # flights older than this go
    keep_newest: int = 1             # never delete the newest N flights
    min_free_bytes: int = 0          # delete oldest flights while the disk has less free than this

    @classmethod
    def from_config(cls, rot) -> "RotationPolicy":
        """From the `log.rotation` config section (RotationSettings: MB, days)."""
        return cls(max_total_bytes=int(rot.max_total_mb * 1e6), max_age_s=rot.max_age_days * 86400.0,
                   keep_newest=int(rot.keep_newest), min_free_bytes=int(rot.min_free_mb * 1e6))


@dataclass(frozen=True)
class LogFile:
    name: str
    size: int        # bytes
    mtime: float     # s, same clock as `now`


@dataclass
class Flight:
    stem: str
    files: list = field(default_factory=list)

    @property
    def size(self) -> int:
        return sum(f.size for f in self.files)

    @property
    def mtime(self) -> float:
        return max(f.mtime for f in self.files)


def group_flights(files) -> list[Flight]:
    """Our files grouped by flight, newest first (others ignored)."""
    flights: dict[str, Flight] = {}
    for f in files:
        m = FLIGHT_FILE.match(f.name)
        if m:
            flights.setdefault(m.group(1), Flight(m.group(1))).files.append(f)
    return sorted(flights.values(), key=lambda fl: (fl.mtime, fl.stem), reverse=True)


def plan_rotation(files, now: float, policy: RotationPolicy, free_bytes: int | None = None) -> list[tuple]:
    """[(file name, reason)] to delete, oldest flight first. free_bytes: free space on the log
    disk now (None: unknown, the free-space bound is not applied)."""
    flights = group_flights(files)
    candidates = flights[max(policy.keep_newest, 0):]     # the newest keep_newest are never touched
    total = sum(fl.size for fl in flights)
    free = free_bytes
    out = []

    def drop(fl: Flight, reason: str) -> None:
        nonlocal total, free
        out.extend((f.name, reason) for f in sorted(fl.files, key=lambda f: f.name))
        total -= fl.size
        if free is not None:
            free += fl.size

    remaining = []
    for fl in candidates:       # newest first
        if policy.max_age_s > 0 and now - fl.mtime > policy.max_age_s:
            drop(fl, f"older than {policy.max_age_s / 86400.0:g} days")
        else:
            remaining.append(fl)
    for fl in reversed(remaining):   # oldest first
        if policy.max_total_bytes > 0 and total > policy.max_total_bytes:
            drop(fl, f"logs over {policy.max_total_bytes / 1e6:g} MB")
        elif policy.min_free_bytes > 0 and free is not None and free < policy.min_free_bytes:
            drop(fl, f"disk free under {policy.min_free_bytes / 1e6:g} MB")
        else:
            break
    # report oldest first
    order = {fl.stem: i for i, fl in enumerate(reversed(flights))}
    out.sort(key=lambda nr: (order[FLIGHT_FILE.match(nr[0]).group(1)], nr[0]))
    return out


@dataclass
class RotationResult:
    deleted: list = field(default_factory=list)     # file names
    freed_bytes: int = 0
    errors: list = field(default_factory=list)      # "name: problem"
    reasons: set = field(default_factory=set)

    def summary(self) -> str:
        if not self.deleted and not self.errors:
            return "log rotation: nothing to delete"
        s = (f"log rotation: deleted {len(self.deleted)} files ({self.freed_bytes / 1e6:.1f} MB): "
             f"{'; '.join(sorted(self.reasons))}")
        return s + (f"; {len(self.errors)} not deleted: {self.errors[0]}" if self.errors else "")


def rotate_logs(log_dir, policy: RotationPolicy, now: float | None = None) -> RotationResult:
    """Apply the policy to the directory (a missing directory: nothing to do)."""
    d = Path(log_dir)
    res = RotationResult()
    try:
        entries = [e for e in os.scandir(d) if e.is_file(follow_symlinks=False)]
    except FileNotFoundError:
        return res
    files, sizes = [], {}
    for e in entries:
        try:
            st = e.stat(follow_symlinks=False)
        except OSError:
            continue
        files.append(LogFile(e.name, st.st_size, st.st_mtime))
        sizes[e.name] = st.st_size
    try:
        free = shutil.disk_usage(d).free
    except OSError:
        free = None
    for name, reason in plan_rotation(files, time.time() if now is None else now, policy, free):
        try:
            os.unlink(d / name)
        except OSError as exc:
            res.errors.append(f"{name}: {exc.strerror or exc}")
            continue
        res.deleted.append(name)
        res.freed_bytes += sizes[name]
        res.reasons.add(reason)
    return res
