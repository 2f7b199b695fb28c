"""MAVLink 2 signing state that survives a restart: the last timestamps, per key, in a file.

The signing spec (mavlink.io, "Message Signing", Timestamp Handling): the current timestamp is
stored regularly in persistent storage; at start-up the timestamp is the larger of the clock's
and the stored one; a stream (link id, system, component) is refused a timestamp not newer than
its last one. Without the stored state a restarted receiver knows no stream, and a captured,
validly signed packet less than a minute old (the new-stream window) is obeyed again.

What is kept, per key (named by a fingerprint of the key, never the key):
- ``timestamp``: our own, the last used or seen (10 us units since 2015-01-01 UTC);
- ``streams``: for every (link id, system, component) stream, its last accepted timestamp and
  our timestamp when we accepted it (how long the stream has been idle at the save);
- ``clean``: written at a clean exit (exact) or by the periodic save (up to SAVE_PERIOD_S old).

On start (`restore`): our timestamp = max(saved + margin, now), margin = one save period, so
nothing we sent after the last save is ever reused. Each stream is refused what it had sent:
after a clean exit, anything up to its saved timestamp; after a crash (a periodic save), up to
where the sender's clock could have been at the crash — its saved timestamp + its idle time at
the save + the margin — so a packet accepted after the last save is refused too, at the price
of a genuine sender's packets stamped within that margin after the crash. A stream first seen
after the last save and before a crash is not known: the spec's new-stream rule (a minute)
applies to it. The pure part (fingerprint, restore, encode, decode) does no I/O;
`SigningStateFile` reads and writes the file atomically (write, fsync, rename) and `StateSaver`
saves at a bounded rate (every SAVE_PERIOD_S, not per packet) and once more at the end.
Both programs use it (companion/link.py, sitl_plant/cli.py), each with its own file.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import threading
from pathlib import Path

FORMAT = "mavlink-signing-state"
VERSION = 1
SAVE_PERIOD_S = 1.0
UNITS_PER_S = 100_000                 # the signing timestamp's unit: 10 us
MARGIN = int(SAVE_PERIOD_S * UNITS_PER_S)
MAX_KEYS = 16                         # entries a file keeps (the most recently saved)
MAX_STREAMS = 4096                    # streams an entry may hold
MAX_TIMESTAMP = (1 << 48) - 1


class SigningStateError(ValueError):
    """A state file that cannot be used; the text names the file and the problem."""


def key_fingerprint(key: bytes) -> str:
    """The name of a key's entry: 16 hex digits of a SHA-256 of the key (the key itself, or any
    part of it, is never stored)."""
    return hashlib.sha256(b"mavwire signing state\x00" + bytes(key)).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class SavedSigning:
    """One key's signing state: our timestamp; {(link id, system, component): (its last
    timestamp, our timestamp when we accepted it)}; written at a clean exit or not."""
    timestamp: int
    streams: dict
    clean: bool


def restore(saved: SavedSigning | None, now: int, margin: int = MARGIN) -> tuple:
    """(our start timestamp, {stream: (the newest timestamp refused, our timestamp it stands
    for)}) after a restart (see the module docstring). The second keeps the sender's clock
    offset, so a stream still silent at the next save is judged from when it really sent."""
    if saved is None:
        return now, {}
    floors = {}
    for stream, (ts, seen_at) in saved.streams.items():
        extra = 0 if saved.clean else max(0, saved.timestamp - seen_at) + margin
        floor = min(ts + extra, MAX_TIMESTAMP)   # after a crash: its clock then, at most
        floors[stream] = (floor, seen_at + (floor - ts))
    return max(saved.timestamp + margin, now), floors


def encode(entries: dict) -> str:
    """{fingerprint: SavedSigning} -> the file's JSON text (the last MAX_KEYS entries)."""
    keep = list(entries.items())[-MAX_KEYS:]
    return json.dumps({"format": FORMAT, "version": VERSION, "keys": {
        fp: {"timestamp": e.timestamp, "clean": e.clean,
             "streams": [[*s, ts, seen] for s, (ts, seen) in sorted(e.streams.items())]}
        for fp, e in keep}}, indent=1) + "\n"


def _int(v, lo: int, hi: int, what: str) -> int:
    if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
        raise SigningStateError(f"{what} must be an integer in {lo}..{hi}")
    return v


def decode(text: str) -> dict:
    """The file's text -> {fingerprint: SavedSigning}; SigningStateError naming what is wrong."""
    try:
        d = json.loads(text)
    except ValueError:
        raise SigningStateError("not JSON") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise SigningStateError(f"not a {FORMAT} file")
    if d.get("version") != VERSION:
        raise SigningStateError(f"version {d.get('version')!r}, expected {VERSION}")
    keys = d.get("keys")
    if not isinstance(keys, dict) or len(keys) > MAX_KEYS:
        raise SigningStateError(f"keys must be a mapping of at most {MAX_KEYS} entries")
    out = {}
    for fp, e in keys.items():
        if not (isinstance(fp, str) and len(fp) == 16 and all(c in "0123456789abcdef" for c in fp)):
            raise SigningStateError("an entry's name must be 16 lower-case hex digits")
        if not isinstance(e, dict) or not isinstance(e.get("clean"), bool):
            raise SigningStateError(f"entry {fp}: expected timestamp, clean, streams")
        streams = e.get("streams")
        if not isinstance(streams, list) or len(streams) > MAX_STREAMS:
            raise SigningStateError(f"entry {fp}: streams must be a list of at most {MAX_STREAMS}")
        st = {}
        for s in streams:
            if not isinstance(s, list) or len(s) != 5:
                raise SigningStateError(f"entry {fp}: a stream is [link id, system, component, "
                                        f"timestamp, accepted at]")
            link, sysid, comp = (_int(v, 0, 255, f"entry {fp}: a stream's ids") for v in s[:3])
            st[(link, sysid, comp)] = tuple(_int(v, 0, MAX_TIMESTAMP, f"entry {fp}: a timestamp")
                                            for v in s[3:])
        out[fp] = SavedSigning(_int(e.get("timestamp"), 0, MAX_TIMESTAMP, f"entry {fp}: timestamp"),
                               st, e["clean"])
    return out


# ----------------------------------------------------------------------------- the file
class SigningStateFile:
    """The state file at `path` (created on the first save; a missing file is a first start)."""

    def __init__(self, path):
        self.path = Path(path)
        self._lock = threading.Lock()

    def _read(self) -> dict:
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return {}
        except (OSError, UnicodeDecodeError) as exc:
            raise SigningStateError(f"signing state {self.path}: cannot read it: "
                                    f"{getattr(exc, 'strerror', None) or exc}") from None
        try:
            return decode(text)
        except SigningStateError as exc:
            raise SigningStateError(f"signing state {self.path}: {exc} (delete it to start "
                                    f"afresh: replays of the last minute are then accepted)") from None

    def load(self, fingerprint: str) -> SavedSigning | None:
        """The saved state of the key with this fingerprint (`key_fingerprint`), None if there
        is none (SigningStateError: a bad file)."""
        return self._read().get(fingerprint)

    def save(self, fingerprint: str, state: SavedSigning) -> None:
        """Store this key's state, keeping the other keys' (atomic: a crash leaves the old file
        or the new one, never half of one). Raises OSError or SigningStateError."""
        with self._lock:
            try:
                entries = self._read()
            except SigningStateError:
                entries = {}                  # ours replaces what could not be read
            entries.pop(fingerprint, None)
            entries[fingerprint] = state               # the most recent last: MAX_KEYS keeps it
            tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as f:
                    f.write(encode(entries))
                    f.flush()
                    os.fsync(f.fileno())
                os.replace(tmp, self.path)
            except BaseException:
                try:
                    os.unlink(tmp)
                except OSError:
                    pass
                raise
            try:                              # the rename itself survives a power cut
                dfd = os.open(self.path.parent, os.O_RDONLY)
                try:
                    os.fsync(dfd)
                finally:
                    os.close(dfd)
            except OSError:
                pass


class StateSaver:
    """Saves a SigningGuard's state to a SigningStateFile every period_s (a daemon thread) and
    once more, marked clean, at stop(). A failed save is reported once through on_error(text)
    and retried at the next period; flying never depends on it."""

    def __init__(self, guard, state_file: SigningStateFile, period_s: float = SAVE_PERIOD_S,
                 on_error=None):
        self.guard, self.file, self.period_s = guard, state_file, period_s
        self.on_error = on_error
        self.saves = 0
        self.error: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="signing-state", daemon=True)

    def start(self) -> "StateSaver":
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.save(clean=False)

    def save(self, clean: bool) -> bool:
        try:
            self.file.save(self.guard.fingerprint, self.guard.snapshot(clean))
        except (OSError, SigningStateError) as exc:
            if self.error is None:
                self.error = (f"signing state {self.file.path} not saved: "
                              f"{getattr(exc, 'strerror', None) or exc}")
                if self.on_error is not None:
                    self.on_error(self.error)
            return False
        self.saves += 1
        return True

    def stop(self) -> bool:
        """End the periodic saves and save once more (clean). Idempotent; True if saved."""
        if self._stop.is_set():
            return False
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        return self.save(clean=True)
