"""A flight's /tick stream as one short fingerprint: equal digests mean the same flight, tick for
tick, less the wall-clock timing field (period and compute time of each step), which is the only
part of a lockstep flight that depends on the machine (docs/results.md "Reproducibility")."""
from __future__ import annotations

import hashlib

WALL_CLOCK_FIELDS = ("timing",)


def _tick_bytes(t, m) -> bytes:
    return repr((t, {k: v for k, v in m.items() if k not in WALL_CLOCK_FIELDS})).encode()


def tick_digest(log, limit: int | None = None) -> tuple[int, str]:
    """(ticks, first 16 hex digits of the sha256 of every tick less its wall-clock fields); with
    ``limit``, the sha256 covers only the first ``limit`` ticks (the count is still all of them)."""
    h = hashlib.sha256()
    n = 0
    for t, m in log.messages("/tick"):
        if limit is None or n < limit:
            h.update(_tick_bytes(t, m))
        n += 1
    return n, h.hexdigest()[:16]


def tick_checkpoints(log, every: int) -> list[tuple[float, str]]:
    """Where a stream first departs from another: (vehicle time s, first 8 hex digits of the
    running sha256) after every ``every`` ticks, over the same bytes as tick_digest."""
    h = hashlib.sha256()
    out = []
    n = 0
    for t, m in log.messages("/tick"):
        h.update(_tick_bytes(t, m))
        n += 1
        if n % every == 0:
            out.append((t, h.hexdigest()[:8]))
    return out
