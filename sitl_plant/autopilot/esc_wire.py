"""ESC_INFO (290) and ESC_STATUS (291) on the wire: the pymavlink dialect installed here has
neither, so both are packed here, field for field as MAVLink common.xml defines them (the
generated C headers mavlink_msg_esc_info.h / mavlink_msg_esc_status.h: payload length, CRC
extra, wire order by field size). PX4 fills them from the esc_status uORB topic in
src/modules/mavlink/streams/ESC_INFO.hpp and ESC_STATUS.hpp (4 ESCs per message, index 0).
A receiver without the definitions sees MAVLink_unknown messages and ignores them.
"""
from __future__ import annotations

import struct

from .mav import mavlink

ESC_INFO, ESC_STATUS = 290, 291
ESC_CONNECTION_TYPE_DSHOT = 5     # MAVLink ESC_CONNECTION_TYPE
INT16_MAX = 32767          # ESC_INFO temperature: "INT16_MAX if data not supplied by ESC"


class _EscMessage(mavlink.MAVLink_message):
    """A message pymavlink lacks: id, name, CRC extra and payload struct from the subclass."""

    msg_id = 0
    name_ = ""
    crc_extra = 0
    packer = struct.Struct("<")

    def __init__(self, *fields):
        mavlink.MAVLink_message.__init__(self, self.msg_id, self.name_)
        self._values = fields

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self.crc_extra, self.packer.pack(*self._values), force_mavlink1)


class EscInfoMessage(_EscMessage):
    """(time_usec, error_count[4], counter, failure_flags[4], temperature[4] cdegC, index,
    count, connection_type, info): 46 bytes, CRC extra 251."""

    msg_id, name_, crc_extra = ESC_INFO, "ESC_INFO", 251
    packer = struct.Struct("<Q4IH4H4h4B")


class EscStatusMessage(_EscMessage):
    """(time_usec, rpm[4], voltage[4] V, current[4] A, index): 57 bytes, CRC extra 10."""

    msg_id, name_, crc_extra = ESC_STATUS, "ESC_STATUS", 10
    packer = struct.Struct("<Q4i4f4fB")


def esc_info(time_usec: int, counter: int, failure_flags, error_count, connection_type: int,
             online_mask: int = 0b1111) -> EscInfoMessage:
    return EscInfoMessage(time_usec, *(min(int(e), 0xFFFFFFFF) for e in error_count),
                          counter & 0xFFFF, *(int(f) for f in failure_flags), *(INT16_MAX,) * 4,
                          0, 4, connection_type, online_mask)


def esc_status(time_usec: int, rpm, voltage_v, current_a) -> EscStatusMessage:
    return EscStatusMessage(time_usec, *(int(round(r)) for r in rpm), *voltage_v, *current_a, 0)
