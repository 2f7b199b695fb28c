"""Crash safety. Control process killed: the writer process finishes the file from what the ring
holds. Both killed (power loss, kill of the process group): at most about one flush interval
is lost."""
import os
import signal
import subprocess
import sys
import textwrap
import time

from companion.flightlog import open_log

CHILD = textwrap.dedent("""
    import sys, time
    from companion.flightlog import FlightLogWriter
    w = FlightLogWriter(sys.argv[1], {"run": {"scenario": "crash"}}, flush_interval_s=1.0)
    t0 = time.monotonic()
    print("ready", w.pid, flush=True)
    while True:  # a 250 Hz loop whose vehicle time is its own elapsed time
        t = time.monotonic() - t0
        w.vehicle_state(t, (1, 0, 0, 0), (0, 0, 0), (0, 0, -2), (0, 0, 0), (0, 0, 0))
        w.timing(t, 0.004, 0.0001, 0)
        time.sleep(0.004)
""")


def _run_then_kill(path, seconds: float, kill_writer: bool):
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE,
                            text=True)
    try:
        word, pid = proc.stdout.readline().split()
        assert word == "ready"
        time.sleep(seconds)
    finally:
        if kill_writer:
            os.kill(int(pid), signal.SIGKILL)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return int(pid)


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_sigkill_of_both_loses_at_most_about_one_flush_interval(tmp_path):
    path = tmp_path / "crash.mcap"
    _run_then_kill(path, 3.0, kill_writer=True)
    log = open_log(path)
    assert not log.complete
    assert log.metadata["run"] == {"scenario": "crash"}
    t = [t for t, _ in log.messages("/vehicle/state")]
    assert t and t[-1] >= 3.0 - 1.5        # the last ~1 s may be lost, no more
    assert t == sorted(t) and t[0] < 0.1


def test_sigkill_of_the_control_process_the_writer_finishes_the_file(tmp_path):
    path = tmp_path / "crash.mcap"
    pid = _run_then_kill(path, 2.0, kill_writer=False)
    end = time.monotonic() + 20
    while not _gone(pid) and time.monotonic() < end:   # reaped by init once it has exited
        time.sleep(0.05)
    assert _gone(pid), "the writer process outlived its control process by 20 s"
    log = open_log(path)
    assert log.complete, log.problem                     # footer, summary: the file is whole
    t = [t for t, _ in log.messages("/vehicle/state")]
    assert t and t[-1] >= 2.0 - 0.1                      # everything the ring held
    ends = [m["message"] for _, m in log.messages("/events")]
    assert any("ended without closing the log" in e for e in ends), ends
