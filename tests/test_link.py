"""CompanionLink against a small fake autopilot on a real UDP socket (unit tests of the link only)."""
import math
import socket
import time

import pytest
from hypothesis import example, given, settings, strategies as st

from companion.link import (ATTITUDE_TARGET_IGNORE_RATES, CommandTimeout, CompanionLink,
                            ConnectionSpec, LinkError, parse_connection, quat_from_euler)
from companion.mav import mavlink
from netutil import free_port


class FakeAutopilot:
    """Sends MAVLink 2 from system 1 / component 1 to the companion's udpin port; parses replies."""

    def __init__(self, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.raw = []

    def send(self, msg, force_mavlink1=False):
        self.sock.sendto(msg.pack(self.mav, force_mavlink1=force_mavlink1), self.dest)

    def receive(self, type_name, timeout=2.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                data, _ = self.sock.recvfrom(4096)
            except socket.timeout:
                continue
            self.raw.append(data)
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == type_name:
                    return m
        raise AssertionError(f"no {type_name} received")

    def heartbeat(self, custom_mode=0, armed=False, status=mavlink.MAV_STATE_STANDBY):
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                            base, custom_mode, status))

    def close(self):
        self.sock.close()




@pytest.fixture
def pair():
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=20.0).start()
    ap = FakeAutopilot(port)
    ap.heartbeat()  # the udpin side learns the autopilot's address from its first packet
    assert link.wait_heartbeat(2.0)
    yield link, ap
    link.close()
    ap.close()


# ----------------------------------------------------------------- connection strings
@pytest.mark.parametrize("text, spec", [
    ("udpin:0.0.0.0:14540", ConnectionSpec("udpin", host="0.0.0.0", port=14540)),
    ("udpout:127.0.0.1:14540", ConnectionSpec("udpout", host="127.0.0.1", port=14540)),
    ("tcp:localhost:5760", ConnectionSpec("tcp", host="localhost", port=5760)),
    ("/dev/ttyTHS1,921600", ConnectionSpec("serial", device="/dev/ttyTHS1", baud=921600)),
    ("/dev/ttyACM0,57600", ConnectionSpec("serial", device="/dev/ttyACM0", baud=57600)),
])
def test_parse_connection_accepts_what_users_type(text, spec):
    assert parse_connection(text) == spec


@pytest.mark.parametrize("text", ["", "udpin", "udpin:0.0.0.0", "udpin:0.0.0.0:0", "udpin:host:99999",
                                  "udp-in:0.0.0.0:14540", "/dev/ttyS0,fast", "/dev/ttyS0,-5", "udpout::14540"])
def test_parse_connection_rejects_with_link_error(text):
    with pytest.raises(LinkError):
        parse_connection(text)


@given(st.text(max_size=40))
@settings(max_examples=300, deadline=None)
def test_parse_connection_random_text_only_raises_link_error(text):
    try:
        spec = parse_connection(text)
    except LinkError:
        return
    assert spec.kind in ("udpin", "udpout", "tcp", "tcpin", "serial")
    if spec.kind == "serial":
        assert spec.baud > 0 and spec.device
    else:
        assert 0 < spec.port < 65536 and spec.host


@given(st.sampled_from(["udpin", "udpout", "tcp", "tcpin"]),
       st.from_regex(r"[a-z0-9.\-]{1,20}", fullmatch=True), st.integers(1, 65535))
@settings(max_examples=100, deadline=None)
def test_parse_connection_round_trips_network_specs(kind, host, port):
    spec = parse_connection(f"{kind}:{host}:{port}")
    assert spec == ConnectionSpec(kind, host=host, port=port)
    assert parse_connection(spec.pymavlink_device()) == spec


# ----------------------------------------------------------------- wire behaviour
def test_heartbeat_is_mavlink2_onboard_controller_and_stays_v2_after_v1_traffic(pair):
    link, ap = pair
    hb = ap.receive("HEARTBEAT")
    assert hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID
    assert hb.get_srcComponent() == 191 and hb.get_srcSystem() == 1
    assert ap.raw[-1][0] == 0xFD  # MAVLink 2 magic
    # a MAVLink 1 packet from the autopilot must not downgrade the companion
    ap.send(ap.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0),
            force_mavlink1=True)
    time.sleep(0.1)
    link.send_actuator_controls(1000, 0.0, 0.0, 0.0, 0.0)
    ap.receive("SET_ACTUATOR_CONTROL_TARGET")
    assert ap.raw[-1][0] == 0xFD


def test_attitude_closes_a_sample_with_latest_position_and_motors(pair):
    link, ap = pair
    ap.send(ap.mav.extended_sys_state_encode(0, mavlink.MAV_LANDED_STATE_ON_GROUND))
    ap.send(ap.mav.actuator_output_status_encode(1_234_000, 4, [0.5, 0.6, 0.7, 0.8] + [0.0] * 28))
    ap.send(ap.mav.local_position_ned_encode(1234, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3))
    first = link.latest()
    assert first is None  # no ATTITUDE yet: no sample
    ap.send(ap.mav.attitude_encode(1234, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03))
    s = link.wait_sample(0, 2.0)
    assert s is not None and s.seq == 1
    assert s.t_ms == 1234 and s.t_s == pytest.approx(1.234)
    assert s.euler == pytest.approx((0.1, -0.2, 0.3))
    assert s.rates_frd == pytest.approx((0.01, 0.02, 0.03))
    assert s.pos_ned == pytest.approx((1.0, 2.0, -3.0)) and s.vel_ned == pytest.approx((0.1, 0.2, -0.3))
    assert s.motors == pytest.approx((0.5, 0.6, 0.7, 0.8))
    assert s.landed and not s.armed
    assert s.quat_wxyz == pytest.approx(quat_from_euler(0.1, -0.2, 0.3))
    assert link.wait_sample(1, 0.05) is None  # no new ATTITUDE, no new sample


def test_messages_from_other_systems_are_ignored(pair):
    link, ap = pair
    other = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    ap.sock.sendto(other.attitude_encode(5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(other), ap.dest)
    assert link.wait_sample(0, 0.2) is None
    assert link.counters["ignored_source"] >= 1


def test_quat_from_euler_matches_hand_values():
    w, x, y, z = quat_from_euler(0.0, 0.0, 3.141592653589793 / 2)
    assert (w, x, y, z) == pytest.approx((2 ** -0.5, 0.0, 0.0, 2 ** -0.5))
    w, x, y, z = quat_from_euler(0.2, 0.0, 0.0)
    assert (w, x) == pytest.approx((0.99500416527, 0.09983341664))


def test_setpoint_senders_fill_the_contract_fields(pair):
    link, ap = pair
    link.send_actuator_controls(2_500_000, 0.1, -0.2, 0.3, 0.6)
    m = ap.receive("SET_ACTUATOR_CONTROL_TARGET")
    assert m.time_usec == 2_500_000 and m.group_mlx == 0
    assert m.target_system == 1 and m.target_component == 1
    assert list(m.controls[:4]) == pytest.approx([0.1, -0.2, 0.3, 0.6])
    link.send_attitude_target(2500, (1.0, 0.0, 0.0, 0.0), 0.55)
    m = ap.receive("SET_ATTITUDE_TARGET")
    assert m.time_boot_ms == 2500 and m.type_mask == ATTITUDE_TARGET_IGNORE_RATES == 7
    assert list(m.q) == pytest.approx([1.0, 0.0, 0.0, 0.0]) and m.thrust == pytest.approx(0.55)


def test_command_long_retries_until_acked(pair):
    link, ap = pair
    import threading
    result = {}
    th = threading.Thread(target=lambda: result.setdefault(
        "r", link.command_long(mavlink.MAV_CMD_DO_SET_MODE, (1, 6, 0), timeout_s=0.2, retries=3)))
    th.start()
    first = ap.receive("COMMAND_LONG")  # ignored: no ACK
    assert first.command == mavlink.MAV_CMD_DO_SET_MODE and first.confirmation == 0
    second = ap.receive("COMMAND_LONG")
    assert second.confirmation == 1 and second.param2 == 6
    ap.send(ap.mav.command_ack_encode(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_ACCEPTED))
    th.join(2.0)
    assert result["r"] == mavlink.MAV_RESULT_ACCEPTED


def test_command_long_reports_denied_and_times_out(pair):
    link, ap = pair
    import threading
    th = threading.Thread(target=lambda: (ap.receive("COMMAND_LONG"), ap.send(
        ap.mav.command_ack_encode(400, mavlink.MAV_RESULT_DENIED))))
    th.start()
    assert link.arm(True, timeout_s=1.0, retries=0) == mavlink.MAV_RESULT_DENIED
    th.join(2.0)
    with pytest.raises(CommandTimeout):
        link.command_long(400, (1,), timeout_s=0.05, retries=1)


def test_mode_and_arming_changes_and_statustext_become_events(pair):
    link, ap = pair
    ap.heartbeat(custom_mode=6 << 16, armed=True, status=mavlink.MAV_STATE_ACTIVE)
    ap.send(ap.mav.statustext_encode(mavlink.MAV_SEVERITY_CRITICAL, b"Failsafe: offboard lost"))
    ap.heartbeat(custom_mode=6 << 16, armed=True, status=mavlink.MAV_STATE_CRITICAL)
    time.sleep(0.2)
    texts = [(e.level, e.text) for e in link.drain_events()]
    assert any("OFFBOARD" in t for _, t in texts)
    assert ("INFO", "armed") in texts
    assert ("FATAL", "autopilot: Failsafe: offboard lost") in texts
    assert any(lvl == "ERROR" and "CRITICAL" in t for lvl, t in texts)
    assert link.drain_events() == []


def test_rx_age_is_infinite_until_the_autopilot_speaks():
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}").start()
    try:
        assert math.isinf(link.rx_age_s()) and math.isinf(link.heartbeat_age_s())
        ap = FakeAutopilot(port)
        ap.heartbeat()
        assert link.wait_heartbeat(2.0)
        assert math.isfinite(link.rx_age_s()) and math.isfinite(link.heartbeat_age_s())
        ap.close()
    finally:
        link.close()


@given(st.lists(st.binary(min_size=1, max_size=300), min_size=1, max_size=5))
@settings(max_examples=40, deadline=None)
@example([b"\xfd"])   # a lone magic byte: the parser would wait for a 265-byte packet
def test_garbage_datagrams_never_stop_the_reader(garbage):
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=0.0).start()
    ap = FakeAutopilot(port)
    try:
        for g in garbage:
            ap.sock.sendto(g, ap.dest)
        # over UDP a packet never spans datagrams: a garbage datagram (even a lone 0xFD that
        # looks like the start of a 265-byte packet) must not swallow the next valid one
        ap.send(ap.mav.attitude_encode(777, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0))
        s = link.wait_sample(0, 2.0)
        assert s is not None and s.t_ms == 777
        assert all(th.is_alive() for th in link._threads if th.name == "mav-reader")
    finally:
        ap.close()
        link.close()


# ----------------------------------------------------------------- one state message per tick
def test_attitude_quaternion_closes_samples_when_chosen(pair):
    link, ap = pair
    link.sample_msg_id = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
    ap.send(ap.mav.local_position_ned_encode(1234, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3))
    ap.send(ap.mav.attitude_encode(1234, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03))   # not the sample message
    assert link.wait_sample(0, 0.1) is None
    q = quat_from_euler(0.1, -0.2, 0.3)
    ap.send(ap.mav.attitude_quaternion_encode(1235, *[c * 1.001 for c in q], 0.04, 0.05, 0.06))
    s = link.wait_sample(0, 2.0)
    assert s is not None and s.seq == 1 and s.t_ms == 1235
    assert s.quat_wxyz == pytest.approx(q, abs=1e-6)                    # normalised
    assert math.fsum(c * c for c in s.quat_wxyz) == pytest.approx(1.0, abs=1e-12)
    assert s.euler == pytest.approx((0.1, -0.2, 0.3), abs=1e-6)         # roll, pitch, yaw from q
    assert s.rates_frd == pytest.approx((0.04, 0.05, 0.06))
    assert s.pos_ned == pytest.approx((1.0, 2.0, -3.0))
    # the same validation as ATTITUDE: a bad rate, a time going backwards
    ap.send(ap.mav.attitude_quaternion_encode(1236, *q, 0.0, 99.0, 0.0))
    ap.send(ap.mav.attitude_quaternion_encode(1200, *q, 0.0, 0.0, 0.0))
    assert link.wait_sample(1, 0.2) is None
    assert link.rejected["attitude_value"] == 1 and link.rejected["attitude_time"] == 1


def test_request_state_streams_switches_to_attitude_quaternion(pair):
    import threading
    from companion.link import request_state_streams, state_streams
    link, ap = pair
    done = {}
    t = threading.Thread(target=lambda: done.setdefault("refused", request_state_streams(link, 500.0)))
    t.start()
    asked = []
    for _ in state_streams(500.0):
        cmd = ap.receive("COMMAND_LONG")
        asked.append((int(cmd.param1), cmd.param2))
        refuse = int(cmd.param1) == mavlink.MAVLINK_MSG_ID_HIGHRES_IMU
        ap.send(ap.mav.command_ack_encode(cmd.command, mavlink.MAV_RESULT_UNSUPPORTED if refuse
                                          else mavlink.MAV_RESULT_ACCEPTED))
    t.join(5.0)
    assert asked[0] == (31, 2000.0) and (30, -1.0) in asked and (32, 2000.0) in asked
    assert done["refused"] == [(mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, mavlink.MAV_RESULT_UNSUPPORTED)]
    assert link.sample_msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
