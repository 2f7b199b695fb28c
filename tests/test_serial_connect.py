"""Serial connection strings of both programs: the forms accepted, the baud check, and that a
device path is opened as a serial port whatever its name (pymavlink's own string parsing would
take a /dev/serial/by-path/ name with ':' for a UDP address)."""
import os
import pty

import pytest

from companion.link import ConnectionSpec, LinkError, open_connection, parse_connection
from companion.mav import mavutil
from sitl_plant.autopilot.mav import open_link, parse_serial


@pytest.mark.parametrize("text, device, baud", [
    ("/dev/ttyTHS1", "/dev/ttyTHS1", 921600),
    ("/dev/ttyTHS1,921600", "/dev/ttyTHS1", 921600),
    ("/dev/ttyUSB0,57600", "/dev/ttyUSB0", 57600),
    ("/dev/serial/by-path/platform-3610000.xhci-usb-0:2.1:1.0,460800",
     "/dev/serial/by-path/platform-3610000.xhci-usb-0:2.1:1.0", 460800),
    ("COM3,115200", "COM3", 115200),
])
def test_both_programs_accept_the_same_serial_forms(text, device, baud):
    assert parse_connection(text) == ConnectionSpec("serial", device=device, baud=baud)
    assert parse_serial(text) == (device, baud)


@pytest.mark.parametrize("text", ["/dev/ttyTHS1,92160", "/dev/ttyTHS1,0", "/dev/ttyTHS1,9216000",
                                  "/dev/ttyTHS1,fast", "/dev/ttyTHS1,1200"])
def test_a_non_standard_baud_is_refused_in_one_line_by_both(text):
    with pytest.raises(LinkError) as e:
        parse_connection(text)
    assert "baud rate" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ValueError) as e:
        parse_serial(text)
    assert "baud rate" in str(e.value) and "921600" in str(e.value)


def test_network_strings_are_not_serial_for_the_plant():
    assert parse_serial("udpout:127.0.0.1:14540") is None
    assert parse_serial("tcp:localhost:5760") is None


@pytest.fixture
def pty_with_colon_name(tmp_path):
    master, slave = pty.openpty()
    link = tmp_path / "platform-usb-0:2.1:1.0"
    link.symlink_to(os.ttyname(slave))
    yield str(link)
    os.close(master)
    os.close(slave)


def test_companion_opens_a_device_path_with_colons_as_serial(pty_with_colon_name):
    conn = open_connection(parse_connection(pty_with_colon_name + ",921600"), 1, 191)
    try:
        assert isinstance(conn, mavutil.mavserial)
        assert conn.port.baudrate == 921600
    finally:
        conn.close()


def test_plant_opens_a_device_path_with_colons_as_serial(pty_with_colon_name):
    conn = open_link(pty_with_colon_name + ",921600")
    try:
        assert isinstance(conn, mavutil.mavserial)
        assert conn.port.baudrate == 921600
    finally:
        conn.close()


def test_a_serial_link_sends_from_its_own_ids_and_reads_the_autopilot(tmp_path):
    """CompanionLink on a serial line (a pty): what it sends carries system 1 / component 195
    as configured, and what the autopilot writes becomes state samples (the reader thread reads
    the line, not a datagram socket)."""
    import select
    import time

    from companion.link import CompanionLink
    from companion.mav import mavlink
    master, slave = pty.openpty()
    link = CompanionLink(os.ttyname(slave) + ",921600", system_id=1, component_id=195,
                         heartbeat_hz=0.0).start()
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    try:
        link.send_heartbeat()
        got = []
        end = time.monotonic() + 2.0
        while not got and time.monotonic() < end:
            if select.select([master], [], [], 0.1)[0]:
                got = [m for m in rx.parse_buffer(os.read(master, 4096)) or [] if m.get_type() == "HEARTBEAT"]
        assert got and (got[0].get_srcSystem(), got[0].get_srcComponent()) == (1, 195)
        for t_ms in (1000, 1004):         # two samples: the reader keeps reading after the first
            os.write(master, ap.attitude_encode(t_ms, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap))
            s = link.wait_sample(0 if t_ms == 1000 else 1, 2.0)
            assert s is not None and s.t_ms == t_ms and s.euler == (0.25, 0.0, 0.0)
        assert link.rejected["handler_error"] == 0 and link.counters["samples"] == 2
    finally:
        link.close()
        os.close(master)
        os.close(slave)
