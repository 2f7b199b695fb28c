"""The tick ring (companion/flightlog/ring.py), in-process: its layout (offsets and sizes from
the module docstring's table), a sealed slot read back field by field, and the consumer's
refusals (a torn slot, a slot of another lap) and skip. The writer process uses it after a fork,
where no in-process test reaches it; these tests call it directly."""
import struct
import zlib

import pytest

from companion.flightlog import ring as r


def test_layout_by_hand():
    # header 64 B, then 672 B slots: seq 8 + crc 4 + present 4 + t 8 = 24, state 16 d = 128 -> 152,
    # setpoint 10 d + H B B + 4 pad = 88 -> 240, axes 24 d + B + 7 pad = 200 -> 440,
    # command 8 d + H + 6 pad = 72 -> 512, motors B + 7 pad + 16 d = 136 -> 648, timing 2 d q = 24
    assert (r.STATE_OFF, r.SETPOINT_OFF, r.AXES_OFF, r.COMMAND_OFF, r.MOTORS_OFF, r.TIMING_OFF) == \
        (24, 152, 240, 440, 512, 648)
    assert r.SLOT_SIZE == 672 == 648 + 24 and r.HEADER_SIZE == 64 and r.CRC_FROM == 12
    assert r.ring_bytes(4) == 64 + 5 * 672                 # 4 slots + the scratch slot
    assert r.ring_bytes(1) == 64 + 2 * 672
    assert [r.slot_offset(i, 4) for i in (0, 1, 3, 4, 9)] == [64, 736, 2080, 64, 736]
    assert (r.STATE, r.SETPOINT, r.AXES, r.COMMAND, r.MOTORS, r.TIMING) == (1, 2, 4, 8, 16, 32)
    assert r.KIND_NAMES[r.AXES] == "control_axes" and r.KIND_NAMES[r.TIMING] == "timing"


def _ring(n):
    buf = bytearray(r.ring_bytes(n))
    return buf, memoryview(buf)


def _write(view, i, n, t, present=r.STATE | r.TIMING, seal=True):
    off = r.slot_offset(i, n)
    r.STATE_S.pack_into(view, off + r.STATE_OFF, *([1.0, 0.0, 0.0, 0.0] + [0.5] * 12))
    r.TIMING_S.pack_into(view, off + r.TIMING_OFF, 0.001, 0.0002, 7)
    if seal:
        r.commit(view, off, i + 1, present, t)
    return off


def test_commit_seals_seq_check_present_and_t():
    buf, view = _ring(2)
    off = _write(view, 1, 2, 3.25, present=r.STATE | r.TIMING)
    seq, crc, present, t = r.HEAD.unpack_from(buf, off)
    assert (seq, present, t) == (2, 33, 3.25)
    assert crc == zlib.adler32(bytes(buf[off + 12: off + 672]))


def test_take_reads_sealed_slots_in_order_and_advances_read_index():
    n = 3
    buf, view = _ring(n)
    rd = r.RingReader(buf, n)
    assert (rd.read, rd.written(), rd.pending(), rd.dropped(), rd.take()) == (0, 0, 0, 0, None)
    for i in range(4):                                     # the 4th laps over slot 0
        _write(view, i, n, 0.5 * i)
        r.U64.pack_into(buf, 0, i + 1)                     # the producer's write_index
        assert rd.pending() == 1
        s = rd.take()
        assert s[:4] == (i + 1, r.SEQ_CRC.unpack_from(buf, r.slot_offset(i, n))[1], 33, 0.5 * i)
        assert s[4:8] == (1.0, 0.0, 0.0, 0.0) and s[8:20] == (0.5,) * 12
        assert s[-3:] == (0.001, 0.0002, 7)
        assert rd.read == i + 1 and r.U64.unpack_from(buf, 8)[0] == i + 1 and rd.pending() == 0
    assert rd.take() is None and rd.stuck == 0
    struct.pack_into("<Q", buf, 16, 5)
    assert rd.dropped() == 5


def test_a_reader_starts_at_the_shared_read_index():
    buf, view = _ring(2)
    r.U64.pack_into(buf, 8, 1)
    _write(view, 1, 2, 2.0)
    r.U64.pack_into(buf, 0, 2)
    rd = r.RingReader(buf, 2)
    assert rd.read == 1 and rd.take()[3] == 2.0


@pytest.mark.parametrize("damage", ["torn", "old lap", "unsealed"])
def test_a_slot_that_does_not_check_is_retried_then_can_be_skipped(damage):
    n = 2
    buf, view = _ring(n)
    off = _write(view, 0, n, 1.0, seal=damage != "unsealed")
    if damage == "torn":
        buf[off + r.TIMING_OFF] ^= 0x01                    # a store not visible yet
    elif damage == "old lap":
        r.commit(view, off, 3, 33, 1.0)                    # seq of tick 2, not tick 0
    r.U64.pack_into(buf, 0, 2)
    rd = r.RingReader(buf, n)
    assert rd.take() is None and rd.stuck == 1 and rd.read == 0
    assert rd.take() is None and rd.stuck == 2
    rd.skip()
    assert (rd.read, rd.stuck, r.U64.unpack_from(buf, 8)[0]) == (1, 0, 1)
    _write(view, 1, n, 2.0)
    assert rd.take()[3] == 2.0 and rd.stuck == 0
