"""Read a flight log back: ``open_log(path) -> FlightLog``.

One sequential pass over the records (no reliance on the summary section), so a file whose
writer was killed before ``finish()`` reads back up to its last complete record / chunk;
``FlightLog.complete`` says whether the footer was there. Anything else wrong (not MCAP, no
header, a corrupt record in the middle, a channel that is not our JSON, a topic with the wrong
schema) raises ``FlightLogError`` naming the file and the problem.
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

from .schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, TOPICS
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
EXPECTED_SCHEMA = {topic: name for topic, (name, _) in TOPICS.items()}


class FlightLog:
    """A parsed flight log. Times are vehicle seconds since boot.

    Attributes: ``path``, ``metadata`` {record name: {key: value}}, ``attachments``
    {name: bytes}, ``complete`` (footer present), ``problem`` (why it is incomplete, or None).
    """

    def __init__(self, path: Path, metadata, attachments, channels, raw, complete, problem):
        self.path = path
        self.metadata: dict[str, dict[str, str]] = metadata
        self.attachments: dict[str, bytes] = attachments
        self.complete: bool = complete
        self.problem: str | None = problem
        self._channels: dict[str, Channel] = channels      # topic -> channel
        self._raw: dict[str, list[tuple[int, bytes]]] = raw  # topic -> [(log_time_ns, data)]
        self._decoded: dict[str, list[tuple[float, dict]]] = {}

    def topics(self) -> list[str]:
        """Topics that have a channel in the file (registration order)."""
        return list(self._channels)

    def count(self, topic: str) -> int:
        self._check_topic(topic)
        return len(self._raw.get(topic, ()))

    def _check_topic(self, topic: str) -> None:
        if topic not in self._channels and topic not in EXPECTED_SCHEMA:
            raise FlightLogError(f"{self.path}: no topic {topic!r} (has {self.topics()})")

    def _decode(self, topic: str) -> list[tuple[float, dict]]:
        if topic not in self._decoded:
            self._check_topic(topic)
            out = []
            for t_ns, data in sorted(self._raw.get(topic, ()), key=lambda m: m[0]):
                out.append((t_ns / 1e9, decode_message(self.path, topic, t_ns, data)))
            self._decoded[topic] = out
        return self._decoded[topic]

    def messages(self, topic: str) -> Iterator[tuple[float, dict]]:
        """(t_s, message dict) in log-time order."""
        return iter(self._decode(topic))

    def arrays(self, topic: str, fields: Sequence[str]) -> dict[str, np.ndarray]:
        """{'t': times (s), field: values} for dotted field paths, e.g. 'euler.roll'.

        null -> NaN; a list field (e.g. 'outputs') gives a 2-D array (NaN padded);
        a string field gives an object array. A missing field raises FlightLogError.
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
    ``attachments``, ``channels`` {topic: Channel}, ``complete``, ``problem``, ``counts``
    {topic: messages seen}."""

    def __init__(self, path: Path):
        self.path = path
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.channels: dict[str, Channel] = {}
        self.complete = False
        self.problem: str | None = None
        self.counts: dict[str, int] = {}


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


def scan_log(path, on_message, topics=None) -> LogInfo:
    """One streaming pass over a flight log: ``on_message(topic, log_time_ns, data)`` for every
    message (raw JSON bytes) of ``topics`` (None: all), in file order. Reads one record (at most
    one chunk, <= 512 KiB uncompressed) at a time, so memory does not grow with the file; messages
    of other topics are skipped without being copied. Same checks and ``FlightLogError`` as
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
            _scan(f, size, path, info, on_message, None if topics is None else set(topics))
        except OSError as e:
            raise FlightLogError(f"{path}: cannot read: {e.strerror or e}") from None
    return info


def _scan(f, size: int, path: Path, info: LogInfo, on_message, want) -> None:
    magic = f.read(8)
    if magic != MCAP_MAGIC:
        if size < 8 and MCAP_MAGIC.startswith(magic):
            raise FlightLogError(f"{path}: truncated: {size} bytes, ends inside the MCAP magic")
        raise FlightLogError(f"{path}: not an MCAP file (bad magic {magic!r})")
    schemas: dict[int, Schema] = {}
    topic_of: dict[int, str] = {}        # channel id -> topic
    wanted: dict[int, str] = {}          # channel id -> topic, for the topics asked for
    channels = info.channels
    counts = info.counts
    saw_header = False

    def add_channel(ch: Channel) -> None:
        if ch.id in topic_of:
            return  # repeated in the summary section
        if ch.message_encoding != MESSAGE_ENCODING:
            raise FlightLogError(f"{path}: topic {ch.topic!r} has message encoding "
                                 f"{ch.message_encoding!r}, expected {MESSAGE_ENCODING!r}")
        schema = schemas.get(ch.schema_id)
        expect = EXPECTED_SCHEMA.get(ch.topic)
        if expect is not None:
            got = schema.name if schema else "(none)"
            if got != expect:
                raise FlightLogError(
                    f"{path}: topic {ch.topic!r} has schema {got!r}, expected {expect!r}")
            if schema.encoding != SCHEMA_ENCODING:
                raise FlightLogError(f"{path}: schema {got!r} has encoding {schema.encoding!r}, "
                                     f"expected {SCHEMA_ENCODING!r}")
        topic_of[ch.id] = ch.topic
        channels[ch.topic] = ch
        counts.setdefault(ch.topic, 0)
        if want is None or ch.topic in want:
            wanted[ch.id] = ch.topic

    def message(channel_id: int, log_time: int, buf, start: int, end: int, offset: int) -> None:
        topic = topic_of.get(channel_id)
        if topic is None:
            raise FlightLogError(f"{path}: message at byte {offset} on unknown channel {channel_id}")
        counts[topic] += 1
        if channel_id in wanted:
            on_message(topic, log_time, bytes(buf[start:end]))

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
    """One message's JSON object; FlightLogError if it is not JSON or not an object."""
    try:
        msg = json.loads(data)
    except ValueError as e:
        raise FlightLogError(f"{path}: {topic} message at t={t_ns / 1e9:.3f} s is not JSON: {e}") from None
    if not isinstance(msg, dict):
        raise FlightLogError(f"{path}: {topic} message at t={t_ns / 1e9:.3f} s is not an object")
    return msg


def open_log(path) -> FlightLog:
    """Parse a flight log (complete or cut short by a crash) into memory; see the module
    docstring. For a long flight prefer ``scan_log`` (streaming, bounded memory)."""
    raw: dict[str, list[tuple[int, bytes]]] = {}

    def keep(topic, t_ns, data):
        raw.setdefault(topic, []).append((t_ns, data))

    info = scan_log(path, keep)
    for topic in info.channels:
        raw.setdefault(topic, [])
    return FlightLog(info.path, info.metadata, info.attachments, info.channels, raw,
                     info.complete, info.problem)
