"""End to end: the lockstep plant that `companion sitl` starts exits when its companion is gone,
even after a SIGKILL that runs none of the companion's cleanup; its output stays beside the
flight log. Both programs are real processes on real UDP sockets."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")   # a zombie has exited; nobody may be left to reap it


def test_sigkill_of_the_companion_stops_its_plant(tmp_path):
    comp = subprocess.Popen([sys.executable, "-m", "companion", "sitl", "--mission", "hover-step",
                             "--scenario", "hover", "--rate-hz", "250", "--log-dir", str(tmp_path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 30
        plant = None
        while time.monotonic() < end and not list(tmp_path.glob("*.mcap")):
            time.sleep(0.05)     # the log opens once the plant's first heartbeat arrived
        plants = [p for p in children(comp.pid)
                  if b"sitl_plant" in Path(f"/proc/{p}/cmdline").read_bytes()]
        assert list(tmp_path.glob("*.mcap")) and len(plants) == 1, "flight did not start"
        plant = plants[0]
        assert running(plant)
        comp.send_signal(signal.SIGKILL)
        comp.wait(5)
        t0 = time.monotonic()
        while running(plant) and time.monotonic() - t0 < 5.0:
            time.sleep(0.05)
        gone_after = time.monotonic() - t0
        # without the watch it would free-run at real time until stopped (it has no end of its own)
        assert not running(plant), "the plant outlived its companion by 5 s"
        assert gone_after < 2.0, gone_after
        out = next(tmp_path.glob("*.plant.txt")).read_text()   # beside the log it belongs to
        assert f"parent process {comp.pid} is gone; stopping" in out
        assert next(tmp_path.glob("*.plant.txt")).stem == next(tmp_path.glob("*.mcap")).stem + ".plant"
    finally:
        if comp.poll() is None:
            comp.kill()
        if plant is not None and running(plant):
            os.kill(plant, signal.SIGKILL)
