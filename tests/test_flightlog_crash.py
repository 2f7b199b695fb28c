"""A SIGKILLed writer loses at most about one flush interval of data."""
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
    print("ready", flush=True)
    while True:  # a 250 Hz loop whose vehicle time is its own elapsed time
        t = time.monotonic() - t0
        w.vehicle_state(t, (1, 0, 0, 0), (0, 0, 0), (0, 0, -2), (0, 0, 0), (0, 0, 0))
        w.timing(t, 0.004, 0.0001, 0)
        time.sleep(0.004)
""")


def test_sigkill_loses_at_most_about_one_flush_interval(tmp_path):
    path = tmp_path / "crash.mcap"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(3.0)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    log = open_log(path)
    assert not log.complete
    assert log.metadata["run"] == {"scenario": "crash"}
    t = [t for t, _ in log.messages("/vehicle/state")]
    assert t and t[-1] >= 3.0 - 1.5        # the last ~1 s may be lost, no more
    assert t == sorted(t) and t[0] < 0.1
