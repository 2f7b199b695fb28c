"""DatagramParser (both programs' copies): the same messages, fields, headers and parser state as
pymavlink's parse_buffer for valid, corrupted and signed datagrams."""
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

import companion.datagram as companion_datagram
import companion.signing as companion_signing
import sitl_plant.autopilot.datagram as plant_datagram
from companion.mav import mavlink

ROOT = Path(__file__).resolve().parent.parent
BOTH = pytest.mark.parametrize("D", [companion_datagram, plant_datagram], ids=["companion", "plant"])
IDS = (31, 32, 375, 30, 139, 82)   # the streams and both setpoints
KEY = bytes(range(32))
floats = st.floats(width=32, allow_nan=True, allow_infinity=True)


def test_the_two_copies_are_equal_below_their_docstrings():
    def body(path):
        text = (ROOT / path).read_text()
        return text[text.index('"""', 3) + 3:].replace("from companion.mav import", "from .mav import")
    assert body("companion/datagram.py") == body("sitl_plant/autopilot/datagram.py")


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


@BOTH
@given(vals=st.lists(floats, min_size=8, max_size=8), t=st.integers(0, 2**32 - 1))
@settings(max_examples=150, deadline=None)
def test_valid_datagrams_decode_as_pymavlink_does(D, vals, t):
    data = tick(vals, t)
    ref, mine = receiver(), receiver()
    out = D.DatagramParser(mine, IDS).parse(data)
    same(ref.parse_buffer(data), out)
    assert len(out) == 6


@BOTH
@given(vals=st.lists(floats, min_size=8, max_size=8), cut=st.integers(0, 400), flip=st.integers(0, 400),
       bit=st.integers(0, 7), prefix=st.binary(max_size=6), suffix=st.binary(max_size=20))
@settings(max_examples=300, deadline=None)
def test_corrupted_datagrams_give_what_pymavlink_gives(D, vals, cut, flip, bit, prefix, suffix):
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


@BOTH
def test_mavlink1_and_unknown_ids_go_to_pymavlink(D):
    mav1 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    v1 = mav1.attitude_encode(5, 0.1, 0.2, 0.3, 0, 0, 0).pack(mav1, force_mavlink1=True)
    hb = mav1.heartbeat_encode(2, 12, 0, 0, 3).pack(mav1)
    data = tick([0.5] * 8, 7) + v1 + hb
    ref, mine = receiver(), receiver()
    out = D.DatagramParser(mine, IDS).parse(data)
    same(ref.parse_buffer(data), out)
    assert [m.get_type() for m in out][-2:] == ["ATTITUDE", "HEARTBEAT"]


@BOTH
def test_a_signing_link_gets_no_unsigned_message_through_the_fast_path(D):
    sender = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    unsigned = tick([0.5] * 8, 9, sender)
    mine = receiver()
    companion_signing.enable(mine, KEY)
    assert not D.DatagramParser(mine, IDS).parse(unsigned)            # all refused by the guard
    companion_signing.enable(sender, KEY)
    signed = tick([0.5] * 8, 10, sender)
    out = D.DatagramParser(mine, IDS).parse(signed)
    assert [m.get_type() for m in out] == ["LOCAL_POSITION_NED", "ACTUATOR_OUTPUT_STATUS", "ATTITUDE_QUATERNION",
                                           "ATTITUDE", "SET_ACTUATOR_CONTROL_TARGET", "SET_ATTITUDE_TARGET"]
    assert all(m._signed for m in out)


def test_a_short_payload_is_zero_extended_and_extensions_read():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    m = mav.attitude_quaternion_encode(3, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0, 0.5, 0.0, 0.0])
    data = m.pack(mav)
    out = companion_datagram.DatagramParser(receiver(), IDS).parse(data)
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
            companion_signing.enable(m, KEY)
    return a, b


def args_for(vals, t):
    a = vals
    return [(31, (t, *a[:7])), (32, (t, *a[:6])), (375, (t * 1000, 15, list(a[:4]) + [0.0] * 28)),
            (30, (t, *a[:6])), (139, (t * 1000, 0, 1, 1, list(a[:8]))),
            (82, (t, 1, 1, 7, list(a[:4]), a[4], a[5], a[6], a[7]))]


@BOTH
@given(vals=st.lists(floats, min_size=8, max_size=8), t=st.integers(0, 2**32 - 1), seq=st.integers(0, 255))
@settings(max_examples=150, deadline=None)
def test_encoded_packets_are_pymavlinks_byte_for_byte(D, vals, t, seq):
    ref, mine = senders()
    ref.seq = mine.seq = seq
    enc = D.PacketEncoder(mine, IDS)
    for mid, args in args_for(vals, t):
        ref.send(mavlink.mavlink_map[mid](*args))
        enc.send(mid, *args)
    assert mine.file.out == ref.file.out
    assert (mine.seq, mine.total_packets_sent, mine.total_bytes_sent) == \
           (ref.seq, ref.total_packets_sent, ref.total_bytes_sent)


@BOTH
def test_a_signing_link_encodes_signed_packets(D):
    _, mine = senders(sign=True)
    enc = D.PacketEncoder(mine, IDS)
    for mid, args in args_for([0.25] * 8, 5):
        enc.send(mid, *args)
    rx = receiver()
    companion_signing.enable(rx, KEY)
    out = D.DatagramParser(rx, IDS).parse(b"".join(mine.file.out))
    assert len(out) == 6 and all(m._signed for m in out)
