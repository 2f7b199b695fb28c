"""End to end, MAVLink 2 signing: separate processes over real UDP on 127.0.0.1.

- `companion sitl --signing` flies a lockstep hover-step with a fresh key handed to the plant;
- with a known key (`--signing-key HEX`), the key appears nowhere in the MCAP (raw file, every
  decoded message, metadata, attachments) nor in the output;
- a third process without the key, with a wrong key, or replaying a captured genuine packet
  cannot arm, change mode or send setpoints: counted by kind, said in STATUSTEXT;
- a captured ARM replayed to a plant restarted with its --signing-state file (after a clean
  stop, after a SIGKILL) is refused and counted; without the file it is obeyed.
"""
import json
import re
import select
import socket
import subprocess
import sys
import time

from mcap.reader import make_reader

from companion.mav import mavlink
from mavwire.signing import enable
from netutil import free_port, stop_process

KEY_HEX = "c4e1f07a93b25d68e0a7f41c39d6b28e5f0a1c7d3e9b4a6f8021d5c7e3b9f4a1"
KEY = bytes.fromhex(KEY_HEX)
FLIGHT = ["--rate-hz", "250", "--mission", "hover-step", "--scenario", "hover", "--controller", "adrc"]
LINK_LINE = re.compile(r"^link: .*; signed, rejected: (\d+) unsigned, (\d+) badly signed, (\d+) replayed$", re.M)


def _fly(tmp_path, *extra):
    p = subprocess.run([sys.executable, "-m", "companion", "sitl", *extra, *FLIGHT, "--log-dir", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    path = re.search(r"^flight log: (.+\.mcap)$", p.stdout, re.M).group(1)
    return p, path


def _decoded(path):
    """Every byte string the MCAP holds once decompressed: messages, metadata, attachments."""
    with open(path, "rb") as f:
        r = make_reader(f)
        out = [m.data for _, _, m in r.iter_messages()]
        f.seek(0)
        out += [json.dumps(md.metadata).encode() for md in make_reader(f).iter_metadata()]
        f.seek(0)
        out += [a.data + a.name.encode() for a in make_reader(f).iter_attachments()]
    return out


def test_companion_sitl_signing_flies_a_signed_lockstep_hover_step(tmp_path):
    from companion.flightlog import open_log
    p, path = _fly(tmp_path, "--signing")
    assert LINK_LINE.search(p.stdout).groups() == ("0", "0", "0"), p.stdout
    log = open_log(path)
    assert log.complete and log.metadata["run"]["signing"] == "on"
    assert "--signing-key @/dev/fd/" in log.metadata["run"]["plant_command"]   # a pipe, not the key
    plant = log.attachments["plant_output.txt"].decode()
    assert ", signed," in plant
    assert ("signing_rejected_unsigned=0 signing_rejected_bad_signature=0 signing_rejected_replay=0"
            in plant), plant
    assert "signing_key: <redacted>" in log.attachments["config.yaml"].decode()


def test_the_key_appears_nowhere_in_the_log_or_the_output(tmp_path):
    p, path = _fly(tmp_path, "--signing-key", KEY_HEX)
    assert LINK_LINE.search(p.stdout), p.stdout
    needles = [KEY_HEX.encode(), KEY_HEX.upper().encode(), KEY, KEY_HEX[:16].encode(), KEY_HEX[-16:].encode()]
    raw = open(path, "rb").read()
    blobs = _decoded(path)
    assert len(blobs) > 1000          # the flight's messages were read back
    for n in needles:
        assert n not in raw
        assert not any(n in b for b in blobs)
        assert n.decode(errors="replace") not in p.stdout + p.stderr
    assert not list(tmp_path.glob("*.plant.txt"))        # nothing left beside the log
    # but the signing state of each program (mavwire/signing_state.py), without the key
    states = sorted(tmp_path.glob("signing-state*.json"))
    assert [f.name for f in states] == ["signing-state-plant.json", "signing-state.json"]
    for f in states:
        assert not any(n in f.read_bytes() for n in needles)
        assert json.loads(f.read_text())["keys"]             # one entry: this key's


ATTACKER = r"""
import json, os, socket, sys, threading, time
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink
port, replay_hex, wrong_hex = int(sys.argv[1]), sys.argv[2], sys.argv[3]
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", 0))
dest = ("127.0.0.1", port)
seen = {"texts": [], "acks": [], "armed": []}
done = threading.Event()

def listen():
    # the plant's udpin sends to every client, so this process hears its answers too
    rx = mavlink.MAVLink(None, 1, 191)
    rx.robust_parsing = True
    sock.settimeout(0.05)
    while not done.is_set():
        try:
            data, _ = sock.recvfrom(4096)
        except socket.timeout:
            continue
        for m in rx.parse_buffer(data) or ():
            t = m.get_type()
            if t == "STATUSTEXT":
                seen["texts"].append(m.text)
            elif t == "COMMAND_ACK":
                seen["acks"].append(m.command)
            elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
                seen["armed"].append(bool(m.base_mode & 128))

def burst(m):
    # force-arm, DO_SET_MODE OFFBOARD, 5 torque setpoints: 7 messages
    sock.sendto(m.command_long_encode(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0).pack(m), dest)
    sock.sendto(m.command_long_encode(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0).pack(m), dest)
    for k in range(5):
        sock.sendto(m.set_actuator_control_target_encode(k * 1000, 0, 1, 1, [0, 0, 0, 0.9, 0, 0, 0, 0]).pack(m), dest)

th = threading.Thread(target=listen)
th.start()
unsigned = mavlink.MAVLink(None, 1, 191)
burst(unsigned)
time.sleep(1.5)                      # the plant says why at most once per (simulated) second
wrong = mavlink.MAVLink(None, 1, 191)
wrong.signing.secret_key, wrong.signing.sign_outgoing = bytes.fromhex(wrong_hex), True
wrong.signing.timestamp = int((time.time() - 1420070400) * 100000)
burst(wrong)
time.sleep(1.5)
for _ in range(3):
    sock.sendto(bytes.fromhex(replay_hex), dest)
    time.sleep(0.05)
time.sleep(1.0)
done.set()
th.join()
print(json.dumps(seen))
"""


class Signer:
    """The genuine companion: signs with the key, talks to the plant's udpin port."""

    def __init__(self, port, component=191):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dest = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, 1, component)
        self.mav.robust_parsing = True
        enable(self.mav, KEY)
        self.texts = []

    def send(self, msg):
        data = msg.pack(self.mav)
        self.sock.sendto(data, self.dest)
        return data

    def wait(self, pred, timeout_s=5.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            r, _, _ = select.select([self.sock], [], [], 0.1)
            if not r:
                continue
            data, _ = self.sock.recvfrom(4096)
            for m in self.mav.parse_buffer(data) or ():
                if m.get_type() == "STATUSTEXT":
                    self.texts.append(m.text)
                if pred(m):
                    return m
        raise AssertionError("timed out")

    def command(self, *args):
        data = self.send(self.mav.command_long_encode(1, 1, args[0], 0, *args[1:], *[0] * (7 - len(args[1:]))))
        ack = self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == args[0])
        return ack.result, data


def test_a_third_process_without_the_key_cannot_arm_set_mode_or_send_setpoints(tmp_path):
    keyfile = tmp_path / "key"
    keyfile.write_text(KEY_HEX)
    keyfile.chmod(0o600)
    port = free_port()
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover", "--realtime",
                              "--rate-hz", "250", "--connect", f"udpin:127.0.0.1:{port}",
                              "--signing-key", f"@{keyfile}"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    signer = Signer(port)
    try:
        hb = None
        for _ in range(50):              # until the plant has started and knows us
            signer.send(signer.mav.heartbeat_encode(18, 8, 0, 0, 4))
            try:
                hb = signer.wait(lambda m: m.get_type() == "HEARTBEAT", 0.2)
                break
            except AssertionError:
                continue
        assert hb is not None and not hb.base_mode & 128
        # a genuine, signed force-arm is obeyed; capture it for the replay
        result, arm_packet = signer.command(400, 1, 21196)
        assert result == mavlink.MAV_RESULT_ACCEPTED
        signer.wait(lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & 128)
        assert signer.command(400, 0, 21196)[0] == mavlink.MAV_RESULT_ACCEPTED
        signer.wait(lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & 128)
        attack = subprocess.run([sys.executable, "-c", ATTACKER, str(port), arm_packet.hex(), "22" * 32],
                                capture_output=True, text=True, timeout=30)
        assert attack.returncode == 0, attack.stderr
        seen = json.loads(attack.stdout)
        assert seen["armed"] and not any(seen["armed"]), seen        # never armed by the attacker
        assert seen["acks"] == [], seen                                # no command was even answered
        signer.wait(lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & 128)
    finally:
        stop_process(plant)
        signer.sock.close()
    out = plant.stdout.read()
    counters = dict(kv.split("=") for kv in re.search(r"counters (.*)$", out, re.M).group(1).split())
    # 7 messages per kind: force-arm, DO_SET_MODE, 5 setpoints; 3 replays of the captured arm
    assert (counters["signing_rejected_unsigned"], counters["signing_rejected_bad_signature"],
            counters["signing_rejected_replay"]) == ("7", "7", "3"), out
    assert counters["setpoints_received"] == "0" and counters["commands_received"] == "2", out
    texts = seen["texts"]
    for needle in ("signing: unsigned COMMAND_LONG refused (1)", "signing: badly signed COMMAND_LONG refused (1)",
                   "signing: replayed COMMAND_LONG refused (1)"):
        assert needle in texts, (texts, seen)
    assert not [t for t in texts if "SET_ACTUATOR" in t]     # rate-limited: one text per burst


# ----------------------------------------------------------------- replay after a restart
def _plant(port, keyfile, state=None):
    return subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover", "--realtime",
                             "--rate-hz", "250", "--connect", f"udpin:127.0.0.1:{port}",
                             "--signing-key", f"@{keyfile}"]
                            + (["--signing-state", str(state)] if state is not None else []),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _up(port, component=192):
    """A genuine sender of another component (a stream of its own, so the captured one stays
    untouched) once the plant answers it."""
    s = Signer(port, component=component)
    for _ in range(100):
        s.send(s.mav.heartbeat_encode(18, 8, 0, 0, 4))
        try:
            s.wait(lambda m: m.get_type() == "HEARTBEAT", 0.2)
            return s
        except AssertionError:
            continue
    raise AssertionError("the plant never answered")


def _obeyed(s, packet) -> bool:
    """Send the captured packet, then a genuine marker command; True if the plant answered the
    capture (it handles datagrams in order: the marker's ACK comes after any answer to it)."""
    s.sock.sendto(packet, s.dest)
    s.send(s.mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))   # REQUEST_MESSAGE
    acks = []
    s.wait(lambda m: m.get_type() == "COMMAND_ACK" and (acks.append(m.command) or m.command == 512))
    return 400 in acks


def _counters(plant):
    stop_process(plant)
    out = plant.stdout.read()
    return out, dict(kv.split("=") for kv in re.search(r"counters (.*)$", out, re.M).group(1).split())


def test_a_captured_arm_replayed_to_a_restarted_plant_is_refused_with_its_signing_state(tmp_path):
    keyfile = tmp_path / "key"
    keyfile.write_text(KEY_HEX)
    keyfile.chmod(0o600)
    state = tmp_path / "signing-state.json"
    port = free_port()
    # 1. a genuine, signed force-arm is obeyed: captured; disarmed; a clean stop saves the state
    plant = _plant(port, keyfile, state)
    try:
        _up(port)
        genuine = Signer(port)
        result, captured = genuine.command(400, 1, 21196)
        assert result == mavlink.MAV_RESULT_ACCEPTED
        assert genuine.command(400, 0, 21196)[0] == mavlink.MAV_RESULT_ACCEPTED
    finally:
        out, _ = _counters(plant)
    assert f"signing state {state}: none yet" in out
    assert KEY_HEX.encode() not in state.read_bytes() and KEY not in state.read_bytes()
    # 2. restarted from the state: the capture is refused and counted; the genuine sender is
    #    not locked out. A second capture, then SIGKILL: only the periodic save is left
    plant = _plant(port, keyfile, state)
    try:
        marker = _up(port)
        assert not _obeyed(marker, captured)
        genuine = Signer(port)
        result, captured2 = genuine.command(400, 1, 21196)
        assert result == mavlink.MAV_RESULT_ACCEPTED
    finally:
        plant.kill()
        plant.wait()
    out2 = plant.stdout.read()
    assert f"signing state {state}: restored (" in out2 and "clean exit" in out2, out2
    # 3. restarted after the crash: the capture made after the last periodic save is refused
    #    (a marker of a stream never seen: 192's packets within the crash margin are refused too)
    plant = _plant(port, keyfile, state)
    try:
        marker = _up(port, component=193)
        assert not _obeyed(marker, captured2)
        assert not _obeyed(marker, captured)
    finally:
        out3, counters = _counters(plant)
    assert "periodic save" in out3, out3
    assert counters["signing_rejected_replay"] == "2" and counters["commands_received"] == "2", out3
    # 4. the same replay to a plant without the state file is obeyed (what the state prevents)
    plant = _plant(port, keyfile)
    try:
        assert _obeyed(_up(port), captured2)
    finally:
        out4, counters = _counters(plant)
    assert counters["signing_rejected_replay"] == "0", out4
