"""The writer process's protobuf encoder (companion/flightlog/tick_encoding.py), in-process:
the bytes of each wire form written out by hand from the protobuf encoding rules (tag =
field number << 3 | wire type; fixed32 = 5, length-delimited = 2; varint lengths), and the same
bytes decoded by protobuf's own parser."""
import math
import struct

import pytest

from companion.flightlog.tick_encoding import TickEncoder, _finite32, _varint


def f32(*v):
    return struct.pack(f"<{len(v)}f", *v)


def test_varint_by_hand():
    assert _varint(0) == [0] and _varint(1) == [1] and _varint(127) == [0x7F]
    assert _varint(128) == [0x80, 0x01] and _varint(300) == [0xAC, 0x02]
    assert _varint(16384) == [0x80, 0x80, 0x01]


def test_floats_and_fixed32_by_hand():
    assert TickEncoder("Vector3").encode("v", {}, [1.0, -2.0, 0.5]) == \
        b"\x0d" + f32(1.0) + b"\x15" + f32(-2.0) + b"\x1d" + f32(0.5)
    # Timing: period_s (1) and compute_s (2) float, missed (3) fixed32
    assert TickEncoder("Timing").encode("t", {}, [0.25, 0.125, 7]) == \
        b"\x0d" + f32(0.25) + b"\x15" + f32(0.125) + b"\x1d" + struct.pack("<I", 7)


def test_string_list_and_sub_message_by_hand():
    # Setpoint: 4 floats, pos_ned_d (5) a Vector3, no vel_ned_d, phase (7) a 5-byte string
    enc = TickEncoder("Setpoint")
    got = enc.encode("sp", {"pos_ned_d": {}, "phase": 5},
                     [0.25, -0.5, 1.0, 12.5, 1.0, 2.0, -3.0, b"hover"])
    want = (b"\x0d" + f32(0.25) + b"\x15" + f32(-0.5) + b"\x1d" + f32(1.0) + b"\x25" + f32(12.5)
            + b"\x2a\x0f" + b"\x0d" + f32(1.0) + b"\x15" + f32(2.0) + b"\x1d" + f32(-3.0)
            + b"\x3a\x05hover")
    assert got == want
    # Motors: outputs (1) packed repeated float, 3 of them: length 12
    assert TickEncoder("Motors").encode("m", {"outputs": 3}, [0.5, 0.25, 1.0]) == b"\x0a\x0c" + f32(0.5, 0.25, 1.0)
    # a long string: a two-byte length varint
    s = b"x" * 200
    assert TickEncoder("Setpoint").encode("long", {"phase": 200}, [0.0] * 4 + [s]) == \
        b"\x0d" + f32(0) + b"\x15" + f32(0) + b"\x1d" + f32(0) + b"\x25" + f32(0) + b"\x3a\xc8\x01" + s


def test_a_whole_tick_decodes_with_protobuf():
    from companion.flightlog.protobuf_dict import message_class
    from companion.flightlog.schemas import TICK_SCHEMA, tick_schema_bytes
    Tick = message_class(TICK_SCHEMA, tick_schema_bytes())
    shape = {"timing": {}, "motors": {"outputs": 2}, "axes": {"pitch": {}}}
    # Tick field order: timing's 3 and motors' 2 values come in Tick's field order (axes 3, motors 5, timing 6)
    vals = [0.5, 1.0, 2.0, 3.0, 4.0, 5.0] + [0.75, 0.25] + [0.001, 0.0005, 9]
    m = Tick.FromString(TickEncoder().encode("k", shape, vals))
    assert not m.HasField("state") and not m.HasField("setpoint") and m.HasField("axes")
    assert not m.axes.HasField("roll") and m.axes.pitch.z1 == 0.5 and m.axes.pitch.u_obs == 5.0
    assert list(m.motors.outputs) == [0.75, 0.25]
    assert (m.timing.period_s, m.timing.missed) == (pytest.approx(0.001), 9)


def test_values_beyond_float32_become_infinities_nan_stays():
    assert _finite32(1e39) == math.inf and _finite32(-1e300) == -math.inf
    assert _finite32(3.4028234663852886e38) == 3.4028234663852886e38   # float32's max itself
    assert _finite32(1.0) == 1.0 and math.isnan(_finite32(math.nan)) and _finite32(7) == 7
    got = TickEncoder("Vector3").encode("v", {}, [1e39, -1e39, math.nan])
    x, y, z = struct.unpack("<xfxfxf", got)
    assert (x, y) == (math.inf, -math.inf) and math.isnan(z)


def test_the_shape_is_compiled_once_per_key_and_a_wrong_count_is_named():
    enc = TickEncoder("Motors")
    calls = []

    def shape():
        calls.append(1)
        return {"outputs": 2}
    a = enc.encode("two", shape, [1.0, 0.5])
    b = enc.encode("two", shape, [0.25, 0.5])
    assert calls == [1] and a == b"\x0a\x08" + f32(1.0, 0.5) and b == b"\x0a\x08" + f32(0.25, 0.5)
    assert enc.compiled("two", shape) is enc.compiled("two", shape)
    with pytest.raises(ValueError, match=r"^Motors shape 'two' takes 2 values, got 3$"):
        enc.encode("two", shape, [1.0, 2.0, 3.0])
    assert TickEncoder("Motors").encode("none", {}, []) == b""          # no outputs: nothing


def test_each_key_keeps_its_own_shape():
    enc = TickEncoder("Motors")
    assert enc.encode("one", {"outputs": 1}, [0.5]) == b"\x0a\x04" + f32(0.5)
    assert enc.encode("three", {"outputs": 3}, [0.5, 0.25, 1.0]) == b"\x0a\x0c" + f32(0.5, 0.25, 1.0)
    assert enc.encode("one", {"outputs": 1}, [1.0]) == b"\x0a\x04" + f32(1.0)


def test_a_long_packed_list_has_a_two_byte_length():
    # 32 floats = 128 bytes: the length varint is 0x80 0x01 (its first byte above 127)
    vals = [0.5] * 32
    assert TickEncoder("Motors").encode("m32", {"outputs": 32}, vals) == b"\x0a\x80\x01" + f32(*vals)
