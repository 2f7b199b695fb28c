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
import struct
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
from mcap.stream_reader import breakup_chunk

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
                try:
                    msg = json.loads(data)
                except ValueError as e:
                    raise FlightLogError(
                        f"{self.path}: {topic} message at t={t_ns / 1e9:.3f} s is not JSON: {e}"
                    ) from None
                if not isinstance(msg, dict):
                    raise FlightLogError(
                        f"{self.path}: {topic} message at t={t_ns / 1e9:.3f} s is not an object")
                out.append((t_ns / 1e9, msg))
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


def open_log(path) -> FlightLog:
    """Parse a flight log (complete or cut short by a crash). See the module docstring."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise FlightLogError(f"{path}: cannot read: {e.strerror or e}") from None
    size = len(data)
    if data[:8] != MCAP_MAGIC:
        if size < 8 and MCAP_MAGIC.startswith(data):
            raise FlightLogError(f"{path}: truncated: {size} bytes, ends inside the MCAP magic")
        raise FlightLogError(f"{path}: not an MCAP file (bad magic {data[:8]!r})")

    schemas: dict[int, Schema] = {}
    channels_by_id: dict[int, Channel] = {}
    channels: dict[str, Channel] = {}
    raw: dict[str, list[tuple[int, bytes]]] = {}
    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, bytes] = {}
    complete = False
    problem = None
    saw_header = False
    view = memoryview(data)

    def add_channel(ch: Channel) -> None:
        if ch.id in channels_by_id:
            return  # repeated in the summary section
        if ch.message_encoding != MESSAGE_ENCODING:
            raise FlightLogError(f"{path}: topic {ch.topic!r} has message encoding "
                                 f"{ch.message_encoding!r}, expected {MESSAGE_ENCODING!r}")
        schema = schemas.get(ch.schema_id)
        want = EXPECTED_SCHEMA.get(ch.topic)
        if want is not None:
            got = schema.name if schema else "(none)"
            if got != want:
                raise FlightLogError(
                    f"{path}: topic {ch.topic!r} has schema {got!r}, expected {want!r}")
            if schema.encoding != SCHEMA_ENCODING:
                raise FlightLogError(f"{path}: schema {got!r} has encoding {schema.encoding!r}, "
                                     f"expected {SCHEMA_ENCODING!r}")
        channels_by_id[ch.id] = ch
        channels[ch.topic] = ch
        raw.setdefault(ch.topic, [])

    def add_message(msg: Message, offset: int) -> None:
        ch = channels_by_id.get(msg.channel_id)
        if ch is None:
            raise FlightLogError(f"{path}: message at byte {offset} on unknown channel "
                                 f"{msg.channel_id}")
        raw[ch.topic].append((msg.log_time, msg.data))

    pos = 8
    while True:
        if pos >= size:
            problem = f"no footer: the writer did not finish (crashed?); read all {size} bytes"
            break
        if pos + _RECORD_HEAD.size > size:
            problem = f"truncated: file ends inside a record header at byte {pos} of {size}"
            break
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        end = pos + _RECORD_HEAD.size + length
        if end > size:
            problem = (f"truncated: file ends inside a record (opcode 0x{opcode:02x}) "
                       f"at byte {pos} of {size}; data up to there is kept")
            break
        reader = _READERS.get(opcode)
        if not saw_header and opcode != Opcode.HEADER:
            raise FlightLogError(f"{path}: first record is opcode 0x{opcode:02x}, not a header")
        if reader is not None:
            body = view[pos + _RECORD_HEAD.size:end]
            try:
                rec = reader(ReadDataStream(io.BytesIO(body)))
                records = breakup_chunk(rec, validate_crc=True) if isinstance(rec, Chunk) \
                    else [rec]
            except FlightLogError:
                raise
            except Exception as e:
                raise FlightLogError(f"{path}: corrupt record (opcode 0x{opcode:02x}) at byte "
                                     f"{pos}: {e!r}") from None
            for r in records:
                if isinstance(r, Header):
                    saw_header = True
                elif isinstance(r, Schema):
                    schemas.setdefault(r.id, r)
                elif isinstance(r, Channel):
                    add_channel(r)
                elif isinstance(r, Message):
                    add_message(r, pos)
                elif isinstance(r, Metadata):
                    metadata[r.name] = dict(r.metadata)
                elif isinstance(r, Attachment):
                    attachments[r.name] = bytes(r.data)
            if isinstance(rec, Footer):
                if data[end:end + 8] != MCAP_MAGIC:
                    problem = "footer present but the closing MCAP magic is missing"
                else:
                    complete = True
                break
        elif opcode == Opcode.MESSAGE:  # unchunked message
            try:
                msg = Message.read(ReadDataStream(io.BytesIO(view[pos + 9:end])), length)
            except Exception as e:
                raise FlightLogError(f"{path}: corrupt message at byte {pos}: {e!r}") from None
            add_message(msg, pos)
        pos = end
    if not saw_header:
        raise FlightLogError(f"{path}: truncated: file ends inside the MCAP header ({size} bytes)")
    return FlightLog(path, metadata, attachments, channels, raw, complete, problem)
