"""Fast decoding and encoding of the per-tick MAVLink stream (one UDP datagram at a time).

Both programs use it (companion/link.py, sitl_plant/autopilot/endpoint.py). The message classes,
formats and CRC_EXTRA come from the dialect of the pymavlink MAVLink object each codec is given
(the program has forced MAVLink 2 before it made that object). tests/test_datagram.py checks it
against pymavlink as the independent reference: the same messages as `parse_buffer`, the same
bytes as `send`, and what one encodes the other decodes.
"""
from __future__ import annotations

import sys


def dialect_of(mav):
    """The pymavlink dialect module (mavlink_map, MAVLink_header, ...) `mav` was made from."""
    for cls in type(mav).__mro__:
        module = sys.modules.get(cls.__module__)
        if hasattr(module, "mavlink_map"):
            return module
    raise TypeError(f"{type(mav).__name__} is not a pymavlink MAVLink object")


class DatagramParser:
    """`parse(data)`: the messages in one datagram, as `mav.parse_buffer(data)` returns them, but
    decoded here for unsigned MAVLink 2 packets of the ids given (the per-tick stream), 2-4x
    faster than pymavlink's generic decode (`python bench/bench_lockstep.py`: parse_tick_*).
    It uses pymavlink's own message classes, payload formats and CRC_EXTRA, checks the length
    and the X.25 CRC (fastcrc, pymavlink's own dependency) and hands everything else to
    `mav.parse_buffer` from the first packet it does not take: other ids, MAVLink 1, signed
    packets, a bad CRC, a truncated packet, garbage, bytes the parser already holds, and every
    datagram while the link signs (so all validation, BAD_DATA and signing checks stay pymavlink's).
    """

    def __init__(self, mav, msg_ids):
        from fastcrc import crc16
        self.mav = mav
        mavlink = dialect_of(mav)
        self._crc = crc16.mcrf4xx
        self._header = mavlink.MAVLink_header
        self._types = {}
        for mid in msg_ids:
            cls = mavlink.mavlink_map[mid]
            arrays = sum(cls.lengths) != len(cls.lengths)
            self._types[mid] = (cls, bytes([cls.crc_extra]), cls.unpacker, cls.unpacker.size,
                                cls.orders, cls.lengths, arrays)

    def parse(self, data):
        mav = self.mav
        if mav.signing.secret_key is not None or len(mav.buf) - mav.buf_index:
            return mav.parse_buffer(data)
        types, crc16, header = self._types, self._crc, self._header
        out = []
        i, n = 0, len(data)
        while i < n:
            if n - i < 12 or data[i] != 0xFD or data[i + 2]:   # not a whole unsigned v2 header
                break
            plen = data[i + 1]
            end = i + plen + 12
            mid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            t = types.get(mid)
            if t is None or end > n:
                break
            cls, extra, unpacker, size, orders, lengths, arrays = t
            crc = data[end - 2] | data[end - 1] << 8
            if crc16(bytes(data[i + 1:end - 2]) + extra) != crc:
                break
            payload = bytes(data[i + 10:end - 2])
            if plen < size:                       # MAVLink 2 trims trailing zeros
                payload += bytes(size - plen)
            v = unpacker.unpack(payload[:size])
            if not arrays:
                fields = [v[o] for o in orders]
            else:
                fields = []
                for o in orders:
                    L = lengths[o]
                    tip = sum(lengths[:o])
                    fields.append(v[tip] if L == 1 or isinstance(v[tip], bytes) else list(v[tip:tip + L]))
            m = cls(*fields)
            m._msgbuf = buf = bytearray(data[i:end])
            m._payload = buf[6:-2]                # as pymavlink's decode sets it
            m._crc = crc
            m._header = header(mid, 0, data[i + 3], plen, data[i + 4], data[i + 5], data[i + 6])
            out.append(m)
            i = end
        if i < n:
            rest = mav.parse_buffer(data[i:] if i else data)
            if rest:
                out.extend(rest)
        return out or None


class PacketEncoder:
    """`send(msg_id, *args)`: mav.send(<message msg_id>(*args)) for the ids given (arguments in
    pymavlink's order), byte for byte what pymavlink packs (payload zero-trimmed, header, X.25 CRC
    with CRC_EXTRA, sequence number), without building a message object; 3-4x faster
    (`python bench/bench_lockstep.py`: pack_tick_*). While the link signs, pymavlink packs and signs."""

    def __init__(self, mav, msg_ids):
        import inspect
        import struct
        from fastcrc import crc16
        self.mav = mav
        mavlink = dialect_of(mav)
        self._crc = crc16.mcrf4xx
        self._header = struct.Struct("<BBBBBBBHB").pack
        self._crc_bytes = struct.Struct("<H").pack
        self._types = {}
        for mid in msg_ids:
            cls = mavlink.mavlink_map[mid]
            src = [0] * len(cls.orders)        # wire position -> argument index
            for i, w in enumerate(cls.orders):
                src[w] = i
            fields = tuple((i, cls.lengths[w]) for w, i in enumerate(src))
            simple = all(n == 1 for _, n in fields)
            # the extension fields' defaults, for calls that leave them out (as pymavlink's do)
            params = list(inspect.signature(cls.__init__).parameters.values())[1:]
            defaults = tuple(q.default for q in params)
            self._types[mid] = (cls, cls.unpacker.pack, bytes([cls.crc_extra]), fields, simple,
                                defaults)

    def send(self, msg_id: int, *args) -> None:
        mav = self.mav
        cls, pack, extra, fields, simple, defaults = self._types[msg_id]
        if mav.signing.sign_outgoing:
            mav.send(cls(*args))
            return
        if len(args) < len(defaults):
            args = args + defaults[len(args):]
        if simple:
            payload = pack(*[args[i] for i, _ in fields])
        else:
            flat = []
            for i, n in fields:
                if n == 1:
                    flat.append(args[i])
                else:
                    flat.extend(args[i][:n])
            payload = pack(*flat)
        payload = payload.rstrip(b"\x00") or payload[:1]      # MAVLink 2 trims trailing zeros
        body = self._header(253, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                            msg_id & 0xFFFF, msg_id >> 16) + payload
        buf = body + self._crc_bytes(self._crc(body[1:] + extra))
        mav.file.write(buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
