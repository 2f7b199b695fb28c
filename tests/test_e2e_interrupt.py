"""End to end: Ctrl-C (SIGINT) in the middle of a SITL flight lands, disarms and closes the log cleanly.

`companion sitl` and the plant run as separate processes over real UDP. The test waits (by reading the
growing, still-open log) until the vehicle is above 1 m, then sends SIGINT to the companion only.
"""
import glob
import signal
import subprocess
import sys
import time

from companion.flightlog import FlightLogError, open_log


def _airborne(path) -> bool:
    """The growing log already shows the vehicle above 1 m (read with the crash-tolerant reader)."""
    try:
        z = open_log(path).arrays("/vehicle/state", ["pos_ned.z"])["pos_ned.z"]
    except (FlightLogError, OSError, KeyError):
        return False
    return len(z) > 0 and z.min() < -1.0


def test_sigint_in_flight_lands_disarms_and_closes_the_log(tmp_path):
    # 1 kHz, not 250 Hz: at 250 Hz lockstep now flies the whole 92 s mission in ~16 s wall (5.8x),
    # faster than this loop's re-reads of the growing log noticed the vehicle in the air
    p = subprocess.Popen([sys.executable, "-m", "companion", "sitl", "--mission", "paper", "--scenario",
                          "scenario1", "--controller", "adrc", "--rate-hz", "1000", "--log-dir", str(tmp_path)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = None
        end = time.monotonic() + 60
        while time.monotonic() < end and p.poll() is None:
            logs = glob.glob(str(tmp_path / "*.mcap"))
            if logs and _airborne(logs[0]):
                path = logs[0]
                break
            time.sleep(0.3)
        assert path is not None, "the vehicle never took off"
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 1, out + err          # an interrupted flight is not a completed one
    assert "Traceback" not in err and "landing" in err
    log = open_log(path)
    assert log.complete                           # finish() ran: summary and index written
    events = [m["message"] for _, m in log.messages("/events")]
    assert any("interrupted by the user" in e for e in events)
    assert any("AUTO.LAND accepted" in e for e in events), "\n".join(events)
    assert any(e == "disarmed" for e in events), events
    z = log.arrays("/vehicle/state", ["pos_ned.z"])["pos_ned.z"]
    assert z.min() < -0.5 and z[-1] > -0.1        # it was in the air and ended on the ground
