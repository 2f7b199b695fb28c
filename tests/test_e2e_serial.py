"""End to end over a serial line: plant and companion as separate processes, each opening a
pseudo-terminal as its serial device at 921600 baud, linked by a relay that carries the bytes at
the line's rate (tests/pty_relay.py). A short hover-step flight in lockstep (each tick waits for
its setpoint, so a loaded machine slows the flight instead of failing it), the MCAP log read
back: serial framing (MAVLink frames split across reads), the baud handling of both programs
(the relay reads the speed each side set) and that the streams fit the line."""
import re
import subprocess
import sys

from companion.flightlog import open_log
from pty_relay import PtyRelay

BAUD = 921600


def test_hover_over_a_921600_baud_serial_line(tmp_path):
    relay = PtyRelay(BAUD).start()
    plant_tty, companion_tty = relay.paths
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover",
                              "--lockstep", "--rate-hz", "250", "--connect", f"{plant_tty},{BAUD}"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        p = subprocess.run([sys.executable, "-m", "companion", "fly", "--connect", f"{companion_tty},{BAUD}",
                            "--lockstep", "--autonomous", "always", "--mission", "hover-step", "--rate-hz", "250", "--duration", "6",
                            "--log-dir", str(tmp_path)],
                           capture_output=True, text=True, timeout=90)
    finally:
        plant.terminate()
        plant_out = plant.communicate(timeout=20)[0]
        stats = relay.stats()
        relay.close()
    assert p.returncode == 0, p.stdout + p.stderr + plant_out + str(stats)
    # both programs set the line to 921600 (pymavlink opens at 1200 first, then sets the rate)
    assert stats["last_speed"] == [BAUD, BAUD], stats
    path = re.search(r"^flight log: (.+\.mcap)$", p.stdout, re.M).group(1)
    log = open_log(path)
    assert log.complete and log.metadata["run"]["connection"] == companion_tty
    events = [m["message"] for _, m in log.messages("/events")]
    for needle in ("OFFBOARD accepted", "arm accepted", "flight duration 6 s reached", "disarmed"):
        assert any(needle in e for e in events), (needle, events)
    st = log.arrays("/vehicle/state", ["pos_ned.z"])
    assert st["pos_ned.z"].min() < -1.5 and st["pos_ned.z"][-1] > -0.1   # flew, then landed
    # every byte went through the relay, thousands of frames parsed; pyserial flushes the input
    # queue when it opens the port, so the first frame read may be a partial one (as on a UART
    # opened mid-stream): a few bad frames at most, where broken framing would give hundreds
    got = re.search(r"link: (\d+) messages received \((\d+) bad,", p.stdout)
    received, bad = int(got.group(1)), int(got.group(2))
    assert received > 5000 and bad <= 3 and stats["dropped"] == [0, 0], (p.stdout, stats)
    print(f"serial line: plant->companion {stats['bytes'][0]} B, companion->plant {stats['bytes'][1]} B")
