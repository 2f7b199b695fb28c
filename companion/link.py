"""The companion's MAVLink 2 link to the autopilot (thin shell: sockets and threads, no control).

One reader thread parses everything the autopilot sends and dispatches it (in lockstep with
loop.lockstep_spin_s > 0 the loop thread reads and dispatches the socket itself, `read_sample()`,
and the reader thread parks while it does):
- a latest-state snapshot (`StateSample`), closed by each ATTITUDE (tick contract,
  docs/architecture.md): waiting on `wait_sample()` gives one call per autopilot tick;
- COMMAND_ACKs routed to the `PendingCommand` of the command they answer (`send_command()`,
  and `command_long()`, which waits for it);
- events (mode/arming changes seen in HEARTBEAT, STATUSTEXT) queued for the flight log.
A second small thread sends the companion HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER) at 1 Hz.
Setpoints are sent from the caller's thread (`send_actuator_controls`, `send_attitude_target`).

`open_connection()` is the ONE place a pymavlink connection is created (MAVLink 2 forced,
auto version detection off, then MAVLink 2 signing when a key is given: mavwire/signing.py).
"""
from __future__ import annotations

import math
import select
import threading
import time
from collections import deque
from dataclasses import dataclass

from mavwire import signing
from mavwire.datagram import DatagramParser, PacketEncoder
from companion.mav import mavlink, mavutil
from companion.control.output import euler_to_quat as quat_from_euler
from companion.vehicle_state import (PX4_MAIN_MAX, PX4_MAIN_OFFBOARD, PX4_SUB_MAX, StateSample,
                                     euler_from_quat, mode_name)

MAV_RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                    4: "FAILED", 5: "IN_PROGRESS", 6: "CANCELLED"}

# SET_ATTITUDE_TARGET type_mask: ignore the three body rates, use attitude + thrust.
ATTITUDE_TARGET_IGNORE_RATES = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                                | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                                | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)

# SET_ATTITUDE_TARGET type_mask of rates mode: attitude ignored, body rates + thrust used (PX4
# mavlink_receiver: attitude ignored and roll and pitch rates given -> vehicle_rates_setpoint).
ATTITUDE_TARGET_RATES_ONLY = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE

# read_sample(): the reader thread stays off the socket this long after the loop's last read
READ_LEASE_S = 0.25
READ_LEASE_NS = int(READ_LEASE_S * 1e9)

# the messages of every tick (decoded by mavwire.datagram.DatagramParser)
STREAM_IDS = (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
              mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, mavlink.MAVLINK_MSG_ID_ATTITUDE)

# the setpoints of every tick (packed by mavwire.datagram.PacketEncoder)
SETPOINT_IDS = (mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET, mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET)

# what CompanionLink.rejected counts (docs/companion.md "Inbound validation")
REJECT_KINDS = ("attitude_value", "attitude_time", "quaternion", "position_value", "position_time",
                "actuator_value", "landed_state", "heartbeat", "statustext", "handler_error")
_CONTROL_CHARS = {c: "?" for c in list(range(0x20)) + [0x7F]}

STATUSTEXT_LEVELS = {0: "FATAL", 1: "FATAL", 2: "FATAL", 3: "ERROR", 4: "WARNING", 5: "INFO",
                     6: "INFO", 7: "DEBUG"}


class LinkError(Exception):
    """A link problem the user can act on (bad connection string, no autopilot, ...)."""


class CommandTimeout(LinkError):
    """No COMMAND_ACK after all retries."""


def command_timeout_text(command: int, retries: int, timeout_s: float) -> str:
    return f"no COMMAND_ACK for command {command} after {retries + 1} tries ({timeout_s} s each)"


# --------------------------------------------------------------------------- connection strings
@dataclass(frozen=True)
class ConnectionSpec:
    """A parsed connection string. kind: udpin | udpout | tcp | tcpin | serial."""
    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def pymavlink_device(self) -> str:
        if self.kind == "serial":
            return self.device
        return f"{self.kind}:{self.host}:{self.port}"


_NET_KINDS = ("udpin", "udpout", "tcp", "tcpin")
# termios rates a Linux UART (and PX4's SER_*_BAUD) offers from 9600 up; any other number is a
# typo (pyserial would set it as a custom rate and the link would read garbage)
SERIAL_BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                     1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)
SERIAL_DEFAULT_BAUD = 921600


def parse_connection(text: str) -> ConnectionSpec:
    """Parse a connection string as users type it.

    `udpin:0.0.0.0:14540`, `udpout:127.0.0.1:14540`, `tcp:host:port`, `tcpin:0.0.0.0:port`,
    serial `/dev/ttyTHS1,921600` (or `/dev/ttyTHS1` at 921600; any device path, also one with ':' as
    /dev/serial/by-path/ names have; `COM3,57600` on Windows), the baud one of SERIAL_BAUD_RATES.
    Raises LinkError naming the problem.
    """
    if not isinstance(text, str) or not text.strip():
        raise LinkError(f"connection string must be a non-empty string, got {text!r}")
    s = text.strip()
    if s.startswith("/") or s.upper().startswith("COM"):
        device, _, baud = s.partition(",")
        if not device or any(c.isspace() for c in device):
            raise LinkError(f"serial device in {text!r} is not a device path")
        if baud == "":
            return ConnectionSpec("serial", device=device, baud=SERIAL_DEFAULT_BAUD)
        if not baud.isdigit() or int(baud) <= 0:
            raise LinkError(f"serial baud rate in {text!r} must be a positive integer, got {baud!r}")
        if int(baud) not in SERIAL_BAUD_RATES:
            raise LinkError(f"serial baud rate {int(baud)} in {text!r} is not a standard rate; use one "
                            f"of {', '.join(map(str, SERIAL_BAUD_RATES))} (the autopilot's SER_*_BAUD)")
        return ConnectionSpec("serial", device=device, baud=int(baud))
    kind, sep, rest = s.partition(":")
    if not sep or kind not in _NET_KINDS:
        raise LinkError(f"connection string {text!r}: expected one of "
                        f"{', '.join(k + ':HOST:PORT' for k in _NET_KINDS)} or /dev/DEVICE,BAUD")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or any(c.isspace() for c in host):
        raise LinkError(f"connection string {text!r}: expected {kind}:HOST:PORT")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise LinkError(f"connection string {text!r}: port must be 1..65535, got {port!r}")
    return ConnectionSpec(kind, host=host, port=int(port))


def open_connection(spec: ConnectionSpec, system_id: int, component_id: int,
                    signing_key: bytes | None = None):
    """Create the pymavlink connection: MAVLink 2 from the first packet, version kept.

    pymavlink's `mavfile.auto_mavlink_version` would re-detect the version from the first
    received bytes (and, when it switches, replace `conn.mav` and with it the signing state);
    clearing `first_byte` disables it, and the v2 dialect is already loaded (companion.mav).
    With `signing_key` (32 bytes), everything sent is signed and unsigned, badly signed and
    replayed input is rejected: `conn.signing_guard` (mavwire/signing.py) counts it; else None.
    """
    try:
        if spec.kind == "serial":   # directly: mavlink_connection() takes a path with ':' for UDP
            conn = mavutil.mavserial(spec.device, baud=spec.baud, source_system=system_id,
                                     source_component=component_id)
        else:
            conn = mavutil.mavlink_connection(spec.pymavlink_device(), source_system=system_id,
                                              source_component=component_id)
    except Exception as exc:  # socket/serial errors: say which connection failed
        raise LinkError(f"cannot open {spec.pymavlink_device()}: {exc}") from exc
    conn.first_byte = False          # no auto version detection
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    conn.mav.robust_parsing = True   # garbage becomes BAD_DATA, never an exception
    conn.signing_guard = signing.enable(conn.mav, signing_key) if signing_key is not None else None
    return conn


# --------------------------------------------------------------------------- streams
def state_streams(rate_hz: float) -> tuple:
    """(message id, rate Hz) the companion asks the autopilot for, in this order (0 = the
    autopilot's default, -1 = off). One state message per tick, ATTITUDE_QUATERNION (attitude and
    body rates; it closes a sample), with position/velocity and the motor outputs at the same
    rate; ATTITUDE and the streams the companion does not read switched off on this link."""
    return ((mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, rate_hz),
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, rate_hz),
            (mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, rate_hz),
            (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0),
            (mavlink.MAVLINK_MSG_ID_ATTITUDE, -1),
            (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, -1),
            (mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, -1))


def request_state_streams(link, rate_hz: float, timeout_s: float = 0.5, retries: int = 3) -> list:
    """Ask for state_streams(rate_hz) (SET_MESSAGE_INTERVAL each); samples are closed by
    ATTITUDE_QUATERNION once the autopilot accepted it at rate_hz, else (an autopilot without the
    stream) by ATTITUDE. -> [(message id, MAV_RESULT)] of the requests that were not accepted."""
    refused = []
    for mid, hz in state_streams(rate_hz):
        r = link.set_message_interval(mid, hz, timeout_s, retries)
        if r != mavlink.MAV_RESULT_ACCEPTED:
            refused.append((mid, r))
        elif mid == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            link.sample_msg_id = mid
    if link.sample_msg_id != mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, rate_hz, timeout_s, retries)
    return refused


@dataclass(frozen=True)
class LinkEvent:
    """Something to record in the flight log: level INFO/WARNING/ERROR/FATAL, text, vehicle time."""
    t_s: float
    level: str
    text: str


class PendingCommand:
    """One COMMAND_LONG sent by `CompanionLink.send_command()`: `result` is its MAV_RESULT once the
    reader thread has routed its COMMAND_ACK here (None until then; IN_PROGRESS is not a result)."""
    __slots__ = ("command", "event", "result")

    def __init__(self, command: int):
        self.command = command
        self.event = threading.Event()
        self.result = None

    @property
    def answered(self) -> bool:
        return self.event.is_set()


# --------------------------------------------------------------------------- the link
class CompanionLink:
    """MAVLink 2 link to one autopilot. `start()` the threads, `close()` when done.

    input_limits: the `link.input_limits` config section (None: the shipped defaults); every
    inbound field is checked against it before use (docs/companion.md "Inbound validation").
    """

    def __init__(self, connection: str | ConnectionSpec, system_id: int = 1, component_id: int = 191,
                 target_system: int = 1, target_component: int = 1, heartbeat_hz: float = 1.0,
                 signing_key: bytes | None = None, input_limits: dict | None = None):
        self.spec = connection if isinstance(connection, ConnectionSpec) else parse_connection(connection)
        self.system_id = system_id
        self.component_id = component_id
        self.target_system = target_system
        self.target_component = target_component
        self.heartbeat_period_s = 1.0 / heartbeat_hz if heartbeat_hz > 0 else 0.0
        self.system_status = mavlink.MAV_STATE_BOOT   # our HEARTBEAT's, until companion/health.py sets it
        self.conn = open_connection(self.spec, system_id, component_id, signing_key)
        self._send_lock = threading.Lock()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._acks: dict[int, list[PendingCommand]] = {}
        self._events: deque[LinkEvent] = deque()
        self._latest: StateSample | None = None
        self._seq = 0
        # latest values of the non-closing messages (reader thread only)
        self._pos = (0.0, 0.0, 0.0)
        self._vel = (0.0, 0.0, 0.0)
        self._pos_t_s = -1.0
        self._quat = None
        self._quat_t_ms = -1
        self._motors = (0.0, 0.0, 0.0, 0.0)
        self._motors_t_s = math.nan
        self._armed = False
        self._main_mode = 0
        self._sub_mode = 0
        self._system_status = 0
        self._landed_state = 0
        self._t_s = 0.0
        self._last_heartbeat_ns = None
        self._last_rx_ns = None
        self._heartbeat_seen = threading.Event()
        self.counters = {"rx": 0, "bad_data": 0, "samples": 0, "tx_setpoints": 0, "tx_commands": 0,
                         "ignored_source": 0}
        # inbound values refused before use, by kind (REJECT_KINDS); the first of each kind is
        # also an event. A handler exception counts as "handler_error".
        self.rejected = dict.fromkeys(REJECT_KINDS, 0)
        self.set_input_limits(input_limits)
        # the message that closes a state sample (one per autopilot tick): ATTITUDE, or
        # ATTITUDE_QUATERNION (request_state_streams: one state message per tick carrying the
        # quaternion and the rates; ATTITUDE switched off)
        self.sample_msg_id = mavlink.MAVLINK_MSG_ID_ATTITUDE
        self._att_t_ms = None          # time of the last accepted sample message (ms)
        self._att_candidate_ms = None  # an out-of-sequence time that the next sample may confirm
        self._dispatch = {
            mavlink.MAVLINK_MSG_ID_ATTITUDE: self._on_attitude,
            mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._on_attitude_quaternion,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._on_local_position,
            mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: self._on_actuator_output,
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._on_extended_sys_state,
            mavlink.MAVLINK_MSG_ID_STATUSTEXT: self._on_statustext,
            mavlink.MAVLINK_MSG_ID_COMMAND_ACK: self._on_command_ack,
        }
        # socket reading (the reader thread)
        conn = self.conn
        self._fd = conn.fd if getattr(conn, "fd", None) is not None else None
        self._mav = conn.mav
        # the per-tick stream decoded by DatagramParser, the rest (and everything while signing)
        # by mav.parse_buffer, which signing.enable wraps
        self._parse = DatagramParser(conn.mav, STREAM_IDS).parse
        self._encode = PacketEncoder(conn.mav, SETPOINT_IDS).send
        self._datagrams = self.spec.kind in ("udpin", "udpout")
        # udpin: pymavlink's recv() makes every sender a destination of our setpoints; we read the
        # socket ourselves and learn only addresses that sent a message from the autopilot
        server = self.spec.kind == "udpin" and getattr(conn, "udp_server", False)
        self._server_port = conn.port if server else None
        self._clients = conn.clients if server else None
        # MAVLink 2 signing: rejections counted by kind as counters["signing_rejected_<kind>"]
        self.signing = self.conn.signing_guard
        if self.signing is not None:
            self.signing.bind(self.counters, self._on_signing_reject)
        # the loop's own reads (read_sample, lockstep on a datagram socket): one thread at a time
        # drains the socket (_read_lock); the reader thread parks while a read lease runs
        self._own_reads = self._datagrams and self._fd is not None
        self._read_lock = threading.Lock()
        self._lease_ns = 0             # monotonic ns until which the loop thread reads
        self._reader_wake = threading.Event()

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> "CompanionLink":
        for name, target in (("mav-reader", self._reader), ("mav-heartbeat", self._heartbeat_loop)):
            th = threading.Thread(target=target, name=name, daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def close(self) -> None:
        self._stop.set()
        self._reader_wake.set()
        for th in self._threads:
            th.join(timeout=1.0)
        self._threads.clear()
        try:
            self.conn.close()
        except Exception:
            pass
        with self._cond:
            self._cond.notify_all()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    # ----------------------------------------------------------------- reading
    def _reader(self) -> None:
        fd = self._fd
        while not self._stop.is_set():
            lease_ns = self._lease_ns - time.monotonic_ns()
            if lease_ns > 0:           # the loop thread reads the socket itself (read_sample)
                self._reader_wake.wait(lease_ns * 1e-9)
                self._reader_wake.clear()
                continue
            if fd is not None:
                try:
                    ready, _, _ = select.select([fd], [], [], 0.05)
                except (OSError, ValueError):
                    return
                if not ready or self._lease_ns > time.monotonic_ns():
                    continue
            with self._read_lock:
                n = self._drain()
            if n is None:
                return
            if fd is None:
                time.sleep(0.0005)

    def read_sample(self, after_seq: int, timeout_s: float, spin=None) -> StateSample | None:
        """wait_sample() for lockstep, in the caller's thread: it reads and dispatches the socket
        itself (no reader-thread hand-over: one wake-up per tick instead of two), busy-polling the
        non-blocking socket for `spin.begin()` s (mavwire.spin_wait.SpinBudget; None: never),
        then blocking in select(). Every message goes through the same _drain() and handlers as
        in the reader thread. The reader thread reads whenever the loop does not: before the
        first call, READ_LEASE_S after the last one (or at once after release_reads()), and on
        links without a datagram socket (serial, TCP), where this is wait_sample()."""
        if not self._own_reads:
            return self.wait_sample(after_seq, timeout_s)
        clock = time.monotonic_ns
        t0 = clock()
        self._lease_ns = t0 + READ_LEASE_NS
        spin_end = t0 + int((spin.begin(t0 * 1e-9) if spin is not None else 0.0) * 1e9)
        end = t0 + int(timeout_s * 1e9)
        fd, lock, stop = self._fd, self._read_lock, self._stop
        spun_ok = True
        while True:
            s = self._latest
            if s is not None and s.seq > after_seq:
                break
            if stop.is_set():
                return None
            with lock:
                if self._drain() is None:
                    return None
            s = self._latest
            if s is not None and s.seq > after_seq:
                break
            now = clock()
            if now < spin_end:
                continue
            spun_ok = False
            if now >= end:
                s = None
                break
            self._lease_ns = now + READ_LEASE_NS
            try:
                select.select([fd], [], [], min(end - now, READ_LEASE_NS // 2) * 1e-9)
            except (OSError, ValueError):    # closed under us
                return None
        if spin is not None:
            spin.end(clock() * 1e-9, spun_ok and s is not None)
        return s

    def release_reads(self) -> None:
        """The loop stopped calling read_sample(): the reader thread takes the socket back now."""
        self._lease_ns = 0
        self._reader_wake.set()

    def _drain(self):
        """Read every datagram that is ready (non-blocking) and dispatch its messages (reader
        thread). -> number of datagrams read, None once the link is closed."""
        conn, mav, parse = self.conn, self._mav, self._parse
        port, clients = self._server_port, self._clients
        datagrams = self._datagrams
        dispatch = self._dispatch
        counters = self.counters
        target_sys, target_comp = self.target_system, self.target_component
        got = False
        n = 0
        while True:  # drain every datagram that is ready
            addr = None
            try:
                if port is not None:
                    try:
                        data, addr = port.recvfrom(65535)
                    except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                        data = b""
                else:
                    data = conn.recv(4096)
            except OSError:
                if self._stop.is_set():
                    return None
                data = b""
            if not data:
                return n
            n += 1
            try:
                msgs = parse(data)
            except Exception as exc:   # robust_parsing should make this impossible
                counters["bad_data"] += 1
                self._handler_error("parser", exc)
                msgs = None
            if datagrams and mav.buf_len():
                # a MAVLink packet never spans UDP datagrams: a partial one left over is
                # garbage and must not swallow the next datagram's packets
                counters["bad_data"] += 1
                mav.buf = bytearray()
                mav.buf_index = 0
                mav.expected_length = mavlink.HEADER_LEN_V1 + 2
            if not msgs:
                continue
            for m in msgs:
                mid = m.get_msgId()
                if mid < 0:
                    counters["bad_data"] += 1
                    continue
                counters["rx"] += 1
                handler = dispatch.get(mid)
                if handler is None:
                    continue
                if m.get_srcSystem() != target_sys or m.get_srcComponent() != target_comp:
                    counters["ignored_source"] += 1
                    continue
                if not got:   # first message of this batch: the link is alive
                    got = True
                    self._last_rx_ns = time.monotonic_ns()
                try:
                    accepted = handler(m) is not False
                except Exception as exc:   # never let one message end the reader
                    accepted = False
                    self._handler_error(m.get_type(), exc)
                if accepted and addr is not None and addr not in clients:
                    clients.add(addr)     # a sender of valid autopilot messages: a peer
                    conn.clients_last_alive[addr] = time.time()

    # ----------------------------------------------------------------- inbound validation
    def set_input_limits(self, limits: dict | None) -> None:
        """The sanity bounds of inbound fields (config `link.input_limits`; None: shipped defaults)."""
        if limits is None:
            from companion.config import defaults
            limits = defaults()["link"]["input_limits"]
        self.max_angle = float(limits["max_angle_rad"])
        self.max_rate = float(limits["max_rate_rad_s"])
        self.max_pos = float(limits["max_position_m"])
        self.max_speed = float(limits["max_speed_m_s"])
        self.max_jump_ms = float(limits["max_time_jump_s"]) * 1e3

    def _reject(self, kind: str, detail: str) -> bool:
        """Count a refused message; returns False (a handler's "not accepted")."""
        n = self.rejected[kind] = self.rejected[kind] + 1
        if n == 1:     # the first of each kind is an event; the counts are reported at the end
            self._event("WARNING", f"link: rejected {kind.replace('_', ' ')}: {detail} "
                                   f"(further ones counted only)")
        return False

    def _handler_error(self, what: str, exc: Exception) -> None:
        n = self.rejected["handler_error"] = self.rejected["handler_error"] + 1
        if n <= 3 or n % 1000 == 0:
            self._event("ERROR", f"link: {what} handler failed ({n}): {type(exc).__name__}: {exc}")

    def rejected_summary(self) -> str:
        """'3 attitude value, 1 heartbeat' (kinds with a non-zero count) or 'none'."""
        parts = [f"{n} {k.replace('_', ' ')}" for k, n in self.rejected.items() if n]
        return ", ".join(parts) if parts else "none"

    def _on_attitude(self, m) -> None:
        roll, pitch, yaw = m.roll, m.pitch, m.yaw
        p, q, r = m.rollspeed, m.pitchspeed, m.yawspeed
        a, w = self.max_angle, self.max_rate
        # plain comparisons: each is False for NaN, so a NaN fails the range test
        if not (-a <= roll <= a and -a <= pitch <= a and -a <= yaw <= a):
            return self._reject("attitude_value", f"angles {roll!r}, {pitch!r}, {yaw!r} rad")
        if not (-w <= p <= w and -w <= q <= w and -w <= r <= w):
            return self._reject("attitude_value", f"rates {p!r}, {q!r}, {r!r} rad/s")
        if self.sample_msg_id != mavlink.MAVLINK_MSG_ID_ATTITUDE:
            return None          # validated, but ATTITUDE_QUATERNION closes the samples
        t_ms = m.time_boot_ms
        if self._quat is not None and self._quat_t_ms == t_ms:
            quat = self._quat
        else:
            quat = quat_from_euler(roll, pitch, yaw)
        return self._close_sample(t_ms, (roll, pitch, yaw), (p, q, r), quat, "ATTITUDE")

    def _close_sample(self, t_ms: int, euler, rates, quat, name: str):
        """Publish one state sample at vehicle time t_ms (the sample message's own stamp) after
        the time check; the latest position, motors and status go with it."""
        last = self._att_t_ms
        if last is not None and not 0 < t_ms - last <= self.max_jump_ms:
            # backwards, repeated or a jump: refused, unless the next sample confirms the new
            # time base (an autopilot reboot, or a genuine gap longer than the jump bound)
            cand = self._att_candidate_ms
            if cand is None or not 0 < t_ms - cand <= self.max_jump_ms:
                self._att_candidate_ms = t_ms
                return self._reject("attitude_time", f"time_boot_ms {t_ms} after {last}")
            self._event("WARNING", f"link: {name} time base moved from {last} ms to {t_ms} ms")
        self._att_t_ms = t_ms
        self._att_candidate_ms = None
        self._t_s = t_s = t_ms * 1e-3
        sample = StateSample(
            seq=self._seq + 1, t_ms=t_ms, t_s=t_s, euler=euler,
            rates_frd=rates, quat_wxyz=quat, pos_ned=self._pos,
            vel_ned=self._vel, pos_t_s=self._pos_t_s, motors=self._motors,
            motors_t_s=self._motors_t_s, armed=self._armed,
            main_mode=self._main_mode, sub_mode=self._sub_mode, system_status=self._system_status,
            landed_state=self._landed_state, rx_ns=time.monotonic_ns())
        with self._cond:
            self._seq += 1
            self._latest = sample
            self.counters["samples"] += 1
            self._cond.notify_all()
        return None

    def _on_attitude_quaternion(self, m) -> None:
        q1, q2, q3, q4 = m.q1, m.q2, m.q3, m.q4
        n2 = q1 * q1 + q2 * q2 + q3 * q3 + q4 * q4
        if not 0.98 <= n2 <= 1.02:      # |q| within 1 %; NaN/inf fail the test
            return self._reject("quaternion", f"|q|^2 = {n2!r}")
        if self.sample_msg_id != mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            self._quat = (q1, q2, q3, q4)       # goes with the ATTITUDE of the same tick
            self._quat_t_ms = m.time_boot_ms
            return None
        p, q, r = m.rollspeed, m.pitchspeed, m.yawspeed
        w = self.max_rate
        if not (-w <= p <= w and -w <= q <= w and -w <= r <= w):
            return self._reject("attitude_value", f"rates {p!r}, {q!r}, {r!r} rad/s")
        k = 1.0 / math.sqrt(n2)
        quat = (q1 * k, q2 * k, q3 * k, q4 * k)
        return self._close_sample(m.time_boot_ms, euler_from_quat(*quat), (p, q, r), quat,
                                  "ATTITUDE_QUATERNION")

    def _on_local_position(self, m) -> None:
        x, y, z, vx, vy, vz = m.x, m.y, m.z, m.vx, m.vy, m.vz
        d, v = self.max_pos, self.max_speed
        if not (-d <= x <= d and -d <= y <= d and -d <= z <= d):
            return self._reject("position_value", f"position {x!r}, {y!r}, {z!r} m")
        if not (-v <= vx <= v and -v <= vy <= v and -v <= vz <= v):
            return self._reject("position_value", f"velocity {vx!r}, {vy!r}, {vz!r} m/s")
        t_s = m.time_boot_ms * 1e-3
        if t_s < self._pos_t_s and self._pos_t_s - t_s <= self.max_jump_ms * 1e-3:
            # older than the one we hold (a reordered datagram); a big step back is a reboot
            return self._reject("position_time", f"time_boot_ms {m.time_boot_ms} before "
                                                 f"{self._pos_t_s * 1e3:.0f}")
        self._pos = (x, y, z)
        self._vel = (vx, vy, vz)
        self._pos_t_s = t_s

    def _on_actuator_output(self, m) -> None:
        out = m.actuator
        a0, a1, a2, a3 = out[0], out[1], out[2], out[3]
        if not (-1e5 <= a0 <= 1e5 and -1e5 <= a1 <= 1e5 and -1e5 <= a2 <= 1e5 and -1e5 <= a3 <= 1e5):
            return self._reject("actuator_value", f"outputs {a0!r}, {a1!r}, {a2!r}, {a3!r}")
        self._motors = (a0, a1, a2, a3)
        self._motors_t_s = m.time_usec * 1e-6

    def _on_heartbeat(self, m) -> None:
        if m.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
            return
        main, sub = (m.custom_mode >> 16) & 0xFF, (m.custom_mode >> 24) & 0xFF
        if main > PX4_MAIN_MAX or sub > PX4_SUB_MAX or (sub and main != 4):
            return self._reject("heartbeat", f"custom_mode {m.custom_mode} (main {main}, sub {sub})")
        if m.system_status > mavlink.MAV_STATE_FLIGHT_TERMINATION:
            return self._reject("heartbeat", f"system_status {m.system_status}")
        armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        first = self._last_heartbeat_ns is None
        if first:
            self._event("INFO", f"autopilot heartbeat: mode {mode_name(main, sub)}, "
                                f"{'armed' if armed else 'disarmed'}")
        else:
            if (main, sub) != (self._main_mode, self._sub_mode):
                self._event("INFO", f"mode {mode_name(self._main_mode, self._sub_mode)} -> "
                                    f"{mode_name(main, sub)}")
            if armed != self._armed:
                self._event("INFO", "armed" if armed else "disarmed")
            if (m.system_status != self._system_status
                    and m.system_status == mavlink.MAV_STATE_CRITICAL):
                self._event("ERROR", "autopilot system_status CRITICAL (failsafe)")
        self._armed, self._main_mode, self._sub_mode = armed, main, sub
        self._system_status = m.system_status
        self._last_heartbeat_ns = time.monotonic_ns()
        self._heartbeat_seen.set()

    def _on_extended_sys_state(self, m) -> None:
        ls = m.landed_state
        if not 0 <= ls <= mavlink.MAV_LANDED_STATE_LANDING:
            return self._reject("landed_state", f"landed_state {ls!r}")
        self._landed_state = ls

    def _on_statustext(self, m) -> None:
        if not 0 <= m.severity <= 7:
            return self._reject("statustext", f"severity {m.severity!r}")
        raw = m.text
        text = raw if isinstance(raw, str) else bytes(raw).decode("utf-8", "replace")
        # at most 50 characters (the field's size), no control characters (terminal escapes)
        text = text.split("\x00", 1)[0][:50].translate(_CONTROL_CHARS)
        self._event(STATUSTEXT_LEVELS[m.severity], "autopilot: " + text)

    def _on_command_ack(self, m) -> None:
        with self._cond:
            waiters = self._acks.get(m.command)
            if not waiters:
                return
            if m.result == mavlink.MAV_RESULT_IN_PROGRESS:
                return
            for w in waiters:
                w.result = m.result
                w.event.set()
            del self._acks[m.command]

    def _on_signing_reject(self, kind: str, msg_id: int) -> None:
        """Reader thread: the first rejection of each kind becomes a flight-log event (the
        counters hold the totals)."""
        if self.counters[signing.COUNTER_PREFIX + kind] == 1:
            self._event("WARNING", f"signing: rejected a {signing.KIND_TEXT[kind]} "
                                   f"{signing.message_name(mavlink, msg_id)} (counted from now on)")

    def _event(self, level: str, text: str) -> None:
        self._events.append(LinkEvent(self._t_s, level, text))

    # ----------------------------------------------------------------- snapshot API
    def latest(self) -> StateSample | None:
        """The most recent state sample (or None before the first ATTITUDE)."""
        return self._latest

    def wait_sample(self, after_seq: int, timeout_s: float) -> StateSample | None:
        """Block until a sample newer than `after_seq` exists; None on timeout or close."""
        with self._cond:
            latest = self._latest
            if latest is not None and latest.seq > after_seq:
                return latest
            self._cond.wait_for(lambda: self._stop.is_set() or (
                self._latest is not None and self._latest.seq > after_seq), timeout_s)
            latest = self._latest
            return latest if latest is not None and latest.seq > after_seq else None

    def wait_heartbeat(self, timeout_s: float) -> bool:
        """Wait for the autopilot's first HEARTBEAT; True if one arrived."""
        return self._heartbeat_seen.wait(timeout_s)

    def heartbeat_age_s(self) -> float:
        """Wall seconds since the last autopilot HEARTBEAT (inf if none yet)."""
        last = self._last_heartbeat_ns
        return math.inf if last is None else (time.monotonic_ns() - last) * 1e-9

    def rx_age_s(self) -> float:
        """Wall seconds since the last handled message from the autopilot (inf if none yet)."""
        last = self._last_rx_ns
        return math.inf if last is None else (time.monotonic_ns() - last) * 1e-9

    def drain_events(self) -> list[LinkEvent]:
        out = []
        while self._events:
            out.append(self._events.popleft())
        return out

    # ----------------------------------------------------------------- sending
    def _send(self, msg) -> None:
        with self._send_lock:
            self.conn.mav.send(msg)

    def _heartbeat_loop(self) -> None:
        if self.heartbeat_period_s <= 0:
            return
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.send_heartbeat()
            next_t += self.heartbeat_period_s
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def send_heartbeat(self) -> None:
        self._send(self.conn.mav.heartbeat_encode(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            self.system_status))

    def send_statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT (MAV_SEVERITY, at most 50 characters: longer text is cut)."""
        self._send(self.conn.mav.statustext_encode(severity, text.encode("utf-8", "replace")[:50]))

    def send_actuator_controls(self, t_usec: int, roll: float, pitch: float, yaw: float,
                               thrust: float) -> None:
        """SET_ACTUATOR_CONTROL_TARGET group 0: normalised roll, pitch, yaw [-1,1], thrust [0,1];
        time_usec = the state sample's time (lockstep contract)."""
        with self._send_lock:
            self._encode(mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET, t_usec, 0,
                         self.target_system, self.target_component,
                         (roll, pitch, yaw, thrust, 0.0, 0.0, 0.0, 0.0))
        self.counters["tx_setpoints"] += 1

    def send_attitude_target(self, t_ms: int, quat_wxyz, thrust: float) -> None:
        """SET_ATTITUDE_TARGET: attitude quaternion [w,x,y,z] + thrust [0,1], body rates ignored;
        time_boot_ms = the state sample's time."""
        with self._send_lock:
            self._encode(mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, t_ms, self.target_system,
                         self.target_component, ATTITUDE_TARGET_IGNORE_RATES, tuple(quat_wxyz),
                         0.0, 0.0, 0.0, thrust)
        self.counters["tx_setpoints"] += 1

    def send_rates_target(self, t_ms: int, rates_frd, thrust: float) -> None:
        """SET_ATTITUDE_TARGET, rates mode: body rates (p, q, r) rad/s + thrust [0,1], attitude
        ignored; time_boot_ms = the state sample's time."""
        self._send(self.conn.mav.set_attitude_target_encode(
            t_ms, self.target_system, self.target_component, ATTITUDE_TARGET_RATES_ONLY,
            (1.0, 0.0, 0.0, 0.0), rates_frd[0], rates_frd[1], rates_frd[2], thrust))
        self.counters["tx_setpoints"] += 1

    def send_command(self, command: int, params=(), confirmation: int = 0) -> PendingCommand:
        """Send one COMMAND_LONG without waiting; the returned PendingCommand gets the result of
        the next COMMAND_ACK for `command` (the reader thread sets it). `forget()` it when giving
        up. The caller decides how long to wait, and on which clock (companion/offboard_sequence.py
        counts vehicle time in lockstep)."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if len(p) != 7:
            raise ValueError("COMMAND_LONG takes at most 7 params")
        pending = PendingCommand(command)
        with self._cond:
            self._acks.setdefault(command, []).append(pending)
        self._send(self.conn.mav.command_long_encode(
            self.target_system, self.target_component, command, int(confirmation), *p))
        self.counters["tx_commands"] += 1
        return pending

    def forget(self, pending: PendingCommand) -> None:
        """Stop routing ACKs to `pending` (its wait is over); a later ACK goes to a newer one."""
        with self._cond:
            lst = self._acks.get(pending.command)
            if lst and pending in lst:
                lst.remove(pending)
                if not lst:
                    del self._acks[pending.command]

    def command_long(self, command: int, params=(), timeout_s: float = 0.5, retries: int = 3) -> int:
        """Send COMMAND_LONG and wait for its COMMAND_ACK; resend (confirmation + 1) on timeout.

        Returns the MAV_RESULT. Raises CommandTimeout after `retries` resends without an ACK.
        Blocks on the wall clock: the flight's own sequence uses send_command() instead (which
        refuses more than 7 params before anything is sent).
        """
        for attempt in range(retries + 1):
            pending = self.send_command(command, params, attempt)
            if pending.event.wait(timeout_s):
                return pending.result
            self.forget(pending)
            if self._stop.is_set():
                break
        raise CommandTimeout(command_timeout_text(command, retries, timeout_s))

    def set_message_interval(self, msg_id: int, rate_hz: float, timeout_s: float = 0.5,
                             retries: int = 3) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL (511): stream msg_id at rate_hz (0 → autopilot default,
        < 0 → off)."""
        interval_us = 0.0 if rate_hz == 0 else -1.0 if rate_hz < 0 else 1e6 / rate_hz
        return self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us),
                                 timeout_s, retries)

    def set_mode_offboard(self, timeout_s: float = 0.5, retries: int = 3) -> int:
        """DO_SET_MODE (176) to PX4 OFFBOARD: base mode CUSTOM, main mode 6."""
        return self.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                                 (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_OFFBOARD, 0),
                                 timeout_s, retries)

    def arm(self, armed: bool = True, force: bool = False, timeout_s: float = 0.5,
            retries: int = 3) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM (400); force sends param2 = 21196 (PX4's magic)."""
        return self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                 (1.0 if armed else 0.0, 21196.0 if force else 0.0),
                                 timeout_s, retries)
