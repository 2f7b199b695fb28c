"""MavlinkEndpoint in-process over real UDP on 127.0.0.1 (a pymavlink GCS socket on the other end)."""
import math
import select

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from sitl_plant.airframe import load_airframe
from sitl_plant.autopilot import modes
from sitl_plant.autopilot.endpoint import MavlinkEndpoint
from sitl_plant.autopilot.flight_controller import FlightController
from sitl_plant.autopilot.mav import force_mavlink2, mavlink, mavutil, open_link
from sitl_plant.scenario import load_scenario
from sitl_plant.vehicle import Vehicle


class Link:
    def __init__(self):
        self.gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
        force_mavlink2(self.gcs)
        port = self.gcs.port.getsockname()[1]
        self.af = load_airframe()
        self.vehicle = Vehicle(self.af, load_scenario("hover"))
        self.fc = FlightController(self.af)
        self.ep = MavlinkEndpoint(open_link(f"udpout:127.0.0.1:{port}"), self.fc,
                                  inject_fault=self.vehicle.inject_fault)
        self.t = 0.0

    def tick(self, t=None):
        self.t = self.t if t is None else t
        self.ep.poll(self.t)
        return self.ep.emit(self.t, self.vehicle.measure(), self.vehicle.landed)

    def recv_all(self, wait_s=0.2):
        out = []
        while True:
            r, _, _ = select.select([self.gcs.port], [], [], wait_s)
            if not r:
                return out
            data = self.gcs.recv()
            out.extend(self.gcs.mav.parse_buffer(data) or ())
            wait_s = 0.02

    def command(self, cmd, *params, target=(1, 1)):
        params = list(params) + [0.0] * (7 - len(params))
        self.gcs.mav.command_long_send(target[0], target[1], cmd, 0, *params)
        select.select([self.ep.conn.port], [], [], 0.5)
        self.ep.poll(self.t)
        acks = [m for m in self.recv_all(0.2) if m.get_type() == "COMMAND_ACK"]
        return acks[-1].result if acks else None


@pytest.fixture
def link():
    lk = Link()
    lk.tick(0.0)
    lk.recv_all()
    yield lk
    lk.gcs.close()
    lk.ep.conn.close()


def test_tick_is_closed_by_attitude_and_stamped_with_sim_time():
    lk = Link()
    assert lk.tick(0.25) is True                  # everything is due at the first tick
    msgs = lk.recv_all()
    types = [m.get_type() for m in msgs]
    assert types[-1] == "ATTITUDE" and "HEARTBEAT" in types and "LOCAL_POSITION_NED" in types
    for m in msgs:
        if hasattr(m, "time_boot_ms"):
            assert m.time_boot_ms == 250
        elif hasattr(m, "time_usec"):
            assert m.time_usec == 250000
    assert all(m.get_msgbuf()[0] == 253 for m in msgs)   # MAVLink 2 only


def test_default_rates_in_simulated_time(link):
    counts = {}
    for k in range(1, 2001):                       # 2 simulated seconds at 1 kHz
        link.tick(k / 1000.0)
        if k % 100 == 0:
            for m in link.recv_all(0.0):
                counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    for m in link.recv_all(0.05):
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts["ATTITUDE"] == 100 and counts["ATTITUDE_QUATERNION"] == 100
    assert counts["LOCAL_POSITION_NED"] in (59, 60, 61) and counts["HIGHRES_IMU"] == 100
    assert counts["HEARTBEAT"] == 2 and counts["SYS_STATUS"] == 2 and counts["EXTENDED_SYS_STATE"] == 2
    assert counts["ACTUATOR_OUTPUT_STATUS"] == 20 and counts["ATTITUDE_TARGET"] == 20
    assert counts["HOME_POSITION"] == 1


def test_set_message_interval_off_default_and_custom(link):
    ok = mavlink.MAV_RESULT_ACCEPTED
    assert link.command(511, 30, -1) == ok
    assert link.command(511, 32, 2000) == ok
    n_att = n_lp = 0
    for k in range(1, 1001):
        link.tick(k / 1000.0)
        if k % 100 == 0:
            for m in link.recv_all(0.0):
                n_att += m.get_type() == "ATTITUDE"
                n_lp += m.get_type() == "LOCAL_POSITION_NED"
    assert n_att == 0 and n_lp == 501        # sent at once when set (t = 1 ms), then every 2 ms
    assert link.command(511, 30, 0) == ok
    assert link.ep.intervals[30] == pytest.approx(0.02)


def test_request_message_autopilot_version(link):
    assert link.command(512, 148) == mavlink.MAV_RESULT_ACCEPTED
    link.gcs.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
    select.select([link.ep.conn.port], [], [], 0.5)
    link.ep.poll(0.0)
    av = [m for m in link.recv_all() if m.get_type() == "AUTOPILOT_VERSION"]
    assert av and av[0].capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av[0].capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET


def test_unknown_command_and_other_target(link):
    assert link.command(31000) == mavlink.MAV_RESULT_UNSUPPORTED
    assert link.command(400, 1, target=(7, 1)) is None           # not for us: ignored, counted
    assert link.ep.counters["wrong_target"] == 1 and not link.fc.armed


def test_arm_and_offboard_rules(link):
    assert link.command(176, 1, 6, 0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    for k in range(3):   # a >= 2 Hz stream
        link.gcs.mav.set_actuator_control_target_send(k * 100000, 0, 1, 1, [0, 0, 0, 0.1] + [0] * 4)
        link.tick(k * 0.1)
    assert link.command(176, 1, 6, 0) == mavlink.MAV_RESULT_ACCEPTED
    assert link.fc.mode == modes.OFFBOARD
    assert link.command(400, 1) == mavlink.MAV_RESULT_ACCEPTED and link.fc.armed
    assert link.command(400, 0) == mavlink.MAV_RESULT_ACCEPTED and not link.fc.armed   # landed


@pytest.mark.parametrize("ftype,instance,result,check", [
    (5, 2, 0, lambda v: v.faults[2].gain == 0.8 and v.faults[1].healthy),
    (1, 0, 0, lambda v: all(v.faults[i].off for i in range(1, 5))),
    (4, 3, 0, lambda v: v.faults[3].bias_rad_s == pytest.approx(0.1 * 291.33)),
    (2, 1, 0, lambda v: v.faults[1].stuck_rad_s is not None),
    (3, 1, 3, lambda v: v.faults[1].healthy),        # GARBAGE: unsupported
    (7, 1, 3, lambda v: v.faults[1].healthy),        # INTERMITTENT: unsupported
    (5, 9, 2, lambda v: all(v.faults[i].healthy for i in range(1, 5))),
])
def test_inject_failure_mapping(link, ftype, instance, result, check):
    assert link.command(420, 101, ftype, instance) == result
    assert check(link.vehicle)


def test_inject_failure_ok_clears_and_other_unit_unsupported(link):
    assert link.command(420, 101, 5, 0) == 0
    assert link.command(420, 101, 0, 0) == 0
    assert all(link.vehicle.faults[i].healthy for i in range(1, 5))
    assert link.command(420, 100, 1, 0) == mavlink.MAV_RESULT_UNSUPPORTED


def test_params_and_timesync(link):
    link.gcs.mav.param_request_list_send(1, 1)
    link.gcs.mav.timesync_send(0, 42)
    link.gcs.mav.timesync_send(5, 43)                # a reply, not a request: ignored
    select.select([link.ep.conn.port], [], [], 0.5)
    link.ep.poll(1.5)
    msgs = link.recv_all()
    params = {m.param_id: m.param_value for m in msgs if m.get_type() == "PARAM_VALUE"}
    assert params["COM_OF_LOSS_T"] == pytest.approx(1.0) and len(params) == msgs[0].param_count
    ts = [m for m in msgs if m.get_type() == "TIMESYNC"]
    assert len(ts) == 1 and ts[0].ts1 == 42 and ts[0].tc1 == 1_500_000_000


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 255), st.lists(st.floats(width=32), min_size=4, max_size=4),
       st.lists(st.floats(width=32), min_size=3, max_size=3), st.floats(width=32),
       st.lists(st.floats(width=32), min_size=8, max_size=8), st.binary(max_size=300))
def test_hostile_input_never_crashes_nor_reaches_motors(link, mask, q, rates, thrust, controls, junk):
    g = link.gcs.mav
    c0 = dict(link.ep.counters)
    g.set_attitude_target_send(0, 1, 1, mask, q, rates[0], rates[1], rates[2], thrust)
    g.set_actuator_control_target_send(0, 0, 1, 1, controls)
    select.select([link.ep.conn.port], [], [], 0.2)
    link.ep.poll(link.t)
    # What validation must have done, from the rule in sitl_plant/autopilot/setpoints.py: a NaN/inf
    # in a used field (or a zero quaternion, or nothing used) rejects; a finite value out of range
    # is clamped; both are counted (the mixer's clip alone would keep throttles in range).
    rejected, clamped = _expected_verdict(mask, q, rates, thrust, link.fc.params.gains.rate_max)
    a_bad = not all(math.isfinite(c) for c in controls[:4])
    a_clamped = not a_bad and (any(abs(c) > 1.0 for c in controls[:3]) or not 0.0 <= controls[3] <= 1.0)
    c = link.ep.counters
    assert c["setpoints_rejected"] - c0["setpoints_rejected"] == rejected + a_bad
    assert c["setpoints_clamped"] - c0["setpoints_clamped"] == clamped + a_clamped
    assert c["setpoints_received"] - c0["setpoints_received"] == (not rejected) + (not a_bad)
    if junk:
        link.gcs.write(junk)
        link.gcs.write(b"\x00" * 300)    # ends any frame the junk began (bad CRC), so the next
        select.select([link.ep.conn.port], [], [], 0.2)   # example's setpoints parse on their own
        link.ep.poll(link.t)
    fc = link.fc
    link.fc.sm.armed, link.fc.sm.mode = True, modes.OFFBOARD
    thr = fc.step(link.t, 0.001, (1, 0, 0, 0), (0, 0, 0), (0, 0, -2), (0, 0, 0), False, 26.8)
    assert all(math.isfinite(x) and 0.0 <= x <= 1.0 for x in thr)
    fc.sm.armed = False


def _expected_verdict(mask, q, rates, thrust, rate_max):
    """(rejected, clamped) for SET_ATTITUDE_TARGET by the documented rule (type_mask bits
    1, 2, 4 ignore roll/pitch/yaw rate, 64 throttle, 128 attitude)."""
    used = False
    clamped = False
    if not mask & 128:
        if not all(math.isfinite(v) for v in q):
            return True, False
        n = math.sqrt(sum(v * v for v in q))
        if n < 1e-6:
            return True, False
        clamped |= abs(n - 1.0) > 1e-3
        used = True
    for i, bit in enumerate((1, 2, 4)):
        if not mask & bit:
            if not math.isfinite(rates[i]):
                return True, False
            clamped |= abs(rates[i]) > rate_max[i]
            used = True
    if not mask & 64:
        if not math.isfinite(thrust):
            return True, False
        clamped |= not 0.0 <= thrust <= 1.0
        used = True
    if not used:
        return True, False
    return False, clamped


def test_sys_status_prearm_bit_follows_the_arming_checks(link):
    prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK

    def sys_status(t, landed):
        link.t = t
        link.ep.poll(t)
        link.ep.emit(t, link.vehicle.measure(), landed)
        return [m for m in link.recv_all() if m.get_type() == "SYS_STATUS"][-1]

    s = sys_status(1.0, landed=True)                # on the ground, POSCTL: arming would pass
    assert s.onboard_control_sensors_present & prearm and s.onboard_control_sensors_enabled & prearm
    assert s.onboard_control_sensors_health & prearm
    s = sys_status(2.0, landed=False)               # not landed: "Arming denied: vehicle not landed"
    assert s.onboard_control_sensors_present & prearm
    assert not s.onboard_control_sensors_health & prearm
    assert link.fc.request_arm(True, False, False)[0] != modes.RESULT_ACCEPTED


def test_a_tick_leaves_in_one_datagram_closed_by_attitude():
    lk = Link()
    assert lk.tick(0.25) is True                  # everything is due at the first tick
    datagrams = []
    while select.select([lk.gcs.port], [], [], 0.2)[0]:
        datagrams.append(lk.gcs.recv())
    assert len(datagrams) == 1                    # one sendto per tick, not one per message
    msgs = lk.gcs.mav.parse_buffer(datagrams[0])
    types = [m.get_type() for m in msgs]
    assert len(types) == 10 and types[-1] == "ATTITUDE" and types[-2] == "ATTITUDE_QUATERNION"


def test_command_answers_leave_at_the_end_of_poll(link):
    # not held back until the next tick's datagram: nothing else is sent in between
    link.gcs.mav.command_long_send(1, 1, 511, 0, 32, 2000, 0, 0, 0, 0, 0)
    select.select([link.ep.conn.port], [], [], 0.5)
    link.ep.poll(link.t)
    acks = [m for m in link.recv_all(0.2) if m.get_type() == "COMMAND_ACK"]
    assert [a.result for a in acks] == [mavlink.MAV_RESULT_ACCEPTED]


def test_with_attitude_off_attitude_quaternion_closes_the_tick(link):
    ok = mavlink.MAV_RESULT_ACCEPTED
    assert link.command(511, 30, -1) == ok
    assert link.ep.closing_stream() == 31
    assert link.command(511, 31, 4000) == ok          # every 4th tick at 1 kHz
    closed = [k for k in range(1, 14) if link.tick(k / 1000.0)]
    assert closed == [1, 4, 8, 12]                    # due since the command (t = 0), then every 4 ms
    msgs = link.recv_all()
    state = [m for m in msgs if m.get_type() in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED")]
    assert state[-1].get_type() == "ATTITUDE_QUATERNION" and state[-1].time_boot_ms == 12
    assert link.command(511, 31, -1) == ok
    assert link.ep.closing_stream() is None           # nothing to wait on: lockstep paces in real time
    assert link.tick(0.016) is False
