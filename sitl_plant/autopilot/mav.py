"""pymavlink, forced to MAVLink 2 from the first packet.

Import this module before anything else that imports pymavlink: it sets ``MAVLINK20=1`` so
mavutil loads the v2.0 dialect, and ``open_link`` switches off pymavlink's auto version
detection (``mavfile.first_byte``/``auto_mavlink_version``) so the link can never downgrade
(a version switch would also replace ``conn.mav`` and drop its signing state); then, with a key,
sets up MAVLink 2 signing (signing.py) before the first packet.
"""
from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402  (must follow the env var)

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # pymavlink was imported earlier without MAVLINK20
    mavutil.set_dialect(mavutil.current_dialect)

mavlink = mavutil.mavlink

PLANT_SYSTEM_ID = 1
PLANT_COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1
DEFAULT_CONNECT = "udpout:127.0.0.1:14540"


def open_link(connect: str = DEFAULT_CONNECT, source_system: int = PLANT_SYSTEM_ID,
              source_component: int = PLANT_COMPONENT_ID, signing_key: bytes | None = None):
    """Open any pymavlink connection string as a MAVLink-2-only link (non-blocking where possible).
    With `signing_key` (32 bytes) the link signs what it sends and rejects unsigned, badly signed
    and replayed input: ``conn.signing_guard`` (signing.SigningGuard), else None."""
    from . import signing
    conn = mavutil.mavlink_connection(connect, source_system=source_system,
                                      source_component=source_component, autoreconnect=True)
    force_mavlink2(conn)
    conn.signing_guard = signing.enable(conn.mav, signing_key) if signing_key is not None else None
    return conn


def force_mavlink2(conn) -> None:
    """Make ``conn`` speak MAVLink 2 only and never re-detect the version from incoming bytes."""
    conn.first_byte = False  # disables mavfile.auto_mavlink_version()
    if conn.WIRE_PROTOCOL_VERSION != "2.0" or mavlink.WIRE_PROTOCOL_VERSION != "2.0":
        raise RuntimeError("pymavlink is not in MAVLink 2 mode; import sitl_plant.autopilot.mav first")
    conn.mav.robust_parsing = True
