"""End to end: the companion's health reports, seen from outside. Plant, UDP relay, companion and an
independent pymavlink listener are four processes; the relay copies what the companion sends to
the listener's own port (what PX4 forwards to a ground station). The flight is made to degrade on
purpose (a deadline every step misses), so a degraded report must appear as well as the
lifecycle ones. The companion runs as under systemd: NOTIFY_SOCKET is a real unix datagram socket
here, WATCHDOG_USEC set; READY=1, the loop's WATCHDOG=1 feeds and STOPPING=1 must arrive."""
import json
import os
import re
import socket
import subprocess
import sys
import threading
from pathlib import Path

from companion.flightlog import open_log
from netutil import free_port, stop_process

HERE = Path(__file__).parent


def test_health_statustexts_reach_an_independent_listener_and_systemd_is_notified(tmp_path):
    plant_port, companion_port, listen_port = free_port(), free_port(), free_port()
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify.sock"))
    notify.settimeout(0.2)
    notes, reading = [], threading.Event()

    def read_notes():       # as systemd does: at once (the socket queues only ~10 datagrams)
        while not reading.is_set():
            try:
                notes.append(notify.recv(4096).decode())
            except socket.timeout:
                pass
    reader = threading.Thread(target=read_notes, daemon=True)
    reader.start()
    cfg = tmp_path / "degrade.yaml"
    cfg.write_text("loop:\n  deadline_fraction: 1.0e-6\n")
    listener = subprocess.Popen([sys.executable, str(HERE / "mav_listen.py"), str(listen_port)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    relay = subprocess.Popen([sys.executable, str(HERE / "mav_relay.py"), str(plant_port),
                              str(companion_port), str(listen_port)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover", "--realtime",
                              "--rate-hz", "250", "--connect", f"udpout:127.0.0.1:{plant_port}"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert json.loads(listener.stdout.readline()) == {"ready": True}
        assert json.loads(relay.stdout.readline()) == {"ready": True}
        env = {**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": "2000000"}
        p = subprocess.run([sys.executable, "-m", "companion", "fly", "--connect",
                            f"udpin:127.0.0.1:{companion_port}", "--config", str(cfg),
                            "--mission", "hover-step", "--rate-hz", "250", "--duration", "4", "--autonomous", "always",
                            "--log-dir", str(tmp_path)],
                           capture_output=True, text=True, timeout=90, env=env)
    finally:
        stop_process(plant, timeout_s=20)
        relay.stdin.close()
        stop_process(relay)
        heard = [json.loads(ln) for ln in listener.communicate(input="", timeout=10)[0].splitlines()]
        reading.set()
        reader.join(2.0)
        notify.close()
    assert p.returncode == 0, p.stdout + p.stderr
    texts = [h["statustext"] for h in heard if "statustext" in h]
    expected = ["companion: started (frbfnn-adrc, torque)", "companion: controller active",
                "companion: deadline misses 100% > 5%", "companion: controller inactive",
                "companion: flight over: duration reached"]
    for e in expected:
        assert any(t.startswith(e) for t in texts), (e, texts)
    assert texts.index("companion: started (frbfnn-adrc, torque)") == 0
    assert texts[-1] == "companion: flight over: duration reached"
    # HEARTBEAT system_status: BOOT while connecting, STANDBY before the mission, CRITICAL once degraded
    statuses = [h["system_status"] for h in heard if "system_status" in h]
    assert statuses[0] in (1, 3) and 3 in statuses and 5 in statuses, statuses
    assert statuses.index(3) < statuses.index(5), statuses
    # the same reports on stderr (the journal) and in the flight log
    for e in expected:
        assert e in p.stderr, (e, p.stderr)
    path = re.search(r"^flight log: (.+\.mcap)$", p.stdout, re.M).group(1)
    events = [m["message"] for _, m in open_log(path).messages("/events")]
    assert any(ev.startswith("health: companion: deadline misses") for ev in events), events
    # systemd: READY=1 before any watchdog feed, fed while flying (>= 1 per s over ~8 s of loop),
    # STOPPING=1 after the last feed
    ready_at = next(i for i, n in enumerate(notes) if n.startswith("READY=1"))
    assert "WATCHDOG=1" not in notes[:ready_at], notes
    assert sum(n == "WATCHDOG=1" for n in notes) >= 5, notes
    stop_at = next(i for i, n in enumerate(notes) if n.startswith("STOPPING=1"))
    assert "WATCHDOG=1" not in notes[stop_at:], notes
