"""Protobuf wire bytes of one ``frbfnn.Tick`` from a flat list of its leaf values, derived from
``schemas.TICK_MESSAGES`` (the same table the embedded schema is built from).

A tick's message has a fixed byte layout once its *shape* is known (which optional
sub-messages are present, the string lengths, the number of motors): tags and lengths are
constants and every value is a 4-byte float / fixed32 or a string. ``TickEncoder`` compiles one
``struct.Struct`` per shape (a handful per flight) and then encodes a tick with one ``pack`` call:
a few microseconds, where building a protobuf message object field by field costs tens. The test
``tests/test_flightlog_protobuf.py`` decodes what it writes with the protobuf library and the
schema embedded in the file, as Foxglove does.

Shape: ``{field: sub-shape}`` per message, only for the fields that need one: a present
sub-message -> its shape dict (absent -> leave the key out), a string -> its UTF-8 length, a
repeated float -> its count. Float and fixed32 fields are always written (proto3 readers take an
explicit 0 like an absent one).
"""
from __future__ import annotations

import math
import struct

from .schemas import TICK_MESSAGES

_WT_LEN, _WT_FIXED32 = 2, 5


def _varint(n: int) -> list[int]:
    out = []
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return out


def _compile(msg: str, shape: dict) -> tuple[str, list, int]:
    """(struct format without byte order, template args with None where a value goes,
    encoded length) of message ``msg`` in ``shape``."""
    fmt, tmpl, size = [], [], 0
    for name, number, ftype, _ in TICK_MESSAGES[msg]:
        if ftype in ("float", "fixed32"):
            fmt.append("Bf" if ftype == "float" else "BI")
            tmpl += [(number << 3) | _WT_FIXED32, None]
            size += 5
            continue
        if name not in shape:
            continue                       # an absent sub-message (or string / list: none)
        sub = shape[name]
        if ftype == "string":
            head = [(number << 3) | _WT_LEN] + _varint(sub)
            fmt.append("B" * len(head) + f"{sub}s")
            tmpl += head + [None]
            size += len(head) + sub
        elif ftype == "repeated float":
            head = [(number << 3) | _WT_LEN] + _varint(4 * sub)
            fmt.append("B" * len(head) + "f" * sub)
            tmpl += head + [None] * sub
            size += len(head) + 4 * sub
        else:
            f2, t2, n2 = _compile(ftype, sub)
            head = [(number << 3) | _WT_LEN] + _varint(n2)
            fmt.append("B" * len(head) + f2)
            tmpl += head + t2
            size += len(head) + n2
    return "".join(fmt), tmpl, size


def _finite32(v):
    """A value struct's 'f' can pack: doubles beyond float32's range become +-inf."""
    if isinstance(v, float) and math.isfinite(v) and abs(v) > 3.4028234663852886e38:
        return math.copysign(math.inf, v)
    return v


class TickEncoder:
    """``encode(key, shape, values) -> bytes``: ``key`` is any hashable naming the shape (the
    caller's cache key), ``values`` the leaf values in field order (strings as bytes)."""

    def __init__(self, msg: str = "Tick"):
        self._msg = msg
        self._cache: dict = {}

    def compiled(self, key, shape):
        """``shape``: the shape dict, or a function returning it (called on a cache miss only)."""
        c = self._cache.get(key)
        if c is None:
            fmt, tmpl, _ = _compile(self._msg, shape() if callable(shape) else shape)
            slots = [i for i, v in enumerate(tmpl) if v is None]
            c = self._cache[key] = (struct.Struct("<" + fmt), tmpl, slots)
        return c

    def encode(self, key, shape, values) -> bytes:
        st, tmpl, slots = self.compiled(key, shape)
        if len(values) != len(slots):
            raise ValueError(f"{self._msg} shape {key!r} takes {len(slots)} values, "
                             f"got {len(values)}")
        args = tmpl[:]
        for i, v in zip(slots, values):
            args[i] = v
        try:
            return st.pack(*args)
        except (OverflowError, struct.error):
            return st.pack(*[_finite32(a) for a in args])
