"""The flood of issue 6, end to end: during a lockstep `companion fly` against a separately started
plant, a third process (tests/mav_flood.py, seeded) floods the companion's UDP port with random
bytes, truncated and corrupted frames, NaN/inf ATTITUDE and LOCAL_POSITION_NED claiming system 1
component 1, and ATTITUDE from another system. The flight must complete in control, and the
companion's counters must show what it dropped."""
import json
import re
import subprocess
import sys
from pathlib import Path

from netutil import free_port, stop_process

FLOOD = str(Path(__file__).with_name("mav_flood.py"))


def test_a_seeded_flood_during_a_lockstep_flight_is_dropped_and_counted_and_the_flight_completes(tmp_path):
    port = free_port()
    comp = subprocess.Popen([sys.executable, "-m", "companion", "fly", "--connect", f"udpin:127.0.0.1:{port}",
                             "--lockstep", "--mission", "hover-step", "--controller", "frbfnn-adrc",
                             "--rate-hz", "250", "--scenario", "hover", "--autonomous", "always", "--log-dir", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover", "--lockstep",
                              "--rate-hz", "250", "--connect", f"udpout:127.0.0.1:{port}"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    flood = subprocess.Popen([sys.executable, FLOOD, str(port), "6", "1000"], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        assert json.loads(flood.stdout.readline())["ready"]
        out, err = comp.communicate(timeout=180)
        flood.stdin.write("stop\n")
        flood.stdin.flush()
        sent = json.loads(flood.stdout.readline())
    finally:
        for p in (comp, plant, flood):
            stop_process(p)
    assert comp.returncode == 0, out + err
    assert "Traceback" not in err
    assert re.search(r"^end: mission complete", out, re.M), out
    row = [l for l in out.splitlines() if l.startswith("hover")]
    assert row and row[0].rstrip().endswith("yes"), out
    link = re.search(r"^link: (\d+) messages received \((\d+) bad, (\d+) from other systems\).*"
                     r"rejected: (.*)$", out, re.M)
    assert link, out
    bad, other = int(link.group(2)), int(link.group(3))
    rejected = dict((k.strip(), int(n)) for n, k in re.findall(r"(\d+) ([a-z ]+)", link.group(4)))
    # every NaN/inf sample claiming the autopilot is refused (the ones the flood sent while the
    # companion was listening: all but those after it exited, so at most what was sent)
    assert 0.5 * sent["attitude_nan"] <= rejected.get("attitude value", 0) <= sent["attitude_nan"], (sent, rejected)
    assert 0.5 * sent["position_nan"] <= rejected.get("position value", 0) <= sent["position_nan"], (sent, rejected)
    assert rejected.get("handler error", 0) == 0, rejected
    assert other >= 0.5 * sent["other_system"], (sent, other)
    # random bytes, truncated and corrupted frames: bad data (a random datagram may hold no frame start)
    assert bad >= 0.5 * (sent["truncated"] + sent["corrupted"]), (sent, bad)
    print(f"\nFLOOD sent {sent}; companion: bad data {bad}, other systems {other}, rejected {rejected}")
