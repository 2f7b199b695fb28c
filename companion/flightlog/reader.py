"""Read a flight log back: ``open_log(path) -> FlightLog``, or stream it: ``scan_log``.

The ONE entry point for review, training and evaluation. Both formats read the same way:
- protobuf logs (now): one ``/tick`` message per control tick; its sub-messages are presented as
  the streams ``/vehicle/state``, ``/setpoint``, ``/control/axes``, ``/command``, ``/motors``,
  ``/timing`` (``schemas.TICK_STREAMS``), and ``/tick`` itself gives the whole tick;
- JSON logs (before): one topic per stream, the same names.
Messages are decoded with the schema embedded in the file (a FileDescriptorSet for protobuf, as
Foxglove does), into dicts: a sub-message that is absent is None, a Timestamp is
``{"sec", "nsec"}``. Floats of protobuf logs are float32 values (NaN stays NaN); JSON's null is None.

One sequential pass over the records (no reliance on the summary section), so a file whose
writer was killed before ``finish()`` reads back up to its last complete record / chunk;
``FlightLog.complete`` says whether the footer was there. Anything else wrong (not MCAP, no
header, a corrupt record in the middle, an encoding we do not read, one of our topics with the
wrong schema, a message its schema does not decode) raises ``FlightLogError`` naming the file
and the problem.
"""
from __future__ import annotations

import io
import json
import os
import struct
import zlib
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)

from .protobuf_dict import message_class, to_dict_function
from .schemas import LEGACY_JSON_TOPICS, TICK_STREAMS, TICK_TOPIC, TOPIC_SCHEMAS
from .writer import FlightLogError

MCAP_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")
# Records we decode outside chunks; everything else (indexes, statistics...) is skipped.
_READERS = {
    Opcode.HEADER: Header.read,
    Opcode.FOOTER: Footer.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.ATTACHMENT: Attachment.read,
    Opcode.METADATA: Metadata.read,
}
# message encoding -> (schema encoding, {our topic: schema name})
EXPECTED = {"protobuf": ("protobuf", TOPIC_SCHEMAS), "json": ("jsonschema", LEGACY_JSON_TOPICS)}
KNOWN_STREAMS = set(LEGACY_JSON_TOPICS) | set(TOPIC_SCHEMAS)


class FlightLog:
    """A parsed flight log. Times are vehicle seconds since boot.

    Attributes: ``path``, ``metadata`` {record name: {key: value}}, ``attachments``
    {name: bytes}, ``complete`` (footer present), ``problem`` (why it is incomplete, or None).
    """

    def __init__(self, path: Path, metadata, attachments, channels, raw, complete, problem,
                 decoders):
        self.path = path
        self.metadata: dict[str, dict[str, str]] = metadata
        self.attachments: dict[str, bytes] = attachments
        self.complete: bool = complete
        self.problem: str | None = problem
        self._channels: dict[str, Channel] = channels      # MCAP topic -> channel
        self._raw: dict[str, list[tuple[int, bytes]]] = raw  # MCAP topic -> [(log_time_ns, data)]
        self._decoders = decoders                           # MCAP topic -> bytes -> dict
        self._decoded: dict[str, list[tuple[float, dict]]] = {}
        self._ticks = TICK_TOPIC in channels

    def topics(self) -> list[str]:
        """The streams this file has (registration order); a protobuf log lists the tick's
        streams and ``/tick`` itself."""
        out = []
        for topic in self._channels:
            if topic == TICK_TOPIC:
                out += list(TICK_STREAMS)
            out.append(topic)
        return out

    def mcap_topics(self) -> list[str]:
        """The file's MCAP channels' topics (``/tick``, not the streams it carries)."""
        return list(self._channels)

    def count(self, topic: str) -> int:
        self._check_topic(topic)
        if self._ticks and topic in TICK_STREAMS:
            return len(self._decode(topic))
        return len(self._raw.get(topic, ()))

    def _check_topic(self, topic: str) -> None:
        if topic not in self.topics() and topic not in KNOWN_STREAMS and topic not in TICK_STREAMS:
            raise FlightLogError(f"{self.path}: no topic {topic!r} (has {self.topics()})")

    def _decode(self, topic: str) -> list[tuple[float, dict]]:
        if topic not in self._decoded:
            self._check_topic(topic)
            if self._ticks and topic in TICK_STREAMS:
                field = TICK_STREAMS[topic]
                self._decoded[topic] = [(t, m[field]) for t, m in self._decode(TICK_TOPIC)
                                        if m.get(field) is not None]
                return self._decoded[topic]
            if self._ticks and topic == TICK_TOPIC:
                decode = self._decoders[topic]
                self._decoded[topic] = [(t_ns / 1e9, complete_tick(decode(t_ns, data)))
                                        for t_ns, data in sorted(self._raw[topic],
                                                                 key=lambda m: m[0])]
                return self._decoded[topic]
            decode = self._decoders.get(topic)
            out = []
            for t_ns, data in sorted(self._raw.get(topic, ()), key=lambda m: m[0]):
                out.append((t_ns / 1e9, decode(t_ns, data)))
            self._decoded[topic] = out
        return self._decoded[topic]

    def messages(self, topic: str) -> Iterator[tuple[float, dict]]:
        """(t_s, message dict) in log-time order."""
        return iter(self._decode(topic))

    def arrays(self, topic: str, fields: Sequence[str]) -> dict[str, np.ndarray]:
        """{'t': times (s), field: values} for dotted field paths, e.g. 'euler.roll'.

        null / an absent sub-message -> NaN; a list field (e.g. 'outputs') gives a 2-D array
        (NaN padded); a string field gives an object array. A missing field raises
        FlightLogError.
        """
        msgs = self._decode(topic)
        out: dict[str, np.ndarray] = {"t": np.array([t for t, _ in msgs], dtype=float)}
        for field in fields:
            keys = field.split(".")
            vals = []
            for t, m in msgs:
                v = m
                for k in keys:
                    if isinstance(v, dict) and k in v:
                        v = v[k]
                    elif v is None:
                        break
                    else:
                        raise FlightLogError(
                            f"{self.path}: {topic} message at t={t:.3f} s has no field {field!r}")
                vals.append(v)
            out[field] = _to_array(vals)
        return out

    @property
    def start_s(self) -> float:
        ts = [m[0] for r in self._raw.values() for m in r[:1]]
        return min(ts) / 1e9 if ts else 0.0

    def __repr__(self) -> str:
        n = sum(len(r) for r in self._raw.values())
        return f"FlightLog({str(self.path)!r}, {n} messages, complete={self.complete})"


def _to_array(vals: list) -> np.ndarray:
    if any(isinstance(v, str) for v in vals):
        return np.array(vals, dtype=object)
    if any(isinstance(v, list) for v in vals):
        width = max((len(v) for v in vals if isinstance(v, list)), default=0)
        a = np.full((len(vals), width), np.nan)
        for i, v in enumerate(vals):
            if isinstance(v, list):
                a[i, : len(v)] = [np.nan if x is None else x for x in v]
        return a
    return np.array([np.nan if v is None else v for v in vals], dtype=float)


class LogInfo:
    """What a streaming pass learned besides the messages: ``path``, ``metadata``,
    ``attachments``, ``channels`` {MCAP topic: Channel}, ``complete``, ``problem``, ``counts``
    {MCAP topic: messages seen}, ``decoders`` {MCAP topic: (t_ns, bytes) -> dict}."""

    def __init__(self, path: Path):
        self.path = path
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.channels: dict[str, Channel] = {}
        self.complete = False
        self.problem: str | None = None
        self.counts: dict[str, int] = {}
        self.decoders: dict = {}


_MSG_HEAD = struct.Struct("<HIQQ")   # channel id, sequence, log time, publish time


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        import zstandard
        return zstandard.decompress(chunk.data, chunk.uncompressed_size)
    if chunk.compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(chunk.data)
    if chunk.compression:
        raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    return bytes(chunk.data)


def scan_log(path, on_message, topics=None, *, raw: bool = False) -> LogInfo:
    """One streaming pass over a flight log: ``on_message(topic, log_time_ns, message dict)``
    for every message of the streams ``topics`` (None: all), in file order (a tick's streams in
    ``TICK_STREAMS`` order). Reads one record (at most one chunk, ~1 MiB uncompressed) at a
    time, so memory does not grow with the file; messages of other topics are skipped without
    being copied or decoded. ``raw=True``: ``on_message(mcap_topic, log_time_ns, bytes)``
    undecoded, for every MCAP topic in ``topics``. Same checks and ``FlightLogError`` as
    ``open_log``; returns the ``LogInfo``."""
    path = Path(path)
    info = LogInfo(path)
    try:
        f = open(path, "rb")
    except OSError as e:
        raise FlightLogError(f"{path}: cannot read: {e.strerror or e}") from None
    with f:
        try:
            size = os.fstat(f.fileno()).st_size
            _scan(f, size, path, info, on_message, None if topics is None else set(topics), raw)
        except OSError as e:
            raise FlightLogError(f"{path}: cannot read: {e.strerror or e}") from None
    return info


def _scan(f, size: int, path: Path, info: LogInfo, on_message, want, raw: bool) -> None:
    magic = f.read(8)
    if magic != MCAP_MAGIC:
        if size < 8 and MCAP_MAGIC.startswith(magic):
            raise FlightLogError(f"{path}: truncated: {size} bytes, ends inside the MCAP magic")
        raise FlightLogError(f"{path}: not an MCAP file (bad magic {magic!r})")
    schemas: dict[int, Schema] = {}
    topic_of: dict[int, str] = {}        # channel id -> topic
    wanted: dict = {}                    # channel id -> sink(t_ns, bytes), for the topics asked for
    channels = info.channels
    counts = info.counts
    saw_header = False

    def add_channel(ch: Channel) -> None:
        if ch.id in topic_of:
            return  # repeated in the summary section
        expected = EXPECTED.get(ch.message_encoding)
        if expected is None:
            raise FlightLogError(f"{path}: topic {ch.topic!r} has message encoding "
                                 f"{ch.message_encoding!r}, expected one of {sorted(EXPECTED)}")
        schema_encoding, ours = expected
        schema = schemas.get(ch.schema_id)
        expect = ours.get(ch.topic)
        if expect is not None:
            got = schema.name if schema else "(none)"
            if got != expect:
                raise FlightLogError(
                    f"{path}: topic {ch.topic!r} has schema {got!r}, expected {expect!r}")
        if schema is not None and schema.encoding != schema_encoding:
            raise FlightLogError(f"{path}: schema {schema.name!r} has encoding "
                                 f"{schema.encoding!r}, expected {schema_encoding!r}")
        decode = make_decoder(path, ch.topic, ch.message_encoding, schema)
        topic_of[ch.id] = ch.topic
        channels[ch.topic] = ch
        info.decoders[ch.topic] = decode
        counts.setdefault(ch.topic, 0)
        if raw:
            if want is None or ch.topic in want:
                wanted[ch.id] = _raw_sink(ch.topic)
        elif ch.topic == TICK_TOPIC and ch.message_encoding == "protobuf":
            streams = [(s, f) for s, f in TICK_STREAMS.items() if want is None or s in want]
            whole = want is None or TICK_TOPIC in want
            if streams or whole:
                if not whole:              # decode only the sub-messages asked for (+ sources)
                    need = {f for _, f in streams}
                    need |= {"setpoint", "command"} if "axes" in need else set()
                    need |= {"setpoint"} if "command" in need else set()
                    decode = make_decoder(path, ch.topic, ch.message_encoding, schema, need)
                wanted[ch.id] = _tick_sink(decode, streams, whole)
        elif want is None or ch.topic in want:
            wanted[ch.id] = _sink(ch.topic, decode)

    def _raw_sink(topic):
        return lambda t_ns, data: on_message(topic, t_ns, data)

    def _sink(topic, decode):
        return lambda t_ns, data: on_message(topic, t_ns, decode(t_ns, data))

    def _tick_sink(decode, streams, whole):
        def sink(t_ns, data):
            m = complete_tick(decode(t_ns, data))
            for stream, field in streams:
                sub = m.get(field)
                if sub is not None:
                    on_message(stream, t_ns, sub)
            if whole:
                on_message(TICK_TOPIC, t_ns, m)
        return sink

    def message(channel_id: int, log_time: int, buf, start: int, end: int, offset: int) -> None:
        topic = topic_of.get(channel_id)
        if topic is None:
            raise FlightLogError(f"{path}: message at byte {offset} on unknown channel {channel_id}")
        counts[topic] += 1
        sink = wanted.get(channel_id)
        if sink is not None:
            sink(log_time, bytes(buf[start:end]))

    def chunk_records(rec: Chunk, offset: int) -> None:
        data = _decompress(rec)
        if rec.uncompressed_crc != 0 and zlib.crc32(data) != rec.uncompressed_crc:
            raise ValueError(f"chunk CRC mismatch (expected {rec.uncompressed_crc})")
        view = memoryview(data)
        p, n = 0, len(data)
        unpack_head, unpack_msg = _RECORD_HEAD.unpack_from, _MSG_HEAD.unpack_from
        while p < n:
            op, length = unpack_head(data, p)
            body, end = p + 9, p + 9 + length
            if end > n:
                raise ValueError("record runs past the end of its chunk")
            if op == Opcode.MESSAGE:
                channel_id, _, log_time, _ = unpack_msg(data, body)
                message(channel_id, log_time, view, body + 22, end, offset)
            elif op == Opcode.CHANNEL:
                add_channel(Channel.read(ReadDataStream(io.BytesIO(view[body:end]))))
            elif op == Opcode.SCHEMA:
                r = Schema.read(ReadDataStream(io.BytesIO(view[body:end])))
                schemas.setdefault(r.id, r)
            p = end

    pos = 8
    while True:
        if pos >= size:
            info.problem = f"no footer: the writer did not finish (crashed?); read all {size} bytes"
            break
        head = f.read(_RECORD_HEAD.size)
        if len(head) < _RECORD_HEAD.size:
            info.problem = f"truncated: file ends inside a record header at byte {pos} of {size}"
            break
        opcode, length = _RECORD_HEAD.unpack(head)
        end = pos + _RECORD_HEAD.size + length
        if end > size:
            info.problem = (f"truncated: file ends inside a record (opcode 0x{opcode:02x}) "
                            f"at byte {pos} of {size}; data up to there is kept")
            break
        if not saw_header and opcode != Opcode.HEADER:
            raise FlightLogError(f"{path}: first record is opcode 0x{opcode:02x}, not a header")
        reader = _READERS.get(opcode)
        if reader is None and opcode != Opcode.MESSAGE:
            f.seek(length, 1)    # indexes, statistics, summary offsets...
            pos = end
            continue
        body = f.read(length)
        if opcode == Opcode.MESSAGE:  # unchunked message
            try:
                channel_id, _, log_time, _ = _MSG_HEAD.unpack_from(body, 0)
            except Exception as e:
                raise FlightLogError(f"{path}: corrupt message at byte {pos}: {e!r}") from None
            message(channel_id, log_time, body, 22, len(body), pos)
            pos = end
            continue
        try:
            rec = reader(ReadDataStream(io.BytesIO(body)))
            if isinstance(rec, Chunk):
                chunk_records(rec, pos)
        except FlightLogError:
            raise
        except Exception as e:
            raise FlightLogError(f"{path}: corrupt record (opcode 0x{opcode:02x}) at byte "
                                 f"{pos}: {e!r}") from None
        if isinstance(rec, Header):
            saw_header = True
        elif isinstance(rec, Schema):
            schemas.setdefault(rec.id, rec)
        elif isinstance(rec, Channel):
            add_channel(rec)
        elif isinstance(rec, Metadata):
            info.metadata[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            info.attachments[rec.name] = bytes(rec.data)
        elif isinstance(rec, Footer):
            if f.read(8) != MCAP_MAGIC:
                info.problem = "footer present but the closing MCAP magic is missing"
            else:
                info.complete = True
            break
        pos = end
    if not saw_header:
        raise FlightLogError(f"{path}: truncated: file ends inside the MCAP header ({size} bytes)")


def decode_message(path, topic: str, t_ns: int, data: bytes) -> dict:
    """One JSON message's object; FlightLogError if it is not JSON or not an object."""
    try:
        msg = json.loads(data)
    except ValueError as e:
        raise FlightLogError(f"{path}: {topic} message at t={t_ns / 1e9:.3f} s is not JSON: {e}") from None
    if not isinstance(msg, dict):
        raise FlightLogError(f"{path}: {topic} message at t={t_ns / 1e9:.3f} s is not an object")
    return msg


_NAN = float("nan")
_AXES = (("roll", "roll_d"), ("pitch", "pitch_d"), ("yaw", "yaw_d"))


def complete_tick(m: dict) -> dict:
    """Put back what a tick does not store twice: each axis's ``u_sat`` (the command's torque)
    and ``x_d`` (the setpoint's attitude), the command's ``thrust_n`` (the setpoint's); NaN when
    the tick lacks the source."""
    sp, cmd, axes = m.get("setpoint"), m.get("command"), m.get("axes")
    if cmd is not None:
        cmd["thrust_n"] = sp["thrust_n"] if sp is not None else _NAN
    if axes is not None:
        tau = cmd["torque_nm"] if cmd is not None else None
        for name, sp_key in _AXES:
            a = axes.get(name)
            if a is not None:
                a["u_sat"] = tau[name] if tau is not None else _NAN
                a["x_d"] = sp[sp_key] if sp is not None else _NAN
    return m


def make_decoder(path, topic: str, message_encoding: str, schema, only=None):
    """``decode(t_ns, data) -> dict`` for one channel, from its schema record alone;
    ``only``: decode just these top-level fields (a protobuf message)."""
    if message_encoding == "json":
        return lambda t_ns, data: decode_message(path, topic, t_ns, data)
    try:
        cls = message_class(schema.name, schema.data)
    except Exception as e:
        raise FlightLogError(f"{path}: schema {getattr(schema, 'name', None)!r} of {topic!r} "
                             f"is not a protobuf FileDescriptorSet that defines it: {e}") from None
    to_dict = to_dict_function(cls.DESCRIPTOR, only)

    def decode(t_ns, data):
        m = cls()
        try:
            m.ParseFromString(data)
        except Exception as e:
            raise FlightLogError(f"{path}: {topic} message at t={t_ns / 1e9:.3f} s does not "
                                 f"decode as {schema.name}: {e}") from None
        return to_dict(m)
    return decode


def open_log(path) -> FlightLog:
    """Parse a flight log (complete or cut short by a crash) into memory; see the module
    docstring. For a long flight prefer ``scan_log`` (streaming, bounded memory)."""
    raw: dict[str, list[tuple[int, bytes]]] = {}

    def keep(topic, t_ns, data):
        raw.setdefault(topic, []).append((t_ns, data))

    info = scan_log(path, keep, raw=True)
    for topic in info.channels:
        raw.setdefault(topic, [])
    return FlightLog(info.path, info.metadata, info.attachments, info.channels, raw,
                     info.complete, info.problem, info.decoders)
