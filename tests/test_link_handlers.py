"""CompanionLink's message handlers and inbound validation, field by field (issue 12, third pass).

Each test drives the link through its public face: MAVLink sent by a fake autopilot on a real UDP
socket on 127.0.0.1, read back as state samples, `rejected` counters and events. Everything sent
before a closing ATTITUDE has been handled once that ATTITUDE's sample is out (one socket, one
reader thread, in order), so the tests wait on samples, not on sleeps. Expected values are
written by hand (PX4 mode numbers from PX4's px4_custom_mode.h, MAVLink field meanings from
common.xml).
"""
import math
import socket
import threading
import time
from types import SimpleNamespace

import pytest

import companion.link as link_module
import companion.link_connection as connection_module
from mavwire import signing
from companion.link import (CompanionLink, ConnectionSpec, LinkError, parse_connection, state_streams)
from companion.vehicle_state import StateSample, euler_from_quat, mode_name
from companion.mav import mavlink
from netutil import free_port
from test_link import FakeAutopilot
from test_link_validation import assert_only_the_autopilot_gets_a_setpoint, stranger_socket

AQ = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION


# ----------------------------------------------------------------- pure helpers
def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _zyx(roll, pitch, yaw):
    """q = q_z(yaw) q_y(pitch) q_x(roll), built from the three axis rotations."""
    qx = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
    qy = (math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0)
    qz = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    return _qmul(qz, _qmul(qy, qx))


@pytest.mark.parametrize("euler", [(0.0, 0.0, 0.0), (0.2, 0.0, 0.0), (0.0, 0.3, 0.0), (0.0, 0.0, 1.5),
                                   (0.1, -0.2, 0.3), (-0.7, 0.4, -2.9), (2.5, -1.2, 0.6)])
def test_euler_from_quat_inverts_the_zyx_rotation(euler):
    assert euler_from_quat(*_zyx(*euler)) == pytest.approx(euler, abs=1e-12)


def test_euler_from_quat_hand_values_and_the_gimbal_lock_clamp():
    c = 2 ** -0.5
    assert euler_from_quat(c, 0.0, 0.0, c) == pytest.approx((0.0, 0.0, math.pi / 2))   # yaw 90 deg
    assert euler_from_quat(c, c, 0.0, 0.0) == pytest.approx((math.pi / 2, 0.0, 0.0))   # roll 90 deg
    # |q| a little above 1 at pitch 90 deg: 2 (w y - z x) = 1.00027 > 1 is clamped, not a
    # math domain error; -1.00027 likewise
    assert euler_from_quat(0.7072, 0.0, 0.7072, 0.0)[1] == math.pi / 2
    assert euler_from_quat(0.7072, 0.0, -0.7072, 0.0)[1] == -math.pi / 2
    assert euler_from_quat(0.7072, 0.0, 0.0, -0.7072)[1] == 0.0
    # exactly +-1 is not clamped away: asin(1) = pi/2
    assert euler_from_quat(c, 0.0, c, 0.0)[1] == pytest.approx(math.pi / 2, abs=1e-7)


@pytest.mark.parametrize("main, sub, name", [
    (1, 0, "MANUAL"), (2, 0, "ALTCTL"), (3, 0, "POSCTL"), (5, 0, "ACRO"), (6, 0, "OFFBOARD"),
    (7, 0, "STABILIZED"), (4, 1, "AUTO.READY"), (4, 2, "AUTO.TAKEOFF"), (4, 3, "AUTO.LOITER"),
    (4, 4, "AUTO.MISSION"), (4, 5, "AUTO.RTL"), (4, 6, "AUTO.LAND"), (4, 9, "AUTO.9"),
    (9, 0, "MODE9"), (0, 0, "MODE0"), (3, 2, "POSCTL"),   # a sub mode outside AUTO is not shown
])
def test_mode_name_uses_px4_main_and_auto_sub_modes(main, sub, name):
    # PX4 src/modules/commander/px4_custom_mode.h: PX4_CUSTOM_MAIN_MODE_* and _SUB_MODE_AUTO_*
    assert mode_name(main, sub) == name


def test_state_streams_ask_for_one_state_message_per_tick_and_switch_the_rest_off():
    assert state_streams(250.0) == ((31, 250.0), (32, 250.0), (375, 250.0), (245, 10.0),
                                    (30, -1), (105, -1), (83, -1))


def _sample(**over):
    kw = dict(seq=1, t_ms=0, t_s=0.0, euler=(0.0,) * 3, rates_frd=(0.0,) * 3, quat_wxyz=(1.0, 0.0, 0.0, 0.0),
              pos_ned=(0.0,) * 3, vel_ned=(0.0,) * 3, pos_t_s=0.0, motors=(0.0,) * 4, motors_t_s=0.0,
              armed=False, main_mode=0, sub_mode=0, system_status=0, landed_state=0, rx_ns=0)
    kw.update(over)
    return StateSample(**kw)


@pytest.mark.parametrize("landed_state, landed, flag", [(0, False, None), (1, True, True), (2, False, False),
                                                        (3, False, False), (4, False, False)])
def test_state_sample_landed_follows_mav_landed_state(landed_state, landed, flag):
    # MAV_LANDED_STATE: 0 UNDEFINED, 1 ON_GROUND, 2 IN_AIR, 3 TAKEOFF, 4 LANDING
    s = _sample(landed_state=landed_state)
    assert s.landed is landed and s.landed_flag is flag


def test_state_sample_offboard_is_px4_main_mode_6_only():
    assert _sample(main_mode=6).offboard is True
    assert _sample(main_mode=4, sub_mode=6).offboard is False and _sample(main_mode=7).offboard is False


@pytest.mark.parametrize("text, spec", [
    ("  udpin:0.0.0.0:14540 ", ConnectionSpec("udpin", host="0.0.0.0", port=14540)),
    ("tcp:[::1]:5760", ConnectionSpec("tcp", host="[::1]", port=5760)),          # host keeps its ':'
    ("udpout:h:1", ConnectionSpec("udpout", host="h", port=1)),
    ("udpout:h:65535", ConnectionSpec("udpout", host="h", port=65535)),
    ("/dev/ttyTHS1", ConnectionSpec("serial", device="/dev/ttyTHS1", baud=921600)),
    ("/dev/ttyUSB0,57600", ConnectionSpec("serial", device="/dev/ttyUSB0", baud=57600)),
    ("/dev/ttyUSB0,9600", ConnectionSpec("serial", device="/dev/ttyUSB0", baud=9600)),
    ("/dev/ttyUSB0,4000000", ConnectionSpec("serial", device="/dev/ttyUSB0", baud=4000000)),
    ("com3,115200", ConnectionSpec("serial", device="com3", baud=115200)),
])
def test_parse_connection_edges_accepted(text, spec):
    assert parse_connection(text) == spec
    assert spec.pymavlink_device() == (spec.device if spec.kind == "serial"
                                       else f"{spec.kind}:{spec.host}:{spec.port}")


@pytest.mark.parametrize("text, words", [
    ("udpout:h:65536", "port must be 1..65535"), ("udpout:h:0", "port must be 1..65535"),
    ("udpout:h:-1", "port must be 1..65535"), ("udpout::14540", "expected udpout:HOST:PORT"),
    ("udpout:a b:14540", "expected udpout:HOST:PORT"), ("udpout:14540", "expected udpout:HOST:PORT"),
    ("serial:/dev/x:1", "expected one of"), ("/dev/ttyUSB0,0", "must be a positive integer"),
    ("/dev/ttyUSB0,fast", "must be a positive integer"), ("/dev/ttyUSB0,12345", "not a standard rate"),
    ("/dev/tty USB0,57600", "not a device path"), (",57600", "expected one of"), (None, "non-empty string"),
    ("   ", "non-empty string"),
])
def test_parse_connection_edges_refused_with_the_reason(text, words):
    with pytest.raises(LinkError, match=words):
        parse_connection(text)


# ----------------------------------------------------------------- over a socket
class StoppedClock:
    """companion.link's (and link_connection's) `time` with monotonic_ns held still (and moved by
    hand): the arrival stamps and ages the link computes are then exact values, not
    measurements. The rest is real time."""

    def __init__(self):
        self.ns = 7_000_000_000_000

    def monotonic_ns(self):
        return self.ns

    def __getattr__(self, name):
        return getattr(time, name)


LIMITS = {"max_angle_rad": 1.0, "max_rate_rad_s": 2.0, "max_position_m": 10.0, "max_speed_m_s": 3.0,
          "max_time_jump_s": 0.5}


@pytest.fixture
def pair():
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=0.0, input_limits=LIMITS).start()
    ap = FakeAutopilot(port)
    ap.heartbeat()
    assert link.wait_heartbeat(2.0)
    yield link, ap
    link.close()
    ap.close()


def _close(link, ap, t_ms, euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)):
    """Send an ATTITUDE at t_ms and wait for its sample: everything sent before is handled."""
    seq = link.latest().seq if link.latest() else 0
    ap.send(ap.mav.attitude_encode(t_ms, *euler, *rates))
    s = link.wait_sample(seq, 2.0)
    assert s is not None and s.t_ms == t_ms, "the closing ATTITUDE made no sample"
    return s


def _refused(link, ap, t_ms, euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), kind="attitude_value"):
    """Send an ATTITUDE that must be refused; -> True once `kind` counted it and no sample came."""
    n = link.rejected[kind]
    seq = link.latest().seq if link.latest() else 0
    ap.send(ap.mav.attitude_encode(t_ms, *euler, *rates))
    end = time.monotonic() + 2.0
    while link.rejected[kind] == n and time.monotonic() < end:
        time.sleep(0.002)
    return link.rejected[kind] == n + 1 and link.wait_sample(seq, 0.0) is None


def test_a_sample_carries_the_latest_value_of_every_message(pair, monkeypatch):
    link, ap = pair
    clock = StoppedClock()
    monkeypatch.setattr(link_module, "time", clock)
    ap.send(ap.mav.local_position_ned_encode(900, 1.5, -2.25, -3.0, 0.5, -0.25, 0.125))
    ap.send(ap.mav.actuator_output_status_encode(900_500, 4, [0.125, 0.25, 0.375, 0.5] + [0.0] * 28))
    ap.send(ap.mav.extended_sys_state_encode(0, mavlink.MAV_LANDED_STATE_IN_AIR))
    ap.heartbeat(custom_mode=6 << 16, armed=True, status=mavlink.MAV_STATE_ACTIVE)
    n0 = link.counters["samples"]
    s = _close(link, ap, 1000, euler=(0.25, -0.5, 0.75), rates=(1.25, -1.5, 1.75))
    assert s.seq == 1 and link.counters["samples"] == n0 + 1
    assert s.t_ms == 1000 and s.t_s == pytest.approx(1.0, abs=1e-12)
    assert s.euler == (0.25, -0.5, 0.75) and s.rates_frd == (1.25, -1.5, 1.75)   # exact in float32
    assert s.quat_wxyz == pytest.approx(_zyx(0.25, -0.5, 0.75), abs=1e-12)
    assert s.pos_ned == (1.5, -2.25, -3.0) and s.vel_ned == (0.5, -0.25, 0.125)
    assert s.pos_t_s == pytest.approx(0.9, abs=1e-12)
    assert s.motors == (0.125, 0.25, 0.375, 0.5) and s.motors_t_s == pytest.approx(0.9005, abs=1e-12)
    assert s.armed is True and s.main_mode == 6 and s.sub_mode == 0 and s.offboard
    assert s.system_status == mavlink.MAV_STATE_ACTIVE == 4
    assert s.landed_state == 2 and s.landed_flag is False
    assert s.rx_ns == clock.ns                     # its arrival, on the monotonic clock
    s2 = _close(link, ap, 1004)
    assert s2.seq == 2 and s2.t_s == pytest.approx(1.004) and s2.pos_ned == (1.5, -2.25, -3.0)
    assert link.latest() is s2


def test_the_configured_limits_bound_angles_rates_positions_and_speeds(pair):
    link, ap = pair
    _close(link, ap, 1000, euler=(0.99, -0.99, 0.99), rates=(1.99, -1.99, 1.99))   # inside
    for i in range(3):
        e = [0.0] * 3
        e[i] = 1.01
        assert _refused(link, ap, 1001 + i, euler=e)
        e[i] = -1.01
        assert _refused(link, ap, 1001 + i, euler=e)
        r = [0.0] * 3
        r[i] = 2.01
        assert _refused(link, ap, 1001 + i, rates=r)
        r[i] = -2.01
        assert _refused(link, ap, 1001 + i, rates=r)
    assert link.rejected["attitude_value"] == 12
    for i in range(6):     # x, y, z over 10 m, vx, vy, vz over 3 m/s, each sign
        for sign in (1.0, -1.0):
            v = [0.0] * 6
            v[i] = sign * (10.5 if i < 3 else 3.1)
            ap.send(ap.mav.local_position_ned_encode(1000, *v))
    ap.send(ap.mav.local_position_ned_encode(1000, 9.9, -9.9, -9.9, 2.9, -2.9, 2.9))   # inside
    s = _close(link, ap, 1010)
    assert link.rejected["position_value"] == 12
    assert s.pos_ned == pytest.approx((9.9, -9.9, -9.9)) and s.vel_ned == pytest.approx((2.9, -2.9, 2.9))
    assert link.rejected_summary() == "12 attitude value, 12 position value"


def test_the_time_jump_bound_is_max_time_jump_s(pair):
    link, ap = pair
    _close(link, ap, 1000)
    _close(link, ap, 1500)                       # 500 ms = max_time_jump_s: accepted
    assert _refused(link, ap, 2001, kind="attitude_time")      # 501 ms: refused once
    assert _refused(link, ap, 1499, kind="attitude_time")      # backwards
    ap.send(ap.mav.attitude_encode(1500, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))   # repeated: no sample
    s = _close(link, ap, 1501)
    assert s.t_ms == 1501 and s.seq == 3 and link.rejected["attitude_time"] == 2


def test_a_new_time_base_is_taken_when_the_next_sample_confirms_it(pair):
    link, ap = pair
    _close(link, ap, 60_000)
    link.drain_events()
    assert _refused(link, ap, 100, kind="attitude_time")           # an autopilot reboot?
    s = _close(link, ap, 600)                                      # 500 ms after it: confirmed
    assert s.t_ms == 600 and s.t_s == pytest.approx(0.6, abs=1e-12)
    events = [(e.level, e.text) for e in link.drain_events()]
    assert ("WARNING", "link: ATTITUDE time base moved from 60000 ms to 600 ms") in events
    # a candidate that the next one does not confirm is replaced: after 10, 511 (501 ms on, more
    # than the bound) is refused again and becomes the candidate instead
    assert _refused(link, ap, 10, kind="attitude_time")
    assert _refused(link, ap, 511, kind="attitude_time")           # backwards from 600, 501 after 10
    s = _close(link, ap, 601)
    assert s.t_ms == 601


def test_a_candidate_time_base_needs_a_sample_after_it(pair):
    link, ap = pair
    _close(link, ap, 60_000)
    assert _refused(link, ap, 100, kind="attitude_time")
    assert _refused(link, ap, 100, kind="attitude_time")           # the same stamp confirms nothing
    assert _refused(link, ap, 99, kind="attitude_time")            # nor one before it
    s = _close(link, ap, 101)
    assert s.t_ms == 101


def test_the_first_rejection_of_each_kind_is_an_event_the_rest_are_counted(pair):
    link, ap = pair
    _close(link, ap, 1000)
    link.drain_events()
    assert _refused(link, ap, 1001, euler=(1.5, 0.0, 0.0))
    assert _refused(link, ap, 1002, rates=(0.0, 0.0, 9.0))
    assert _refused(link, ap, 999, kind="attitude_time")
    _close(link, ap, 1001)             # the reader is past them: their events are queued
    events = link.drain_events()
    assert [(e.level, e.text) for e in events] == [
        ("WARNING", "link: rejected attitude value: angles 1.5, 0.0, 0.0 rad (further ones counted only)"),
        ("WARNING", "link: rejected attitude time: time_boot_ms 999 after 1000 (further ones counted only)")]
    assert all(e.t_s == pytest.approx(1.0, abs=1e-12) for e in events)       # stamped with the vehicle time of the last sample
    assert link.rejected_summary() == "2 attitude value, 1 attitude time"


def test_an_attitude_that_does_not_close_samples_is_still_validated(pair):
    link, ap = pair
    link.sample_msg_id = AQ
    ap.send(ap.mav.attitude_encode(1000, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0))     # angle > 1 rad
    ap.send(ap.mav.attitude_encode(1000, 0.0, 0.0, 0.0, 0.0, 2.5, 0.0))     # rate > 2 rad/s
    ap.send(ap.mav.attitude_encode(1000, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0))     # good, not a sample
    q = _zyx(0.0, 0.0, 0.5)
    ap.send(ap.mav.attitude_quaternion_encode(1000, *q, 0.0, 0.0, 0.0))
    s = link.wait_sample(0, 2.0)
    assert s.seq == 1 and s.t_ms == 1000 and s.euler == pytest.approx((0.0, 0.0, 0.5), abs=1e-6)
    assert link.rejected["attitude_value"] == 2 and link.counters["samples"] == 1


def test_attitude_quaternion_validation_and_normalisation(pair):
    link, ap = pair
    link.sample_msg_id = AQ
    w, x, y, z = _zyx(0.3, -0.2, 0.1)
    # |q|^2 must be within [0.98, 1.02]: 1.0149^2 = 1.030 and 0.9849^2 = 0.970 are refused
    for k in (1.0149, 0.9849, math.nan, math.inf):
        ap.send(ap.mav.attitude_quaternion_encode(1000, w * k, x * k, y * k, z * k, 0.0, 0.0, 0.0))
    ap.send(ap.mav.attitude_quaternion_encode(1000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    for i in range(3):          # each rate beyond 2 rad/s, each sign
        for sign in (1.0, -1.0):
            r = [0.0] * 3
            r[i] = sign * 2.01
            ap.send(ap.mav.attitude_quaternion_encode(1000, w, x, y, z, *r))
    k = 1.0099                  # |q|^2 = 1.0199: accepted, normalised
    ap.send(ap.mav.attitude_quaternion_encode(1000, w * k, x * k, y * k, z * k, 1.99, -1.99, 1.5))
    s = link.wait_sample(0, 2.0)
    assert s is not None and s.seq == 1
    assert link.rejected["quaternion"] == 5 and link.rejected["attitude_value"] == 6
    assert s.quat_wxyz == pytest.approx((w, x, y, z), abs=1e-6)
    assert s.euler == pytest.approx((0.3, -0.2, 0.1), abs=1e-6)
    assert s.rates_frd == pytest.approx((1.99, -1.99, 1.5)) and s.t_ms == 1000
    k = 0.9901                  # |q|^2 = 0.9803: accepted
    ap.send(ap.mav.attitude_quaternion_encode(1004, w * k, x * k, y * k, z * k, 0.0, 0.0, 0.0))
    s = link.wait_sample(1, 2.0)
    assert s is not None and s.t_ms == 1004
    assert s.quat_wxyz == pytest.approx((w, x, y, z), abs=1e-6)
    events = [e.text for e in link.drain_events()]
    assert any(t.startswith("link: rejected quaternion: |q|^2 = 1.03") for t in events)
    # the first rate refused: +2.01 rad/s roll, as float32 carries it
    assert ("link: rejected attitude value: rates 2.009999990463257, 0.0, 0.0 rad/s (further ones "
            "counted only)") in events


def test_with_attitude_closing_the_quaternion_of_the_same_tick_goes_with_it(pair):
    link, ap = pair
    q = _zyx(0.0, 0.0, 0.5)            # not the ATTITUDE's angles: which one is taken shows
    ap.send(ap.mav.attitude_quaternion_encode(1000, *q, 0.0, 0.0, 0.0))
    s = _close(link, ap, 1000, euler=(0.1, 0.2, 0.3))
    assert s.quat_wxyz == pytest.approx(q, abs=1e-7)       # the autopilot's own quaternion
    assert s.euler == pytest.approx((0.1, 0.2, 0.3))       # and the ATTITUDE's angles
    assert link.counters["samples"] == 1                   # it closed nothing itself
    # an ATTITUDE of another tick does not take a stale quaternion: it is rebuilt from its angles
    s = _close(link, ap, 1004, euler=(-0.4, 0.0, 0.0))
    assert s.quat_wxyz == pytest.approx(_zyx(-0.4, 0.0, 0.0), abs=1e-7)
    # a refused quaternion is not kept for the next ATTITUDE
    ap.send(ap.mav.attitude_quaternion_encode(1008, 0.5, 0.5, 0.5, 0.6, 0.0, 0.0, 0.0))   # |q|^2 1.11
    s = _close(link, ap, 1008, euler=(0.0, 0.0, 0.2))
    assert s.quat_wxyz == pytest.approx(_zyx(0.0, 0.0, 0.2), abs=1e-7)


def test_an_older_position_is_refused_a_big_step_back_is_a_reboot(pair):
    link, ap = pair
    ap.send(ap.mav.local_position_ned_encode(10_000, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    ap.send(ap.mav.local_position_ned_encode(9_999, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0))    # reordered
    ap.send(ap.mav.local_position_ned_encode(9_500, 2.5, 0.0, 0.0, 0.0, 0.0, 0.0))    # 0.5 s back
    s = _close(link, ap, 1000)
    assert s.pos_ned[0] == 1.0 and s.pos_t_s == 10.0 and link.rejected["position_time"] == 2
    ap.send(ap.mav.local_position_ned_encode(10_000, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0))   # same time
    s = _close(link, ap, 1004)
    assert s.pos_ned[0] == 3.0 and link.rejected["position_time"] == 2
    ap.send(ap.mav.local_position_ned_encode(9_499, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0))    # 0.501 s back
    s = _close(link, ap, 1008)
    assert s.pos_ned[0] == 4.0 and s.pos_t_s == pytest.approx(9.499)
    events = [e.text for e in link.drain_events()]
    assert "link: rejected position time: time_boot_ms 9999 before 10000 (further ones counted only)" in events


def test_actuator_outputs_beyond_1e5_are_refused(pair):
    link, ap = pair
    link.drain_events()
    # the smallest float32 steps past 1e5 (1e5 + 1/128): every motor output, each sign
    for i in range(4):
        for bad in (100000.0078125, -100000.0078125):
            out = [0.5] * 4
            out[i] = bad
            ap.send(ap.mav.actuator_output_status_encode(2_000_000, 4, out + [0.0] * 28))
    ap.send(ap.mav.actuator_output_status_encode(3_000_000, 4, [1e5, -1e5, 0.25, 0.75] + [9.0] * 28))
    s = _close(link, ap, 1000)
    assert link.rejected["actuator_value"] == 8
    assert s.motors == (1e5, -1e5, 0.25, 0.75) and s.motors_t_s == pytest.approx(3.0, abs=1e-12)
    assert ("link: rejected actuator value: outputs 100000.0078125, 0.5, 0.5, 0.5 (further ones "
            "counted only)") in [e.text for e in link.drain_events()]


def test_before_any_actuator_output_the_motors_are_zero_and_their_time_nan(pair):
    link, ap = pair
    s = _close(link, ap, 1000)
    assert s.motors == (0.0, 0.0, 0.0, 0.0) and math.isnan(s.motors_t_s)
    assert s.pos_ned == (0.0, 0.0, 0.0) and s.vel_ned == (0.0, 0.0, 0.0) and s.pos_t_s == -1.0
    assert s.armed is False and s.main_mode == 0 and s.landed_state == 0 and s.landed_flag is None


def test_landed_state_is_taken_in_range_and_refused_beyond(pair):
    link, ap = pair
    ap.send(ap.mav.extended_sys_state_encode(0, mavlink.MAV_LANDED_STATE_LANDING))     # 4
    s = _close(link, ap, 1000)
    assert s.landed_state == 4 and link.rejected["landed_state"] == 0
    ap.send(ap.mav.extended_sys_state_encode(0, 5))
    ap.send(ap.mav.extended_sys_state_encode(0, 255))
    s = _close(link, ap, 1004)
    assert s.landed_state == 4 and link.rejected["landed_state"] == 2
    ap.send(ap.mav.extended_sys_state_encode(0, 0))
    assert _close(link, ap, 1008).landed_state == 0


def _hb(ap, main=0, sub=0, armed=False, status=mavlink.MAV_STATE_STANDBY, mav_type=mavlink.MAV_TYPE_QUADROTOR):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    ap.send(ap.mav.heartbeat_encode(mav_type, mavlink.MAV_AUTOPILOT_PX4, base, (main << 16) | (sub << 24), status))


def test_heartbeat_mode_decoding_and_its_bounds(pair):
    link, ap = pair
    _hb(ap, main=4, sub=6, armed=True, status=mavlink.MAV_STATE_ACTIVE)       # AUTO.LAND
    s = _close(link, ap, 1000)
    assert (s.main_mode, s.sub_mode, s.armed, s.system_status) == (4, 6, True, 4)
    _hb(ap, main=9)                                  # TERMINATION, PX4's highest main mode
    s = _close(link, ap, 1004)
    assert (s.main_mode, s.sub_mode, s.armed) == (9, 0, False)
    _hb(ap, main=4, sub=10)                          # AUTO.VTOL_TAKEOFF, the highest sub mode
    assert _close(link, ap, 1008).sub_mode == 10
    assert link.rejected["heartbeat"] == 0
    _hb(ap, main=10)                                 # no main mode 10
    _hb(ap, main=4, sub=11)                          # no AUTO sub mode 11
    _hb(ap, main=3, sub=1)                           # a sub mode outside AUTO
    _hb(ap, main=6, status=mavlink.MAV_STATE_FLIGHT_TERMINATION + 1)    # system_status 9
    s = _close(link, ap, 1012)
    assert link.rejected["heartbeat"] == 4 and (s.main_mode, s.sub_mode) == (4, 10)
    _hb(ap, main=6, armed=True, status=mavlink.MAV_STATE_FLIGHT_TERMINATION)    # 8: accepted
    s = _close(link, ap, 1016)
    assert s.system_status == 8 and s.main_mode == 6 and link.rejected["heartbeat"] == 4


def test_heartbeats_of_a_gcs_or_another_companion_are_not_the_autopilots(pair):
    link, ap = pair
    _close(link, ap, 1000)
    link.drain_events()
    _hb(ap, main=6, armed=True, mav_type=mavlink.MAV_TYPE_GCS)
    _hb(ap, main=4, sub=6, armed=True, mav_type=mavlink.MAV_TYPE_ONBOARD_CONTROLLER)
    s = _close(link, ap, 1004)
    assert (s.main_mode, s.armed) == (0, False) and link.drain_events() == []


def test_heartbeat_changes_become_events_once(pair):
    link, ap = pair
    events = [(e.level, e.text) for e in link.drain_events()]
    assert events == [("INFO", "autopilot heartbeat: mode MODE0, disarmed")]     # the fixture's first
    _close(link, ap, 1000)
    _hb(ap, main=3)
    _hb(ap, main=3)                                                    # no change: no event
    _hb(ap, main=6, armed=True, status=mavlink.MAV_STATE_ACTIVE)
    _hb(ap, main=6, armed=True, status=mavlink.MAV_STATE_CRITICAL)
    _hb(ap, main=6, armed=True, status=mavlink.MAV_STATE_CRITICAL)     # still critical: said once
    _hb(ap, main=4, sub=6, armed=True, status=mavlink.MAV_STATE_CRITICAL)
    _hb(ap, main=4, sub=3, armed=True, status=mavlink.MAV_STATE_ACTIVE)
    _hb(ap, main=4, sub=3, armed=False, status=mavlink.MAV_STATE_STANDBY)
    _close(link, ap, 1004)
    assert [(e.level, e.text) for e in link.drain_events()] == [
        ("INFO", "mode MODE0 -> POSCTL"),
        ("INFO", "mode POSCTL -> OFFBOARD"), ("INFO", "armed"),
        ("ERROR", "autopilot system_status CRITICAL (failsafe)"),
        ("INFO", "mode OFFBOARD -> AUTO.LAND"),
        ("INFO", "mode AUTO.LAND -> AUTO.LOITER"),
        ("INFO", "disarmed")]


def test_the_first_heartbeat_says_mode_and_arming_and_starts_the_ages(monkeypatch):
    clock = StoppedClock()
    monkeypatch.setattr(link_module, "time", clock)     # before the link: every stamp is the fake's
    monkeypatch.setattr(connection_module, "time", clock)
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=0.0).start()
    ap = FakeAutopilot(port)
    try:
        assert math.isinf(link.heartbeat_age_s()) and math.isinf(link.rx_age_s())
        _hb(ap, main=4, sub=4, armed=True, status=mavlink.MAV_STATE_CRITICAL)
        assert link.wait_heartbeat(2.0)
        assert [(e.level, e.text) for e in link.drain_events()] == [
            ("INFO", "autopilot heartbeat: mode AUTO.MISSION, armed")]    # no CRITICAL change yet
        assert link.heartbeat_age_s() == 0.0 and link.rx_age_s() == 0.0
        clock.ns += 1_500_000_000
        assert link.heartbeat_age_s() == pytest.approx(1.5, abs=1e-12)
        assert link.rx_age_s() == pytest.approx(1.5, abs=1e-12)
    finally:
        link.close()
        ap.close()


def test_statustext_severity_levels_and_text_cleaning(pair):
    link, ap = pair
    _close(link, ap, 1000)
    link.drain_events()
    for sev in range(8):
        ap.send(ap.mav.statustext_encode(sev, f"s{sev}".encode()))
    ap.send(ap.mav.statustext_encode(8, b"no such severity"))
    ap.send(ap.mav.statustext_encode(6, b"tab\there\x7fdel\x00after the nul"))
    ap.send(ap.mav.statustext_encode(6, b"\xff\xfe raw"))
    ap.send(ap.mav.statustext_encode(4, b"x" * 50))
    _close(link, ap, 1004)
    events = [(e.level, e.text) for e in link.drain_events()]
    # MAV_SEVERITY: 0 EMERGENCY, 1 ALERT, 2 CRITICAL -> FATAL; 3 ERROR; 4 WARNING; 5 NOTICE, 6 INFO; 7 DEBUG
    assert events[:8] == [("FATAL", "autopilot: s0"), ("FATAL", "autopilot: s1"), ("FATAL", "autopilot: s2"),
                          ("ERROR", "autopilot: s3"), ("WARNING", "autopilot: s4"), ("INFO", "autopilot: s5"),
                          ("INFO", "autopilot: s6"), ("DEBUG", "autopilot: s7")]
    assert events[8] == ("WARNING", "link: rejected statustext: severity 8 (further ones counted only)")
    assert events[9] == ("INFO", "autopilot: tab?here?del")
    assert events[10][1].endswith(" raw") and "\ufffd" in events[10][1]    # not text: replaced
    assert events[11] == ("WARNING", "autopilot: " + "x" * 50)
    assert link.rejected["statustext"] == 1 and len(events) == 12


def test_every_limit_is_inclusive_at_its_bound(pair):
    link, ap = pair
    # the bounds are exact in float32 (1, 2, 10, 3 and 1e5): a value at the bound is taken
    _close(link, ap, 1000, euler=(1.0, 1.0, 1.0), rates=(2.0, 2.0, 2.0))
    _close(link, ap, 1004, euler=(-1.0, -1.0, -1.0), rates=(-2.0, -2.0, -2.0))
    ap.send(ap.mav.local_position_ned_encode(1000, 10.0, 10.0, 10.0, 3.0, 3.0, 3.0))
    assert _close(link, ap, 1008).pos_ned == (10.0, 10.0, 10.0)
    ap.send(ap.mav.local_position_ned_encode(1001, -10.0, -10.0, -10.0, -3.0, -3.0, -3.0))
    s = _close(link, ap, 1012)
    assert s.pos_ned == (-10.0, -10.0, -10.0) and s.vel_ned == (-3.0, -3.0, -3.0)
    ap.send(ap.mav.actuator_output_status_encode(1, 4, [-1e5, 1e5, -1e5, 1e5] + [0.0] * 28))
    assert _close(link, ap, 1016).motors == (-1e5, 1e5, -1e5, 1e5)
    ap.send(ap.mav.actuator_output_status_encode(2, 4, [1e5, -1e5, 1e5, -1e5] + [0.0] * 28))
    assert _close(link, ap, 1018).motors == (1e5, -1e5, 1e5, -1e5)
    link.sample_msg_id = AQ
    ap.send(ap.mav.attitude_quaternion_encode(1020, 1.0, 0.0, 0.0, 0.0, 2.0, -2.0, 2.0))
    ap.send(ap.mav.attitude_quaternion_encode(1024, 1.0, 0.0, 0.0, 0.0, -2.0, 2.0, -2.0))
    end = time.monotonic() + 2.0
    while link.latest().t_ms != 1024 and time.monotonic() < end:
        time.sleep(0.002)
    assert link.latest().rates_frd == (-2.0, 2.0, -2.0)
    assert sum(link.rejected.values()) == 0


def test_the_first_position_rejection_says_what_was_wrong(pair):
    link, ap = pair
    link.drain_events()
    ap.send(ap.mav.local_position_ned_encode(1000, 0.0, 12.5, 0.0, 0.0, 0.0, 0.0))
    ap.send(ap.mav.local_position_ned_encode(1000, 0.0, 0.0, 0.0, 0.0, 0.0, -4.5))
    _close(link, ap, 1000)
    assert [e.text for e in link.drain_events() if "position" in e.text] == [
        "link: rejected position value: position 0.0, 12.5, 0.0 m (further ones counted only)"]
    assert link.rejected["position_value"] == 2


def test_messages_of_another_system_or_component_are_counted_and_ignored(pair):
    link, ap = pair
    assert link.counters["ignored_source"] == 0
    for sysid, compid in ((7, 1), (1, 2), (2, 2)):
        other = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        ap.sock.sendto(other.local_position_ned_encode(1, 5.0, 5.0, 5.0, 0, 0, 0).pack(other), ap.dest)
        ap.sock.sendto(other.heartbeat_encode(2, 12, 128, 6 << 16, 4).pack(other), ap.dest)
    s = _close(link, ap, 1000)
    assert link.counters["ignored_source"] == 6
    assert s.pos_ned == (0.0, 0.0, 0.0) and s.armed is False and s.main_mode == 0


def test_streams_fall_back_to_attitude_when_attitude_quaternion_is_refused(pair):
    from companion.link import request_state_streams
    link, ap = pair
    done = {}
    th = threading.Thread(target=lambda: done.setdefault("refused", request_state_streams(link, 250.0)))
    th.start()
    asked = []
    for _ in range(8):        # the seven of state_streams, then ATTITUDE back on
        cmd = ap.receive("COMMAND_LONG")
        asked.append((int(cmd.param1), cmd.param2))
        refuse = int(cmd.param1) == AQ
        ap.send(ap.mav.command_ack_encode(cmd.command, mavlink.MAV_RESULT_UNSUPPORTED if refuse
                                          else mavlink.MAV_RESULT_ACCEPTED))
    th.join(5.0)
    assert done["refused"] == [(AQ, mavlink.MAV_RESULT_UNSUPPORTED)]
    assert asked[-1] == (30, 4000.0)           # ATTITUDE at 250 Hz: every 4000 us
    assert link.sample_msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE


KEY = bytes(range(32))


def test_with_a_signing_key_unsigned_input_is_refused_counted_and_said_once():
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=0.0, signing_key=KEY).start()
    ap = FakeAutopilot(port)                       # unsigned
    signed = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    signing.enable(signed, KEY)
    try:
        assert link.signing is not None
        ap.heartbeat()
        ap.heartbeat()
        key = signing.COUNTER_PREFIX + "unsigned"
        end = time.monotonic() + 2.0
        while link.counters[key] < 2 and time.monotonic() < end:
            time.sleep(0.002)
        assert link.counters[key] == 2 and not link.wait_heartbeat(0.0)   # never reached the handler
        ap.sock.sendto(signed.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                               0, 0, 0).pack(signed), ap.dest)
        assert link.wait_heartbeat(2.0)
        assert [(e.level, e.text) for e in link.drain_events()] == [
            ("WARNING", "signing: rejected a unsigned HEARTBEAT (counted from now on)"),
            ("INFO", "autopilot heartbeat: mode MODE0, disarmed")]
        link.send_actuator_controls(1000, 0.0, 0.0, 0.0, 0.0)
        m = ap.receive("SET_ACTUATOR_CONTROL_TARGET")
        assert ap.raw[-1][2] & 1                    # incompat_flags: MAVLINK_IFLAG_SIGNED
        assert m.time_usec == 1000
    finally:
        link.close()
        ap.close()


def test_without_a_key_nothing_is_signed_or_checked(pair):
    link, ap = pair
    assert link.signing is None and link.conn.signing_guard is None
    link.send_actuator_controls(1000, 0.0, 0.0, 0.0, 0.0)
    ap.receive("SET_ACTUATOR_CONTROL_TARGET")
    assert ap.raw[-1][0] == 0xFD and not ap.raw[-1][2] & 1


def test_setpoint_senders_stamp_fill_and_count(pair):
    link, ap = pair
    n0 = link.counters["tx_setpoints"]
    link.send_rates_target(2500, (0.25, -0.5, 0.125), 0.625)
    m = ap.receive("SET_ATTITUDE_TARGET")
    # PX4 mavlink_receiver: attitude ignored (type_mask bit 128), the three body rates used
    assert (m.time_boot_ms, m.type_mask, m.target_system, m.target_component) == (2500, 128, 1, 1)
    assert list(m.q) == [1.0, 0.0, 0.0, 0.0] and m.thrust == 0.625
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == (0.25, -0.5, 0.125)
    link.send_attitude_target(2504, (0.5, 0.5, 0.5, 0.5), 0.25)
    m = ap.receive("SET_ATTITUDE_TARGET")
    assert m.time_boot_ms == 2504 and list(m.q) == [0.5, 0.5, 0.5, 0.5] and m.thrust == 0.25
    link.send_actuator_controls(2_508_000, 0.25, -0.5, 0.125, 0.5)
    m = ap.receive("SET_ACTUATOR_CONTROL_TARGET")
    # group 0 (flight control): roll, pitch, yaw, thrust, the other four unused (zero)
    assert (m.time_usec, m.group_mlx, m.target_system, m.target_component) == (2_508_000, 0, 1, 1)
    assert list(m.controls) == [0.25, -0.5, 0.125, 0.5, 0.0, 0.0, 0.0, 0.0]
    assert link.counters["tx_setpoints"] == n0 + 3


def test_statustext_out_is_cut_to_the_field_and_any_text_is_sent(pair):
    link, ap = pair
    link.send_statustext(mavlink.MAV_SEVERITY_WARNING, "y" * 60)
    m = ap.receive("STATUSTEXT")
    assert (m.severity, m.text) == (4, "y" * 50)
    link.send_statustext(mavlink.MAV_SEVERITY_INFO, "lone \ud800 surrogate")   # not encodable: replaced
    m = ap.receive("STATUSTEXT")
    assert (m.severity, m.text) == (6, "lone ? surrogate")


def test_attitude_target_body_rates_are_zero_and_ignored(pair):
    link, ap = pair
    link.send_attitude_target(3000, (1.0, 0.0, 0.0, 0.0), 0.5)
    m = ap.receive("SET_ATTITUDE_TARGET")
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == (0.0, 0.0, 0.0)
    assert m.type_mask == 7                  # the three body-rate IGNORE bits of common.xml (1, 2, 4)


def test_message_interval_in_microseconds_and_the_off_and_default_values(pair):
    link, ap = pair
    answers = []

    def autopilot():
        for _ in range(3):
            m = ap.receive("COMMAND_LONG")
            answers.append((m.command, m.param1, m.param2))
            ap.send(ap.mav.command_ack_encode(m.command, 0))
    t = threading.Thread(target=autopilot)
    t.start()
    results = [link.set_message_interval(AQ, rate, timeout_s=1.0) for rate in (1.0, 0.0, -1.0)]
    t.join(5.0)
    # MAV_CMD_SET_MESSAGE_INTERVAL 511: param2 the interval in us, 0 = the default rate, -1 = off
    assert answers == [(511, AQ, 1e6), (511, AQ, 0.0), (511, AQ, -1.0)] and results == [0, 0, 0]


def test_rx_counts_each_message_once(pair):
    link, ap = pair
    n = link.counters["rx"]
    for i in range(5):
        ap.heartbeat()
    _close(link, ap, 100)
    assert link.counters["rx"] == n + 6


def test_the_time_jump_limit_is_in_milliseconds(pair):
    link, _ = pair
    link.set_input_limits(dict(LIMITS, max_time_jump_s=0.25))
    assert link.max_jump_ms == 250.0


def test_forgetting_a_command_that_is_not_outstanding_changes_nothing(pair):
    link, ap = pair
    kept = link.send_command(400, (1.0,))
    ap.receive("COMMAND_LONG")
    other = link_module.PendingCommand(400)
    link.forget(other)                       # not in the list of command 400: nothing removed
    ap.send(ap.mav.command_ack_encode(400, 0))
    assert kept.event.wait(2.0) and kept.result == 0
    assert link.send_command(176, (1, 6, 0, 0, 0, 0, 0)) is not None   # seven params are allowed
    with pytest.raises(ValueError, match="^COMMAND_LONG takes at most 7 params$"):
        link.send_command(176, (0,) * 8)


# ----------------------------------------------------------------- fifth pass (issue 12)
def test_a_udpout_link_sends_from_its_own_ids_and_reads_what_its_peer_answers():
    """udpout (the companion dials the autopilot): every message leaves as system 1 / component
    195 as configured, and the answer to it is read from the same socket."""
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.settimeout(2.0)
    link = CompanionLink(f"udpout:127.0.0.1:{peer.getsockname()[1]}", system_id=1, component_id=195,
                         heartbeat_hz=0.0, input_limits=LIMITS).start()
    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    try:
        link.send_heartbeat()
        data, addr = peer.recvfrom(4096)
        (m,) = rx.parse_buffer(data)
        assert m.get_type() == "HEARTBEAT" and (m.get_srcSystem(), m.get_srcComponent()) == (1, 195)
        assert m.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER == 18
        for seq, t_ms in ((0, 1000), (1, 1004)):    # two: the reader keeps reading after the first
            peer.sendto(ap.attitude_encode(t_ms, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap), addr)
            s = link.wait_sample(seq, 2.0)
            assert s is not None and s.t_ms == t_ms and s.euler == (0.25, 0.0, 0.0)
        assert link.counters["rx"] == 2 and link.rejected["handler_error"] == 0
    finally:
        link.close()
        peer.close()


def test_a_stranger_on_the_udpin_port_is_counted_and_never_gets_a_setpoint(pair):
    """As tests/test_link_validation.py's, with a link of its own: mutmut attributes a test to
    CompanionLink.__init__ only when the link is built for it (not by a module-scoped fixture)."""
    link, ap = pair
    other = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    with stranger_socket() as stranger:
        bad, ignored = link.counters["bad_data"], link.counters["ignored_source"]
        stranger.sendto(other.heartbeat_encode(2, 12, 0, 0, 0).pack(other), ap.dest)
        _close(link, ap, 1000)                     # handled in order: the stranger's came first
        assert link.counters["ignored_source"] == ignored + 1 and link.counters["bad_data"] == bad
        assert_only_the_autopilot_gets_a_setpoint(link, ap, stranger)


def test_before_any_heartbeat_samples_say_no_mode_and_events_vehicle_time_zero():
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=0.0, input_limits=LIMITS).start()
    ap = FakeAutopilot(port)
    try:
        ap.send(ap.mav.statustext_encode(6, b"before any sample"))
        ap.send(ap.mav.attitude_encode(1000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        s = link.wait_sample(0, 2.0)
        assert s is not None
        # MAV_STATE_UNINIT (0), no main or sub mode, disarmed, MAV_LANDED_STATE_UNDEFINED
        assert (s.armed, s.main_mode, s.sub_mode, s.system_status, s.landed_state) == (False, 0, 0, 0, 0)
        assert link.drain_events() == [link_module.LinkEvent(0.0, "INFO", "autopilot: before any sample")]
    finally:
        link.close()
        ap.close()


def test_a_parser_that_raises_is_counted_said_and_the_reader_goes_on():
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=0.0, input_limits=LIMITS)
    real = link._connection.parse
    calls = []

    def raises_once(data):
        if not calls:
            calls.append(data)
            raise ValueError("cannot parse")
        return real(data)
    link._connection.parse = raises_once            # before start(): the reader thread's first datagram
    link.start()
    ap = FakeAutopilot(port)
    try:
        ap.send(ap.mav.statustext_encode(6, b"lost with its datagram"))
        s = _close(link, ap, 1000)       # the next datagram is read as before
        assert s.t_ms == 1000 and link.counters["bad_data"] == 1 and link.rejected["handler_error"] == 1
        assert [(e.level, e.text) for e in link.drain_events()] == [
            ("ERROR", "link: parser handler failed (1): ValueError: cannot parse")]
    finally:
        link.close()
        ap.close()


def test_command_long_tries_retries_plus_one_times_and_counts_each(pair):
    link, ap = pair
    n0 = link.counters["tx_commands"]
    with pytest.raises(link_module.CommandTimeout) as exc:
        link.command_long(400, (1.0,), timeout_s=0.05, retries=1)
    assert str(exc.value) == "no COMMAND_ACK for command 400 after 2 tries (0.05 s each)"
    got = [ap.receive("COMMAND_LONG") for _ in range(2)]
    assert [(m.command, m.confirmation, m.param1) for m in got] == [(400, 0, 1.0), (400, 1, 1.0)]
    with pytest.raises(AssertionError):
        ap.receive("COMMAND_LONG", timeout=0.2)   # no third try
    assert link.counters["tx_commands"] == n0 + 2


def _returns(fn, *a, **kw):
    """fn(*a, **kw) in a thread: its value or exception (a wait that never ends fails the test)."""
    out = {}

    def call():
        try:
            out["value"] = fn(*a, **kw)
        except Exception as exc:
            out["error"] = exc
    th = threading.Thread(target=call, daemon=True)
    th.start()
    th.join(5.0)
    assert not th.is_alive(), f"{fn.__name__} did not return"
    return out


def test_mode_and_interval_requests_use_the_timeout_and_retries_they_are_given(pair):
    link, ap = pair
    out = _returns(link.set_mode_offboard, timeout_s=0.05, retries=0)
    assert str(out["error"]) == "no COMMAND_ACK for command 176 after 1 tries (0.05 s each)"
    m = ap.receive("COMMAND_LONG")
    # DO_SET_MODE: param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1), param2 PX4 main mode OFFBOARD (6)
    assert (m.command, m.param1, m.param2, m.param3) == (176, 1.0, 6.0, 0.0)
    out = _returns(link.set_message_interval, AQ, 250.0, timeout_s=0.05, retries=0)
    assert str(out["error"]) == "no COMMAND_ACK for command 511 after 1 tries (0.05 s each)"
    m = ap.receive("COMMAND_LONG")
    assert (m.command, m.param1, m.param2) == (511, AQ, 4000.0)
    with pytest.raises(AssertionError):
        ap.receive("COMMAND_LONG", timeout=0.2)   # one try each


def test_an_attitude_quaternion_time_base_move_names_its_message(pair):
    link, ap = pair
    link.sample_msg_id = AQ
    link.drain_events()

    def aq(t_ms):
        ap.send(ap.mav.attitude_quaternion_encode(t_ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    aq(60_000)
    assert link.wait_sample(0, 2.0).t_ms == 60_000
    aq(100)                                        # refused: the candidate of a new time base
    aq(600)                                        # 500 ms after it: confirmed
    s = link.wait_sample(1, 2.0)
    assert s is not None and s.t_ms == 600 and link.rejected["attitude_time"] == 1
    assert ("WARNING", "link: ATTITUDE_QUATERNION time base moved from 60000 ms to 600 ms") in [
        (e.level, e.text) for e in link.drain_events()]


class SteppingClock:
    """companion.link_connection's `time`: monotonic_ns advances step_ns at every read."""

    def __init__(self, step_ns):
        self.ns = 5_000_000_000_000
        self.step_ns = step_ns

    def monotonic_ns(self):
        self.ns += self.step_ns
        return self.ns


class Budget:
    """A SpinBudget stand-in: begin() gives spin_s, end() records whether the spin caught the sample."""

    def __init__(self, spin_s):
        self.spin_s, self.ends = spin_s, []

    def begin(self, t):
        return self.spin_s

    def end(self, t, ok):
        self.ends.append(ok)


@pytest.mark.parametrize("spin_s, polls_before_select", [(None, 1), (0.05, 5)])
def test_read_sample_busy_polls_only_within_its_spin_budget_then_blocks(monkeypatch, spin_s, polls_before_select):
    """No sample comes within the 0.1 s timeout; the clock moves 10 ms at every read. Without a
    budget the first empty poll already blocks in select(); with 0.05 s it polls at 10, 20, 30,
    40 ms without blocking and blocks from the poll at 50 ms on; both poll up to 100 ms (10 polls)."""
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=0.0)      # not started: no reader thread
    try:
        log = []
        connection = link._connection
        drain = connection.drain
        monkeypatch.setattr(connection, "drain", lambda: log.append("poll") or drain())
        monkeypatch.setattr(connection_module, "select", SimpleNamespace(
            select=lambda r, w, x, timeout: log.append("select") or ([], [], [])))
        monkeypatch.setattr(connection_module, "time", SteppingClock(10_000_000))
        budget = Budget(spin_s) if spin_s is not None else None
        assert link.read_sample(0, 0.1, budget) is None
        assert log == ["poll"] * polls_before_select + ["select", "poll"] * (10 - polls_before_select)
        if budget is not None:
            assert budget.ends == [False]                      # the spin did not catch a sample
    finally:
        link.close()


def test_an_unknown_connection_kind_lists_every_form_a_user_can_type():
    with pytest.raises(LinkError) as exc:
        parse_connection("serial:/dev/x:1")
    assert str(exc.value) == ("connection string 'serial:/dev/x:1': expected one of udpin:HOST:PORT, "
                              "udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or /dev/DEVICE,BAUD")


def test_vehicle_state_constants_are_mavlinks():
    """companion.vehicle_state keeps MAVLink's enum values without importing pymavlink: checked here
    against pymavlink's generated dialect."""
    from companion import vehicle_state as vs
    from companion.mav import mavlink
    for name in ("UNDEFINED", "ON_GROUND", "IN_AIR", "TAKEOFF", "LANDING"):
        assert getattr(vs, f"MAV_LANDED_STATE_{name}") == getattr(mavlink, f"MAV_LANDED_STATE_{name}")


# ----------------------------------------------------------------- ACKs for us only (issue 20)
def test_a_ground_stations_denied_arm_is_not_ours_and_our_own_ack_still_is(pair):
    """A ground station (255/190) arms while we do; the autopilot DENIES the station's and, after it,
    ACCEPTS ours (1/191). Matched by command alone, the first would be taken as our answer."""
    link, ap = pair
    link.drain_events()
    pending = link.send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
    ap.receive("COMMAND_LONG")
    ap.send(ap.mav.command_ack_encode(400, mavlink.MAV_RESULT_DENIED, 0, 0, 255, 190))
    _close(link, ap, 1000)                           # handled in order: the station's ACK came first
    assert not pending.answered and link.rejected["ack_not_ours"] == 1
    assert [(e.level, e.text) for e in link.drain_events()] == [
        ("WARNING", "link: rejected ack not ours: COMMAND_ACK of command 400 result 2 for 255/190 "
                    "(further ones counted only)")]
    ap.send(ap.mav.command_ack_encode(400, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 1, 191))
    assert pending.event.wait(2.0) and pending.result == mavlink.MAV_RESULT_ACCEPTED
    assert link.rejected_summary() == "1 ack not ours"


def test_a_new_system_status_is_announced_at_once_not_a_period_later():
    """A MAV_STATE change goes out in an extra HEARTBEAT when it is set: with a 1000 s period the
    thread's own heartbeat (sent at start) says BOOT, the next one says STANDBY at once; setting
    the same state again sends nothing more."""
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=0.001, input_limits=LIMITS).start()
    ap = FakeAutopilot(port)
    try:
        ap.heartbeat()
        assert link.wait_heartbeat(2.0)          # the link now knows where the autopilot is
        link.system_status = mavlink.MAV_STATE_STANDBY
        assert ap.receive("HEARTBEAT", timeout=2.0).system_status == mavlink.MAV_STATE_STANDBY
        link.system_status = mavlink.MAV_STATE_STANDBY
        with pytest.raises(AssertionError, match="no HEARTBEAT"):
            ap.receive("HEARTBEAT", timeout=0.3)
    finally:
        link.close()
        ap.close()
