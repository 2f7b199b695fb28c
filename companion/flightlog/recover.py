"""Rewrite a truncated flight log (killed writer: no footer, no summary, maybe a partial last
chunk) as a clean, indexed MCAP: ``recover_log(src, dst) -> Recovery``.

One sequential pass over ``src`` (records parsed with the ``mcap`` library's record classes and
``breakup_chunk``, chunk CRCs checked), everything written again with ``mcap.writer.Writer``, which
adds what a killed writer never wrote: chunk and message indexes, statistics, the summary section
and the footer. Kept: the header's profile and library, every schema, channel, metadata record and
attachment that survived, and every message of every complete chunk, in file order. The pass
stops at the first record that is cut off or corrupt; what came before is kept. The messages of a
cut-off last chunk are lost (a chunk's zstd frame decodes only whole), but its fixed
fields survive, so its ``message_end_time`` still counts as the last time the source shows.
A ``recovery`` metadata record says what was done (source file, why it was incomplete, counts).
"""
from __future__ import annotations

import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from .reader import MCAP_MAGIC
from .writer import CHUNK_SIZE_BYTES, FlightLogError

_HEAD = struct.Struct("<BQ")
_CHUNK_FIXED = struct.Struct("<QQQI")     # message_start_time, message_end_time, uncompressed size, crc
RECOVERY_METADATA = "recovery"


@dataclass
class Recovery:
    """What ``recover_log`` kept. Times are log times (vehicle s since boot)."""

    src: Path
    dst: Path
    complete: bool = False                    # the source had its footer (nothing was missing)
    problem: str = ""                         # where / why the pass stopped ('' if complete)
    counts: dict = field(default_factory=dict)   # topic -> messages kept
    first_s: float | None = None
    last_s: float | None = None               # newest message kept
    last_seen_s: float | None = None          # newest time the source shows (chunk headers too)
    schemas: int = 0
    channels: int = 0
    metadata: int = 0
    attachments: int = 0

    @property
    def messages(self) -> int:
        return sum(self.counts.values())

    @property
    def kept_s(self) -> float:
        return 0.0 if self.first_s is None else self.last_s - self.first_s

    @property
    def seen_s(self) -> float:
        return 0.0 if self.first_s is None else self.last_seen_s - self.first_s

    @property
    def share(self) -> float:
        """Vehicle seconds kept / vehicle seconds the source shows (1.0 when nothing was lost)."""
        return 1.0 if self.seen_s <= 0 else self.kept_s / self.seen_s

    def summary(self) -> str:
        lines = [f"recovered {self.src} -> {self.dst}",
                 f"source: {'complete (had its footer)' if self.complete else self.problem}",
                 f"kept {self.messages} messages, {self.kept_s:.3f} s of vehicle time "
                 f"(t = {self.first_s or 0.0:.3f} .. {self.last_s or 0.0:.3f} s) of the "
                 f"{self.seen_s:.3f} s the source shows (to t = {self.last_seen_s or 0.0:.3f} s): "
                 f"{100.0 * self.share:.1f} %",
                 f"schemas {self.schemas}, channels {self.channels}, metadata records "
                 f"{self.metadata}, attachments {self.attachments}"]
        for topic, n in self.counts.items():
            lines.append(f"  {topic:<16} {n:>8} messages")
        return "\n".join(lines)


def _partial_chunk_end_ns(body: bytes) -> int | None:
    """message_end_time of a chunk record cut off inside its data (its fixed fields survive)."""
    if len(body) < _CHUNK_FIXED.size:
        return None
    return _CHUNK_FIXED.unpack_from(body, 0)[1]


def recover_log(src, dst) -> Recovery:
    """Rewrite ``src`` as a clean indexed MCAP at ``dst`` (see the module docstring).
    FlightLogError (naming the file) if ``src`` is unreadable or not MCAP, or ``dst`` cannot be
    written; ``dst`` is written to a temporary name first and renamed when complete."""
    src, dst = Path(src), Path(dst)
    try:
        if dst.exists() and src.resolve() == dst.resolve():
            raise FlightLogError(f"{dst}: is the input file; give another output name")
        raw = open(src, "rb")
    except OSError as e:
        raise FlightLogError(f"{src}: cannot read: {e.strerror or e}") from None
    rec = Recovery(src, dst)
    tmp = dst.with_name(dst.name + ".part")
    with raw:
        if raw.read(8) != MCAP_MAGIC:
            raise FlightLogError(f"{src}: not an MCAP file (bad magic)")
        try:
            out = open(tmp, "wb")
        except OSError as e:
            raise FlightLogError(f"{dst}: cannot write: {e.strerror or e}") from None
        try:
            with out:
                _copy(raw, os.fstat(raw.fileno()).st_size, out, rec)
            os.replace(tmp, dst)
        except OSError as e:
            _unlink(tmp)
            raise FlightLogError(f"{dst}: cannot write: {e.strerror or e}") from None
        except BaseException:
            _unlink(tmp)
            raise
    return rec


def _unlink(p: Path) -> None:
    try:
        os.unlink(p)
    except OSError:
        pass


def _copy(f, size: int, out, rec: Recovery) -> None:
    writer = None
    schema_ids: dict[int, int] = {}       # source schema id -> output id
    channel_ids: dict[int, int] = {}      # source channel id -> output id
    topic_of: dict[int, str] = {}

    def start(profile: str = "", library: str = "") -> Writer:
        w = Writer(out, chunk_size=CHUNK_SIZE_BYTES, compression=CompressionType.ZSTD)
        w.start(profile=profile, library=library or "frbfnn-flight companion.flightlog")
        return w

    def take(r) -> None:
        nonlocal writer
        if writer is None:
            writer = start()
        if isinstance(r, Schema):
            if r.id not in schema_ids:
                schema_ids[r.id] = writer.register_schema(r.name, r.encoding, r.data)
                rec.schemas += 1
        elif isinstance(r, Channel):
            if r.id in channel_ids:
                return
            sid = schema_ids.get(r.schema_id, 0) if r.schema_id else 0
            channel_ids[r.id] = writer.register_channel(r.topic, r.message_encoding, sid,
                                                        dict(r.metadata))
            topic_of[r.id] = r.topic
            rec.counts.setdefault(r.topic, 0)
            rec.channels += 1
        elif isinstance(r, Message):
            cid = channel_ids.get(r.channel_id)
            if cid is None:
                return                               # on a channel that never arrived: dropped
            writer.add_message(cid, r.log_time, bytes(r.data), r.publish_time, r.sequence)
            rec.counts[topic_of[r.channel_id]] += 1
            t = r.log_time / 1e9
            rec.first_s = t if rec.first_s is None else min(rec.first_s, t)
            rec.last_s = t if rec.last_s is None else max(rec.last_s, t)
        elif isinstance(r, Metadata):
            writer.add_metadata(r.name, dict(r.metadata))
            rec.metadata += 1
        elif isinstance(r, Attachment):
            writer.add_attachment(create_time=r.create_time, log_time=r.log_time, name=r.name,
                                  media_type=r.media_type, data=bytes(r.data))
            rec.attachments += 1

    last_chunk_end_ns = None
    pos = 8
    while True:
        if pos >= size:
            rec.problem = f"no footer: the writer did not finish (crashed?); read all {size} bytes"
            break
        head = f.read(_HEAD.size)
        if len(head) < _HEAD.size:
            rec.problem = f"truncated: file ends inside a record header at byte {pos} of {size}"
            break
        opcode, length = _HEAD.unpack(head)
        end = pos + _HEAD.size + length
        if end > size:
            rec.problem = (f"truncated: file ends inside a record (opcode 0x{opcode:02x}) at byte "
                           f"{pos} of {size}")
            if opcode == Opcode.CHUNK:     # its messages are lost; its header says until when
                end_ns = _partial_chunk_end_ns(f.read(min(size - pos - _HEAD.size, 64)))
                if end_ns is not None:
                    last_chunk_end_ns = max(last_chunk_end_ns or 0, end_ns)
            break
        if opcode == Opcode.FOOTER:
            rec.complete = True
            rec.problem = ""
            break
        if opcode in (Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK,
                      Opcode.METADATA, Opcode.ATTACHMENT):
            body = f.read(length)
            try:
                stream = ReadDataStream(io.BytesIO(body))
                if opcode == Opcode.HEADER:
                    h = Header.read(stream)
                    if writer is None:
                        writer = start(h.profile, h.library)
                    pos = end
                    continue
                if opcode == Opcode.CHUNK:
                    chunk = Chunk.read(stream)
                    records = breakup_chunk(chunk, validate_crc=True)
                    last_chunk_end_ns = max(last_chunk_end_ns or 0, chunk.message_end_time)
                elif opcode == Opcode.MESSAGE:
                    records = [Message.read(stream, length)]
                else:
                    records = [{Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
                                Opcode.METADATA: Metadata,
                                Opcode.ATTACHMENT: Attachment}[opcode].read(stream)]
            except Exception as e:
                rec.problem = (f"corrupt record (opcode 0x{opcode:02x}) at byte {pos} of {size}: "
                               f"{e!r}; kept what came before")
                break
            for r in records:
                take(r)
        else:
            f.seek(length, 1)       # indexes, statistics, summary offsets, data end: rewritten
        pos = end
    if writer is None:
        writer = start()
    if rec.last_s is not None:
        rec.last_seen_s = (rec.last_s if last_chunk_end_ns is None
                           else max(rec.last_s, last_chunk_end_ns / 1e9))
    writer.add_metadata(RECOVERY_METADATA, {
        "source": str(rec.src), "source_complete": str(rec.complete).lower(),
        "source_problem": rec.problem, "messages_kept": str(rec.messages),
        "last_kept_s": f"{rec.last_s or 0.0:.6f}", "last_seen_s": f"{rec.last_seen_s or 0.0:.6f}"})
    writer.finish()


__all__ = ["Recovery", "recover_log", "RECOVERY_METADATA"]
