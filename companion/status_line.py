"""The one-line live status a terminal shows while a flight runs (companion sitl / fly)."""
from __future__ import annotations

import sys
import threading
import time


class StatusLine:
    """One line on a terminal, rewritten in place twice a second while a flight runs:
    vehicle time, mission phase, speed against real time. Silent when stream is not a TTY
    (pipes, logs, CI), so scripted output stays the results alone."""

    PERIOD_S = 0.5

    def __init__(self, loop, stream=None):
        self.loop = loop
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._stop = threading.Event()
        self._thread = None
        self._last = (time.monotonic(), 0.0)

    def text(self, now: float | None = None) -> str:
        loop = self.loop
        now = time.monotonic() if now is None else now
        s = loop.last_sample
        t = s.t_s if s is not None else 0.0
        wall0, t_prev = self._last
        speed = (t - t_prev) / (now - wall0) if now > wall0 else 0.0
        self._last = (now, t)
        mission = f"mission {t - loop.t0:5.1f} s, " if loop.t0 is not None else ""
        return (f"vehicle time {t:6.1f} s, {mission}phase {loop.phase}, "
                f"{speed:4.2f}x real time")

    def show(self, text: str) -> None:
        if self.enabled:
            self.stream.write("\r\033[K" + text)
            self.stream.flush()

    def _run(self) -> None:
        while not self._stop.wait(self.PERIOD_S):
            self.show(self.text())

    def start(self) -> "StatusLine":
        if self.enabled:
            self._last = (time.monotonic(), 0.0)
            self._thread = threading.Thread(target=self._run, name="status", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)

    def clear(self) -> None:
        if self.enabled:
            self.stream.write("\r\033[K")
            self.stream.flush()


