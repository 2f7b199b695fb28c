"""A console whose reader goes away (`| head`): output is dropped, the program goes on and exits
as it would have, with no BrokenPipeError traceback (mavwire/pipe_guard.py)."""
from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

from mavwire.pipe_guard import PipeGuard


class Pipe(io.StringIO):
    """A stream whose reader leaves after `room` characters."""

    def __init__(self, room):
        super().__init__()
        self.room = room

    def write(self, text):
        if self.tell() + len(text) > self.room:
            raise BrokenPipeError(32, "Broken pipe")
        return super().write(text)


def test_writes_pass_until_the_reader_goes_then_are_dropped_without_an_error():
    pipe = Pipe(room=10)
    g = PipeGuard(pipe)
    assert g.write("12345") == 5 and not g.reader_gone
    assert g.write("678901234") == 9 and g.reader_gone          # the pipe broke: dropped
    assert g.write("more") == 4
    g.flush()
    assert pipe.getvalue() == "12345"
    assert g.getvalue() == "12345"                              # the rest is the wrapped stream's


def _into_a_closed_pipe(cmd):
    """Run cmd with stdout a pipe whose reader has already gone (`| head` that has quit)."""
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run(cmd, stdout=w, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    return p.returncode, p.stderr


def test_sitl_plant_params_into_a_closed_pipe_ends_quietly():
    code, err = _into_a_closed_pipe([sys.executable, "-m", "sitl_plant", "params", "--scenario", "scenario3"])
    assert code == 0 and "Traceback" not in err and "BrokenPipe" not in err, err


def test_companion_review_into_a_closed_pipe_ends_quietly():
    log = Path(__file__).parent / "data" / "flightlog_json_v1.mcap"
    code, err = _into_a_closed_pipe([sys.executable, "-m", "companion", "review", str(log)])
    assert code == 0 and "Traceback" not in err and "BrokenPipe" not in err, err
