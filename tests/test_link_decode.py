"""companion/link_decode.py without a socket, thread or clock: every check against hand-written
values at and beyond its bounds, and the StateDecoder's samples, refusals and events.

Messages are plain namespaces with MAVLink's field names (common.xml); PX4 mode numbers from
PX4's px4_custom_mode.h. The same code runs behind CompanionLink's reader (tests/test_link_*.py
drive it over a real UDP socket).
"""
import math
from types import SimpleNamespace as Msg

import pytest

from companion.control.output import euler_to_quat
from companion.link_decode import (NO_HEARTBEAT, REJECT_KINDS, Heartbeat, InputLimits, LinkEvent, Rejected,
                                   StateDecoder, check_actuators, check_attitude, check_command_ack_target,
                                   check_heartbeat, check_landed_state, check_position, check_quaternion,
                                   check_rates, check_statustext, heartbeat_events, rejected_summary,
                                   sample_time_step)
from companion.mav import mavlink
from companion.vehicle_state import StateSample, euler_from_quat

LIM = InputLimits(max_angle=1.0, max_rate=2.0, max_pos=10.0, max_speed=3.0, max_jump_ms=500.0)
ATT, AQ = mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION


def att(t_ms=1000, roll=0.0, pitch=0.0, yaw=0.0, p=0.0, q=0.0, r=0.0):
    return Msg(time_boot_ms=t_ms, roll=roll, pitch=pitch, yaw=yaw, rollspeed=p, pitchspeed=q, yawspeed=r)


def aq(t_ms=1000, q=(1.0, 0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)):
    return Msg(time_boot_ms=t_ms, q1=q[0], q2=q[1], q3=q[2], q4=q[3], rollspeed=rates[0],
               pitchspeed=rates[1], yawspeed=rates[2])


def pos(t_ms=900, xyz=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0)):
    return Msg(time_boot_ms=t_ms, x=xyz[0], y=xyz[1], z=xyz[2], vx=v[0], vy=v[1], vz=v[2])


def hb(main=0, sub=0, armed=False, status=mavlink.MAV_STATE_STANDBY, mav_type=mavlink.MAV_TYPE_QUADROTOR,
       custom_mode=None):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return Msg(type=mav_type, base_mode=base, system_status=status,
               custom_mode=(main << 16 | sub << 24) if custom_mode is None else custom_mode)


def text_of(d):
    return [(e.level, e.text) for e in d.events]


# ----------------------------------------------------------------- limits and constants
def test_input_limits_from_the_config_section_keys_and_the_jump_in_ms():
    lim = InputLimits.from_mapping({"max_angle_rad": 3.5, "max_rate_rad_s": 50, "max_position_m": 1e4,
                                    "max_speed_m_s": 100, "max_time_jump_s": 0.25})
    assert lim == InputLimits(3.5, 50.0, 1e4, 100.0, 250.0)
    assert type(lim.max_rate) is float and type(lim.max_jump_ms) is float


def test_reject_kinds_are_the_counters_of_a_new_decoder():
    d = StateDecoder(LIM)
    assert d.rejected == dict.fromkeys(REJECT_KINDS, 0) and len(REJECT_KINDS) == 11
    assert d.sample_msg_id == ATT and d.seq == 0 and d.t_s == 0.0 and list(d.events) == []


# ----------------------------------------------------------------- value checks
ANGLE_BAD = [(i, v) for i in range(3) for v in (1.001, -1.001, math.nan, math.inf, -math.inf)]


@pytest.mark.parametrize("i, bad", ANGLE_BAD)
def test_each_angle_beyond_max_angle_or_not_finite_is_refused(i, bad):
    e = [0.5, -0.5, 0.25]
    e[i] = bad
    got = check_attitude(att(roll=e[0], pitch=e[1], yaw=e[2]), LIM)
    assert got == Rejected("attitude_value", f"angles {e[0]!r}, {e[1]!r}, {e[2]!r} rad")


@pytest.mark.parametrize("i, bad", [(i, v) for i in range(3) for v in (2.001, -2.001, math.nan)])
def test_each_rate_beyond_max_rate_or_not_finite_is_refused(i, bad):
    w = [1.5, -1.5, 0.5]
    w[i] = bad
    assert check_rates(*w, LIM) == Rejected("attitude_value", f"rates {w[0]!r}, {w[1]!r}, {w[2]!r} rad/s")
    assert check_attitude(att(p=w[0], q=w[1], r=w[2]), LIM) == check_rates(*w, LIM)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_angle_and_rate_bounds_are_inclusive(sign):
    a, w = sign * 1.0, sign * 2.0
    assert check_attitude(att(roll=a, pitch=a, yaw=a, p=w, q=w, r=w), LIM) == ((a, a, a), (w, w, w))
    assert check_rates(w, -w, w, LIM) == (w, -w, w)


def test_a_quaternion_within_one_percent_of_unit_norm_is_taken_with_its_norm():
    assert check_quaternion(aq(q=(0.5, 0.5, 0.5, 0.5))) == ((0.5, 0.5, 0.5, 0.5), 1.0)
    lo, hi = (0.96, 0.22, 0.1, 0.0), (0.932, 0.376, 0.1, 0.0)      # |q|^2 exactly 0.98 and 1.02
    assert check_quaternion(aq(q=lo)) == (lo, 0.98) and check_quaternion(aq(q=hi)) == (hi, 1.02)
    assert check_quaternion(aq(q=(0.0, 0.0, 0.0, 0.99)))[1] == pytest.approx(0.9801)


@pytest.mark.parametrize("q", [(0.985, 0.0, 0.0, 0.0), (0.0, 1.011, 0.0, 0.0), (0.0, 0.0, math.nan, 0.0),
                               (0.0, 0.0, 0.0, math.inf), (0.0, 0.0, 0.0, 0.0)])
def test_a_quaternion_off_unit_norm_is_refused_with_its_norm(q):
    n2 = q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2
    assert check_quaternion(aq(q=q)) == Rejected("quaternion", f"|q|^2 = {n2!r}")


@pytest.mark.parametrize("i, bad", [(i, v) for i in range(3) for v in (10.5, -10.5, math.nan)])
def test_each_position_beyond_max_position_is_refused(i, bad):
    x = [1.0, -2.0, -3.0]
    x[i] = bad
    assert check_position(pos(xyz=x), LIM, -1.0) == Rejected(
        "position_value", f"position {x[0]!r}, {x[1]!r}, {x[2]!r} m")


@pytest.mark.parametrize("i, bad", [(i, v) for i in range(3) for v in (3.5, -3.5, math.inf)])
def test_each_velocity_beyond_max_speed_is_refused(i, bad):
    v = [1.0, -2.0, 0.5]
    v[i] = bad
    assert check_position(pos(v=v), LIM, -1.0) == Rejected(
        "position_value", f"velocity {v[0]!r}, {v[1]!r}, {v[2]!r} m/s")


@pytest.mark.parametrize("s", [1.0, -1.0])
def test_position_and_speed_bounds_are_inclusive(s):
    x, v = (s * 10.0, -s * 10.0, s * 10.0), (s * 3.0, -s * 3.0, s * 3.0)
    assert check_position(pos(t_ms=1500, xyz=x, v=v), LIM, -1.0) == (x, v, 1.5)


def test_an_older_position_is_refused_unless_the_step_back_is_a_reboot():
    # held: 2.0 s; 500 ms jump bound
    assert check_position(pos(t_ms=1500), LIM, 2.0) == Rejected("position_time", "time_boot_ms 1500 before 2000")
    assert check_position(pos(t_ms=1999), LIM, 2.0) == Rejected("position_time", "time_boot_ms 1999 before 2000")
    assert check_position(pos(t_ms=1499), LIM, 2.0)[2] == 1.499      # more than 0.5 s back: a reboot
    assert check_position(pos(t_ms=2000), LIM, 2.0)[2] == 2.0        # the same time again is taken
    assert check_position(pos(t_ms=0), LIM, -1.0)[2] == 0.0


def test_actuator_outputs_bounds_and_time():
    out = [1e5, -1e5, 0.5, 0.25] + [7.0] * 28
    assert check_actuators(Msg(actuator=out, time_usec=900_500)) == ((1e5, -1e5, 0.5, 0.25), 0.9005)
    for b in (1e5, -1e5):                                    # inclusive at both ends, every output
        assert check_actuators(Msg(actuator=[b] * 4, time_usec=0)) == ((b,) * 4, 0.0)
    for i in range(4):
        for bad in (1.0001e5, -1.0001e5, math.nan):
            a = [0.5, 0.5, 0.5, 0.5] + [0.0] * 28
            a[i] = bad
            assert check_actuators(Msg(actuator=a, time_usec=0)) == Rejected(
                "actuator_value", f"outputs {a[0]!r}, {a[1]!r}, {a[2]!r}, {a[3]!r}")


# ----------------------------------------------------------------- heartbeat
def test_heartbeats_of_a_ground_station_or_a_companion_are_not_the_autopilots():
    assert check_heartbeat(hb(mav_type=mavlink.MAV_TYPE_GCS, main=77)) is None
    assert check_heartbeat(hb(mav_type=mavlink.MAV_TYPE_ONBOARD_CONTROLLER)) is None
    assert check_heartbeat(hb(mav_type=mavlink.MAV_TYPE_FIXED_WING, main=6)) == Heartbeat(False, 6, 0, 3)


@pytest.mark.parametrize("main, sub, ok", [
    (6, 0, True), (9, 0, True), (10, 0, False), (4, 10, True), (4, 11, False), (4, 4, True),
    (6, 3, False), (0, 0, True), (1, 1, False),
])
def test_heartbeat_custom_mode_is_px4s_main_and_auto_sub_mode(main, sub, ok):
    cm = main << 16 | sub << 24
    want = (Heartbeat(True, main, sub, 4) if ok else
            Rejected("heartbeat", f"custom_mode {cm} (main {main}, sub {sub})"))
    assert check_heartbeat(hb(main, sub, armed=True, status=4)) == want


def test_heartbeat_mode_bytes_are_masked_and_the_low_bytes_ignored():
    # bits 0-15 are not PX4's main or sub mode: ignored
    assert check_heartbeat(hb(custom_mode=(4 << 16) | (3 << 24) | 0xFFFF)) == Heartbeat(False, 4, 3, 3)


@pytest.mark.parametrize("status, ok", [(0, True), (8, True), (9, False), (200, False)])
def test_heartbeat_system_status_is_a_mav_state(status, ok):
    want = Heartbeat(False, 3, 0, status) if ok else Rejected("heartbeat", f"system_status {status}")
    assert check_heartbeat(hb(main=3, status=status)) == want


@pytest.mark.parametrize("base_mode, armed", [(128, True), (128 | 1, True), (255, True), (127, False), (0, False)])
def test_armed_is_the_safety_armed_flag(base_mode, armed):
    m = hb(main=6)
    m.base_mode = base_mode
    assert check_heartbeat(m).armed is armed


def test_the_first_heartbeat_says_mode_and_arming():
    assert heartbeat_events(None, Heartbeat(True, 4, 4, 6)) == [("INFO", "autopilot heartbeat: mode AUTO.MISSION, armed")]
    assert heartbeat_events(None, Heartbeat(False, 3, 0, 3)) == [("INFO", "autopilot heartbeat: mode POSCTL, disarmed")]


def test_heartbeat_changes_are_said_in_order_and_only_a_change_to_critical_is_an_error():
    old = Heartbeat(False, 3, 0, 3)
    assert heartbeat_events(old, old) == []
    assert heartbeat_events(old, Heartbeat(True, 6, 0, 5)) == [
        ("INFO", "mode POSCTL -> OFFBOARD"), ("INFO", "armed"),
        ("ERROR", "autopilot system_status CRITICAL (failsafe)")]
    assert heartbeat_events(Heartbeat(True, 4, 4, 5), Heartbeat(False, 4, 6, 5)) == [
        ("INFO", "mode AUTO.MISSION -> AUTO.LAND"), ("INFO", "disarmed")]
    assert heartbeat_events(old, Heartbeat(False, 3, 0, 4)) == []          # ACTIVE: not an error
    crit = Heartbeat(False, 3, 0, mavlink.MAV_STATE_CRITICAL)               # 5
    assert heartbeat_events(crit, crit) == []                                # still critical: said once
    assert heartbeat_events(crit, Heartbeat(False, 3, 0, 6)) == []           # EMERGENCY: not this event
    assert heartbeat_events(Heartbeat(False, 3, 0, 6), crit) == [("ERROR", "autopilot system_status CRITICAL (failsafe)")]


# ----------------------------------------------------------------- landed state, statustext, time
@pytest.mark.parametrize("ls, ok", [(0, True), (1, True), (4, True), (5, False), (-1, False), (200, False)])
def test_landed_state_is_a_mav_landed_state(ls, ok):
    assert check_landed_state(Msg(landed_state=ls)) == (ls if ok else Rejected("landed_state", f"landed_state {ls!r}"))


def test_statustext_severity_maps_to_a_level_and_beyond_is_refused():
    levels = [check_statustext(Msg(severity=s, text="x"))[0] for s in range(8)]
    assert levels == ["FATAL", "FATAL", "FATAL", "ERROR", "WARNING", "INFO", "INFO", "DEBUG"]
    assert check_statustext(Msg(severity=8, text="x")) == Rejected("statustext", "severity 8")
    assert check_statustext(Msg(severity=-1, text="x")) == Rejected("statustext", "severity -1")


def test_statustext_is_cut_at_nul_and_50_characters_and_cleaned_of_control_characters():
    assert check_statustext(Msg(severity=6, text="tab\there\x7fdel~\x1f \x00after\x00more")) == (
        "INFO", "autopilot: tab?here?del~? ")
    assert check_statustext(Msg(severity=4, text="y" * 51))[1] == "autopilot: " + "y" * 50
    assert check_statustext(Msg(severity=4, text=b"\xff\xfe raw \x1b[2J")) == (
        "WARNING", "autopilot: \ufffd\ufffd raw ?[2J")
    assert check_statustext(Msg(severity=5, text=bytearray(b"bytes"))) == ("INFO", "autopilot: bytes")


@pytest.mark.parametrize("t, last, cand, step", [
    (5, None, None, "next"), (1001, 1000, None, "next"), (1500, 1000, None, "next"),
    (1501, 1000, None, "refused"), (1000, 1000, None, "repeat"), (1000, 1000, 1000, "repeat"), (999, 1000, None, "refused"),
    (150, 1000, 100, "moved"), (600, 1000, 100, "moved"), (601, 1000, 100, "refused"),
    (101, 1000, 100, "moved"), (100, 1000, 100, "refused"), (99, 1000, 100, "refused"),
])
def test_sample_time_steps(t, last, cand, step):
    assert sample_time_step(t, last, cand, 500.0) == step


def test_rejected_summary_names_the_non_zero_kinds():
    assert rejected_summary(dict.fromkeys(REJECT_KINDS, 0)) == "none"
    assert rejected_summary({"attitude_value": 3, "quaternion": 0, "heartbeat": 1}) == "3 attitude value, 1 heartbeat"


@pytest.mark.parametrize("target, ours", [
    ((1, 191), True), ((0, 0), True), ((1, 0), True), ((0, 191), True),   # 0: not given (MAVLink 1)
    ((255, 190), False), ((1, 195), False), ((2, 191), False), ((255, 0), False), ((0, 190), False),
])
def test_a_command_ack_is_ours_only_when_it_names_our_system_and_component_or_none(target, ours):
    m = Msg(command=400, result=2, target_system=target[0], target_component=target[1])
    want = None if ours else Rejected("ack_not_ours", f"COMMAND_ACK of command 400 result 2 for {target[0]}/{target[1]}")
    assert check_command_ack_target(m, 1, 191) == want


# ----------------------------------------------------------------- the decoder
def test_a_sample_before_any_other_message_holds_the_defaults():
    d = StateDecoder(LIM)
    s = d.on_attitude(att(1000, 0.25, -0.5, 0.75, 1.25, -1.5, 1.75), rx_ns=42)
    assert type(s) is StateSample and s.seq == 1 and d.seq == 1
    assert (s.t_ms, s.t_s, s.rx_ns) == (1000, 1.0, 42) and d.t_s == 1.0
    assert s.euler == (0.25, -0.5, 0.75) and s.rates_frd == (1.25, -1.5, 1.75)
    assert s.quat_wxyz == euler_to_quat(0.25, -0.5, 0.75)
    assert (s.pos_ned, s.vel_ned, s.pos_t_s) == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), -1.0)
    assert s.motors == (0.0, 0.0, 0.0, 0.0) and math.isnan(s.motors_t_s)
    assert (s.armed, s.main_mode, s.sub_mode, s.system_status, s.landed_state) == (False, 0, 0, 0, 0)
    assert NO_HEARTBEAT == Heartbeat(False, 0, 0, 0) and list(d.events) == []


def test_a_sample_carries_the_latest_accepted_value_of_every_message():
    d = StateDecoder(LIM)
    assert d.on_local_position(pos(900, (1.5, -2.25, -3.0), (0.5, -0.25, 0.125))) is None
    assert d.on_local_position(pos(950, (99.0, 0.0, 0.0))) is False           # refused: the first stays
    assert d.on_actuator_output(Msg(actuator=[0.125, 0.25, 0.375, 0.5], time_usec=900_500)) is None
    assert d.on_actuator_output(Msg(actuator=[math.nan, 0.0, 0.0, 0.0], time_usec=950_000)) is False
    assert d.on_extended_sys_state(Msg(landed_state=2)) is None
    assert d.on_extended_sys_state(Msg(landed_state=9)) is False
    assert d.on_heartbeat(hb(main=6, armed=True, status=4)) is True
    assert d.on_heartbeat(hb(main=77)) is False
    assert d.on_heartbeat(hb(mav_type=mavlink.MAV_TYPE_GCS)) is None
    s = d.on_attitude(att(1000), rx_ns=7)
    assert (s.pos_ned, s.vel_ned, s.pos_t_s) == ((1.5, -2.25, -3.0), (0.5, -0.25, 0.125), 0.9)
    assert (s.motors, s.motors_t_s) == ((0.125, 0.25, 0.375, 0.5), 0.9005)
    assert (s.armed, s.main_mode, s.sub_mode, s.system_status, s.landed_state) == (True, 6, 0, 4, 2)
    assert d.on_local_position(pos(850)) is False                            # older than the one held
    assert d.rejected["position_value"] == 1 and d.rejected["position_time"] == 1
    assert d.rejected["actuator_value"] == d.rejected["landed_state"] == d.rejected["heartbeat"] == 1


def test_a_refused_attitude_makes_no_sample_and_the_first_refusal_of_a_kind_is_an_event():
    d = StateDecoder(LIM)
    d.on_attitude(att(1000), 0)
    assert d.on_attitude(att(1004, roll=2.0), 0) is False
    assert d.on_attitude(att(1008, roll=3.0), 0) is False
    assert d.rejected["attitude_value"] == 2 and d.seq == 1
    assert list(d.events) == [LinkEvent(1.0, "WARNING", "link: rejected attitude value: angles 2.0, 0.0, 0.0 rad "
                                                        "(further ones counted only)")]


def test_handler_errors_are_counted_and_the_first_three_and_every_thousandth_said():
    d = StateDecoder(LIM)
    for _ in range(2000):
        d.handler_error("ATTITUDE", ValueError("boom"))
    assert d.rejected["handler_error"] == 2000
    assert [e.text for e in d.events] == [f"link: ATTITUDE handler failed ({n}): ValueError: boom"
                                          for n in (1, 2, 3, 1000, 2000)]
    assert {e.level for e in d.events} == {"ERROR"}


def test_a_repeated_sample_time_is_no_new_sample_and_no_refusal():
    """A lockstep plant repeats its first sample until its partner answers (sitl_plant/sim.py):
    the same time again carries nothing new."""
    d = StateDecoder(LIM)
    assert d.on_attitude(att(60_000), 0).seq == 1
    assert d.on_attitude(att(60_000, 0.3), 0) is None
    assert (d.seq, d.repeats, d.att_candidate_ms, d.rejected["attitude_time"]) == (1, 1, None, 0)
    assert not d.events
    assert d.on_attitude(att(60_001), 0).seq == 2


def test_sample_times_backwards_or_jumping_are_refused_until_a_new_base_is_confirmed():
    d = StateDecoder(LIM)
    d.on_attitude(att(60_000), 0)
    assert d.on_attitude(att(59_999), 0) is False
    assert d.att_candidate_ms == 59_999
    assert d.on_attitude(att(100), 0) is False
    assert list(d.events)[-1].text == ("link: rejected attitude time: time_boot_ms 59999 after 60000 "
                                       "(further ones counted only)")
    s = d.on_attitude(att(600), 5)                                            # confirms 100
    assert s.t_ms == 600 and s.seq == 2 and d.rejected["attitude_time"] == 2
    assert d.att_t_ms == 600 and d.att_candidate_ms is None
    assert list(d.events)[-1] == LinkEvent(60.0, "WARNING", "link: ATTITUDE time base moved from 60000 ms to 600 ms")
    assert d.on_attitude(att(604), 0).seq == 3 and d.t_s == 0.604


def test_with_attitude_closing_the_quaternion_of_the_same_tick_goes_with_it_as_sent():
    d = StateDecoder(LIM)
    q = (0.9, 0.3, 0.3, 0.1)                                 # |q|^2 = 1.0: not normalised here
    assert d.on_attitude_quaternion(aq(1000, q, rates=(9.0, 0.0, 0.0)), 0) is None   # rates unchecked
    assert d.tick_quat == (1000, q) and d.seq == 0
    assert d.on_attitude(att(1000, 0.1), 0).quat_wxyz == q
    assert d.on_attitude(att(1004, 0.1), 0).quat_wxyz == euler_to_quat(0.1, 0.0, 0.0)   # another tick
    assert d.on_attitude_quaternion(aq(1008, (2.0, 0.0, 0.0, 0.0)), 0) is False
    assert d.tick_quat == (1000, q) and d.rejected["quaternion"] == 1


def test_with_attitude_quaternion_closing_attitude_is_validated_only():
    d = StateDecoder(LIM)
    d.sample_msg_id = AQ
    assert d.on_attitude(att(1000, 0.1), 0) is None and d.seq == 0
    assert d.on_attitude(att(1004, 5.0), 0) is False and d.rejected["attitude_value"] == 1


def test_attitude_quaternion_samples_are_normalised_with_euler_and_rates():
    d = StateDecoder(LIM)
    d.sample_msg_id = AQ
    q = (0.5 * 1.005, 0.1 * 1.005, 0.3 * 1.005, math.sqrt(1 - 0.35) * 1.005)
    s = d.on_attitude_quaternion(aq(2000, q, rates=(1.0, -2.0, 0.5)), rx_ns=9)
    k = 1.0 / math.sqrt(sum(c * c for c in q))
    assert s.quat_wxyz == (q[0] * k, q[1] * k, q[2] * k, q[3] * k)
    assert s.euler == euler_from_quat(*s.quat_wxyz) and s.rates_frd == (1.0, -2.0, 0.5)
    assert (s.t_ms, s.rx_ns, s.seq) == (2000, 9, 1)
    assert d.on_attitude_quaternion(aq(2004, rates=(0.0, 2.5, 0.0)), 0) is False
    assert list(d.events)[-1].text == ("link: rejected attitude value: rates 0.0, 2.5, 0.0 rad/s "
                                       "(further ones counted only)")
    d.on_attitude_quaternion(aq(100), 0)
    d.on_attitude_quaternion(aq(200), 0)
    assert list(d.events)[-1].text == "link: ATTITUDE_QUATERNION time base moved from 2000 ms to 200 ms"


def test_statustext_and_heartbeat_events_carry_the_last_sample_time():
    d = StateDecoder(LIM)
    assert d.on_statustext(Msg(severity=3, text="before")) is None
    d.on_heartbeat(hb(main=3))
    d.on_attitude(att(1500), 0)
    d.on_heartbeat(hb(main=6, armed=True))
    assert d.on_statustext(Msg(severity=9, text="bad")) is False
    assert list(d.events) == [
        LinkEvent(0.0, "ERROR", "autopilot: before"),
        LinkEvent(0.0, "INFO", "autopilot heartbeat: mode POSCTL, disarmed"),
        LinkEvent(1.5, "INFO", "mode POSCTL -> OFFBOARD"), LinkEvent(1.5, "INFO", "armed"),
        LinkEvent(1.5, "WARNING", "link: rejected statustext: severity 9 (further ones counted only)")]
    assert d.heartbeat == Heartbeat(True, 6, 0, 3)
