"""pymavlink, forced to MAVLink 2 from the first packet.

Import this module before anything else that imports pymavlink: it sets ``MAVLINK20=1`` so
mavutil loads the v2.0 dialect, and ``open_link`` switches off pymavlink's auto version
detection (``mavfile.first_byte``/``auto_mavlink_version``) so the link can never downgrade
(a version switch would also replace ``conn.mav`` and drop its signing state); then, with a key,
sets up MAVLink 2 signing (mavwire/signing.py) before the first packet.
"""
from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402  (must follow the env var)

from mavwire import signing  # noqa: E402

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # pymavlink was imported earlier without MAVLINK20
    mavutil.set_dialect(mavutil.current_dialect)

mavlink = mavutil.mavlink

PLANT_SYSTEM_ID = 1
PLANT_COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1
DEFAULT_CONNECT = "udpout:127.0.0.1:14540"


# termios rates from 9600 up (PX4's SER_*_BAUD choices); another number is a typo
SERIAL_BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                     1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)


def parse_serial(connect: str):
    """(device, baud) for a serial connection string `/dev/ttyX[,BAUD]` or `COMn[,BAUD]` (baud
    921600 when not given), None for any other (network) string. ValueError names a bad baud."""
    s = connect.strip()
    if not (s.startswith("/") or s.upper().startswith("COM")):
        return None
    device, _, baud = s.partition(",")
    if not baud:
        return device, 921600
    if not baud.isdigit() or int(baud) not in SERIAL_BAUD_RATES:
        raise ValueError(f"serial baud rate {baud!r} is not a standard rate; use one of "
                         f"{', '.join(map(str, SERIAL_BAUD_RATES))}")
    return device, int(baud)


NETWORK_SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin")
CONNECTION_FORMS = ("udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or "
                    "/dev/DEVICE[,BAUD]")


def check_connection(connect: str) -> None:
    """ValueError (naming the forms expected) unless `connect` is SCHEME:HOST:PORT with a known
    network scheme and a port 0..65535, or a serial device (parse_serial)."""
    if parse_serial(connect) is not None:
        return
    scheme, _, rest = connect.strip().partition(":")
    host, _, port = rest.rpartition(":")
    if scheme in NETWORK_SCHEMES and host and port.isdigit() and int(port) <= 65535:
        return
    raise ValueError(f"expected one of {CONNECTION_FORMS}")


def open_link(connect: str = DEFAULT_CONNECT, source_system: int = PLANT_SYSTEM_ID,
              source_component: int = PLANT_COMPONENT_ID, signing_key: bytes | None = None):
    """Open any pymavlink connection string, or a serial device (parse_serial), as a
    MAVLink-2-only link (non-blocking where possible).
    With `signing_key` (32 bytes) the link signs what it sends and rejects unsigned, badly signed
    and replayed input: ``conn.signing_guard`` (signing.SigningGuard), else None."""
    check_connection(connect)
    serial = parse_serial(connect)
    if serial is not None:   # directly: mavlink_connection() takes a path with ':' for UDP
        conn = mavutil.mavserial(serial[0], baud=serial[1], source_system=source_system,
                                 source_component=source_component, autoreconnect=True)
    else:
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
