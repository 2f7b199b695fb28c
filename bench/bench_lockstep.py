"""Lockstep wire speed: the companion's own link against `python -m sitl_plant run --lockstep` in
a separate process, and the floors it is measured against, between two processes over UDP on
127.0.0.1 (blocking reads; --spin adds busy-polled ones):

- `exchange(...)`: the companion's receive/parse/send path (CompanionLink's reader thread, the
  streams Flight requests, SET_ACTUATOR_CONTROL_TARGET back) with a trivial PD law in place of the
  controller and no flight log, against the real plant (its physics included): us per exchange;
- `pymavlink_floor()`: a bare pymavlink exchange of the same messages (one datagram of the tick's
  state messages, parse_buffer, one setpoint back), no physics: us per round trip;
- `wire_floor()`: the same through the programs' own codec (PacketEncoder, DatagramParser);
- `udp_floor()`: raw UDP datagrams of the same sizes, no MAVLink: us per round trip;
- `tick_codec_us()`: in-process pack/parse of one tick, pymavlink against the programs' codec;
- `signing_us()` (with --signing): in-process signing and checking of one setpoint, pymavlink's own
  signing against the programs' guard (mavwire.signing).

    python bench/bench_lockstep.py [--sim-s 5] [--rate-hz 1000] [--signing] [--n 5000] [--spin]

Prints figures only (no assertions); every function returns its numbers (bench/run.py).
"""
from __future__ import annotations

import argparse
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from companion.link import CompanionLink, ConnectionSpec, request_state_streams  # noqa: E402
from companion.mav import mavlink  # noqa: E402
from mavwire import signing as wire_signing  # noqa: E402
from mavwire.datagram import DatagramParser, PacketEncoder  # noqa: E402
from mavwire.spin_wait import SpinBudget  # noqa: E402

HOVER = 26.8 * 9.8 / 480.0
RP_MAX = 2 * 0.74 / math.sqrt(2) * 120.0
SIGNING_KEY = bytes(range(32))
DEFAULT_SPIN_S = 0.0005      # the spin budget measured against the hand-over (loop.lockstep_spin_s, --lockstep-spin-s)


def _pd(s):
    """Hover at 2 m with a PD law (plain floats; stands in for the controller)."""
    kp, kd = 2.28 * 36 / RP_MAX, 2.28 * 9.6 / RP_MAX
    roll, pitch, yaw = s.euler
    p, q, r = s.rates_frd
    thrust = HOVER * (1 + (1.5 * (s.pos_ned[2] + 2.0) + 2.0 * s.vel_ned[2]) / 9.8) if s.armed else 0.0
    return (-kp * roll - kd * p, -kp * pitch - kd * q, -yaw - r, min(max(thrust, 0.0), 1.0))


def exchange(sim_s: float = 5.0, rate_hz: float = 1000.0, signing: bool = False,
             scenario: str = "hover", spin_s: float | None = DEFAULT_SPIN_S) -> dict:
    """Fly a hover through the companion's link against the plant; measure sim_s vehicle seconds
    once hovering. spin_s: the loop reads its own socket as a lockstep flight with
    loop.lockstep_spin_s > 0 does (CompanionLink.read_sample), busy-polling at most spin_s on both
    sides (0: own reads, blocking);
    None: the reader thread hands each sample over (wait_sample, before issue 7's spin), plant
    blocking. -> {us_per_exchange, cpu_us_per_exchange (this process), sim_s_per_wall_s,
    exchanges, plant: its exit lines, spin: the companion's spin summary}."""
    key = SIGNING_KEY if signing else None
    link = CompanionLink(ConnectionSpec("udpin", host="127.0.0.1", port=0), signing_key=key)
    port = link.conn.port.getsockname()[1]
    link.spec = ConnectionSpec("udpin", host="127.0.0.1", port=port)
    cmd = [sys.executable, "-m", "sitl_plant", "run", "--scenario", scenario, "--lockstep",
           "--rate-hz", str(int(rate_hz)), "--connect", f"udpout:127.0.0.1:{port}",
           "--parent-pid", str(os.getpid()), "--lockstep-spin-s", f"{spin_s or 0.0:g}"]
    budget = SpinBudget(spin_s) if spin_s is not None else None
    if signing:
        cmd += ["--signing-key", SIGNING_KEY.hex()]
    plant = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = {}
    try:
        link.start()
        if not link.wait_heartbeat(20.0):
            raise RuntimeError("no HEARTBEAT from the plant")
        request_state_streams(link, rate_hz)

        def sequence():    # OFFBOARD + arm from another thread (the loop keeps streaming)
            link.set_mode_offboard()
            link.arm(True)
        seq = None
        last, wall0, t0, n, cpu0 = 0, None, None, 0, None
        while True:
            s = link.wait_sample(last, 2.0) if budget is None else link.read_sample(last, 2.0, budget)
            if s is None:
                raise RuntimeError("lockstep stalled")
            last = s.seq
            roll, pitch, yaw, thrust = _pd(s)
            link.send_actuator_controls(s.t_ms * 1000, roll, pitch, yaw, thrust)
            n += 1
            if seq is None and s.t_s >= 0.6:
                seq = threading.Thread(target=sequence, daemon=True)
                seq.start()
            elif wall0 is None and s.armed and s.pos_ned[2] < -1.5 and s.t_s > 4.0:
                wall0, t0, n = time.perf_counter(), s.t_s, 0     # hovering: measure from here
                cpu0 = time.process_time()
            elif wall0 is not None and s.t_s - t0 >= sim_s:
                wall = time.perf_counter() - wall0
                cpu = time.process_time() - cpu0
                out = {"us_per_exchange": 1e6 * wall / n, "cpu_us_per_exchange": 1e6 * cpu / n,
                       "sim_s_per_wall_s": (s.t_s - t0) / wall, "exchanges": n, "z_m": s.pos_ned[2],
                       "spin": budget.summary() if budget is not None else "reader thread"}
                break
    finally:
        link.release_reads()
        link.close()
        plant.terminate()
        text, _ = plant.communicate(timeout=10)
        out["plant"] = " | ".join(line.replace("sitl-plant: ", "") for line in text.splitlines()
                                  if "speed" in line or "lockstep waits" in line or "timeouts" in line)
    return out


# ------------------------------------------------------------------ floors (two bare processes)
def _tick_datagram(mav, t_ms: int) -> bytes:
    """One tick as the plant sends it to the companion (one datagram, the closing message last)."""
    msgs = (mav.local_position_ned_encode(t_ms, 1.0, 2.0, -2.0, 0.1, 0.2, 0.0),
            mav.actuator_output_status_encode(t_ms * 1000, 15, [0.5, 0.5, 0.5, 0.5] + [0.0] * 28),
            mav.attitude_quaternion_encode(t_ms, 1.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.03))
    return b"".join(m.pack(mav) for m in msgs)


def _recv(sock, spin: bool) -> bytes:
    """The next datagram: blocking (the default; on this VM a blocked reader is woken sooner than
    a spinning one gets the CPU back once the cores are shared) or busy-polled."""
    if not spin:
        return sock.recv(65535)
    while True:
        try:
            return sock.recv(65535)
        except BlockingIOError:
            pass


class _Parts:
    def __init__(self):
        self.parts = []

    def write(self, buf):
        self.parts.append(buf)


def _peer(kind: str, port: int, spin: bool) -> None:
    """The far end of a floor: answers each datagram with one tick."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(not spin)
    dest = ("127.0.0.1", port)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    raw = _tick_datagram(mav, 1)
    out = _Parts()
    mav.file = out
    enc = PacketEncoder(mav, (31, 32, 375))
    parse = DatagramParser(mav, (139,)).parse
    act = [0.5, 0.5, 0.5, 0.5] + [0.0] * 28
    sock.sendto(b"hello", dest)
    t_ms = 0
    while True:
        data = _recv(sock, spin)
        if data == b"stop":
            return
        if kind == "udp":
            sock.sendto(raw, dest)
        elif kind == "codec":
            for m in parse(data) or ():
                t_ms = m.time_usec // 1000 + 1
            enc.send(32, t_ms, 1.0, 2.0, -2.0, 0.1, 0.2, 0.0)
            enc.send(375, t_ms * 1000, 15, act)
            enc.send(31, t_ms, 1.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.03)
            sock.sendto(b"".join(out.parts), dest)
            out.parts.clear()
        else:
            for m in mav.parse_buffer(data) or ():
                t_ms = m.time_usec // 1000 + 1
            sock.sendto(_tick_datagram(mav, t_ms), dest)


def _floor(kind: str, n: int, spin: bool) -> float:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    peer = subprocess.Popen([sys.executable, __file__, "--_peer", kind, str(port), "spin" if spin else "block"])
    try:
        sock.settimeout(20.0)
        _, addr = sock.recvfrom(100)
        sock.settimeout(None)
        sock.setblocking(not spin)
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        mav.robust_parsing = True
        setpoint = mav.set_actuator_control_target_encode(0, 0, 1, 1, [0.0] * 8).pack(mav)
        out = _Parts()
        mav.file = out
        enc = PacketEncoder(mav, (139,))
        parse = DatagramParser(mav, (31, 32, 375)).parse
        t0 = None
        for i in range(n + 200):                       # the first 200 warm up
            if i == 200:
                t0 = time.perf_counter()
            if kind == "udp":
                sock.sendto(setpoint, addr)
            elif kind == "codec":
                enc.send(139, i * 1000, 0, 1, 1, (0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0))
                sock.sendto(out.parts.pop(), addr)
            else:
                sock.sendto(mav.set_actuator_control_target_encode(i * 1000, 0, 1, 1, (
                    0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0)).pack(mav), addr)
            data = _recv(sock, spin)
            if kind == "codec":
                parse(data)
            elif kind != "udp":
                mav.parse_buffer(data)
        us = (time.perf_counter() - t0) / n * 1e6
        sock.sendto(b"stop", addr)
    finally:
        try:
            peer.wait(5)
        except subprocess.TimeoutExpired:
            peer.kill()
        sock.close()
    return us


def pymavlink_floor(n: int = 5000, spin: bool = False) -> float:
    """us per round trip: one tick's state messages and one setpoint, each packed and parsed by
    pymavlink (parse_buffer), two processes (blocking reads, or busy-polled with spin)."""
    return _floor("mavlink", n, spin)


def wire_floor(n: int = 5000, spin: bool = False) -> float:
    """us per round trip of the same exchange through the programs' own codec (PacketEncoder,
    DatagramParser), no physics and no control: the wire part of the lockstep floor."""
    return _floor("codec", n, spin)


def udp_floor(n: int = 5000, spin: bool = False) -> float:
    """us per round trip of raw UDP datagrams of the same sizes, two processes."""
    return _floor("udp", n, spin)


def tick_codec_us(n: int = 3000) -> dict:
    """In-process us to pack and to parse one tick's state messages (position, motors, quaternion)
    and one setpoint: pymavlink's encode/pack and parse_buffer against PacketEncoder and
    DatagramParser (the programs' hot path). Best of 3."""

    class Sink:
        def write(self, buf):
            pass
    tx = mavlink.MAVLink(Sink(), srcSystem=1, srcComponent=1)
    enc = PacketEncoder(tx, (31, 32, 375, 139))
    data = _tick_datagram(tx, 5)
    setpoint = tx.set_actuator_control_target_encode(5000, 0, 1, 1, [0.1] * 8).pack(tx)

    def best(fn):
        return _best_us(fn, n)
    rx = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    rx.robust_parsing = True
    fast = DatagramParser(rx, (31, 32, 375, 139)).parse
    act = [0.5, 0.5, 0.5, 0.5] + [0.0] * 28
    return {
        "pack_tick_pymavlink_us": best(lambda i: _tick_datagram(tx, i)),
        "pack_tick_encoder_us": best(lambda i: (enc.send(32, i, 1.0, 2.0, -2.0, 0.1, 0.2, 0.0),
                                                enc.send(375, i * 1000, 15, act),
                                                enc.send(31, i, 1.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.03))),
        "parse_tick_pymavlink_us": best(lambda i: rx.parse_buffer(data)),
        "parse_tick_parser_us": best(lambda i: fast(data)),
        "parse_setpoint_pymavlink_us": best(lambda i: rx.parse_buffer(setpoint)),
        "parse_setpoint_parser_us": best(lambda i: fast(setpoint)),
    }


def _best_us(fn, n: int) -> float:
    """Best of 3 runs of fn(i) for i in range(n): us per call."""
    out = []
    for _ in range(3):
        t0 = time.perf_counter()
        for i in range(n):
            fn(i)
        out.append((time.perf_counter() - t0) / n * 1e6)
    return min(out)


def signing_us(n: int = 3000) -> dict:
    """In-process us to sign one setpoint (SET_ACTUATOR_CONTROL_TARGET, pack + sign) and to check
    one (parse_buffer of the signed packet): pymavlink's own signing (mavutil's setup_signing)
    against the programs' guard (mavwire.signing.enable). Every packet is new (fresh timestamp),
    so each check runs the HMAC. Best of 3."""
    def pair(guard: bool):
        tx, rx = mavlink.MAVLink(None, 1, 191), mavlink.MAVLink(None, 1, 1)
        rx.robust_parsing = True
        for m in (tx, rx):
            if guard:
                wire_signing.enable(m, SIGNING_KEY)
            else:
                m.signing.secret_key, m.signing.sign_outgoing = SIGNING_KEY, True
                m.signing.timestamp = wire_signing.now_timestamp()
        return tx, rx
    out = {}
    for name, guard in (("pymavlink", False), ("guard", True)):
        tx, rx = pair(guard)
        msg = tx.set_actuator_control_target_encode(5000, 0, 1, 1, [0.1] * 8)
        out[f"sign_setpoint_{name}_us"] = _best_us(lambda i: msg.pack(tx), n)
        pkts = [msg.pack(tx) for _ in range(3 * n)]
        it = iter(pkts)
        out[f"check_setpoint_{name}_us"] = _best_us(lambda i: rx.parse_buffer(next(it)), n)
    return out


def main() -> None:
    if len(sys.argv) == 5 and sys.argv[1] == "--_peer":
        return _peer(sys.argv[2], int(sys.argv[3]), sys.argv[4] == "spin")
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim-s", type=float, default=5.0)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--signing", action="store_true", help="also measure with MAVLink 2 signing")
    ap.add_argument("--n", type=int, default=5000, help="round trips per floor")
    ap.add_argument("--spin", action="store_true", help="also measure the floors busy-polled")
    ap.add_argument("--lockstep-spin-s", type=float, action="append", default=None,
                    help="spin budget(s) of the lockstep exchange (repeatable; -1: the reader-thread "
                         "hand-over of before issue 7; default: -1 and %g)" % DEFAULT_SPIN_S)
    ap.add_argument("--only-exchange", action="store_true", help="skip the codec and the floors")
    a = ap.parse_args()
    spins = [None if v < 0 else v for v in (a.lockstep_spin_s or [-1.0, DEFAULT_SPIN_S])]
    if a.only_exchange:
        a.spin, floors = False, False
    else:
        floors = True
    for k, v in (tick_codec_us() if floors else {}).items():
        print(f"{k:30s} {v:7.1f} us")
    for k, v in (signing_us() if floors and a.signing else {}).items():
        print(f"{k:30s} {v:7.1f} us")
    for spin in ((False, True) if a.spin else (False,) if floors else ()):
        how = "busy-polled" if spin else "blocking"
        print(f"raw UDP floor ({how}):   {udp_floor(a.n, spin):7.1f} us per round trip")
        print(f"pymavlink floor ({how}): {pymavlink_floor(a.n, spin):7.1f} us per round trip")
        print(f"wire floor, our codec ({how}): {wire_floor(a.n, spin):7.1f} us per round trip")
    for signed in ((False, True) if a.signing else (False,)):
        for spin_s in spins:
            r = exchange(a.sim_s, a.rate_hz, signing=signed, spin_s=spin_s)
            how = "reader thread" if spin_s is None else f"own reads, spin {spin_s * 1e6:.0f} us"
            print(f"lockstep exchange{' signed' if signed else ''} ({how}): {r['us_per_exchange']:7.1f} us "
                  f"per exchange, companion CPU {r['cpu_us_per_exchange']:6.1f} us, "
                  f"{r['sim_s_per_wall_s']:.2f} sim s/wall s ({r['exchanges']} exchanges, z = {r['z_m']:.2f} m)")
            print(f"   companion: {r['spin']}")
            print(f"   plant: {r['plant']}")


if __name__ == "__main__":
    main()
