"""companion/offboard_sequence.py: the take-off/landing sequence as a pure state machine, stepped
by hand with vehicle and wall times, ACKs and vehicle flags, against hand-written sequences."""
import pytest

from companion.offboard_sequence import (NO_ACK, Log, OffboardSequence, Send, StartMission, Stop,
                                         arm_command, land_command, lockstep_wall_cap,
                                         offboard_command, realtime_wall_cap)

ACCEPTED, TEMP_REJECTED, DENIED = 0, 1, 2
DT = 0.004          # 250 Hz


class Driver:
    """Steps a sequence on a 250 Hz vehicle clock (wall clock = vehicle clock unless told), with
    the flags held here; `run` records every action with its tick's vehicle time."""

    def __init__(self, seq=None, **kw):
        self.seq = seq or OffboardSequence(0.5, 0.5, 3, 10.0, **kw)
        self.t = 0.0
        self.wall = 100.0
        self.first_t = 0.0
        self.armed = self.landed = True
        self.armed = False
        self.mission_done = False
        self.takeover = ""
        self.abort = False
        self.log = []

    def step(self, ack=None, sample=True, wall_dt=None):
        self.wall += DT if wall_dt is None else wall_dt
        if sample:
            self.t = round(self.t + DT, 6)
        out = self.seq.step(self.t if sample else None, self.wall, self.t - self.first_t,
                            self.armed, self.landed, self.mission_done, self.takeover,
                            self.abort, ack)
        self.log += [(self.t, a) for a in out]
        return list(out)

    def until(self, pred, max_steps=100_000, **kw):
        for _ in range(max_steps):
            out = self.step(**kw)
            if any(pred(a) for a in out):
                return out
        raise AssertionError("never happened")


def sends(out):
    return [a for a in out if isinstance(a, Send)]


def texts(out):
    return [a.text for a in out if isinstance(a, Log)]


def take_off(d):
    """Prestream, OFFBOARD accepted, arm accepted: -> the tick that started the mission."""
    out = d.until(lambda a: isinstance(a, Send))
    assert sends(out) == [offboard_command()]
    out = d.step(ack=ACCEPTED)
    assert texts(out) == ["OFFBOARD accepted"] and sends(out) == [arm_command(True)]
    out = d.step(ack=ACCEPTED)
    d.armed = True
    assert texts(out) == ["arm accepted; mission starts"] and StartMission() in out
    return out


def test_offboard_is_requested_once_prestream_s_of_vehicle_time_streamed_whatever_the_wall_clock():
    d = Driver()
    out = d.until(lambda a: isinstance(a, Send), wall_dt=5.0)   # a very slow lockstep plant
    assert d.t == pytest.approx(0.5)                 # 0.5 s of setpoints, in vehicle time
    assert out == [offboard_command()] and out[0].confirmation == 0
    assert offboard_command().params == (1, 6, 0) and offboard_command().command == 176


def test_the_whole_sequence_by_hand_take_off_mission_landed_disarm_stop():
    d = Driver()
    take_off(d)
    assert d.seq.armed and d.seq.state == "mission"
    for _ in range(1000):                            # the mission: nothing to do
        assert d.step() == []
    d.landed = False
    for _ in range(10):
        assert d.step() == []
    d.mission_done = True
    assert d.step() == []                            # done, but not yet on the ground
    d.landed = True
    out = d.step()
    assert out == [arm_command(False)]               # disarm, not forced
    out = d.step(ack=ACCEPTED)
    assert out == [Log("INFO", "disarmed"), Stop("mission complete")]
    assert not d.seq.armed and d.seq.done and d.seq.error == ""
    assert d.step() == []                            # finished: nothing more, ever


def test_each_command_goes_out_the_tick_its_condition_holds_and_its_ack_is_read_the_next():
    d = Driver()
    take_off(d)
    sent = [(t, a.name) for t, a in d.log if isinstance(a, Send)]
    assert sent == [(pytest.approx(0.5), "OFFBOARD"), (pytest.approx(0.504), "arm")]
    (t_start,) = [t for t, a in d.log if isinstance(a, StartMission)]
    assert t_start == pytest.approx(0.508)


def test_offboard_rejected_is_retried_retry_wait_s_later_then_accepted():
    d = Driver()
    d.until(lambda a: isinstance(a, Send))
    out = d.step(ack=TEMP_REJECTED)
    assert texts(out) == ["OFFBOARD rejected (result 1), retrying"] and not sends(out)
    t_rej = d.t
    out = d.until(lambda a: isinstance(a, Send))
    assert d.t - t_rej == pytest.approx(0.5) and sends(out) == [offboard_command()]
    out = d.step(ack=ACCEPTED)
    assert sends(out) == [arm_command(True)]


def test_offboard_refused_every_time_fails_after_retries_plus_one_requests():
    d = Driver()
    requests = 0
    while not d.seq.done:
        out = d.step()
        requests += len(sends(out))
        if sends(out):
            out = d.step(ack=DENIED)
    assert requests == 4
    assert d.seq.error == "autopilot refused OFFBOARD (result 2)"
    assert d.log[-1][1] == Stop("autopilot refused OFFBOARD (result 2)")


def test_an_unanswered_command_is_resent_with_rising_confirmation_then_fails():
    d = Driver()
    d.until(lambda a: isinstance(a, Send))
    t0 = d.t
    resends = []
    while not d.seq.done:
        for a in d.step():
            if isinstance(a, Send):
                resends.append((round(d.t - t0, 3), a.confirmation))
    assert resends == [(0.5, 1), (1.0, 2), (1.5, 3)]          # every ack_timeout_s of vehicle time
    assert d.seq.error == "no COMMAND_ACK for command 176 after 4 tries (0.5 s each)"
    assert round(d.t - t0, 3) == 2.0


def test_ack_timeouts_count_vehicle_time_not_a_slow_wall_clock():
    d = Driver()
    d.until(lambda a: isinstance(a, Send))
    for _ in range(100):                    # 0.4 s vehicle while 100 s of wall time pass
        assert d.step(wall_dt=1.0) == []
    out = d.step(ack=ACCEPTED, wall_dt=1.0)
    assert sends(out) == [arm_command(True)]


def test_a_dead_link_ends_on_the_wall_cap_without_samples():
    d = Driver()
    d.until(lambda a: isinstance(a, Send))
    n = 0
    while not d.seq.done:                   # no sample: vehicle time stands still
        d.step(sample=False, wall_dt=0.1)
        n += 1
    # 4 tries, each capped at lockstep_wall_cap(0.5) = 7.5 wall s
    assert n * 0.1 == pytest.approx(4 * lockstep_wall_cap(0.5), abs=0.5)
    assert d.seq.error.startswith("no COMMAND_ACK for command 176")


def test_realtime_wall_cap_is_the_wait_itself():
    assert realtime_wall_cap(0.5) == 0.5 and lockstep_wall_cap(0.5) == 7.5
    d = Driver(wall_cap=realtime_wall_cap)
    d.until(lambda a: isinstance(a, Send))
    n = 0
    while not d.seq.done:
        d.step(sample=False, wall_dt=0.01)
        n += 1
    assert n * 0.01 == pytest.approx(2.0, abs=0.02)       # 4 x 0.5 s, as command_long on the wall


def test_no_samples_at_all_fails_after_the_no_samples_wall_time():
    d = Driver()
    injected_ticks = 0                      # the Driver's own clock, 1 s per tick (no real time)
    while not d.seq.done:
        d.step(sample=False, wall_dt=1.0)
        injected_ticks += 1
    assert d.seq.error == "no state samples: could not stream setpoints before OFFBOARD"
    assert 59 <= injected_ticks <= 61


def test_arm_refused_fails_the_flight():
    d = Driver()
    d.until(lambda a: isinstance(a, Send))
    d.step(ack=ACCEPTED)
    out = d.step(ack=TEMP_REJECTED)
    assert out == [Log("ERROR", "autopilot refused to arm (result 1)"),
                   Stop("autopilot refused to arm (result 1)")]
    assert not d.seq.armed


def run_for(d, seconds):
    """Step `seconds` of vehicle time; every action, in order."""
    out = []
    for _ in range(int(round(seconds / DT))):
        out += d.step()
    return out


def test_mission_done_but_never_down_is_said_once_and_never_disarms_in_the_air():
    d = Driver()
    take_off(d)
    d.landed = False
    d.mission_done = True
    out = run_for(d, 10.0 + 2 * DT)                  # past disarm_timeout_s (10 s)
    assert logs(out) == [("ERROR", "mission done but not down after 10 s: no disarm in the air; "
                                   "waiting for touchdown")]
    out = run_for(d, 100.0)                          # still descending: nothing sent, ever
    assert out == [] and d.seq.state == "wait_landed" and not d.seq.done
    d.landed = True                                  # down: the ordinary disarm, not forced
    assert d.step() == [arm_command(False)] and arm_command(False).params == (0.0, 0.0)
    assert d.step(ack=ACCEPTED) == [Log("INFO", "disarmed"), Stop("mission complete")]


def test_mission_done_and_the_autopilot_disarms_by_itself_ends_the_flight_without_a_command():
    d = Driver()
    take_off(d)
    d.landed, d.mission_done = False, True
    d.step()
    d.armed = False                                  # COM_DISARM_LAND: the autopilot disarmed it
    assert d.step() == [Log("INFO", "the autopilot landed and disarmed"), Stop("mission complete")]
    assert not d.seq.armed


def test_abort_in_the_air_lands_with_auto_land_then_disarms_on_touchdown():
    d = Driver()
    take_off(d)
    d.landed = False
    d.step()
    d.abort = True
    out = d.step()
    assert out == [land_command()] and land_command().params == (1, 4, 6)
    out = d.step(ack=ACCEPTED)
    assert out == [Log("WARNING", "interrupted: AUTO.LAND accepted, waiting for touchdown")]
    for _ in range(500):
        assert d.step() == []
    d.landed = True
    out = d.step()
    assert out == [arm_command(False)]
    out = d.step(ack=ACCEPTED)
    assert out == [Log("INFO", "disarmed"), Stop("interrupted")]


def test_abort_with_auto_land_refused_stops_so_the_offboard_loss_failsafe_lands():
    d = Driver()
    take_off(d)
    d.landed = False
    d.abort = True
    d.step()
    out = d.step(ack=DENIED)
    assert texts(out) == ["interrupted: AUTO.LAND refused (2); stopping setpoints so the autopilot's "
                          "offboard-loss failsafe lands"] and out[-1] == Stop("interrupted")


def test_abort_before_arming_just_stops_and_on_the_ground_disarms():
    d = Driver()
    d.step()
    d.abort = True
    assert d.step() == [Stop("interrupted")]
    d = Driver()
    take_off(d)
    d.abort = True                      # armed, still on the ground
    out = d.step()
    assert out == [arm_command(False)]


def test_abort_while_a_command_is_outstanding_waits_for_its_answer_first():
    d = Driver()
    d.until(lambda a: isinstance(a, Send))
    d.step(ack=ACCEPTED)                # arm sent
    d.abort = True
    assert d.step() == []               # the arm's ACK is not in yet
    out = d.step(ack=ACCEPTED)          # armed after all: land it (on the ground: disarm)
    assert StartMission() in out and out[-1] == arm_command(False)


def test_takeover_sends_nothing_and_ends_when_the_autopilot_has_disarmed():
    d = Driver()
    take_off(d)
    d.landed = False
    d.takeover = "failsafe: autopilot switched to AUTO.LAND"
    for _ in range(100):
        assert d.step() == []
    d.abort = True                      # Ctrl-C during the failsafe: still no command
    out = d.step()
    assert texts(out) == ["interrupted during the autopilot's failsafe: it keeps the vehicle; "
                          "waiting for it to land and disarm"] and not sends(out)
    for _ in range(100):
        assert not sends(d.step())
    d.landed, d.armed = True, False
    out = d.step()
    assert out == [Log("INFO", "autopilot landed and disarmed after the failsafe"),
                   Stop("failsafe: autopilot switched to AUTO.LAND")]
    assert not sends([a for _, a in d.log if d.log.index((_, a)) > 3])


def test_a_failsafe_after_the_mission_ends_before_touchdown_is_a_takeover_not_a_forced_disarm():
    # the mission is done, the vehicle still descending (wait_landed), then the autopilot takes
    # over: the sequence must not disarm it, least of all force it after disarm_timeout_s (10 s)
    d = Driver()
    take_off(d)
    d.landed = False
    d.mission_done = True
    for _ in range(250):                 # 1 s of waiting for "landed"
        assert d.step() == []
    assert d.seq.state == "wait_landed"
    d.takeover = "failsafe: autopilot switched to AUTO.LAND"
    for _ in range(30 * 250):            # 30 s: three disarm timeouts, no command at all
        assert d.step() == []
    assert d.seq.state == "takeover" and d.seq.armed
    d.landed, d.armed = True, False
    assert d.step() == [Log("INFO", "autopilot landed and disarmed after the failsafe"),
                        Stop("failsafe: autopilot switched to AUTO.LAND")]
    assert not any(isinstance(a, Send) and a == arm_command(False, True) for _, a in d.log)


def test_takeover_landed_but_still_armed_after_the_timeout_is_disarmed():
    d = Driver()
    take_off(d)
    d.takeover = "failsafe: x"
    out = d.until(lambda a: isinstance(a, Send))
    assert texts(out) == ["landed after the failsafe but still armed: disarming"]
    assert sends(out) == [arm_command(False)]
    assert d.step(ack=ACCEPTED)[-1] == Stop("failsafe: x")


def test_a_disarm_without_answer_is_reported_and_the_flight_still_ends():
    d = Driver()
    take_off(d)
    d.mission_done = True
    d.step()                            # landed: disarm sent
    out = d.until(lambda a: isinstance(a, Stop))
    assert texts(out) == ["disarm: no COMMAND_ACK for command 400 after 4 tries (0.5 s each)"]
    assert out[-1] == Stop("mission complete") and d.seq.armed


def test_the_same_inputs_give_the_same_actions():
    def run():
        d = Driver()
        take_off(d)
        d.landed = False
        for i in range(300):
            d.abort = i > 200
            d.step(ack=ACCEPTED if i == 202 else None, wall_dt=0.001 * (i % 7))
        return d.log
    assert run() == run()


def test_the_commands_carry_px4s_numbers():
    # common.xml: MAV_CMD_DO_SET_MODE 176 (param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1, param2 the
    # PX4 main mode, param3 the sub mode: px4_custom_mode.h OFFBOARD 6, AUTO 4 / LAND 6);
    # MAV_CMD_COMPONENT_ARM_DISARM 400 (param1 1 arm / 0 disarm, param2 21196 forces)
    assert offboard_command() == Send("OFFBOARD", 176, (1, 6, 0), 0)
    assert land_command() == Send("AUTO.LAND", 176, (1, 4, 6), 0)
    assert arm_command(True) == Send("arm", 400, (1.0, 0.0), 0)
    assert arm_command(False) == Send("disarm", 400, (0.0, 0.0), 0)
    assert arm_command(False, force=True) == Send("disarm", 400, (0.0, 21196.0), 0)
    assert arm_command(True, force=True) == Send("arm", 400, (1.0, 21196.0), 0)


def logs(out):
    return [(a.level, a.text) for a in out if isinstance(a, Log)]


def test_each_outcome_is_logged_at_its_level():
    d = Driver()                                     # rejected, then accepted, armed
    d.until(lambda a: isinstance(a, Send))
    assert logs(d.step(ack=TEMP_REJECTED)) == [("WARNING", "OFFBOARD rejected (result 1), retrying")]
    d.until(lambda a: isinstance(a, Send))
    assert logs(d.step(ack=ACCEPTED)) == [("INFO", "OFFBOARD accepted")]
    d.armed = True
    assert logs(d.step(ack=ACCEPTED)) == [("INFO", "arm accepted; mission starts")]
    assert d.seq.state == "mission" and not d.seq.done

    d = Driver()                                     # mission over and down, disarm refused
    take_off(d)
    d.mission_done = True
    out = d.step()
    assert sends(out) == [arm_command(False)] and d.seq.state == "disarming"
    out = d.step(ack=DENIED)
    assert logs(out) == [("ERROR", "disarm refused (result 2)")] and out[-1] == Stop("mission complete")
    assert d.seq.armed and d.seq.done and d.seq.state == "done"

    d = Driver()                                     # abort, AUTO.LAND refused
    take_off(d)
    d.landed, d.abort = False, True
    d.step()
    assert d.seq.state == "land_request"
    assert logs(d.step(ack=DENIED))[0][0] == "ERROR"

    d = Driver()                                     # abort, AUTO.LAND unanswered
    take_off(d)
    d.landed, d.abort = False, True
    out = d.until(lambda a: isinstance(a, Stop))
    assert logs(out) == [("ERROR", "interrupted: AUTO.LAND refused (no answer: no COMMAND_ACK for "
                                   "command 176 after 4 tries (0.5 s each)); stopping setpoints so "
                                   "the autopilot's offboard-loss failsafe lands")]
    assert out[-1] == Stop("interrupted")

    d = Driver()                                     # abort, AUTO.LAND accepted
    take_off(d)
    d.landed, d.abort = False, True
    d.step()
    d.step(ack=ACCEPTED)
    assert d.seq.state == "landing"

    d = Driver()                                     # the failsafe that never lands
    take_off(d)
    d.landed, d.takeover = False, "failsafe: y"
    assert d.step() == []
    d.abort = True
    assert logs(d.step())[0][0] == "WARNING"
    out = d.until(lambda a: isinstance(a, Stop))
    assert logs(out)[-1][0] == "ERROR" and "did not land and disarm in" in logs(out)[-1][1]
    assert out[-1] == Stop("failsafe: y") and not sends(out)

    d = Driver()                                     # the failsafe landed but left it armed
    take_off(d)
    d.takeover = "failsafe: x"
    out = d.until(lambda a: isinstance(a, Send))
    assert logs(out) == [("WARNING", "landed after the failsafe but still armed: disarming")]

    d = Driver()                                     # a disarm without answer
    take_off(d)
    d.mission_done = True
    d.step()
    out = d.until(lambda a: isinstance(a, Stop))
    assert logs(out) == [("ERROR", "disarm: no COMMAND_ACK for command 400 after 4 tries (0.5 s each)")]


# ---------------------------------------------------------------- fifth pass (issue 12): the survivors
def test_the_state_names_through_a_take_off_a_rejection_and_a_failure():
    d = Driver()
    assert d.seq.state == "prestream"
    d.until(lambda a: isinstance(a, Send))
    assert d.seq.state == "offboard"                 # DO_SET_MODE outstanding
    d.step(ack=TEMP_REJECTED)
    assert d.seq.state == "offboard_retry"
    d.until(lambda a: isinstance(a, Send))
    assert d.seq.state == "offboard"
    d.step(ack=ACCEPTED)
    assert d.seq.state == "arming"                   # the arm outstanding
    d.step(ack=DENIED)
    assert (d.seq.state, d.seq.done) == ("failed", True)


def test_fail_from_the_shell_ends_the_sequence_with_its_text():
    d = Driver()
    d.until(lambda a: isinstance(a, Send))           # OFFBOARD outstanding; the shell's send raised
    text = "link error: OFFBOARD not sent: [Errno 101] Network is unreachable"
    assert d.seq.fail(text) == [Log("ERROR", text), Stop(text)]
    assert (d.seq.error, d.seq.state, d.seq.done) == (text, "failed", True)
    assert d.step(ack=ACCEPTED) == [] and d.step() == []      # an ACK after it changes nothing


def test_an_unanswered_arm_fails_naming_command_400():
    d = Driver()
    d.until(lambda a: isinstance(a, Send))
    assert sends(d.step(ack=ACCEPTED)) == [arm_command(True)]
    out = d.until(lambda a: isinstance(a, Stop))     # never answered: resent 3 times, then fails
    text = "no COMMAND_ACK for command 400 after 4 tries (0.5 s each)"
    assert out == [Log("ERROR", text), Stop(text)]
    assert d.seq.error == text and d.seq.state == "failed" and not d.seq.armed


def test_abort_armed_on_the_ground_disarms_and_ends_interrupted():
    d = Driver()
    take_off(d)
    d.abort = True                                   # armed, landed (never took off)
    assert d.step() == [arm_command(False)]
    assert d.step(ack=ACCEPTED) == [Log("INFO", "disarmed"), Stop("interrupted")]


def test_abort_while_offboard_is_being_retried_stops_at_once():
    d = Driver()
    d.until(lambda a: isinstance(a, Send))
    d.step(ack=TEMP_REJECTED)                        # waiting retry_wait_s before the next request
    d.abort = True
    assert d.step() == [Stop("interrupted")]         # not armed: nothing to land, no new request
    assert d.seq.state == "done"
    assert all(d.step() == [] for _ in range(200))


def test_abort_while_waiting_for_landed_after_the_mission_lands_with_auto_land():
    d = Driver()
    take_off(d)
    d.landed, d.mission_done = False, True
    assert d.step() == [] and d.seq.state == "wait_landed"
    d.abort = True
    assert d.step() == [land_command()]


def test_abort_of_a_vehicle_armed_in_the_air_before_our_arm_lands_it():
    # the sample says armed and flying (armed by someone else) while we still prestream:
    # _land goes by the sample's armed flag too, not only our own
    d = Driver()
    d.armed, d.landed = True, False
    d.step()
    d.abort = True
    assert d.step() == [land_command()]
    assert not d.seq.armed


def test_mission_done_while_landed_disarms_that_very_tick():
    d = Driver()
    take_off(d)
    d.step()
    d.mission_done = True                            # on the ground already ("landed")
    assert d.step() == [arm_command(False)] and d.seq.state == "disarming"


def test_auto_land_not_down_after_the_default_60_s_says_so_and_keeps_waiting_without_a_disarm():
    d = Driver()
    take_off(d)
    d.landed, d.abort = False, True
    assert d.step() == [land_command()]
    d.step(ack=ACCEPTED)
    t_accepted = d.t
    out = d.until(lambda a: isinstance(a, Log))
    assert d.t - t_accepted == pytest.approx(60.0, abs=DT)      # land_timeout_s default
    assert out == [Log("ERROR", "AUTO.LAND: not down 60 s after the request: no disarm in the air; "
                                "waiting for touchdown")]
    assert run_for(d, 200.0) == [] and not d.seq.done           # a 51 m descent takes longer
    d.landed = True
    assert d.step() == [arm_command(False)]
    assert d.step(ack=ACCEPTED) == [Log("INFO", "disarmed"), Stop("interrupted")]


def test_a_failsafe_that_never_lands_ends_after_the_default_120_s():
    d = Driver()
    take_off(d)
    d.landed, d.takeover = False, "failsafe: autopilot switched to AUTO.RTL"
    assert d.step() == [] and d.seq.state == "takeover"
    t_takeover = d.t
    out = d.until(lambda a: isinstance(a, Stop))
    assert d.t - t_takeover == pytest.approx(120.0, abs=DT)     # takeover_timeout_s default
    assert out == [Log("ERROR", "the autopilot's failsafe did not land and disarm in 120 s"),
                   Stop("failsafe: autopilot switched to AUTO.RTL")]


def test_the_autopilot_disarming_after_a_failsafe_clears_armed():
    d = Driver()
    take_off(d)
    d.landed, d.takeover = False, "failsafe: x"
    d.step()
    assert d.seq.armed                               # still ours until the autopilot disarms
    d.landed, d.armed = True, False
    assert d.step()[-1] == Stop("failsafe: x")
    assert not d.seq.armed


def _raw_step(seq, t, wall, ack=None):
    """One step with vehicle time t (None: no sample), nothing streamed, on the ground."""
    return list(seq.step(t, wall, 0.0, False, True, False, "", False, ack))


def test_a_dead_link_from_the_start_resends_and_retries_on_exact_wall_seconds():
    # prestream_s 0 (allowed: >= 0): OFFBOARD goes out on the first iteration, before any sample.
    # The wall steps are exact binary fractions, so "after 0.5 s" is an exact edge: a wait of
    # 0.5 s ends on the step where 0.5 s have passed, as the vehicle-time waits do (>=).
    seq = OffboardSequence(0.0, 0.5, 3, 10.0, wall_cap=realtime_wall_cap)
    assert _raw_step(seq, None, 0.0) == [offboard_command()]
    for w in (0.125, 0.25, 0.375):
        assert _raw_step(seq, None, w) == []
    assert _raw_step(seq, None, 0.5) == [Send("OFFBOARD", 176, (1, 6, 0), 1)]   # the resend, whole
    out = _raw_step(seq, None, 0.625, ack=TEMP_REJECTED)
    assert texts(out) == ["OFFBOARD rejected (result 1), retrying"] and seq.state == "offboard_retry"
    for w in (0.75, 0.875, 1.0):                     # the retry wait runs on the wall cap alone
        assert _raw_step(seq, None, w) == []
    assert _raw_step(seq, None, 1.125) == [offboard_command()]   # retry_wait_s = 0.5 s after


def test_a_retry_wait_begun_before_any_sample_counts_from_the_first_sample():
    seq = OffboardSequence(0.0, 0.5, 3, 10.0, wall_cap=realtime_wall_cap)
    assert _raw_step(seq, None, 0.0) == [offboard_command()]
    _raw_step(seq, None, 0.125, ack=TEMP_REJECTED)   # the wait starts without a vehicle time
    assert _raw_step(seq, 10.0, 0.25) == []          # the first sample: vehicle time 10 s
    assert _raw_step(seq, 10.25, 0.375) == []
    assert _raw_step(seq, 10.5, 0.5) == [offboard_command()]      # 0.5 vehicle s after it


def test_a_command_sent_before_the_first_sample_times_out_on_vehicle_time_once_samples_flow():
    # defect found working the survivor at _waited_out's `_wait_t = self._t`: a command sent
    # without a vehicle time (prestream_s 0, first iteration) was never resent nor failed while
    # samples flowed, since its vehicle timeout had no start and the wall cap counts only
    # sample-less steps: an unanswered OFFBOARD hung the take-off for ever
    seq = OffboardSequence(0.0, 0.5, 3, 10.0, wall_cap=realtime_wall_cap)
    assert _raw_step(seq, None, 0.0) == [offboard_command()]
    resent = []
    for i in range(1, 1001):                          # 4 s of samples at 250 Hz, from t = 10 s
        t = round(10.0 + (i - 1) * DT, 6)
        for a in _raw_step(seq, t, i * DT):
            resent.append((t, a))
        if seq.done:
            break
    # the first sample (t = 10 s) starts the command's vehicle clock: resent every 0.5 s
    assert [(pytest.approx(t), a.confirmation) for t, a in resent if isinstance(a, Send)] == \
        [(10.5, 1), (11.0, 2), (11.5, 3)]
    assert seq.error == "no COMMAND_ACK for command 176 after 4 tries (0.5 s each)" and t == pytest.approx(12.0)
