"""Helpers shared by the tests that use real sockets and processes (not a test module)."""
import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

RELAY = str(Path(__file__).with_name("mav_relay.py"))


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port on 127.0.0.1 that is free right now (UDP by default, socket.SOCK_STREAM for TCP)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_process(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout_s: float = 5.0) -> None:
    """Ask a child process to stop with sig; kill it if it does not within timeout_s."""
    if proc.poll() is not None:
        return
    proc.send_signal(sig)
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class Relay:
    """The test's end of tests/mav_relay.py (plant <-> companion over UDP): `cmd("drop" | "pass" |
    "status")`, `wait_for(cond, timeout_s, what)` on the vehicle as the autopilot reports it."""

    def __init__(self, listen_port, companion_port):
        self.p = subprocess.Popen([sys.executable, RELAY, str(listen_port), str(companion_port)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert json.loads(self.p.stdout.readline())["ready"]

    def cmd(self, c):
        self.p.stdin.write(c + "\n")
        self.p.stdin.flush()
        return json.loads(self.p.stdout.readline())

    def wait_for(self, cond, timeout_s, what):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            st = self.cmd("status")
            if cond(st):
                return st
            time.sleep(0.05)
        raise AssertionError(f"{what} not seen within {timeout_s} s: {st}")

    def close(self):
        if self.p.poll() is None:
            try:
                self.cmd("quit")
            except (OSError, ValueError):
                pass
        stop_process(self.p)
