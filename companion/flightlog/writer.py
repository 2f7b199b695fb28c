"""The companion's MCAP flight-log writer: O(1) calls on the control loop, a writer process.

The logging calls copy their numbers into a slot of a shared-memory ring (``ring.py``): one
``struct.pack_into`` per call, no encoding, no system call, no lock. All calls of one tick (same
``t``) fill one slot; the slot is sealed when a call for another tick arrives (or at ``close()``),
and becomes ONE ``/tick`` message (``frbfnn.Tick``, protobuf). A separate process, forked at
construction (``writer_process.py``), encodes, compresses and writes the MCAP file, so the
writer's work never holds the control process's GIL. Events go over a pipe and are never
dropped; a full ring (disk stall) drops the newest ticks, counts them, and the log says so
(``full_wait_s`` > 0, as in lockstep: the caller first waits that long for room).

Crash safety: the writer process closes the current MCAP chunk and flushes the file at least
every ``flush_interval_s`` wall seconds. If the control process dies, the writer process sees its
pipe close, writes what the ring holds and finishes the file (footer, index). If both die, the
file reads back (non-seeking pass, ``companion.flightlog.reader``) up to the last flushed chunk.

Disk full (or any OSError writing the file, or the file reaching ``max_bytes``) mid-flight: the
writer process stops logging for good, tries once to leave an ERROR event in the file and tells
the control process, which calls ``on_error(text)`` once (from a small thread that waits on that
pipe) and turns every later logging call into a no-op, so the control loop goes on. ``error``
holds the exception, ``stopped_t_s`` the last tick's vehicle time at the last successful flush
(the file holds at least that much; None: no flush succeeded), and ``close()`` raises
FlightLogError naming it.

Timestamps: MCAP log_time = publish_time = vehicle time since boot of the sample, in ns.
Linux/POSIX only (``os.fork``, anonymous shared ``mmap``).
"""
from __future__ import annotations

import datetime as _dt
import math
import mmap
import os
import pickle
import platform
import re
import struct
import threading
import time
from pathlib import Path
from typing import Mapping

from mcap.writer import CompressionType, Writer

from . import ring as _r
from .schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, level_number, topics
from .writer_process import _media as _media_type
from .writer_process import child_main   # imported here: nothing is imported after the fork

# Defaults for the writer (the one place they live; config may override flush_interval_s).
DEFAULT_FLUSH_INTERVAL_S = 1.0
DEFAULT_QUEUE_SIZE = 16_384    # ticks the ring holds (16 s at 1 kHz; 11 MB of shared memory)
CHUNK_SIZE_BYTES = 1024 * 1024  # chunks also close at every flush (1 s): ~300 KB at 1 kHz
# chunk compression: "small" = zstd's optimal parser, 3-byte matches (~0.42 of the size, ~30 us
# of writer-process CPU per 1 kHz tick); "fast" = zstd level 3 (~0.54, a few us)
COMPRESSIONS = ("small", "fast")
DISPLAY_RATE_HZ = 25.0          # /vehicle/pose and /tf: the 3D panel's views of the state
_EVENT_TEXT_MAX = 3000          # an event frame stays below PIPE_BUF: written whole or not at all

class FlightLogError(Exception):
    """A flight log could not be written or read; the message names the file and the problem."""


def log_path(log_dir, scenario: str, controller: str, now: _dt.datetime | None = None) -> Path:
    """``<log_dir>/<YYYYmmdd-HHMMSS>_<scenario>_<controller>.mcap`` (local time).

    Characters other than letters, digits, ``.``, ``-`` are replaced by ``-`` in the names.
    If that file already exists a ``-1``, ``-2``... suffix is added so a run never overwrites one.
    """
    now = now or _dt.datetime.now()
    def clean(s: str) -> str:
        return re.sub(r"[^A-Za-z0-9.\-]+", "-", str(s)).strip("-") or "none"
    stem = f"{now:%Y%m%d-%H%M%S}_{clean(scenario)}_{clean(controller)}"
    path = Path(log_dir) / f"{stem}.mcap"
    n = 1
    while path.exists():
        path = Path(log_dir) / f"{stem}-{n}.mcap"
        n += 1
    return path


def run_metadata(scenario: str, controller: str, config_yaml: str = "",
                 extra: Mapping[str, str] | None = None,
                 now: _dt.datetime | None = None) -> dict[str, dict[str, str]]:
    """The standard metadata records: ``run`` (scenario, controller, start time, versions) and
    ``config`` (the YAML text as one string). ``wall_time`` is added by the writer itself."""
    from importlib.metadata import PackageNotFoundError, version

    def ver(pkg: str) -> str:
        try:
            return version(pkg)
        except PackageNotFoundError:
            return "unknown"

    now = now or _dt.datetime.now().astimezone()
    run = {
        "scenario": str(scenario),
        "controller": str(controller),
        "start_time": now.isoformat(),
        "frbfnn_flight_version": ver("frbfnn-flight"),
        "python_version": platform.python_version(),
        "pymavlink_version": ver("pymavlink"),
        "mcap_version": ver("mcap"),
        "numpy_version": ver("numpy"),
    }
    run.update({str(k): str(v) for k, v in (extra or {}).items()})
    return {"run": run, "config": {"yaml": config_yaml}}





_NAN = math.nan
_NAN3 = (_NAN, _NAN, _NAN)
_AXIS_NAN = (_NAN,) * 8
_MOTOR_S = {n: struct.Struct(f"<B7x{n}d").pack_into for n in range(_r.MAX_MOTORS + 1)}
_FRAME = struct.Struct("!i")   # multiprocessing.Connection's framing: length, then the pickle
# the hot path's names, bound once
_STATE, _SETPOINT, _AXES, _COMMAND, _MOTORS, _TIMING = (
    _r.STATE, _r.SETPOINT, _r.AXES, _r.COMMAND, _r.MOTORS, _r.TIMING)
_STATE_OFF, _SETPOINT_OFF, _AXES_OFF, _COMMAND_OFF, _MOTORS_OFF, _TIMING_OFF = (
    _r.STATE_OFF, _r.SETPOINT_OFF, _r.AXES_OFF, _r.COMMAND_OFF, _r.MOTORS_OFF, _r.TIMING_OFF)
_pack_state, _pack_setpoint, _pack_axes = (_r.STATE_S.pack_into, _r.SETPOINT_S.pack_into,
                                           _r.AXES_S.pack_into)
_pack_command, _pack_timing = _r.COMMAND_S.pack_into, _r.TIMING_S.pack_into
_U64, _commit = _r.U64, _r.commit


def _axis(a) -> tuple:
    """One axis's values in ring order (a missing key -> NaN; a None value makes the pack raise
    struct.error, and _axis_nan() is used instead)."""
    if a is None:
        return _AXIS_NAN
    g = a.get
    return (g("z1", _NAN), g("z2", _NAN), g("z3", _NAN), g("nn", _NAN), g("u", _NAN),
            g("u_sat", _NAN), g("u_obs", _NAN), g("x_d", _NAN))


def _axis_nan(a) -> tuple:
    return tuple(_NAN if v is None else v for v in _axis(a))


class FlightLogWriter:
    """Writes one flight's MCAP log through a writer process (see the module docstring).

    metadata: {record name: {key: value}} written as MCAP Metadata records (values str()-ed);
    attachments: {file name: bytes} (e.g. ``config.yaml``, the network model file).
    queue_size: ticks the shared ring holds before it drops (disk stall).
    compression: "small" (default) or "fast" chunk compression (``COMPRESSIONS``).
    on_error: called once, from a waiting thread, with a one-line text if writing fails.
    fileobj: write there instead of opening ``path`` (tests inject failing files; inherited by
    the forked writer process).
    max_bytes: > 0, the file never grows beyond it: the writer process's RLIMIT_FSIZE (the kernel
    refuses the write, EFBIG) stops logging as a full disk does (config log.max_mb).
    All ``t`` arguments are vehicle time since boot in seconds.
    """

    def __init__(self, path, metadata: Mapping[str, Mapping[str, str]],
                 attachments: Mapping[str, bytes] | None = None,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
                 queue_size: int = DEFAULT_QUEUE_SIZE, source_name: str = "companion",
                 on_error=None, fileobj=None, display_rate_hz: float = DISPLAY_RATE_HZ,
                 compression: str = "small", full_wait_s: float = 0.0, max_bytes: int = 0):
        if not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be > 0, got {flush_interval_s!r}")
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size!r}")
        if not display_rate_hz > 0:
            raise ValueError(f"display_rate_hz must be > 0, got {display_rate_hz!r}")
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")
        if not max_bytes >= 0:
            raise ValueError(f"max_bytes must be >= 0, got {max_bytes!r}")
        self.path = Path(path)
        self.max_bytes = int(max_bytes)
        self.flush_interval_s = float(flush_interval_s)
        self._on_error = on_error
        if fileobj is not None:
            file = fileobj
        else:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                file = open(self.path, "wb")
            except OSError as e:
                raise FlightLogError(f"{self.path}: cannot create flight log: {e}") from e
        try:
            mcap, channels = _start_file(file, metadata, attachments)
        except OSError as e:
            file.close()
            raise FlightLogError(f"{self.path}: cannot write flight log: {e}") from e

        self.dropped = 0           # ticks dropped because the ring was full
        # a full ring: wait up to this long for the writer process before dropping (lockstep: time
        # is virtual and the plant waits for us, so nothing need be lost); 0: drop at once (realtime)
        self.full_wait_s = float(full_wait_s)
        self.full_waits = 0        # ticks that waited for room
        self.messages_written = 0  # MCAP messages (known after close())
        self.encode_errors = 0     # calls whose values could not be logged (bad input)
        self.error: BaseException | None = None  # why logging stopped, if it did
        self.failed = False                        # logging stopped (error); calls are no-ops
        self.stopped_t_s: float | None = None      # failed: the file holds ticks at least to this, s
        self._closed = False
        self._late_attachments: list[tuple[str, bytes]] = []
        self._n = queue_size
        self._buf = mmap.mmap(-1, _r.ring_bytes(queue_size))
        self._view = memoryview(self._buf)
        for page in range(0, len(self._buf), mmap.PAGESIZE):
            self._buf[page] = 0    # touch every page now, not one fault per page in flight
        self._scratch = _r.HEADER_SIZE + queue_size * _r.SLOT_SIZE
        self._w = 0                # ticks committed
        self._open = False         # a slot is being filled
        self._off = self._scratch
        self._t = 0.0
        self._present = 0
        self._codes: dict[str, int] = {}
        self._pending: list[bytes] = []   # control frames the pipe could not take yet
        self._lock = threading.Lock()
        self._stats: dict = {}
        ctl_r, ctl_w = os.pipe()
        st_r, st_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the writer process: never returns
            child_main(self._buf, queue_size, mcap, file, channels, ctl_r, st_w,
                       self.flush_interval_s, source_name, 1.0 / display_rate_hz,
                       keep_fds={ctl_r, st_w}, small=compression == "small",
                       max_bytes=self.max_bytes)
        os.close(ctl_r)
        os.close(st_w)
        self.pid = pid
        self._ctl = ctl_w
        os.set_blocking(ctl_w, False)
        self._status = st_r
        if fileobj is None:
            file.close()           # the writer process has its own copy of the descriptor
        self._monitor = threading.Thread(target=self._watch, name="flightlog-status", daemon=True)
        self._monitor.start()

    # ---- caller side: a pack_into per call, no encoding -----------------------------------
    # Each call: the open slot if it is this tick's and lacks this kind (the common case, tested
    # inline), else _slot() seals it and opens the next. A failing pack (bad input) is _bad().
    def _slot(self, t, kind: int) -> int:
        """Offset of the slot for tick ``t`` (sealing the open one if ``t`` is another tick or
        the kind is already there); the scratch slot if the ring is full."""
        if self._open:
            if t == self._t and not self._present & kind:
                return self._off
            self._seal()
        if t != t or t is None:      # NaN / None: cannot be a log time
            raise ValueError(f"bad time {t!r}")
        self._t = float(t)
        self._open = True
        self._present = 0
        if self._w - _U64.unpack_from(self._buf, 8)[0] >= self._n and not self._room():
            self.dropped += 1
            _U64.pack_into(self._buf, 16, self.dropped)
            self._off = self._scratch
        else:
            self._off = _r.slot_offset(self._w, self._n)
        return self._off

    def _room(self) -> bool:
        """The ring is full: wait (full_wait_s at most, while logging works) for the writer
        process to take a slot. True if it did."""
        if self.full_wait_s <= 0.0 or self.failed:
            return False
        self.full_waits += 1
        end = time.monotonic() + self.full_wait_s
        while time.monotonic() < end and not self.failed:
            time.sleep(0.0005)
            if self._w - _U64.unpack_from(self._buf, 8)[0] < self._n:
                return True
        return False

    def _seal(self) -> None:
        self._open = False
        if self._off == self._scratch or not self._present:
            return
        _commit(self._view, self._off, self._w + 1, self._present, self._t)
        self._w += 1
        _U64.pack_into(self._buf, 0, self._w)

    def _bad(self, kind: int, t, e: Exception) -> None:
        """A sample that cannot be logged (e.g. None where a sequence belongs): skipped, counted,
        the first one reported as an ERROR event; the log goes on."""
        self.encode_errors += 1
        if self.encode_errors == 1:
            self.event(t if isinstance(t, (int, float)) and t == t else self._t, "ERROR",
                       f"flight log: cannot encode {_r.KIND_NAMES[kind]} sample: {e!r}")

    def _code(self, s) -> int:
        c = self._codes.get(s)
        if c is None:
            c = len(self._codes) + 1
            self._codes[s] = c
            self._send(("str", c, str(s)))
        return c

    def vehicle_state(self, t, quat_wxyz, rates_frd, pos_ned, vel_ned, euler) -> None:
        """State sample: quaternion body->world (w,x,y,z), body rates rad/s, NED m and m/s,
        Euler (roll, pitch, yaw) rad."""
        if self.failed:
            return
        try:
            off = (self._off if self._open and t == self._t and not self._present & _STATE
                   else self._slot(t, _STATE))
            _pack_state(self._buf, off + _STATE_OFF, *quat_wxyz, *euler, *rates_frd, *pos_ned,
                        *vel_ned)
            self._present |= _STATE
        except Exception as e:
            self._bad(_STATE, t, e)

    def setpoint(self, t, roll_d, pitch_d, yaw_d, thrust_n, pos_ned_d, vel_ned_d,
                 phase: str) -> None:
        """Desired attitude (rad), collective thrust (N), position/velocity reference (NED,
        may be None) and the mission phase name."""
        if self.failed:
            return
        try:
            off = (self._off if self._open and t == self._t and not self._present & _SETPOINT
                   else self._slot(t, _SETPOINT))
            code = self._codes.get(phase) or self._code(phase)
            _pack_setpoint(self._buf, off + _SETPOINT_OFF, roll_d, pitch_d, yaw_d, thrust_n,
                           *(_NAN3 if pos_ned_d is None else pos_ned_d),
                           *(_NAN3 if vel_ned_d is None else vel_ned_d), code,
                           pos_ned_d is not None, vel_ned_d is not None)
            self._present |= _SETPOINT
        except Exception as e:
            self._bad(_SETPOINT, t, e)

    def control_axes(self, t, axes: dict) -> None:
        """{'roll'|'pitch'|'yaw': {'z1','z2','z3','nn','u','u_obs', 'u_sat','x_d'}} (a missing
        key -> NaN, a missing axis -> absent). u_sat and x_d are not stored: they are the
        tick's command torque and setpoint attitude (the reader gives those back)."""
        if self.failed:
            return
        try:
            off = (self._off if self._open and t == self._t and not self._present & _AXES
                   else self._slot(t, _AXES))
            g = axes.get
            r, p, y = g("roll"), g("pitch"), g("yaw")
            try:
                _pack_axes(self._buf, off + _AXES_OFF, *_axis(r), *_axis(p), *_axis(y),
                           (r is not None) | (p is not None) << 1 | (y is not None) << 2)
            except struct.error:           # a None value ('d' refuses it): NaN
                _pack_axes(self._buf, off + _AXES_OFF, *_axis_nan(r), *_axis_nan(p),
                           *_axis_nan(y),
                           (r is not None) | (p is not None) << 1 | (y is not None) << 2)
            self._present |= _AXES
        except Exception as e:
            self._bad(_AXES, t, e)

    def command(self, t, torque_nm, thrust_n, normalized, mode: str) -> None:
        """What was sent: torque (N m, roll/pitch/yaw), thrust (N), the 4 normalised controls
        (roll, pitch, yaw, thrust) and the output mode name."""
        if self.failed:
            return
        try:
            off = (self._off if self._open and t == self._t and not self._present & _COMMAND
                   else self._slot(t, _COMMAND))
            code = self._codes.get(mode) or self._code(mode)
            _pack_command(self._buf, off + _COMMAND_OFF, *torque_nm, thrust_n, *normalized, code)
            self._present |= _COMMAND
        except Exception as e:
            self._bad(_COMMAND, t, e)

    def motors(self, t, outputs) -> None:
        """ACTUATOR_OUTPUT_STATUS motor throttles (0..1), at most 16."""
        if self.failed:
            return
        try:
            off = (self._off if self._open and t == self._t and not self._present & _MOTORS
                   else self._slot(t, _MOTORS))
            _MOTOR_S[len(outputs)](self._buf, off + _MOTORS_OFF, len(outputs), *outputs)
            self._present |= _MOTORS
        except Exception as e:
            self._bad(_MOTORS, t, e)

    def timing(self, t, period_s, compute_s, missed: int) -> None:
        """Loop timing: measured period (s), compute time (s), deadlines missed so far
        (cumulative count since the start of the loop)."""
        if self.failed:
            return
        try:
            off = (self._off if self._open and t == self._t and not self._present & _TIMING
                   else self._slot(t, _TIMING))
            _pack_timing(self._buf, off + _TIMING_OFF, period_s, compute_s, missed)
            self._present |= _TIMING
        except Exception as e:
            self._bad(_TIMING, t, e)

    def event(self, t, level, text: str) -> None:
        """A foxglove.Log event (level 'DEBUG'|'INFO'|'WARNING'|'ERROR'|'FATAL' or 0..5).
        Never dropped (unless logging has stopped on a write error: then a no-op); thread-safe."""
        if self.failed:
            return
        text = str(text)
        if len(text) > _EVENT_TEXT_MAX:
            text = text[:_EVENT_TEXT_MAX] + " [...]"
        self._send(("event", t if isinstance(t, (int, float)) else math.nan,
                    level_number(level), text))

    def _send(self, msg) -> None:
        """One control frame to the writer process without ever blocking: what the pipe cannot
        take now waits in ``_pending`` for the next call (frames below PIPE_BUF go whole)."""
        data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
        frame = _FRAME.pack(len(data)) + data
        with self._lock:
            self._pending.append(frame)
            try:
                while self._pending:
                    os.write(self._ctl, self._pending[0])
                    self._pending.pop(0)
            except BlockingIOError:
                pass
            except OSError:             # the writer process is gone; _watch reports it
                self._pending.clear()

    def attach_at_close(self, name: str, data: bytes) -> None:
        """An attachment known only at the end of the flight (e.g. the online-adapted network):
        written by close(), so a flight that dies before close() does not have it."""
        self._late_attachments.append((str(name), bytes(data)))

    def close(self) -> None:
        """Seal the last tick, hand the late attachments over, wait until the writer process
        has written everything and finished the file. Idempotent. Raises FlightLogError if
        writing failed."""
        if self._closed:
            return
        self._closed = True
        if self._open:
            self._seal()
        with self._lock:
            os.set_blocking(self._ctl, True)
            try:
                for frame in self._pending:
                    os.write(self._ctl, frame)
                self._pending.clear()
                for name, data in self._late_attachments:
                    _send_all(self._ctl, ("attach", name, data))
                _send_all(self._ctl, ("close",))
            except OSError:
                pass                    # the writer process is gone: _watch has its reason
            os.close(self._ctl)
        self._monitor.join()
        os.waitpid(self.pid, 0)
        os.close(self._status)
        self._view.release()
        self._buf.close()
        self.messages_written = self._stats.get("messages_written", 0)
        self.encode_errors += self._stats.get("encode_errors", 0)
        if self.error is not None:
            raise FlightLogError(f"{self.path}: flight log writer failed: {self.error!r}") \
                from self.error

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---- the status pipe --------------------------------------------------------------
    def _watch(self) -> None:
        """Wait (blocked, holding no GIL) for the writer process's reports."""
        f = os.fdopen(os.dup(self._status), "rb")
        try:
            while True:
                try:
                    msg = pickle.load(f)
                except (EOFError, pickle.UnpicklingError, OSError):
                    if "messages_written" not in self._stats and self.error is None:
                        self.error = RuntimeError("the flight log writer process ended "
                                                  "without finishing the file")
                        self.failed = True
                    return
                if msg[0] == "error":
                    _, err_no, text, self.stopped_t_s = msg
                    self.error = (OSError(err_no, text.split(": ", 1)[-1]) if err_no
                                  else RuntimeError(text))
                    self.failed = True
                    if self._on_error is not None:
                        try:
                            self._on_error(text)
                        except Exception:
                            pass
                elif msg[0] == "done":
                    self._stats = msg[1]
                    return
        finally:
            f.close()


def _send_all(fd: int, msg) -> None:
    data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_FRAME.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _start_file(file, metadata, attachments):
    """Header, schemas, channels, metadata, attachments; flushed (before the fork, so the
    writer process does not inherit buffered bytes). Returns (mcap writer, {topic: channel})."""
    mcap = Writer(file, chunk_size=CHUNK_SIZE_BYTES, compression=CompressionType.ZSTD)
    mcap.start(profile="", library="frbfnn-flight companion.flightlog")
    channels: dict[str, int] = {}
    for topic, (name, schema) in topics().items():
        sid = mcap.register_schema(name, SCHEMA_ENCODING, schema)
        channels[topic] = mcap.register_channel(topic, MESSAGE_ENCODING, sid)
    wall = time.time_ns()
    md = {str(k): {str(a): str(b) for a, b in v.items()} for k, v in metadata.items()}
    md.setdefault("wall_time", {
        "start_unix_ns": str(wall),
        "start_iso": _dt.datetime.fromtimestamp(wall / 1e9).astimezone().isoformat(),
    })
    for name, rec in md.items():
        mcap.add_metadata(name, rec)
    for name, data in (attachments or {}).items():
        mcap.add_attachment(create_time=wall, log_time=0, name=str(name),
                            media_type=_media_type(str(name)), data=bytes(data))
    mcap.flush()   # through mcap's own buffer (it wraps an unbuffered file in one) into the file
    return mcap, channels
