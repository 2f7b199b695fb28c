"""The tick ring: shared memory between the control loop (producer) and the log-writer process
(consumer), so a tick crosses processes without a system call, a pickle or the GIL.

Layout (little endian): a 64-byte header (``write_index`` u64 at 0, ``read_index`` u64 at 8,
``dropped`` u64 at 16), then ``n`` slots of ``SLOT_SIZE`` bytes, then one scratch slot that a
dropped tick is written to (never committed). Slot ``i`` (tick number ``i``, counted from 0) is at
``64 + (i % n) * SLOT_SIZE`` and holds, in the leaf order of ``frbfnn.Tick``:

    seq u64 (i + 1), check u32 (adler32 of bytes 12..end), present u32 (bits below), t f64 (s)
    STATE     quat w x y z, euler roll pitch yaw, rates p q r, pos x y z, vel x y z   16 f64
    SETPOINT  roll_d pitch_d yaw_d thrust_n, pos_d x y z, vel_d x y z; phase code u16,
              has_pos u8, has_vel u8                                              10 f64
    AXES      roll, pitch, yaw x (z1 z2 z3 nn u u_sat u_obs x_d); axis mask u8       24 f64
    COMMAND   torque roll pitch yaw, thrust_n, normalized roll pitch yaw thrust;
              mode code u16                                                        8 f64
    MOTORS    count u8, up to 16 f64
    TIMING    period_s compute_s f64, missed i64

The producer fills a slot kind by kind, then writes seq and crc and only then advances
``write_index``; the consumer takes a slot when its seq and crc match (so a slot whose stores are
not all visible yet is retried, whatever the CPU's memory ordering) and advances ``read_index``
after copying it. Strings (phase, mode) travel once each over the control pipe as codes.
"""
from __future__ import annotations

import struct
import zlib

HEADER_SIZE = 64
HEAD = struct.Struct("<QIId")                # seq, crc, present, t
SEQ_CRC = struct.Struct("<QI")
PRESENT_T = struct.Struct("<Id")
U64 = struct.Struct("<Q")
CRC_FROM = 12                                # crc covers present, t and every kind

STATE, SETPOINT, AXES, COMMAND, MOTORS, TIMING = 1, 2, 4, 8, 16, 32
KIND_NAMES = {STATE: "vehicle_state", SETPOINT: "setpoint", AXES: "control_axes",
              COMMAND: "command", MOTORS: "motors", TIMING: "timing"}

STATE_OFF, STATE_S = 24, struct.Struct("<16d")
SETPOINT_OFF, SETPOINT_S = 152, struct.Struct("<10dHBB")
AXES_OFF, AXES_S = 240, struct.Struct("<24dB")
COMMAND_OFF, COMMAND_S = 440, struct.Struct("<8dH")
MOTORS_OFF, MAX_MOTORS = 512, 16
TIMING_OFF, TIMING_S = 648, struct.Struct("<2dq")
SLOT_SIZE = 672
SLOT = struct.Struct("<QIId" "16d" "10dHBB4x" "24dB7x" "8dH6x" "B7x16d" "2dq")
assert SLOT.size == SLOT_SIZE
AXIS_FIELDS = ("z1", "z2", "z3", "nn", "u", "u_sat", "u_obs", "x_d")


def ring_bytes(n_slots: int) -> int:
    """Size of the shared mapping for ``n_slots`` slots (plus the scratch slot)."""
    return HEADER_SIZE + (n_slots + 1) * SLOT_SIZE


def slot_offset(i: int, n_slots: int) -> int:
    return HEADER_SIZE + (i % n_slots) * SLOT_SIZE


def commit(view: memoryview, off: int, seq: int, present: int, t: float) -> None:
    """Seal the slot at ``off`` of ``view`` (a memoryview of the ring; producer side). The
    check is adler32: a torn slot is what it must catch, and it is ~3x cheaper than crc32."""
    PRESENT_T.pack_into(view, off + 12, present, t)
    SEQ_CRC.pack_into(view, off, seq, zlib.adler32(view[off + CRC_FROM: off + SLOT_SIZE]))


class RingReader:
    """Consumer side: ``take()`` -> the unpacked slot tuple of the next tick, or None."""

    def __init__(self, buf, n_slots: int):
        self.buf, self.n = buf, n_slots
        self.read = U64.unpack_from(buf, 8)[0]
        self.stuck = 0           # consecutive takes that found the next slot not yet sealed

    def written(self) -> int:
        return U64.unpack_from(self.buf, 0)[0]

    def dropped(self) -> int:
        return U64.unpack_from(self.buf, 16)[0]

    def pending(self) -> int:
        return self.written() - self.read

    def take(self):
        if self.read >= self.written():
            return None
        off = slot_offset(self.read, self.n)
        raw = bytes(self.buf[off: off + SLOT_SIZE])
        seq, crc = SEQ_CRC.unpack_from(raw, 0)
        if seq != self.read + 1 or zlib.adler32(memoryview(raw)[CRC_FROM:]) != crc:
            self.stuck += 1
            return None
        self.stuck = 0
        self.read += 1
        U64.pack_into(self.buf, 8, self.read)
        return SLOT.unpack(raw)

    def skip(self) -> None:
        """Give up on a slot that never sealed (counted by the caller)."""
        self.read += 1
        self.stuck = 0
        U64.pack_into(self.buf, 8, self.read)
