"""The link's connection (thin shell: a socket and a reader, no decisions about the values).

`parse_connection()` reads the connection strings users type; `open_connection()` is the ONE
place a pymavlink connection is created (MAVLink 2 forced, auto version detection off, then
MAVLink 2 signing when a key is given: mavwire/signing.py). `Connection` owns that connection:
the send lock, the packet encoder of the per-tick setpoints, and the reads: the reader thread
(`reader_loop`) or, in lockstep, the loop's own thread (`read_until`), which park each other with
a read lease. Every message read goes through ONE `drain()`, which counts it, drops what does not
come from the autopilot and hands the rest to the handler of its id (companion/link.py's table).
Nothing here imports the configuration (the config validates connection strings with this module).
"""
from __future__ import annotations

import select
import threading
import time
from dataclasses import dataclass

from mavwire import signing
from mavwire.datagram import DatagramParser, PacketEncoder
from companion.mav import mavlink, mavutil

# read_until(): the reader thread stays off the socket this long after the loop's last read
READ_LEASE_S = 0.25
READ_LEASE_NS = int(READ_LEASE_S * 1e9)

# the messages of every tick (decoded by mavwire.datagram.DatagramParser)
STREAM_IDS = (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
              mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, mavlink.MAVLINK_MSG_ID_ATTITUDE)

# the setpoints of every tick (packed by mavwire.datagram.PacketEncoder)
SETPOINT_IDS = (mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET, mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET)


class LinkError(Exception):
    """A link problem the user can act on (bad connection string, no autopilot, ...)."""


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


def _parse_serial(text: str, s: str) -> ConnectionSpec:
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
        return _parse_serial(text, s)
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


# --------------------------------------------------------------------------- the connection
class Connection:
    """One open connection to the autopilot and its reads.

    dispatch: {message id: handler(msg)} (a handler returns False when it refused the message);
    only messages of the autopilot (target_system, target_component) reach a handler.
    counters: the link's counter dict ("rx", "bad_data", "ignored_source" are counted here).
    on_error(what, exc): a parser's or handler's exception (counted by the caller; never raised).
    """

    def __init__(self, spec: ConnectionSpec, system_id: int, component_id: int,
                 signing_key: bytes | None, target: tuple, dispatch: dict, counters: dict, on_error):
        self.spec = spec
        self.conn = conn = open_connection(spec, system_id, component_id, signing_key)
        self.target_system, self.target_component = target
        self.dispatch = dispatch
        self.counters = counters
        self.on_error = on_error
        self.send_lock = threading.Lock()
        self.stop = threading.Event()
        self.last_rx_ns = None           # monotonic ns of the last batch with an autopilot message
        self.fd = conn.fd if getattr(conn, "fd", None) is not None else None
        self.mav = conn.mav
        # the per-tick stream decoded by DatagramParser, the rest (and everything while signing)
        # by mav.parse_buffer, which signing.enable wraps
        self.parse = DatagramParser(conn.mav, STREAM_IDS).parse
        self.encode = PacketEncoder(conn.mav, SETPOINT_IDS).send
        self.datagrams = spec.kind in ("udpin", "udpout")
        # udpin: pymavlink's recv() makes every sender a destination of our setpoints; we read the
        # socket ourselves and learn only addresses that sent a message from the autopilot
        server = spec.kind == "udpin" and getattr(conn, "udp_server", False)
        self.server_port = conn.port if server else None
        self.clients = conn.clients if server else None
        # the loop's own reads (read_until, lockstep on a datagram socket): one thread at a time
        # drains the socket (read_lock); the reader thread parks while a read lease runs
        self.own_reads = self.datagrams and self.fd is not None
        self.read_lock = threading.Lock()
        self.lease_ns = 0              # monotonic ns until which the loop thread reads
        self.reader_wake = threading.Event()

    def send(self, msg) -> None:
        with self.send_lock:
            self.conn.mav.send(msg)

    def stop_reads(self) -> None:
        """End the reader loop and any read_until() (the caller joins its threads)."""
        self.stop.set()
        self.reader_wake.set()

    def close_socket(self) -> None:
        try:
            self.conn.close()
        except Exception:
            pass

    # ----------------------------------------------------------------- reading
    def reader_loop(self) -> None:
        """The reader thread: drain the socket whenever the loop thread holds no read lease."""
        fd = self.fd
        while not self.stop.is_set():
            lease_ns = self.lease_ns - time.monotonic_ns()
            if lease_ns > 0:           # the loop thread reads the socket itself (read_until)
                self.reader_wake.wait(lease_ns * 1e-9)
                self.reader_wake.clear()
                continue
            if fd is not None:
                try:
                    ready, _, _ = select.select([fd], [], [], 0.05)
                except (OSError, ValueError):
                    return
                if not ready or self.lease_ns > time.monotonic_ns():
                    continue
            with self.read_lock:
                n = self.drain()
            if n is None:
                return
            if fd is None:
                time.sleep(0.0005)

    def read_until(self, found, timeout_s: float, spin=None):
        """Read and dispatch the socket in the caller's thread until `found()` is not None ->
        that value; None on timeout or close. Busy-polls the non-blocking socket for
        `spin.begin()` s (mavwire.spin_wait.SpinBudget; None: never), then blocks in select().
        The reader thread parks for READ_LEASE_S after each read (release_reads(): at once)."""
        clock = time.monotonic_ns
        t0 = clock()
        self.lease_ns = t0 + READ_LEASE_NS
        spin_end = t0 + int((spin.begin(t0 * 1e-9) if spin is not None else 0.0) * 1e9)
        end = t0 + int(timeout_s * 1e9)
        fd, lock, stop = self.fd, self.read_lock, self.stop
        spun_ok = True
        while True:
            s = found()
            if s is not None:
                break
            if stop.is_set():
                return None
            with lock:
                if self.drain() is None:
                    return None
            s = found()
            if s is not None:
                break
            now = clock()
            if now < spin_end:
                continue
            spun_ok = False
            if now >= end:
                break
            self.lease_ns = now + READ_LEASE_NS
            try:
                select.select([fd], [], [], min(end - now, READ_LEASE_NS // 2) * 1e-9)
            except (OSError, ValueError):    # closed under us
                return None
        if spin is not None:
            spin.end(clock() * 1e-9, spun_ok and s is not None)
        return s

    def release_reads(self) -> None:
        """The loop stopped calling read_until(): the reader thread takes the socket back now."""
        self.lease_ns = 0
        self.reader_wake.set()

    def _recv(self):
        """One datagram (or stream chunk) -> (bytes, sender address or None); b"" when none is
        ready, None once the link is closed."""
        port = self.server_port
        try:
            if port is not None:
                try:
                    return port.recvfrom(65535)
                except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                    return b"", None
            return self.conn.recv(4096), None
        except OSError:
            if self.stop.is_set():
                return None
            return b"", None

    def _parse_datagram(self, data):
        counters, mav = self.counters, self.mav
        try:
            msgs = self.parse(data)
        except Exception as exc:   # robust_parsing should make this impossible
            counters["bad_data"] += 1
            self.on_error("parser", exc)
            msgs = None
        if self.datagrams and mav.buf_len():
            # a MAVLink packet never spans UDP datagrams: a partial one left over is
            # garbage and must not swallow the next datagram's packets
            counters["bad_data"] += 1
            mav.buf = bytearray()
            mav.buf_index = 0
            mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        return msgs

    def drain(self):
        """Read every datagram that is ready (non-blocking) and dispatch its messages.
        -> number of datagrams read, None once the link is closed."""
        dispatch, counters, clients = self.dispatch, self.counters, self.clients
        target_sys, target_comp = self.target_system, self.target_component
        got = False
        n = 0
        while True:  # drain every datagram that is ready
            got_data = self._recv()
            if got_data is None:
                return None
            data, addr = got_data
            if not data:
                return n
            n += 1
            msgs = self._parse_datagram(data)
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
                    self.last_rx_ns = time.monotonic_ns()
                try:
                    accepted = handler(m) is not False
                except Exception as exc:   # never let one message end the reader
                    accepted = False
                    self.on_error(m.get_type(), exc)
                if accepted and addr is not None and addr not in clients:
                    clients.add(addr)     # a sender of valid autopilot messages: a peer
                    self.conn.clients_last_alive[addr] = time.time()
