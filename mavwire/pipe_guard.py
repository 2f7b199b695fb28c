"""A console stream whose reader may go away (`companion review LOG | head`, quitting `less`).

Writes go through until the pipe breaks (EPIPE). After that they are dropped, and the file
descriptor is pointed at /dev/null, so the interpreter's last flush at exit finds nothing to
complain about. The program carries on and ends as it would have. A flight never stops because
nobody reads its console: closing the terminal's pipe must not bring a vehicle down, so a
SIGPIPE death or a BrokenPipeError out of a print in the flight loop are both wrong.
"""
from __future__ import annotations

import os
import sys


class PipeGuard:
    """Wraps a text stream (sys.stdout, sys.stderr). `reader_gone` turns True at the first EPIPE."""

    def __init__(self, stream):
        self._stream = stream
        self.reader_gone = False

    def write(self, text: str) -> int:
        if not self.reader_gone:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._gone()
        return len(text)

    def flush(self) -> None:
        if not self.reader_gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._gone()

    def _gone(self) -> None:
        self.reader_gone = True
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):   # no descriptor (a StringIO): nothing to flush
            pass

    def __getattr__(self, name):          # isatty, fileno, encoding, ...: the wrapped stream's
        return getattr(self._stream, name)


def guard_console() -> None:
    """Wrap sys.stdout and sys.stderr (once) in PipeGuard: a program's entry point calls this."""
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, PipeGuard):
            setattr(sys, name, PipeGuard(stream))
