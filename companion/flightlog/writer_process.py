"""The flight log's writer process (forked by ``FlightLogWriter``): takes sealed ticks from the
shared ring, encodes each as one ``/tick`` message (``tick_encoding.py``), adds the display-rate
``/vehicle/pose`` and ``/tf`` views and the ``/events`` from the control pipe, and writes the MCAP
file (zstd chunks, closed and flushed at least every ``flush_interval_s``).

It ends when the control process says ``close`` or when the control pipe reaches end-of-file
(the control process died): either way it first writes everything the ring still holds and then
finishes the file. SIGINT is ignored (a Ctrl-C in the terminal reaches the whole process group;
the control process decides how the flight ends). Reports go back over the status pipe:
``("error", errno, text, t)`` once if the file cannot be written (t: the vehicle time of the
last tick in the file when a flush last succeeded, s; None if none did), ``("done", stats)`` at the end. With ``max_bytes`` the file size is
bounded by the kernel (RLIMIT_FSIZE on this process, SIGXFSZ ignored): a write beyond it fails
with EFBIG and logging stops exactly as on a full disk.
"""
from __future__ import annotations

import math
import os
import pickle
import resource
import select
import signal
import struct
import time

import mcap.writer as _mcap_writer
import zstandard
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from . import ring as _r
from .schemas import BODY_FRAME, ENU_FRAME, TICK_TOPIC, WORLD_FRAME
from .tick_encoding import TickEncoder

_BATCH = 1024             # ticks between looks at the pipe and the flush deadline
# wait on the control pipe when there is nothing to write: the ring holds 16 s of ticks and the
# pipe wakes us for events and close, so a long wait loses nothing; each wake-up costs a core
# 40-90 us here, taken from the two lockstep processes (at 5 ms: 200 wake-ups/s, now 50)
_IDLE_S = 0.02
_STUCK_LIMIT = 50         # looks at an unsealed slot (~1 s) before it is given up
_FRAME = struct.Struct("!i")
_S2 = math.sqrt(0.5)
_AXIS_SHAPES = {m: {n: {} for i, n in enumerate(("roll", "pitch", "yaw")) if m >> i & 1}
                for m in range(8)}


class _ChunkCompressor:
    """zstd with the optimal parser and 3-byte matches for the chunks: our rows of float32
    fields compress to ~0.42 of their size at ~15 MB/s, where zstd's default level 3 gives
    ~0.54 at ~200 MB/s (bench/bench_flightlog.py, docs/flightlog.md). The frames are ordinary
    zstd: every reader (Foxglove, mcap) decodes them."""

    def __init__(self):
        self._c = zstandard.ZstdCompressor(compression_params=zstandard.ZstdCompressionParameters(
            window_log=20, chain_log=16, hash_log=16, search_log=1, min_match=3,
            target_length=8, strategy=zstandard.STRATEGY_BTOPT))

    def compress(self, data: bytes) -> bytes:
        return self._c.compress(data)


def use_chunk_compressor() -> None:
    """mcap 1.x's Writer compresses a chunk with ``zstandard.compress`` (level 3, no other
    choice): give it ours instead. Done in the writer process only, after the fork."""
    _mcap_writer.zstandard = _ChunkCompressor()


def child_main(buf, n_slots, mcap, file, channels, ctl_fd, status_fd, flush_interval_s,
               source_name, display_period_s, keep_fds, small: bool = True,
               max_bytes: int = 0) -> None:
    """Entry point after the fork; never returns. max_bytes > 0: the file's size limit."""
    code = 0
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if max_bytes > 0:
            limit_file_size(max_bytes)
        if small:
            use_chunk_compressor()
        keep = set(keep_fds) | {0, 1, 2}
        try:
            keep.add(file.fileno())
        except (AttributeError, OSError, ValueError):
            pass
        _close_other_fds(keep)
        _Writer(buf, n_slots, mcap, file, channels, ctl_fd, status_fd, flush_interval_s,
                source_name, display_period_s).run()
    except BaseException:
        code = 1
    finally:
        os._exit(code)


def limit_file_size(max_bytes: int) -> None:
    """This process writes no file beyond max_bytes: the kernel's RLIMIT_FSIZE makes such a
    write fail with EFBIG (SIGXFSZ, which would kill the process, ignored)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    _, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    soft = max_bytes if hard == resource.RLIM_INFINITY else min(max_bytes, hard)
    resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def _close_other_fds(keep: set[int]) -> None:
    """The fork inherited every descriptor of the control process (sockets of the MAVLink
    link...): close them, so that closing one there really closes it."""
    try:
        fds = [int(x) for x in os.listdir("/proc/self/fd")]
    except OSError:
        fds = range(3, 1024)
    for fd in fds:
        if fd not in keep:
            try:
                os.close(fd)
            except OSError:
                pass


def _t_ns(t) -> int:
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f"non-finite time {t!r}")
    return max(0, int(round(t * 1e9)))


class _Writer:
    def __init__(self, buf, n_slots, mcap, file, channels, ctl_fd, status_fd, flush_interval_s,
                 source_name, display_period_s):
        self.ring = _r.RingReader(buf, n_slots)
        self.mcap, self.file, self.ch = mcap, file, channels
        self.ctl, self.status = ctl_fd, os.fdopen(status_fd, "wb")
        self.flush_interval_s = flush_interval_s
        self.source_name = source_name
        self.display_period_s = display_period_s
        self.enc = TickEncoder()
        self.codes: dict[int, str] = {}
        self.inbox = bytearray()
        self.late: list[tuple[str, bytes]] = []
        self.closing = False
        self.parent_gone = False
        self.eof = False
        self.failed = False
        self.messages_written = 0
        self.encode_errors = 0
        self.dropped_reported = 0
        self.last_t = 0.0
        self.flushed_t = None      # the last tick's time when a flush last succeeded
        self.next_display_t = -math.inf
        self.next_enu_t = -math.inf
        self.dirty = False

    # ---- main loop --------------------------------------------------------------------
    def run(self) -> None:
        next_flush = time.monotonic() + self.flush_interval_s
        while True:
            try:
                self._read_pipe(0.0)
                n = 0 if self.failed else self._drain()
                now = time.monotonic()
                if now >= next_flush:
                    if self.dirty and not self.failed:
                        self.mcap.flush()      # finalises the chunk in progress + file flush
                        self.dirty = False
                        self.flushed_t = self.last_t
                    next_flush = now + self.flush_interval_s
                if self.closing and (self.failed or not self.ring.pending()):
                    break
                if n == 0:
                    self._read_pipe(_IDLE_S)
            except Exception as e:          # disk full etc.: stop for good, say so once
                self._stop_logging(e)
        if not self.failed:
            try:
                if self.parent_gone:
                    self._event(self.last_t, 3, "flight log: the control process ended without "
                                                "closing the log; the writer process finished it")
                wall = time.time_ns()
                for name, data in self.late:
                    self.mcap.add_attachment(create_time=wall, log_time=_t_ns(self.last_t),
                                             name=name, media_type=_media(name), data=data)
                self.mcap.finish()
                # finish() leaves its last records in mcap's stream (the file itself, or the
                # BufferedWriter mcap wraps a raw file in); flush() pushes them into the file
                self.mcap.flush()
            except Exception as e:
                self._stop_logging(e)
        try:
            self.file.close()
        except Exception:
            pass
        self._report(("done", {"messages_written": self.messages_written,
                               "encode_errors": self.encode_errors,
                               "failed": self.failed}))

    def _report(self, msg) -> None:
        try:
            pickle.dump(msg, self.status)
            self.status.flush()
        except Exception:
            pass

    def _stop_logging(self, e: Exception) -> None:
        if self.failed:
            return
        self.failed = True
        what = f"{e.strerror or e}" if isinstance(e, OSError) else repr(e)
        text = (f"flight log stopped at t = {self.last_t:.3f} s: {what} "
                f"({self.messages_written} messages written); control continues")
        try:   # the file may take one more small record (it often will not)
            self._event(self.last_t, 4, text)
            self.mcap.flush()
        except Exception:
            pass
        self._report(("error", e.errno if isinstance(e, OSError) else 0, text, self.flushed_t))

    # ---- the control pipe -------------------------------------------------------------
    def _read_pipe(self, timeout: float) -> None:
        if self.eof:
            return
        r, _, _ = select.select([self.ctl], [], [], timeout)
        if not r:
            return
        data = os.read(self.ctl, 1 << 16)
        if not data:                        # end of the pipe: after "close", or a dead parent
            if not self.closing:
                self.parent_gone = self.closing = True
            self.eof = True
            return
        self.inbox += data
        while len(self.inbox) >= 4:
            (n,) = _FRAME.unpack_from(self.inbox, 0)
            if len(self.inbox) < 4 + n:
                break                       # the rest of a large frame comes with later reads
            msg = pickle.loads(bytes(self.inbox[4: 4 + n]))
            del self.inbox[: 4 + n]
            self._handle(msg)

    def _handle(self, msg) -> None:
        kind = msg[0]
        if kind == "str":
            self.codes[msg[1]] = msg[2]
        elif kind == "event":
            if not self.failed:
                _, t, level, text = msg
                self._event(t, level, text)
        elif kind == "attach":
            self.late.append((msg[1], msg[2]))
        elif kind == "close":
            self.closing = True

    # ---- writing ----------------------------------------------------------------------
    def _add(self, topic: str, t_ns: int, data: bytes) -> None:
        self.mcap.add_message(self.ch[topic], t_ns, data, t_ns)
        self.messages_written += 1
        self.dirty = True

    def _event(self, t, level: int, text: str) -> None:
        try:
            t_ns = _t_ns(t)
        except (TypeError, ValueError):
            t_ns = _t_ns(self.last_t)
        m = Log(level=level, message=text, name=self.source_name, file="", line=0)
        m.timestamp.FromNanoseconds(t_ns)
        self._add("/events", t_ns, m.SerializeToString())

    def _drain(self) -> int:
        ring = self.ring
        n = 0
        dropped = ring.dropped()
        if dropped != self.dropped_reported:
            self._event(self.last_t, 3, f"flight log queue full: dropped "
                                        f"{dropped - self.dropped_reported} ticks (total {dropped})")
            self.dropped_reported = dropped
        while n < _BATCH:
            slot = ring.take()
            if slot is None:
                if ring.stuck > _STUCK_LIMIT:
                    ring.skip()
                    self.encode_errors += 1
                    continue
                break
            n += 1
            try:
                self._tick(slot)
            except Exception as e:
                if isinstance(e, OSError):
                    raise
                self.encode_errors += 1
                if self.encode_errors == 1:
                    self._event(self.last_t, 4, f"flight log: cannot encode a tick: {e!r}")
        return n

    def _string(self, code: int) -> bytes:
        s = self.codes.get(code)
        if s is None:              # its pipe frame has not arrived yet: wait for it a little
            self._read_pipe(0.1)
            s = self.codes.get(code, "?")
        return s.encode()

    def _tick(self, v) -> None:
        """Slot tuple (ring.SLOT order) -> one /tick message (+ the display views)."""
        present, t = v[2], v[3]
        t_ns = _t_ns(t)
        self.last_t = t_ns / 1e9
        vals: list = []
        key = [present]
        phase = mode = b""
        if present & _r.STATE:
            vals += v[4:20]
        if present & _r.SETPOINT:
            has_pos, has_vel = v[31], v[32]
            phase = self._string(v[30])
            vals += v[20:24]
            if has_pos:
                vals += v[24:27]
            if has_vel:
                vals += v[27:30]
            vals.append(phase)
            key += [has_pos, has_vel, len(phase)]
        if present & _r.AXES:
            mask = v[57]
            for i in range(3):           # z1 z2 z3 nn u, u_obs (u_sat, x_d: see schemas)
                if mask >> i & 1:
                    b = 33 + 8 * i
                    vals += v[b: b + 5]
                    vals.append(v[b + 6])
            key.append(mask)
        if present & _r.COMMAND:
            mode = self._string(v[66])
            vals += v[58:61]             # torque; thrust_n is the setpoint's (see schemas)
            vals += v[62:66]
            vals.append(mode)
            key.append(len(mode))
        if present & _r.MOTORS:
            k = v[67]
            vals += v[68:68 + k]
            key.append(k)
        if present & _r.TIMING:
            missed = v[86]
            vals += (v[84], v[85], 0 if missed < 0 else min(missed, 0xFFFFFFFF))

        def shape() -> dict:             # only when this shape is new
            sh: dict = {}
            if present & _r.STATE:
                sh["state"] = {"quat": {}, "euler": {}, "rates_frd": {}, "pos_ned": {},
                               "vel_ned": {}}
            if present & _r.SETPOINT:
                sh["setpoint"] = {"phase": len(phase)}
                if v[31]:
                    sh["setpoint"]["pos_ned_d"] = {}
                if v[32]:
                    sh["setpoint"]["vel_ned_d"] = {}
            if present & _r.AXES:
                sh["axes"] = {a: {} for a in _AXIS_SHAPES[v[57]]}
            if present & _r.COMMAND:
                sh["command"] = {"torque_nm": {}, "normalized": {}, "mode": len(mode)}
            if present & _r.MOTORS:
                sh["motors"] = {"outputs": v[67]}
            if present & _r.TIMING:
                sh["timing"] = {}
            return sh
        self._add(TICK_TOPIC, t_ns, self.enc.encode(tuple(key), shape, vals))
        if present & _r.STATE and self.last_t >= self.next_display_t:
            self.next_display_t = self.last_t + self.display_period_s
            self._display(t_ns, v)

    def _display(self, t_ns: int, v) -> None:
        """/vehicle/pose and /tf (ned -> base_link) from a state; enu -> ned once a second."""
        qw, qx, qy, qz = v[4:8]
        x, y, z = v[14:17]
        pose = PoseInFrame(frame_id=WORLD_FRAME)
        pose.timestamp.FromNanoseconds(t_ns)
        p, q = pose.pose.position, pose.pose.orientation
        p.x, p.y, p.z = x, y, z
        q.x, q.y, q.z, q.w = qx, qy, qz, qw
        self._add("/vehicle/pose", t_ns, pose.SerializeToString())
        tf = FrameTransform(parent_frame_id=WORLD_FRAME, child_frame_id=BODY_FRAME)
        tf.timestamp.FromNanoseconds(t_ns)
        tr, rot = tf.translation, tf.rotation
        tr.x, tr.y, tr.z = x, y, z
        rot.x, rot.y, rot.z, rot.w = qx, qy, qz, qw
        self._add("/tf", t_ns, tf.SerializeToString())
        if self.last_t >= self.next_enu_t:  # fixed enu -> ned: a 180 deg turn about (1,1,0)/sqrt2
            self.next_enu_t = self.last_t + 1.0
            tf = FrameTransform(parent_frame_id=ENU_FRAME, child_frame_id=WORLD_FRAME)
            tf.timestamp.FromNanoseconds(t_ns)
            tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = _S2, _S2, 0.0, 0.0
            self._add("/tf", t_ns, tf.SerializeToString())


def _media(name: str) -> str:
    ext = os.path.splitext(name)[1].lower()
    return {".yaml": "application/yaml", ".yml": "application/yaml", ".json": "application/json",
            ".txt": "text/plain", ".csv": "text/csv"}.get(ext, "application/octet-stream")
