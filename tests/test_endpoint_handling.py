"""The plant endpoint's inbound validation, message handling and what each stream carries (issue 12,
third pass). MavlinkEndpoint in-process over real UDP on 127.0.0.1 (tests/test_endpoint_link.py's
`Link`: a pymavlink GCS socket, system 255 / component 190, on the other end). The measurement
given to emit() is a fixed one with distinct values, so every field is checked against a hand
value. MAVLink numbers from common.xml (MAV_TYPE_QUADROTOR 2, MAV_AUTOPILOT_PX4 12, MAV_STATE
STANDBY 3 / ACTIVE 4 / CRITICAL 5, MAV_LANDED_STATE ON_GROUND 1 / IN_AIR 2 / LANDING 4,
MAV_SEVERITY CRITICAL 2 / WARNING 4 / INFO 6, MAV_PARAM_TYPE_REAL32 9)."""
import math
import select
from types import SimpleNamespace

import pytest

from sitl_plant.autopilot import modes
from sitl_plant.autopilot.endpoint import BAD_INPUT_TEXT_PERIOD_S, HOME_ALT_MM, HOME_LAT_E7, HOME_LON_E7
from sitl_plant.autopilot.mav import mavlink
from test_endpoint_link import Link

ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4

MEAS = SimpleNamespace(roll=0.125, pitch=-0.25, yaw=1.5, rates_frd=(0.5, -0.75, 0.0625),
                       quat=(0.5, 0.5, -0.5, 0.5), pos_ned=(1.5, -2.5, -3.25), vel_ned=(0.25, -0.5, 0.75),
                       accel_frd=(0.375, -0.125, -9.75))


@pytest.fixture
def lk():
    k = Link()
    k.ep.emit(0.0, MEAS, True)
    k.recv_all(0.1)
    yield k
    k.gcs.close()
    k.ep.conn.close()


def fresh():
    """A Link whose GCS side has heard the endpoint once (a udpin socket learns its peer then)."""
    k = Link()
    k.ep.emit(0.0, MEAS, True)
    k.recv_all(0.1)
    return k


def emit(k, t, landed=True, meas=MEAS):
    k.t = t
    closed = k.ep.emit(t, meas, landed)
    return closed, k.recv_all(0.1)


def of(msgs, name):
    return [m for m in msgs if m.get_type() == name]


def texts(msgs):
    return [(m.severity, m.text) for m in of(msgs, "STATUSTEXT")]


def deliver(k, *send_calls):
    """Send with the GCS, let the endpoint poll, -> what it answered."""
    for call in send_calls:
        call(k.gcs.mav)
    select.select([k.ep.conn.port], [], [], 0.5)
    k.ep.poll(k.t)
    return k.recv_all(0.1)


def command(k, cmd, *params, target=(1, 1)):
    p = list(params) + [0.0] * (7 - len(params))
    msgs = deliver(k, lambda g: g.command_long_send(target[0], target[1], cmd, 0, *p))
    acks = of(msgs, "COMMAND_ACK")
    return (acks[-1] if acks else None), msgs


# ----------------------------------------------------------------- what each stream carries
def test_every_stream_carries_the_measurement_and_the_controller_outputs():
    k = Link()
    fc = k.fc
    fc.out_throttle = [0.125, 0.25, 0.375, 0.5]
    fc.out_rate_sp = (0.0625, -0.125, 0.1875)
    fc.out_controls = (0.0, 0.0, 0.0, 0.625)
    closed, msgs = emit(k, 0.25)
    assert closed is True
    a = of(msgs, "ATTITUDE")[0]
    assert (a.time_boot_ms, a.roll, a.pitch, a.yaw) == (250, 0.125, -0.25, 1.5)
    assert (a.rollspeed, a.pitchspeed, a.yawspeed) == (0.5, -0.75, 0.0625)
    q = of(msgs, "ATTITUDE_QUATERNION")[0]
    assert (q.time_boot_ms, q.q1, q.q2, q.q3, q.q4) == (250, 0.5, 0.5, -0.5, 0.5)
    assert (q.rollspeed, q.pitchspeed, q.yawspeed) == (0.5, -0.75, 0.0625)
    lp = of(msgs, "LOCAL_POSITION_NED")[0]
    assert (lp.time_boot_ms, lp.x, lp.y, lp.z, lp.vx, lp.vy, lp.vz) == (250, 1.5, -2.5, -3.25, 0.25, -0.5, 0.75)
    imu = of(msgs, "HIGHRES_IMU")[0]
    assert (imu.time_usec, imu.xacc, imu.yacc, imu.zacc) == (250_000, 0.375, -0.125, -9.75)
    assert (imu.xgyro, imu.ygyro, imu.zgyro) == (0.5, -0.75, 0.0625)
    assert (imu.xmag, imu.ymag, imu.zmag, imu.diff_pressure) == (0.0, 0.0, 0.0, 0.0)
    assert imu.abs_pressure == pytest.approx(1013.25) and imu.pressure_alt == 3.25
    assert imu.temperature == 25.0 and imu.fields_updated == 0b111111
    act = of(msgs, "ACTUATOR_OUTPUT_STATUS")[0]
    assert act.time_usec == 250_000 and act.active == 0b1111
    assert list(act.actuator[:5]) == [0.125, 0.25, 0.375, 0.5, 0.0]
    at = of(msgs, "ATTITUDE_TARGET")[0]
    assert at.time_boot_ms == 250 and at.type_mask == 128 and list(at.q) == [1.0, 0.0, 0.0, 0.0]
    assert (at.body_roll_rate, at.body_pitch_rate, at.body_yaw_rate, at.thrust) == (0.0625, -0.125, 0.1875, 0.625)
    home = of(msgs, "HOME_POSITION")[0]
    assert (home.latitude, home.longitude, home.altitude) == (HOME_LAT_E7, HOME_LON_E7, HOME_ALT_MM)
    assert (home.latitude, home.longitude, home.altitude) == (473977420, 85455940, 488000)
    assert (home.x, home.y, home.z, list(home.q), home.time_usec) == (0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 250_000)
    assert (home.approach_x, home.approach_y, home.approach_z) == (0.0, 0.0, 0.0)
    hb = of(msgs, "HEARTBEAT")[0]
    assert (hb.type, hb.autopilot, hb.system_status) == (2, 12, 3)           # quadrotor, PX4, standby
    assert hb.custom_mode == fc.mode.custom_mode == 3 << 16                  # POSCTL at start
    assert hb.base_mode == modes.base_mode_flags(fc.mode, False)
    ess = of(msgs, "EXTENDED_SYS_STATE")[0]
    assert (ess.vtol_state, ess.landed_state) == (0, 1)
    k.gcs.close()
    k.ep.conn.close()


def test_attitude_target_carries_the_attitude_setpoint_when_there_is_one(lk):
    lk.fc.out_q_sp = (0.0, 1.0, 0.0, 0.0)
    lk.ep.next_due[83] = 0.0
    _, msgs = emit(lk, 0.5)
    at = of(msgs, "ATTITUDE_TARGET")[0]
    assert at.type_mask == 0 and list(at.q) == [0.0, 1.0, 0.0, 0.0]


def test_the_home_position_is_the_one_given(lk):
    lk.ep.home_ned = (10.0, -20.0, -0.5)
    assert lk.command(512, 242) == ACCEPTED             # REQUEST_MESSAGE HOME_POSITION
    lk.gcs.mav.command_long_send(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)
    msgs = deliver(lk)
    home = of(msgs, "HOME_POSITION")
    assert home and (home[0].x, home[0].y, home[0].z) == (10.0, -20.0, -0.5)


@pytest.mark.parametrize("armed, failsafe, status", [(False, False, 3), (True, False, 4), (True, True, 5),
                                                     (False, True, 3)])
def test_heartbeat_system_status_standby_active_critical(lk, armed, failsafe, status):
    lk.fc.sm.armed, lk.fc.sm.failsafe = armed, failsafe
    lk.ep.next_due[0] = 0.0
    _, msgs = emit(lk, 1.0)
    hb = of(msgs, "HEARTBEAT")[0]
    assert hb.system_status == status
    assert bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) is armed


@pytest.mark.parametrize("landed, armed, mode, state", [
    (True, True, modes.AUTO_LAND, 1), (False, True, modes.AUTO_LAND, 4), (False, False, modes.AUTO_LAND, 2),
    (False, True, modes.OFFBOARD, 2)])
def test_extended_sys_state_on_ground_landing_in_air(lk, landed, armed, mode, state):
    lk.fc.sm.armed, lk.fc.sm.mode = armed, mode
    lk.ep.next_due[245] = 0.0
    _, msgs = emit(lk, 1.0, landed=landed)
    assert of(msgs, "EXTENDED_SYS_STATE")[0].landed_state == state


def test_sys_status_reports_the_counters_saturated_at_65535(lk):
    c = lk.ep.counters
    c.update(bad_data=70_000, setpoints_rejected=7, setpoints_clamped=65_535, wrong_target=3,
             commands_unsupported=2)
    lk.ep.next_due[1] = 0.0
    _, msgs = emit(lk, 1.0)
    s = of(msgs, "SYS_STATUS")[0]
    assert (s.errors_comm, s.errors_count1, s.errors_count2, s.errors_count3, s.errors_count4) == \
        (65535, 7, 65535, 3, 2)
    assert (s.load, s.voltage_battery, s.current_battery, s.battery_remaining, s.drop_rate_comm) == \
        (0, 50000, -1, -1, 0)
    sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
               | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
               | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
    assert s.onboard_control_sensors_present == s.onboard_control_sensors_enabled == sensors
    assert s.onboard_control_sensors_health == sensors         # landed in POSCTL: arming would pass


def test_nothing_but_heartbeat_and_version_without_a_measurement():
    k = Link()
    try:
        closed = k.ep.emit(0.1, None, True)
        msgs = k.recv_all(0.1)
        assert closed is True        # ATTITUDE was due (there was nothing to send it with)
        assert sorted({m.get_type() for m in msgs}) == ["HEARTBEAT"]
    finally:
        k.gcs.close()
        k.ep.conn.close()


def test_a_late_tick_does_not_burst_and_keeps_the_period_from_then(lk):
    for msg_id in lk.ep.intervals:
        lk.ep.intervals[msg_id] = None
    lk.ep.intervals[32], lk.ep.next_due[32] = 0.1, 0.0
    sent = []
    for t in (0.0, 0.05, 0.1, 1.0, 1.05, 1.1, 1.15, 1.2):
        _, msgs = emit(lk, t)
        if of(msgs, "LOCAL_POSITION_NED"):
            sent.append(t)
    # due at 0, 0.1, then 0.2 was missed: sent at 1.0 and due again at 1.1 (not at 0.3, 0.4, ...)
    assert sent == [0.0, 0.1, 1.0, 1.1, 1.2]
    assert lk.ep.next_due[32] == pytest.approx(1.3)


def test_repeat_tick_sends_the_last_ticks_streams_again_with_its_time_less_those_switched_off():
    """The lockstep plant's first sample, repeated until a partner answers (sitl_plant/sim.py)."""
    k = Link()
    try:
        k.ep.emit(0.0, MEAS, True)
        first = k.recv_all(0.1)
        k.ep.intervals[105] = None                              # HIGHRES_IMU off since
        k.ep.repeat_tick()
        again = k.recv_all(0.1)
        names = [m.get_type() for m in first]
        assert "HIGHRES_IMU" in names and names[-1] == "ATTITUDE"
        assert [m.get_type() for m in again] == [n for n in names if n != "HIGHRES_IMU"]
        assert of(again, "ATTITUDE")[0].time_boot_ms == 0
        assert of(again, "ATTITUDE")[0].roll == pytest.approx(MEAS.roll)
        assert [m.get_seq() for m in again][0] == (first[-1].get_seq() + 1) % 256   # packed afresh
    finally:
        k.gcs.close()
        k.ep.conn.close()


def test_the_autopilots_queued_messages_go_out_with_the_tick(lk):
    lk.fc.events.extend([(2, "first"), (6, "second " + "x" * 60)])
    _, msgs = emit(lk, 0.5)
    assert texts(msgs) == [(2, "first"), (6, ("second " + "x" * 60)[:50])]
    assert lk.fc.events == []
    lk.ep.statustext(4, "caf\u00e9 \u2192 ok")
    lk.ep.flush()
    assert texts(lk.recv_all(0.1)) == [(4, "caf? ? ok")]      # ASCII, the rest replaced


# ----------------------------------------------------------------- setpoints
def test_actuator_setpoints_for_another_system_or_component_are_counted_not_used(lk):
    c = lk.ep.counters
    for target in ((7, 1), (1, 5), (2, 0)):
        deliver(lk, lambda g: g.set_actuator_control_target_send(1_000_000, 0, *target, [0, 0, 0, 0.5] + [0] * 4))
    assert c["wrong_target"] == 3 and c["setpoints_received"] == 0 and lk.fc.sp_actuator is None
    deliver(lk, lambda g: g.set_actuator_control_target_send(2_000_000, 0, 0, 0, [0.25, -0.5, 0.75, 0.5] + [0] * 4))
    sp = lk.fc.sp_actuator
    assert c["setpoints_received"] == 1 and c["wrong_target"] == 3       # broadcast 0/0 is for us
    assert (sp.roll, sp.pitch, sp.yaw, sp.thrust) == (0.25, -0.5, 0.75, 0.5)
    assert lk.ep.latest_setpoint_ms == 2000 and lk.fc.last_offboard_kind == "actuator"


def test_actuator_group_other_than_0_is_rejected_and_said(lk):
    msgs = deliver(lk, lambda g: g.set_actuator_control_target_send(1_000_000, 1, 1, 1, [0, 0, 0, 0.5] + [0] * 4))
    assert lk.ep.counters["setpoints_rejected"] == 1 and lk.fc.sp_actuator is None
    assert texts(msgs) == [(4, "offboard: actuator group != 0 ignored (1)")]


def test_an_out_of_range_actuator_setpoint_is_clamped_counted_said_and_used(lk):
    msgs = deliver(lk, lambda g: g.set_actuator_control_target_send(3_999_999, 0, 1, 1, [2.0, -3.0, 0.5, 1.5] + [0] * 4))
    c = lk.ep.counters
    assert (c["setpoints_clamped"], c["setpoints_received"], c["setpoints_rejected"]) == (1, 1, 0)
    sp = lk.fc.sp_actuator
    assert (sp.roll, sp.pitch, sp.yaw, sp.thrust) == (1.0, -1.0, 0.5, 1.0)
    assert lk.ep.latest_setpoint_ms == 3999                      # time_usec // 1000
    assert texts(msgs) == [(4, "offboard: actuator sp clamped to range (1)")]


def test_a_nan_actuator_setpoint_is_rejected_and_said(lk):
    msgs = deliver(lk, lambda g: g.set_actuator_control_target_send(1_000_000, 0, 1, 1, [0, math.nan, 0, 0.5] + [0] * 4))
    assert lk.ep.counters["setpoints_rejected"] == 1 and lk.ep.counters["setpoints_received"] == 0
    assert lk.fc.sp_actuator is None and lk.ep.latest_setpoint_ms == -1
    assert texts(msgs) == [(4, "offboard: NaN/inf actuator sp rejected (1)")]


def test_attitude_setpoints_validated_clamped_and_stamped(lk):
    c = lk.ep.counters
    msgs = deliver(lk, lambda g: g.set_attitude_target_send(1500, 1, 1, 7, [2.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.25))
    sp = lk.fc.sp_attitude
    assert (c["setpoints_clamped"], c["setpoints_received"]) == (1, 1)      # |q| = 2: normalised
    assert tuple(sp.q) == pytest.approx((1.0, 0.0, 0.0, 0.0)) and sp.thrust == 0.25
    assert lk.ep.latest_setpoint_ms == 1500 and lk.fc.last_offboard_kind == "attitude"
    assert texts(msgs) == [(4, "offboard: attitude sp clamped to range (1)")]
    deliver(lk, lambda g: g.set_attitude_target_send(1400, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5))
    assert lk.ep.latest_setpoint_ms == 1500 and c["setpoints_received"] == 2     # the newest stamp stays
    lk.t = 1.5
    msgs = deliver(lk, lambda g: g.set_attitude_target_send(1600, 1, 1, 7, [math.inf, 0.0, 0.0, 0.0], 0, 0, 0, 0.5))
    assert c["setpoints_rejected"] == 1 and lk.fc.sp_attitude.thrust == 0.5
    assert texts(msgs) == [(4, "offboard: NaN/inf attitude sp rejected (1)")]
    deliver(lk, lambda g: g.set_attitude_target_send(1700, 9, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.75))
    assert c["wrong_target"] == 1 and lk.fc.sp_attitude.thrust == 0.5


def test_bad_input_is_said_at_most_once_a_simulated_second_with_its_count(lk):
    bad = lambda g: g.set_actuator_control_target_send(0, 0, 1, 1, [math.nan, 0, 0, 0] + [0] * 4)   # noqa: E731
    lk.t = 10.0
    said = texts(deliver(lk, bad, bad))
    lk.t = 10.0 + BAD_INPUT_TEXT_PERIOD_S - 0.001
    said += texts(deliver(lk, bad))
    lk.t = 10.0 + BAD_INPUT_TEXT_PERIOD_S
    said += texts(deliver(lk, bad))
    assert BAD_INPUT_TEXT_PERIOD_S == 1.0
    assert said == [(4, "offboard: NaN/inf actuator sp rejected (1)"),
                    (4, "offboard: NaN/inf actuator sp rejected (4)")]
    assert lk.ep.counters["setpoints_rejected"] == 4


def test_garbage_and_a_truncated_packet_are_bad_data(lk):
    lk.t = 20.0
    lk.gcs.write(b"\xfd\x09\x00\x00\x00\xff\xbe\x00\x00\x00" + b"\x00" * 11)    # a bad-CRC frame
    select.select([lk.ep.conn.port], [], [], 0.5)
    lk.ep.poll(lk.t)
    said = texts(lk.recv_all(0.1))
    assert lk.ep.counters["bad_data"] >= 1
    assert said and said[0] == (4, f"link: garbage bytes / bad CRC dropped ({lk.ep.counters['bad_data']})")
    n = lk.ep.counters["bad_data"]
    lk.t = 30.0
    whole = lk.gcs.mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(lk.gcs.mav)
    lk.gcs.write(whole[:20])                                 # cut: the rest never comes
    select.select([lk.ep.conn.port], [], [], 0.5)
    assert lk.ep.poll(lk.t) == 0
    assert texts(lk.recv_all(0.1)) == [(4, f"link: truncated packet dropped ({n + 1})")]
    # the parser starts afresh: the next whole packet is handled
    lk.gcs.write(whole)
    select.select([lk.ep.conn.port], [], [], 0.5)
    assert lk.ep.poll(lk.t) == 1 and lk.ep.counters["commands_received"] == 1


# ----------------------------------------------------------------- commands
def test_arm_takes_only_0_or_1_and_the_force_magic(lk):
    ack, msgs = command(lk, 400, 0.5)
    assert ack.result == DENIED and not lk.fc.armed and texts(msgs) == []
    lk.ep.emit(lk.t, MEAS, False)                      # in the air: arming needs the force magic
    lk.recv_all(0.1)
    ack, msgs = command(lk, 400, 1, 21195)
    assert ack.result == TEMP_REJECTED and not lk.fc.armed
    assert texts(msgs) == [(2, "Arming denied: vehicle not landed")]
    ack, msgs = command(lk, 400, 1, 21196)
    assert ack.result == ACCEPTED and lk.fc.armed and texts(msgs) == [(6, "Armed")]
    ack, _ = command(lk, 400, 0, 0)                    # disarm in the air needs force too
    assert ack.result == TEMP_REJECTED and lk.fc.armed
    ack, _ = command(lk, 400, 0, 21196)
    assert ack.result == ACCEPTED and not lk.fc.armed


def test_the_ack_goes_to_the_sender_and_names_the_command(lk):
    ack, _ = command(lk, 400, 0)
    assert (ack.command, ack.result, ack.progress, ack.result_param2) == (400, ACCEPTED, 0, 0)
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert lk.ep.counters["commands_received"] == 1 and lk.ep.counters["commands_unsupported"] == 0


def test_commands_for_another_target_get_no_answer(lk):
    for target in ((2, 1), (1, 2)):
        ack, _ = command(lk, 400, 1, target=target)
        assert ack is None
    assert lk.ep.counters["wrong_target"] == 2 and lk.ep.counters["commands_received"] == 0
    ack, _ = command(lk, 400, 0, target=(0, 0))             # broadcast
    assert ack.result == ACCEPTED and lk.ep.counters["commands_received"] == 1


def test_set_mode_unknown_is_denied_and_said(lk):
    for params in ((1, 99, 0), (0, 6, 0), (1, 4, 99), (math.nan, 6, 0)):
        ack, msgs = command(lk, 176, *params)
        assert ack.result == DENIED and texts(msgs) == [(2, "Unknown mode")]
    assert lk.fc.mode == modes.POSCTL


def test_nav_land_is_auto_land(lk):
    ack, _ = command(lk, 21)
    assert ack.result == ACCEPTED and lk.fc.mode == modes.AUTO_LAND


@pytest.mark.parametrize("params, result, interval", [
    ((32, math.nan), DENIED, None), ((math.nan, 1000), DENIED, None), ((999, 1000), UNSUPPORTED, None),
    ((32, -2), DENIED, None), ((32, -1), ACCEPTED, "off"), ((32, 0), ACCEPTED, 1.0 / 30.0),
    ((32, 250_000), ACCEPTED, 0.25), ((148, 1000), UNSUPPORTED, None)])
def test_set_message_interval_results(lk, params, result, interval):
    lk.t = 2.5
    before = dict(lk.ep.intervals)
    ack, msgs = command(lk, 511, *params)
    assert ack.result == result and texts(msgs) == []
    assert lk.ep.counters["commands_unsupported"] == (result == UNSUPPORTED)
    if interval is None:
        assert lk.ep.intervals == before
    else:
        assert lk.ep.intervals[32] == (None if interval == "off" else pytest.approx(interval))
        assert lk.ep.next_due[32] == 2.5                   # sent at once from now


@pytest.mark.parametrize("msg_id, result", [(math.nan, UNSUPPORTED), (math.inf, UNSUPPORTED), (999, UNSUPPORTED),
                                            (0, ACCEPTED), (148, ACCEPTED)])
def test_request_message_results(lk, msg_id, result):
    ack, msgs = command(lk, 512, msg_id)
    assert ack.result == result and texts(msgs) == []
    if result == ACCEPTED:
        names = [m.get_type() for m in msgs]
        assert names.index("COMMAND_ACK") < names.index(mavlink.mavlink_map[int(msg_id)].msgname)


def test_request_message_autopilot_version_fields(lk):
    _, msgs = command(lk, 512, 148)
    av = of(msgs, "AUTOPILOT_VERSION")[0]
    assert av.capabilities == (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                               | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                               | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
    assert av.flight_sw_version == 0x00010000 and av.uid == 1 and av.vendor_id == av.product_id == 0


def test_inject_failure_text_and_unit_checks(lk):
    ack, msgs = command(lk, 420, 101, 5, 2)
    assert ack.result == ACCEPTED and texts(msgs) == [(6, "Failure injected: motor 2 gain")]
    ack, msgs = command(lk, 420, 101, 1, 0)
    assert ack.result == ACCEPTED and texts(msgs) == [(6, "Failure injected: motor all off")]
    for params in ((101, math.nan, 0), (101, 6, 0)):
        ack, msgs = command(lk, 420, *params)
        assert ack.result == UNSUPPORTED and texts(msgs) == []
    for inst in (math.nan, 5, -1):
        ack, msgs = command(lk, 420, 101, 5, inst)
        assert ack.result == DENIED and texts(msgs) == [(2, "Failure injection: instance 0 (all) or 1..4")]
    assert lk.ep.counters["commands_unsupported"] == 2


def test_inject_failure_without_a_vehicle_is_unsupported_and_a_refusal_is_failed():
    k = fresh()
    try:
        k.ep.inject_fault = None
        ack, _ = command(k, 420, 101, 5, 2)
        assert ack.result == UNSUPPORTED

        def refuse(motor, kind, magnitude):
            raise ValueError(f"motor {motor} cannot take {kind} " + "y" * 40)
        k.ep.inject_fault = refuse
        ack, msgs = command(k, 420, 101, 4, 3)
        assert ack.result == FAILED
        assert texts(msgs) == [(2, "Failure injection failed: motor 3 cannot take bias")]    # cut at 50

        calls = []
        k.ep.inject_fault = lambda *a: calls.append(a)
        command(k, 420, 101, 4, 0)
        assert calls == [(1, "bias", 0.10), (2, "bias", 0.10), (3, "bias", 0.10), (4, "bias", 0.10)]
        calls.clear()
        command(k, 420, 101, 0, 4)
        assert calls == [(4, "clear", None)]
    finally:
        k.gcs.close()
        k.ep.conn.close()


def test_a_handler_error_is_counted_said_and_the_endpoint_goes_on():
    k = fresh()
    try:
        def broken(motor, kind, magnitude):
            raise KeyError(motor)
        k.ep.inject_fault = broken
        ack, msgs = command(k, 420, 101, 1, 1)
        assert ack is None and k.ep.counters["link_errors"] == 1
        assert texts(msgs) == [(4, "link: error handling COMMAND_LONG: KeyError")]
        ack, _ = command(k, 400, 0)
        assert ack.result == ACCEPTED
    finally:
        k.gcs.close()
        k.ep.conn.close()


# ----------------------------------------------------------------- params
def test_param_read_by_name_or_index_and_set_is_read_only(lk):
    table = lk.fc.params.param_table()
    i = next(j for j, (n, _) in enumerate(table) if n == "COM_OF_LOSS_T")
    msgs = deliver(lk, lambda g: g.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1))
    pv = of(msgs, "PARAM_VALUE")
    assert len(pv) == 1 and pv[0].param_id == "COM_OF_LOSS_T" and pv[0].param_index == i
    assert pv[0].param_count == len(table) and pv[0].param_type == 9 and pv[0].param_value == pytest.approx(1.0)
    msgs = deliver(lk, lambda g: g.param_request_read_send(1, 1, b"", 0))
    pv = of(msgs, "PARAM_VALUE")
    assert len(pv) == 1 and pv[0].param_id == table[0][0] and pv[0].param_index == 0
    last = len(table) - 1
    msgs = deliver(lk, lambda g: g.param_request_read_send(1, 1, b"COM_OF_LOSS_T", last))   # index wins
    assert of(msgs, "PARAM_VALUE")[0].param_index == last
    msgs = deliver(lk, lambda g: g.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1),
                   lambda g: g.param_request_read_send(1, 1, b"COM_OF_LOSS_T", len(table)))
    assert [p.param_id for p in of(msgs, "PARAM_VALUE")] == ["COM_OF_LOSS_T"]   # unknown: no answer
    msgs = deliver(lk, lambda g: g.param_set_send(1, 1, b"COM_OF_LOSS_T", 5.0, 9))
    pv = of(msgs, "PARAM_VALUE")
    assert len(pv) == 1 and pv[0].param_value == pytest.approx(1.0) and pv[0].param_index == i
    msgs = deliver(lk, lambda g: g.param_request_list_send(3, 1), lambda g: g.param_request_read_send(1, 7, b"", 0),
                   lambda g: g.param_set_send(2, 1, b"COM_OF_LOSS_T", 5.0, 9))
    assert of(msgs, "PARAM_VALUE") == [] and lk.ep.counters["wrong_target"] == 3


def test_autopilot_version_says_px4_style_capabilities_and_nothing_else(lk):
    _, msgs = command(lk, 512, 148)
    av = of(msgs, "AUTOPILOT_VERSION")[0]
    assert (av.middleware_sw_version, av.os_sw_version, av.board_version) == (0, 0, 0)
    assert list(av.flight_custom_version) == list(av.middleware_custom_version) == \
        list(av.os_custom_version) == [0] * 8


def test_sys_status_counters_all_saturate(lk):
    for i, name in enumerate(("bad_data", "setpoints_rejected", "setpoints_clamped", "wrong_target",
                              "commands_unsupported")):
        lk.ep.counters[name] = 65_536 + i
    lk.ep.next_due[1] = 0.0
    _, msgs = emit(lk, 1.0)
    s = of(msgs, "SYS_STATUS")[0]
    assert (s.errors_comm, s.errors_count1, s.errors_count2, s.errors_count3, s.errors_count4) == (65535,) * 5


def test_a_one_microsecond_interval_is_accepted(lk):
    ack, _ = command(lk, 511, 32, 1)
    assert ack.result == ACCEPTED and lk.ep.intervals[32] == pytest.approx(1e-6)


def test_before_the_first_tick_the_vehicle_counts_as_landed():
    k = Link()
    try:
        k.ep.statustext(6, "hello")                 # the GCS side learns the endpoint's address
        k.ep.flush()
        k.recv_all(0.1)
        ack, _ = command(k, 400, 1)                 # POSCTL, never ticked: arming is allowed
        assert ack.result == ACCEPTED and k.fc.armed
    finally:
        k.gcs.close()
        k.ep.conn.close()


def test_a_closed_socket_is_a_link_error_not_a_crash(lk):
    lk.ep.conn.port.close()
    assert lk.ep.poll(1.0) == 0
    assert lk.ep.counters["link_errors"] == 1


def test_signed_endpoint_refuses_unsigned_commands_and_signs_its_tick():
    import time

    from mavref import pymavlink_signing    # the other end of the wire: pymavlink's own signing
    from netutil import free_port
    from sitl_plant.airframe import load_airframe
    from sitl_plant.autopilot.endpoint import MavlinkEndpoint
    from sitl_plant.autopilot.flight_controller import FlightController
    from sitl_plant.autopilot.mav import open_link
    import socket
    key = bytes(range(32))
    port = free_port()
    conn = open_link(f"udpin:127.0.0.1:{port}", signing_key=key)
    fc = FlightController(load_airframe())
    fc.out_throttle = [0.125, 0.25, 0.375, 0.5]
    ep = MavlinkEndpoint(conn, fc)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        plain = mavlink.MAVLink(None, 255, 190)
        signed = pymavlink_signing(mavlink.MAVLink(None, 255, 190), key)
        sock.sendto(plain.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(plain), ("127.0.0.1", port))
        sock.sendto(plain.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(plain), ("127.0.0.1", port))
        end = time.monotonic() + 2.0
        while ep.counters.get("signing_rejected_unsigned", 0) < 2 and time.monotonic() < end:
            select.select([conn.port], [], [], 0.05)
            ep.poll(3.0)
        assert ep.counters["signing_rejected_unsigned"] == 2 and ep.counters["commands_received"] == 0
        assert not fc.armed
        sock.sendto(signed.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(signed), ("127.0.0.1", port))
        end = time.monotonic() + 2.0
        while ep.counters["commands_received"] == 0 and time.monotonic() < end:
            select.select([conn.port], [], [], 0.05)
            ep.poll(3.0)
        ep.emit(3.0, MEAS, True)
        sock.settimeout(1.0)
        got = []
        while "ATTITUDE" not in [m.get_type() for m in got]:
            data, _ = sock.recvfrom(65535)
            assert data[0] == 0xFD and data[2] & 1                     # signed
            got += signed.parse_buffer(data) or []
        said = [(m.severity, m.text) for m in got if m.get_type() == "STATUSTEXT"]
        assert said[0] == (4, "signing: unsigned COMMAND_LONG refused (1)")     # once a second
        assert len([s for s in said if s[1].startswith("signing")]) == 1
        act = [m for m in got if m.get_type() == "ACTUATOR_OUTPUT_STATUS"][0]
        assert list(act.actuator[:4]) == [0.125, 0.25, 0.375, 0.5]
        # a name too long for the 50 characters is said by its id; a second later, with the count
        sock.sendto(plain.set_actuator_control_target_encode(0, 0, 1, 1, [0.0] * 8).pack(plain), ("127.0.0.1", port))
        end = time.monotonic() + 2.0
        while ep.counters["signing_rejected_unsigned"] < 3 and time.monotonic() < end:
            select.select([conn.port], [], [], 0.05)
            ep.poll(4.0)
        data, _ = sock.recvfrom(65535)
        assert [(m.severity, m.text) for m in signed.parse_buffer(data) if m.get_type() == "STATUSTEXT"] == \
            [(4, "signing: unsigned msg 139 refused (3)")]
    finally:
        sock.close()
        conn.close()
