"""The companion's MCAP flight-log writer: O(1) calls on the control loop, one writer thread.

Every public logging call puts one small tuple on a deque and returns; the background thread
encodes JSON and writes MCAP. If the telemetry deque is full (disk stall) the oldest telemetry is
dropped, counted, and reported as an event; events (``event()``) are never dropped.

Crash safety: the thread closes the current MCAP chunk and flushes the file at least every
``flush_interval_s`` wall seconds (``mcap.writer.Writer.flush()`` finalises the chunk in progress),
so a SIGKILLed process loses about that much. A file without ``finish()`` still reads back with a
non-seeking pass up to the last complete chunk (``companion.flightlog.reader``).

Disk full (or any OSError writing the file) mid-flight: the writer thread stops logging for good,
tries once to leave an ERROR event in the file, and reports the failure once through
``on_error(text)`` (the companion prints it); every later logging call is a no-op, so the control
loop goes on. ``error`` holds the exception and ``close()`` raises FlightLogError naming it.

Timestamps: MCAP log_time = publish_time = vehicle time since boot of the sample, in ns.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import re
import threading
import time
from collections import deque
from pathlib import Path
from typing import Mapping

from mcap.writer import CompressionType, Writer

from .schemas import (
    BODY_FRAME,
    ENU_FRAME,
    LOG_LEVELS,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    TOPICS,
    WORLD_FRAME,
    schema_bytes,
)

# Defaults for the writer (the one place they live; config may override flush_interval_s).
DEFAULT_FLUSH_INTERVAL_S = 1.0
DEFAULT_QUEUE_SIZE = 20_000  # telemetry items (~10 s at a 250 Hz loop with 8 calls per tick)
CHUNK_SIZE_BYTES = 128 * 1024  # small chunks: closing one holds the GIL ~1 ms, not ~3-4 ms
_IDLE_SLEEP_S = 0.005
_BATCH = 256  # items written between flush-deadline checks
_YIELD_EVERY_S = 0.0005  # while busy the writer thread sleeps _YIELD_SLEEP_S this often
_YIELD_SLEEP_S = 0.00005  # a real sleep, so a waiting control loop does get the GIL

_RAD2DEG = 180.0 / math.pi
_S2 = math.sqrt(0.5)
# enu -> ned: x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned, i.e. a 180 deg turn about (1,1,0)/sqrt2.
_ENU_TO_NED_ROT = {"x": _S2, "y": _S2, "z": 0.0, "w": 0.0}

# item kinds on the telemetry deque
_STATE, _SETPOINT, _AXES, _COMMAND, _MOTORS, _TIMING = range(6)
_KIND_NAMES = ("vehicle_state", "setpoint", "control_axes", "command", "motors", "timing")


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


def _media_type(name: str) -> str:
    ext = os.path.splitext(name)[1].lower()
    return {
        ".yaml": "application/yaml", ".yml": "application/yaml", ".json": "application/json",
        ".txt": "text/plain", ".csv": "text/csv",
    }.get(ext, "application/octet-stream")


def _finite_or_none(x):
    """Recursively replace non-finite floats by None (JSON has no NaN/inf)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_none(v) for v in x]
    return x


def _dumps(obj) -> bytes:
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
    except ValueError:
        return json.dumps(_finite_or_none(obj), separators=(",", ":"), allow_nan=False).encode()


def _xyz(v) -> dict | None:
    if v is None:
        return None
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _rpy(v, scale: float = 1.0) -> dict:
    return {"roll": float(v[0]) * scale, "pitch": float(v[1]) * scale, "yaw": float(v[2]) * scale}


def _level_number(level) -> int:
    if isinstance(level, int):
        return level if 0 <= level <= 5 else 0
    s = str(level).upper()
    s = {"WARN": "WARNING", "CRITICAL": "FATAL", "ERR": "ERROR"}.get(s, s)
    return LOG_LEVELS.get(s, 0)


class FlightLogWriter:
    """Writes one flight's MCAP log from a background thread (see the module docstring).

    metadata: {record name: {key: value}} written as MCAP Metadata records (values str()-ed);
    attachments: {file name: bytes} (e.g. ``config.yaml``, the network model file).
    on_error: called once, from the writer thread, with a one-line text if writing fails.
    fileobj: write there instead of opening ``path`` (tests inject failing files).
    All ``t`` arguments are vehicle time since boot in seconds.
    """

    def __init__(self, path, metadata: Mapping[str, Mapping[str, str]],
                 attachments: Mapping[str, bytes] | None = None,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
                 queue_size: int = DEFAULT_QUEUE_SIZE, source_name: str = "companion",
                 on_error=None, fileobj=None):
        if not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be > 0, got {flush_interval_s!r}")
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size!r}")
        self.path = Path(path)
        self.flush_interval_s = float(flush_interval_s)
        self._source_name = source_name
        self._on_error = on_error
        if fileobj is not None:
            self._file = fileobj
        else:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = open(self.path, "wb")
            except OSError as e:
                raise FlightLogError(f"{self.path}: cannot create flight log: {e}") from e
        try:
            self._start_file(metadata, attachments)
        except OSError as e:
            self._file.close()
            raise FlightLogError(f"{self.path}: cannot write flight log: {e}") from e

        self._telemetry: deque = deque(maxlen=queue_size)
        self._queue_size = queue_size
        self._events: deque = deque()
        self._late_attachments: list[tuple[str, bytes]] = []
        self.dropped = 0          # telemetry items dropped because the queue was full
        self._dropped_reported = 0
        self.messages_written = 0
        self.encode_errors = 0
        self.error: BaseException | None = None  # set if the writer thread died
        self.failed = False                        # logging stopped (error); calls are no-ops
        self._last_t = 0.0
        self._next_enu_tf_t = -math.inf
        self._stop = False
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="flightlog-writer", daemon=True)
        self._thread.start()

    def _start_file(self, metadata, attachments) -> None:
        self._mcap = Writer(self._file, chunk_size=CHUNK_SIZE_BYTES,
                            compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library="frbfnn-flight companion.flightlog")
        self._ch: dict[str, int] = {}
        for topic, (name, schema) in TOPICS.items():
            sid = self._mcap.register_schema(name, SCHEMA_ENCODING, schema_bytes(schema))
            self._ch[topic] = self._mcap.register_channel(topic, MESSAGE_ENCODING, sid)
        wall = time.time_ns()
        md = {str(k): {str(a): str(b) for a, b in v.items()} for k, v in metadata.items()}
        md.setdefault("wall_time", {
            "start_unix_ns": str(wall),
            "start_iso": _dt.datetime.fromtimestamp(wall / 1e9).astimezone().isoformat(),
        })
        for name, rec in md.items():
            self._mcap.add_metadata(name, rec)
        for name, data in (attachments or {}).items():
            self._mcap.add_attachment(create_time=wall, log_time=0, name=str(name),
                                      media_type=_media_type(str(name)), data=bytes(data))
        self._file.flush()

    # ---- caller side: O(1), no encoding -------------------------------------------------
    def _put(self, item) -> None:
        if self.failed:
            return
        q = self._telemetry
        if len(q) >= self._queue_size:
            self.dropped += 1   # deque(maxlen) discards the oldest on append
        q.append(item)

    def vehicle_state(self, t, quat_wxyz, rates_frd, pos_ned, vel_ned, euler) -> None:
        """State sample: quaternion body->world (w,x,y,z), body rates rad/s, NED m and m/s,
        Euler (roll, pitch, yaw) rad."""
        self._put((_STATE, t, quat_wxyz, rates_frd, pos_ned, vel_ned, euler))

    def setpoint(self, t, roll_d, pitch_d, yaw_d, thrust_n, pos_ned_d, vel_ned_d,
                 phase: str) -> None:
        """Desired attitude (rad), collective thrust (N), position/velocity reference (NED,
        may be None) and the mission phase name."""
        self._put((_SETPOINT, t, roll_d, pitch_d, yaw_d, thrust_n, pos_ned_d, vel_ned_d, phase))

    def control_axes(self, t, axes: dict) -> None:
        """{'roll'|'pitch'|'yaw': {'z1','z2','z3','nn','u','u_sat','x_d'}} (missing keys -> null).
        The dict is read by the writer thread later: pass a fresh one each call."""
        self._put((_AXES, t, axes))

    def command(self, t, torque_nm, thrust_n, normalized, mode: str) -> None:
        """What was sent: torque (N m, roll/pitch/yaw), thrust (N), the 4 normalised controls
        (roll, pitch, yaw, thrust) and the output mode name."""
        self._put((_COMMAND, t, torque_nm, thrust_n, normalized, mode))

    def motors(self, t, outputs) -> None:
        """ACTUATOR_OUTPUT_STATUS motor throttles (0..1)."""
        self._put((_MOTORS, t, outputs))

    def timing(self, t, period_s, compute_s, missed: int) -> None:
        """Loop timing: measured period (s), compute time (s), deadlines missed so far
        (cumulative count since the start of the loop)."""
        self._put((_TIMING, t, period_s, compute_s, missed))

    def event(self, t, level, text: str) -> None:
        """A foxglove.Log event (level 'DEBUG'|'INFO'|'WARNING'|'ERROR'|'FATAL' or 0..5).
        Never dropped (unless logging has stopped on a write error: then a no-op)."""
        if self.failed:
            return
        self._events.append((t, level, text))

    def attach_at_close(self, name: str, data: bytes) -> None:
        """An attachment known only at the end of the flight (e.g. the online-adapted network):
        written by close(), so a flight that dies before close() does not have it."""
        self._late_attachments.append((str(name), bytes(data)))

    def close(self) -> None:
        """Drain both queues, write the late attachments and the summary/index, close the
        file. Idempotent. Raises FlightLogError if the writer thread failed."""
        if self._closed:
            return
        self._closed = True
        self._stop = True
        self._thread.join()
        try:
            if self.error is None:
                wall = time.time_ns()
                for name, data in self._late_attachments:
                    self._mcap.add_attachment(create_time=wall, log_time=self._t_ns(self._last_t),
                                              name=name, media_type=_media_type(name), data=data)
                self._mcap.finish()
        except Exception as e:  # disk full etc.
            self.error = e
        finally:
            self._file.close()
        if self.error is not None:
            raise FlightLogError(f"{self.path}: flight log writer failed: {self.error!r}") \
                from self.error

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---- writer thread ------------------------------------------------------------------
    def _run(self) -> None:
        try:
            next_flush = time.monotonic() + self.flush_interval_s
            dirty = False
            while True:
                n = self._drain_some()
                dirty = dirty or n > 0
                now = time.monotonic()
                if now >= next_flush:
                    if dirty:
                        self._mcap.flush()   # finalises the chunk in progress + file flush
                        dirty = False
                    next_flush = now + self.flush_interval_s
                if n == 0:
                    if self._stop and not self._telemetry and not self._events:
                        return
                    time.sleep(_IDLE_SLEEP_S)
        except BaseException as e:  # keep the control loop alive; close() reports it
            self._stop_logging(e)

    def _stop_logging(self, e: BaseException) -> None:
        """The file cannot be written (disk full...): stop for good, say so once."""
        self.error = e
        self.failed = True
        self._telemetry.clear()
        self._events.clear()
        what = (f"{e.strerror or e}" if isinstance(e, OSError) else repr(e))
        text = (f"flight log stopped at t = {self._last_t:.3f} s: {what} "
                f"({self.messages_written} messages written); control continues")
        try:   # the file may take one more small record (it often will not)
            self._write_event(self._last_t, "ERROR", text)
            self._mcap.flush()
        except BaseException:
            pass
        if self._on_error is not None:
            try:
                self._on_error(text)
            except Exception:
                pass

    def _drain_some(self) -> int:
        """Write up to _BATCH telemetry items plus all pending events; return items handled."""
        n = 0
        ev = self._events
        while ev:
            t, level, text = ev.popleft()
            self._write_event(t, level, text)
            n += 1
        if self.dropped != self._dropped_reported:
            new = self.dropped - self._dropped_reported
            self._dropped_reported = self.dropped
            self._write_event(self._last_t, "WARNING",
                              f"flight log queue full: dropped {new} telemetry messages "
                              f"(total {self._dropped_reported})")
        q = self._telemetry
        last_yield = time.perf_counter()
        while q and n < _BATCH:
            item = q.popleft()
            try:
                self._write_item(item)
            except Exception as e:  # a malformed sample must not stop the log
                self.encode_errors += 1
                if self.encode_errors == 1:
                    self._write_event(self._last_t, "ERROR",
                                      f"flight log: cannot encode {_KIND_NAMES[item[0]]} "
                                      f"sample: {e!r}")
            n += 1
            now = time.perf_counter()
            if now - last_yield > _YIELD_EVERY_S:
                # hand the GIL over now rather than hold it for a whole switch interval (5 ms)
                time.sleep(_YIELD_SLEEP_S)
                last_yield = time.perf_counter()
        return n

    def _add(self, topic: str, t_ns: int, obj) -> None:
        self._mcap.add_message(self._ch[topic], t_ns, _dumps(obj), t_ns)
        self.messages_written += 1

    @staticmethod
    def _t_ns(t) -> int:
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"non-finite time {t!r}")
        return max(0, int(round(t * 1e9)))

    def _write_event(self, t, level, text) -> None:
        try:
            t_ns = self._t_ns(t)
        except (TypeError, ValueError):
            t_ns = self._t_ns(self._last_t)
        self._add("/events", t_ns, {
            "timestamp": {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000},
            "level": _level_number(level), "message": str(text),
            "name": self._source_name, "file": "", "line": 0,
        })

    def _write_item(self, item) -> None:
        kind = item[0]
        t_ns = self._t_ns(item[1])
        self._last_t = t_ns / 1e9
        ts = {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
        if kind == _STATE:
            _, t, q, w, p, v, e = item
            quat_xyzw = {"x": float(q[1]), "y": float(q[2]), "z": float(q[3]), "w": float(q[0])}
            pos = _xyz(p)
            self._add("/vehicle/state", t_ns, {
                "timestamp": ts,
                "quat": {"w": float(q[0]), "x": float(q[1]), "y": float(q[2]), "z": float(q[3])},
                "euler": _rpy(e), "euler_deg": _rpy(e, _RAD2DEG),
                "rates_frd": {"p": float(w[0]), "q": float(w[1]), "r": float(w[2])},
                "pos_ned": pos, "vel_ned": _xyz(v),
            })
            self._add("/vehicle/pose", t_ns, {
                "timestamp": ts, "frame_id": WORLD_FRAME,
                "pose": {"position": pos, "orientation": quat_xyzw},
            })
            self._add("/tf", t_ns, {
                "timestamp": ts, "parent_frame_id": WORLD_FRAME, "child_frame_id": BODY_FRAME,
                "translation": pos, "rotation": quat_xyzw,
            })
            if self._last_t >= self._next_enu_tf_t:  # fixed enu->ned, repeated each 1 s
                self._next_enu_tf_t = self._last_t + 1.0
                self._add("/tf", t_ns, {
                    "timestamp": ts, "parent_frame_id": ENU_FRAME, "child_frame_id": WORLD_FRAME,
                    "translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": _ENU_TO_NED_ROT,
                })
        elif kind == _SETPOINT:
            _, t, r, p, y, thrust, pos_d, vel_d, phase = item
            self._add("/setpoint", t_ns, {
                "timestamp": ts, "roll_d": float(r), "pitch_d": float(p), "yaw_d": float(y),
                "att_d_deg": _rpy((r, p, y), _RAD2DEG), "thrust_n": float(thrust),
                "pos_ned_d": _xyz(pos_d), "vel_ned_d": _xyz(vel_d), "phase": str(phase),
            })
        elif kind == _AXES:
            axes = item[2]
            msg = {"timestamp": ts}
            for axis in ("roll", "pitch", "yaw"):
                a = axes.get(axis)
                msg[axis] = None if a is None else {
                    k: (None if a.get(k) is None else float(a[k]))
                    for k in ("z1", "z2", "z3", "nn", "u", "u_sat", "x_d")
                }
            self._add("/control/axes", t_ns, msg)
        elif kind == _COMMAND:
            _, t, tau, thrust, nrm, mode = item
            self._add("/command", t_ns, {
                "timestamp": ts, "torque_nm": _rpy(tau), "thrust_n": float(thrust),
                "normalized": {"roll": float(nrm[0]), "pitch": float(nrm[1]),
                               "yaw": float(nrm[2]), "thrust": float(nrm[3])},
                "mode": str(mode),
            })
        elif kind == _MOTORS:
            self._add("/motors", t_ns, {"timestamp": ts,
                                        "outputs": [float(x) for x in item[2]]})
        elif kind == _TIMING:
            _, t, period, compute, missed = item
            self._add("/timing", t_ns, {"timestamp": ts, "period_s": float(period),
                                        "compute_s": float(compute), "missed": int(missed)})
        else:  # pragma: no cover - only our own methods enqueue
            raise ValueError(f"unknown item kind {kind!r}")
