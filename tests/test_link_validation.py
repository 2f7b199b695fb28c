"""Inbound validation in CompanionLink: no field reaches a state sample unchecked, nothing kills the
reader. A fake autopilot on a real UDP socket (unit tests of the link only; the flood over a
whole flight is tests/test_e2e_flood.py)."""
import contextlib
import math
import socket
import time

import pytest
from hypothesis import given, settings, strategies as st

from companion.link import REJECT_KINDS, CompanionLink
from companion.mav import mavlink
from netutil import free_port
from test_link import FakeAutopilot

BAD_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, 1e30, -1e30])


@pytest.fixture(scope="module")
def pair():
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=0.0).start()
    ap = FakeAutopilot(port)
    ap.heartbeat()
    assert link.wait_heartbeat(2.0)
    yield link, ap
    link.close()
    ap.close()


class Clock:
    """Strictly increasing ATTITUDE times across the module's tests (the link refuses repeats)."""
    t_ms = 1000

    @classmethod
    def next(cls, step=1):
        cls.t_ms += step
        return cls.t_ms


def _good_attitude(ap, link, t_ms):
    """A valid ATTITUDE still closes a sample after whatever came before (the reader is alive)."""
    seq = link.latest().seq if link.latest() else 0
    ap.send(ap.mav.attitude_encode(t_ms, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0))
    s = link.wait_sample(seq, 2.0)
    assert s is not None and s.t_ms == t_ms
    return s


@given(field=st.integers(0, 5), bad=BAD_FLOATS)
@settings(max_examples=40)
def test_an_attitude_with_any_non_finite_or_absurd_field_makes_no_sample(pair, field, bad):
    link, ap = pair
    before = link.rejected["attitude_value"]
    seq = link.latest().seq if link.latest() else 0
    vals = [0.0] * 6
    vals[field] = bad
    ap.send(ap.mav.attitude_encode(Clock.next(), *vals))
    deadline = time.monotonic() + 2.0
    while link.rejected["attitude_value"] == before and time.monotonic() < deadline:
        time.sleep(0.002)
    assert link.rejected["attitude_value"] == before + 1
    assert link.wait_sample(seq, 0.0) is None             # nothing was published
    _good_attitude(ap, link, Clock.next())


@pytest.mark.parametrize("angles, rates, ok", [
    ((3.14, -3.14, 3.14159), (49.9, -49.9, 0.0), True),   # inside pi and 50 rad/s
    ((3.2, 0.0, 0.0), (0.0, 0.0, 0.0), False),            # |roll| > pi
    ((0.0, 0.0, -3.2), (0.0, 0.0, 0.0), False),
    ((0.0, 0.0, 0.0), (0.0, 50.1, 0.0), False),           # |q| > 50 rad/s
])
def test_attitude_bounds_are_pi_and_50_rad_s(pair, angles, rates, ok):
    link, ap = pair
    seq = link.latest().seq if link.latest() else 0
    ap.send(ap.mav.attitude_encode(Clock.next(), *angles, *rates))
    s = link.wait_sample(seq, 0.5 if ok else 0.1)
    assert (s is not None) == ok


def test_sample_time_backwards_or_jumping_is_refused_unless_confirmed(pair):
    link, ap = pair
    t = Clock.next()
    _good_attitude(ap, link, t)
    before = link.rejected["attitude_time"]
    seq = link.latest().seq
    for t_bad in (t, t - 5, t + 60_000):                  # repeated, backwards, 60 s ahead (> 5 s)
        ap.send(ap.mav.attitude_encode(t_bad, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        time.sleep(0.05)
    assert link.wait_sample(seq, 0.05) is None
    assert link.rejected["attitude_time"] == before + 2   # a repeat is no sample, and no refusal
    _good_attitude(ap, link, t + 4)                       # the stream goes on from t
    # a new time base (an autopilot reboot) is taken once a second sample confirms it
    ap.send(ap.mav.attitude_encode(100, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    time.sleep(0.05)
    assert link.latest().t_ms == t + 4
    s = _good_attitude(ap, link, 104)
    assert s.t_ms == 104
    Clock.t_ms = 104


def test_non_unit_quaternion_position_actuator_landed_state_are_refused(pair):
    link, ap = pair
    r0 = dict(link.rejected)
    t = Clock.next()
    ap.send(ap.mav.attitude_quaternion_encode(t, 0.9, 0.3, 0.3, 0.3, 0, 0, 0))     # |q| = 1.04
    ap.send(ap.mav.attitude_quaternion_encode(t, math.nan, 0.0, 0.0, 0.0, 0, 0, 0))
    ap.send(ap.mav.local_position_ned_encode(t, 10_001.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    ap.send(ap.mav.local_position_ned_encode(t, 0.0, 0.0, math.inf, 0.0, 0.0, 0.0))
    ap.send(ap.mav.local_position_ned_encode(t, 0.0, 0.0, -2.0, 0.0, math.nan, 0.0))
    ap.send(ap.mav.actuator_output_status_encode(t * 1000, 4, [0.5, math.nan, 0.5, 0.5] + [0.0] * 28))
    ap.send(ap.mav.extended_sys_state_encode(0, 200))
    time.sleep(0.1)
    s = _good_attitude(ap, link, t)
    assert link.rejected["quaternion"] == r0["quaternion"] + 2
    assert link.rejected["position_value"] == r0["position_value"] + 3
    assert link.rejected["actuator_value"] == r0["actuator_value"] + 1
    assert link.rejected["landed_state"] == r0["landed_state"] + 1
    assert all(math.isfinite(v) for v in s.quat_wxyz + s.pos_ned + s.vel_ned)
    assert abs(sum(v * v for v in s.quat_wxyz) - 1.0) < 1e-9
    assert s.landed_state in range(5)


def test_heartbeat_and_statustext_fields_are_checked(pair):
    link, ap = pair
    link.drain_events()
    r0 = dict(link.rejected)
    ap.heartbeat(custom_mode=77 << 16)                       # no PX4 main mode 77
    ap.heartbeat(custom_mode=(6 << 16) | (3 << 24))          # a sub mode outside AUTO
    ap.heartbeat(status=200)
    ap.send(ap.mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, b"ok \x1b[2J\x07bell\xff"))
    ap.send(ap.mav.statustext_encode(99, b"bad severity"))
    time.sleep(0.2)
    assert link.rejected["heartbeat"] == r0["heartbeat"] + 3
    assert link.rejected["statustext"] == r0["statustext"] + 1
    texts = [e.text for e in link.drain_events()]
    shown = [t for t in texts if t.startswith("autopilot: ok")]
    assert shown and "\x1b" not in shown[0] and "\x07" not in shown[0]
    assert not any("MODE77" in t for t in texts)             # the bad mode never became a mode change


def test_a_handler_exception_is_counted_and_the_reader_lives_on(pair):
    link, ap = pair
    def boom(m):
        raise ValueError("math domain error")
    saved = link._dispatch[mavlink.MAVLINK_MSG_ID_SYS_STATUS] if mavlink.MAVLINK_MSG_ID_SYS_STATUS in link._dispatch else None
    link._dispatch[mavlink.MAVLINK_MSG_ID_SYS_STATUS] = boom
    try:
        n0 = link.rejected["handler_error"]
        ap.send(ap.mav.sys_status_encode(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        time.sleep(0.1)
        assert link.rejected["handler_error"] == n0 + 1
        assert any("math domain error" in e.text for e in link.drain_events())
        _good_attitude(ap, link, Clock.next())
    finally:
        if saved is None:
            del link._dispatch[mavlink.MAVLINK_MSG_ID_SYS_STATUS]
    assert set(link.rejected) == set(REJECT_KINDS)


@contextlib.contextmanager
def stranger_socket():
    """A UDP socket on 127.0.0.1 that is not the autopilot's (0.2 s receive timeout)."""
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    stranger.settimeout(0.2)
    try:
        yield stranger
    finally:
        stranger.close()


def assert_only_the_autopilot_gets_a_setpoint(link, ap, stranger):
    link.send_actuator_controls(1000, 0.0, 0.0, 0.0, 0.0)
    ap.receive("SET_ACTUATOR_CONTROL_TARGET")             # the autopilot gets it
    with pytest.raises(socket.timeout):
        stranger.recvfrom(4096)                           # the stranger does not


def test_a_stranger_on_the_udpin_port_never_receives_our_setpoints(pair):
    link, ap = pair
    with stranger_socket() as stranger:
        other = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
        stranger.sendto(b"\x00garbage", ap.dest)
        stranger.sendto(other.heartbeat_encode(2, 12, 0, 0, 0).pack(other), ap.dest)
        time.sleep(0.1)
        assert_only_the_autopilot_gets_a_setpoint(link, ap, stranger)


def test_a_stranger_claiming_the_autopilot_with_bad_values_is_not_learned_as_a_peer(pair):
    link, ap = pair
    with stranger_socket() as stranger:
        fake = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)   # claims to be the autopilot
        stranger.sendto(fake.attitude_encode(Clock.next(), math.nan, 0, 0, 0, 0, 0).pack(fake), ap.dest)
        time.sleep(0.1)
        assert_only_the_autopilot_gets_a_setpoint(link, ap, stranger)


def test_the_cli_builds_the_link_with_the_configured_input_limits():
    """link.input_limits from a user's config reaches the link (not only the shipped defaults)."""
    from companion.flight import make_link
    from companion.config import parse_config
    cfg = parse_config({"link": {"input_limits": {"max_rate_rad_s": 5.0}}})
    port = free_port()
    link = make_link(cfg, f"udpin:127.0.0.1:{port}").start()
    ap = FakeAutopilot(port)
    try:
        ap.heartbeat()
        assert link.wait_heartbeat(2.0)
        before = link.rejected["attitude_value"]
        ap.send(ap.mav.attitude_encode(1000, 0.0, 0.0, 0.0, 6.0, 0.0, 0.0))   # 6 rad/s > 5
        deadline = time.monotonic() + 2.0
        while link.rejected["attitude_value"] == before and time.monotonic() < deadline:
            time.sleep(0.005)
        assert link.rejected["attitude_value"] == before + 1 and link.latest() is None
    finally:
        link.close()
        ap.close()


def test_attitude_quaternion_fields_map_to_w_x_y_z_in_order(pair):
    # MAVLink ATTITUDE_QUATERNION: q1 = w, q2 = x, q3 = y, q4 = z. Every component distinct, so a
    # swapped pair cannot pass; float32 on the wire, hence rel=1e-6.
    link, ap = pair
    w, x, y = 0.5, 0.1, 0.3
    z = math.sqrt(1.0 - w * w - x * x - y * y)              # 0.80623, |q| = 1
    t = Clock.next()
    ap.send(ap.mav.attitude_quaternion_encode(t, w, x, y, z, 0, 0, 0))
    time.sleep(0.05)
    s = _good_attitude(ap, link, t)
    assert s.quat_wxyz == pytest.approx((w, x, y, z), rel=1e-6)
