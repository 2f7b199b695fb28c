"""End to end: `companion fly` (realtime pacing) against a separately started realtime plant.

Two processes, real UDP on 127.0.0.1: the plant as an external autopilot would be, the companion in
its aircraft mode (monotonic-clock pacing, udpin). A --duration limit ends the mission in the air:
the companion hands over to AUTO.LAND and disarms on touchdown.
"""
import re
import subprocess
import sys

from companion.flightlog import open_log
from netutil import free_port




def test_fly_realtime_against_an_external_plant_lands_after_duration(tmp_path):
    port = free_port()
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover", "--realtime",
                              "--rate-hz", "500", "--connect", f"udpout:127.0.0.1:{port}"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        p = subprocess.run([sys.executable, "-m", "companion", "fly", "--connect", f"udpin:127.0.0.1:{port}",
                            "--mission", "hover-step", "--controller", "adrc", "--rate-hz", "250", "--autonomous", "always",
                            "--duration", "6", "--log-dir", str(tmp_path)],
                           capture_output=True, text=True, timeout=90)
    finally:
        plant.terminate()
        plant_out = plant.communicate(timeout=20)[0]
    assert p.returncode == 0, p.stdout + p.stderr + plant_out
    path = re.search(r"^flight log: (.+\.mcap)$", p.stdout, re.M).group(1)
    log = open_log(path)
    assert log.complete and log.metadata["run"]["loop_mode"] == "realtime"
    events = [m["message"] for _, m in log.messages("/events")]
    order = ["OFFBOARD accepted", "arm accepted", "flight duration 6 s reached", "AUTO.LAND accepted",
             "disarmed"]
    at = 0
    for needle in order:   # each event occurs, in this order
        at = next((i for i in range(at, len(events)) if needle in events[i]), None)
        assert at is not None, (needle, events)
    st = log.arrays("/vehicle/state", ["pos_ned.z"])
    assert st["pos_ned.z"].min() < -1.5 and st["pos_ned.z"][-1] > -0.1   # flew, then landed
    # realtime: one step per new sample at 250 Hz (vehicle time); allow for a loaded shared machine
    rate = (len(st["t"]) - 1) / (st["t"][-1] - st["t"][0])
    assert 125 < rate <= 251, rate
