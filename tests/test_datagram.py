"""The per-tick codec (mavwire/datagram.py, both programs' one codec) against pymavlink as the
independent reference: DatagramParser gives the same messages, fields, headers and parser state
as pymavlink's parse_buffer for valid, corrupted and signed datagrams; PacketEncoder packs what
pymavlink packs, byte for byte, and pymavlink decodes what it packs (signed too)."""
import struct

import pytest
from hypothesis import given, settings, strategies as st

import mavwire.datagram as D
import mavwire.signing as signing
from companion.mav import mavlink
from mavref import pymavlink_signing

IDS = (31, 32, 375, 30, 139, 82)   # the streams and both setpoints
KEY = bytes(range(32))
floats = st.floats(width=32, allow_nan=True, allow_infinity=True)


def receiver():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    mav.robust_parsing = True
    return mav


def tick(vals, t, sender=None, sys_id=1):
    """One tick's datagram (position, motors, quaternion, attitude) plus both setpoints."""
    mav = sender or mavlink.MAVLink(None, srcSystem=sys_id, srcComponent=1)
    a = vals
    msgs = (mav.local_position_ned_encode(t, *a[:6]),
            mav.actuator_output_status_encode(t * 1000, 15, list(a[:4]) + [0.0] * 28),
            mav.attitude_quaternion_encode(t, *a[:7]),
            mav.attitude_encode(t, *a[:6]),
            mav.set_actuator_control_target_encode(t * 1000, 0, 1, 1, list(a[:8])),
            mav.set_attitude_target_encode(t, 1, 1, 7, list(a[:4]), a[4], a[5], a[6], a[7]))
    return b"".join(m.pack(mav) for m in msgs)


def same(a, b):
    """Same message list: types, fields (NaN-safe via repr), headers, raw bytes."""
    a, b = a or [], b or []
    assert [m.get_type() for m in a] == [m.get_type() for m in b]
    for x, y in zip(a, b):
        assert repr(x.to_dict()) == repr(y.to_dict())
        assert (x.get_msgId(), x.get_srcSystem(), x.get_srcComponent(), x.get_seq()) == \
               (y.get_msgId(), y.get_srcSystem(), y.get_srcComponent(), y.get_seq())
        if x.get_msgId() >= 0:
            assert x.get_msgbuf() == y.get_msgbuf() and x.get_crc() == y.get_crc()


@given(vals=st.lists(floats, min_size=8, max_size=8), t=st.integers(0, 2**32 - 1))
@settings(max_examples=150, deadline=None)
def test_valid_datagrams_decode_as_pymavlink_does(vals, t):
    """... and by the parser itself: pymavlink's parse_buffer (the slow path every fallback takes,
    which would give the same messages) is never called for a whole tick, alone or after one."""
    data = tick(vals, t)
    ref, mine = receiver(), receiver()
    parser = D.DatagramParser(mine, IDS)
    fallbacks = []
    mine.parse_buffer = lambda d: fallbacks.append(d)
    out = parser.parse(data)
    same(ref.parse_buffer(data), out)
    same(ref.parse_buffer(data), parser.parse(data))
    assert len(out) == 6 and fallbacks == []


@given(vals=st.lists(floats, min_size=8, max_size=8), cut=st.integers(0, 400), flip=st.integers(0, 400),
       bit=st.integers(0, 7), prefix=st.binary(max_size=6), suffix=st.binary(max_size=20))
@settings(max_examples=300, deadline=None)
def test_corrupted_datagrams_give_what_pymavlink_gives(vals, cut, flip, bit, prefix, suffix):
    data = bytearray(tick(vals, 1234))
    if flip < len(data):
        data[flip] ^= 1 << bit
    data = prefix + bytes(data[:max(cut, 1)]) + suffix
    ref, mine = receiver(), receiver()
    parser = D.DatagramParser(mine, IDS)
    same(ref.parse_buffer(data), parser.parse(data))
    assert ref.buf_len() == mine.buf_len()            # what is left for the next datagram too
    nxt = tick(vals, 1235)
    same(ref.parse_buffer(nxt), parser.parse(nxt))


def test_mavlink1_and_unknown_ids_go_to_pymavlink():
    mav1 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    v1 = mav1.attitude_encode(5, 0.1, 0.2, 0.3, 0, 0, 0).pack(mav1, force_mavlink1=True)
    hb = mav1.heartbeat_encode(2, 12, 0, 0, 3).pack(mav1)
    data = tick([0.5] * 8, 7) + v1 + hb
    ref, mine = receiver(), receiver()
    parser = D.DatagramParser(mine, IDS)
    out = parser.parse(data)
    same(ref.parse_buffer(data), out)
    assert [m.get_type() for m in out][-2:] == ["ATTITUDE", "HEARTBEAT"]
    # pymavlink consumed all it was given: the next tick takes the fast path again
    fallbacks = []
    mine.parse_buffer = lambda d: fallbacks.append(d)
    nxt = tick([0.25] * 8, 8)
    same(ref.parse_buffer(nxt), parser.parse(nxt))
    assert fallbacks == []


def test_a_signing_link_gets_no_unsigned_message_through_the_fast_path():
    sender = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    unsigned = tick([0.5] * 8, 9, sender)
    mine = receiver()
    signing.enable(mine, KEY)
    assert not D.DatagramParser(mine, IDS).parse(unsigned)            # all refused by the guard
    signing.enable(sender, KEY)
    signed = tick([0.5] * 8, 10, sender)
    out = D.DatagramParser(mine, IDS).parse(signed)
    assert [m.get_type() for m in out] == ["LOCAL_POSITION_NED", "ACTUATOR_OUTPUT_STATUS", "ATTITUDE_QUATERNION",
                                           "ATTITUDE", "SET_ACTUATOR_CONTROL_TARGET", "SET_ATTITUDE_TARGET"]
    assert all(m._signed for m in out)


def test_a_short_payload_is_zero_extended_and_extensions_read():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    m = mav.attitude_quaternion_encode(3, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0, 0.5, 0.0, 0.0])
    data = m.pack(mav)
    out = D.DatagramParser(receiver(), IDS).parse(data)
    assert out[0].repr_offset_q == [0.0, 0.5, 0.0, 0.0] and out[0].rollspeed == 0.0
    assert struct.unpack("<I", bytes(out[0].get_msgbuf()[10:14]))[0] == 3


class Sink:
    def __init__(self):
        self.out = []

    def write(self, buf):
        self.out.append(bytes(buf))


def senders(sign=False):
    a = mavlink.MAVLink(Sink(), srcSystem=1, srcComponent=1)
    b = mavlink.MAVLink(Sink(), srcSystem=1, srcComponent=1)
    if sign:
        for m in (a, b):
            signing.enable(m, KEY)
    return a, b


def args_for(vals, t):
    a = vals
    return [(31, (t, *a[:7])), (32, (t, *a[:6])), (375, (t * 1000, 15, list(a[:4]) + [0.0] * 28)),
            (30, (t, *a[:6])), (139, (t * 1000, 0, 1, 1, list(a[:8]))),
            (82, (t, 1, 1, 7, list(a[:4]), a[4], a[5], a[6], a[7]))]


@given(vals=st.lists(floats, min_size=8, max_size=8), t=st.integers(0, 2**32 - 1), seq=st.integers(0, 255))
@settings(max_examples=150, deadline=None)
def test_encoded_packets_are_pymavlinks_byte_for_byte(vals, t, seq):
    ref, mine = senders()
    ref.seq = mine.seq = seq
    enc = D.PacketEncoder(mine, IDS)
    for mid, args in args_for(vals, t):
        ref.send(mavlink.mavlink_map[mid](*args))
        enc.send(mid, *args)
    assert mine.file.out == ref.file.out
    assert (mine.seq, mine.total_packets_sent, mine.total_bytes_sent) == \
           (ref.seq, ref.total_packets_sent, ref.total_bytes_sent)


def test_a_signing_link_encodes_signed_packets():
    _, mine = senders(sign=True)
    enc = D.PacketEncoder(mine, IDS)
    for mid, args in args_for([0.25] * 8, 5):
        enc.send(mid, *args)
    rx = receiver()
    signing.enable(rx, KEY)
    out = D.DatagramParser(rx, IDS).parse(b"".join(mine.file.out))
    assert len(out) == 6 and all(m._signed for m in out)


def _same_field(decoded, given) -> bool:
    """decoded == given as a float32 field holds it (arrays element-wise, NaN equal to NaN)."""
    if isinstance(given, (list, tuple)):
        return len(decoded) == len(given) and all(map(_same_field, decoded, given))
    if isinstance(given, float):
        given = struct.unpack("<f", struct.pack("<f", given))[0]
        return decoded == given or (decoded != decoded and given != given)
    return decoded == given


@given(vals=st.lists(floats, min_size=8, max_size=8), t=st.integers(0, 2**32 - 1), sign=st.booleans())
@settings(max_examples=100, deadline=None)
def test_pymavlink_decodes_what_the_encoder_packs_to_the_arguments(vals, t, sign):
    """Not only the same bytes as pymavlink's send: pymavlink's own decoder (with pymavlink's own
    signing check when the link signs) reads every argument back (as float32, NaN-safe)."""
    _, mine = senders(sign=sign)
    enc = D.PacketEncoder(mine, IDS)
    rx = receiver()
    if sign:
        pymavlink_signing(rx, KEY)
    for mid, args in args_for(vals, t):
        enc.send(mid, *args)
        (m,) = rx.parse_buffer(mine.file.out[-1])
        assert m.get_msgId() == mid and m._signed == sign
        ref = mavlink.mavlink_map[mid](*args)
        assert all(_same_field(getattr(m, n), getattr(ref, n)) for n in ref.fieldnames), (m, ref)


def test_the_codec_takes_its_dialect_from_the_mavlink_object_and_refuses_anything_else():
    mav = receiver()
    assert D.dialect_of(mav) is mavlink
    with pytest.raises(TypeError, match="^object is not a pymavlink MAVLink object$"):
        D.DatagramParser(object(), IDS)
