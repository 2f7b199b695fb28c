"""companion/sequencers.py OffboardSequencer: the thin shell between the pure sequence
(companion/offboard_sequence.py) and the link and loop: what it sends (command, params,
confirmation), which ACK it feeds back, which vehicle flags it reads, and what it does with the
sequence's log lines, mission start and stop. A recording link and loop stand in for the real
ones; every expected value is written by hand."""
import threading
from types import SimpleNamespace

from conftest import FakeTime

from companion.config import load_config
import companion.sequencers as sequencers_module
from companion.flightlog.events import PILOT_END
from companion.link import LinkError
from companion.sequencers import OffboardSequencer, PilotSequencer

DT = 0.004


class Pending:
    def __init__(self, command):
        self.command, self.result, self.answered = command, None, False

    def answer(self, result):
        self.result, self.answered = result, True


class RecordingLink:
    def __init__(self):
        self.sent, self.forgotten, self.fail_next = [], [], None

    def send_command(self, command, params, confirmation):
        if self.fail_next:
            raise self.fail_next
        p = Pending(command)
        self.sent.append((command, tuple(params), confirmation, p))
        return p

    def forget(self, p):
        self.forgotten.append(p)


class RecordingLoop:
    def __init__(self):
        self.last_sample = None
        self.streamed_s = 0.0
        self.mission_done, self.abort_requested = threading.Event(), threading.Event()
        self.takeover = ""
        self.events, self.stops, self.starts = [], [], 0
        self.sequencer = None

    @property
    def down(self):              # the loop's touchdown decision: here the sample's landed flag
        return self.last_sample is not None and self.last_sample.landed

    def _event(self, t, level, text):
        self.events.append((t, level, text))

    def start_mission(self):
        self.starts += 1

    def stop(self, reason):
        self.stops.append(reason)


def rig(mode="lockstep"):
    link, loop = RecordingLink(), RecordingLoop()
    seq = OffboardSequencer(link, loop, load_config(None, {"loop.mode": mode})).start()
    state = {"t": 0.0, "armed": False, "landed": True}

    def tick():
        state["t"] = round(state["t"] + DT, 6)
        s = SimpleNamespace(t_s=state["t"], armed=state["armed"], landed=state["landed"])
        loop.last_sample = s
        loop.streamed_s = state["t"]
        seq.tick(s)
    return link, loop, seq, state, tick


def test_offboard_then_arm_then_mission_then_disarm_through_the_link():
    link, loop, seq, state, tick = rig()
    assert loop.sequencer is seq
    while not link.sent:
        tick()
    assert state["t"] == 0.5                                    # link.offboard_prestream_s of vehicle time
    assert [s[:3] for s in link.sent] == [(176, (1, 6, 0), 0)]
    link.sent[0][3].answer(0)
    tick()                                                      # the ACK is read: arm goes out
    assert loop.events == [(0.504, "INFO", "OFFBOARD accepted")]
    assert link.forgotten == [link.sent[0][3]]                  # the answered command is let go
    assert [s[:3] for s in link.sent[1:]] == [(400, (1.0, 0.0), 0)]
    link.sent[1][3].answer(0)
    state["armed"] = True
    tick()
    assert loop.starts == 1 and loop.events[-1] == (0.508, "INFO", "arm accepted; mission starts")
    state["landed"] = False
    for _ in range(10):
        tick()
    loop.mission_done.set()
    for _ in range(10):                                         # in the air: no disarm (reads `landed`)
        tick()
    assert len(link.sent) == 2
    state["landed"] = True
    tick()
    assert [s[:3] for s in link.sent[2:]] == [(400, (0.0, 0.0), 0)]
    link.sent[2][3].answer(0)
    tick()
    assert loop.events[-1][1:] == ("INFO", "disarmed") and loop.stops == ["mission complete"]
    assert not seq.armed and seq.error == ""


def test_a_resend_forgets_the_unanswered_command_and_counts_its_confirmation():
    link, loop, seq, state, tick = rig()
    while not link.sent:
        tick()
    first = link.sent[0][3]
    for _ in range(125):                                        # link.command_timeout_s = 0.5 s
        tick()
    assert [(c, conf) for c, _, conf, _ in link.sent] == [(176, 0), (176, 1)]
    assert link.forgotten == [first]
    link.sent[1][3].answer(1)                                   # TEMPORARILY_REJECTED
    tick()
    assert loop.events[-1][1:] == ("WARNING", "OFFBOARD rejected (result 1), retrying")


def test_a_link_error_on_send_fails_the_flight_with_the_reason():
    link, loop, seq, state, tick = rig()
    link.fail_next = LinkError("socket closed")
    while not loop.stops:
        tick()
    assert loop.stops == ["link error: OFFBOARD not sent: socket closed"]
    assert loop.events[-1][1] == "ERROR" and "socket closed" in loop.events[-1][2]
    assert seq.error == "link error: OFFBOARD not sent: socket closed"


def test_no_sample_ticks_keep_the_vehicle_time_still():
    link, loop, seq, state, tick = rig()
    tick()
    for _ in range(1000):                                       # a dead link: only the wall cap runs
        seq.tick(None)
    assert link.sent == [] and loop.stops == []


def test_a_dead_links_wall_cap_is_the_ack_timeout_in_realtime_and_5_v_plus_5_s_in_lockstep(monkeypatch):
    """No sample after OFFBOARD went out (vehicle time stands still): the resend comes after
    wall_cap(command_timeout_s 0.5 s) wall seconds: 0.5 s in realtime, 5 x 0.5 + 5 = 7.5 s in
    lockstep (companion/offboard_sequence.py), here in 0.25 s steps of the wall clock."""
    for mode, resend_after in (("realtime", 2), ("lockstep", 30)):
        clock = FakeTime(mono_ns=100_000_000_000)
        monkeypatch.setattr(sequencers_module, "time", clock)
        link, loop, seq, state, tick = rig(mode)
        while not link.sent:
            tick()
        n = 0
        while len(link.sent) == 1 and n < 100:
            clock.mono_ns += 250_000_000
            seq.tick(None)
            n += 1
        assert n == resend_after, mode
        assert [(c, conf) for c, _, conf, _ in link.sent] == [(176, 0), (176, 1)]


class PilotLoop(RecordingLoop):
    def __init__(self):
        super().__init__()
        self.stop_requested = threading.Event()
        self.end_reason = ""

    def stop(self, reason):
        super().stop(reason)
        self.end_reason = self.end_reason or reason
        self.stop_requested.set()


def pilot_rig():
    link, loop = RecordingLink(), PilotLoop()
    seq = PilotSequencer(link, loop, load_config(None))
    return link, loop, seq


def test_the_pilots_sequencer_says_it_waits_for_the_pilot_and_ends_at_the_disarm():
    link, loop, seq = pilot_rig()
    assert seq.start() is seq and loop.sequencer is seq
    assert loop.events == [(0.0, "INFO", "flight.autonomous off: waiting for the pilot to arm and select "
                                         "OFFBOARD; no mode or arming command will be sent")]
    seq.tick(None)                                             # no sample yet: nothing
    loop.last_sample = SimpleNamespace(t_s=1.0, armed=False)
    seq.tick(loop.last_sample)                                 # disarmed before arming: waits
    assert loop.stops == [] and not seq.armed
    loop.last_sample = SimpleNamespace(t_s=2.0, armed=True)
    seq.tick(loop.last_sample)
    assert seq.armed and loop.stops == []
    loop.last_sample = SimpleNamespace(t_s=3.0, armed=False)   # the pilot (or the autopilot) disarmed
    seq.tick(loop.last_sample)
    seq.tick(loop.last_sample)                                 # stopping: said once
    assert loop.stops == [PILOT_END] and link.sent == []       # never a command


def test_an_abort_ends_a_pilots_flight_on_the_ground_and_only_warns_in_the_air():
    link, loop, seq = pilot_rig()
    loop.last_sample = SimpleNamespace(t_s=1.0, armed=False)
    loop.end_reason = "interrupted (Ctrl-C)"
    loop.abort_requested.set()
    seq.tick(loop.last_sample)
    assert loop.stops == ["interrupted (Ctrl-C)"]
    link, loop, seq = pilot_rig()
    loop.last_sample = SimpleNamespace(t_s=5.0, armed=True)
    loop.end_reason = "duration reached"
    loop.abort_requested.set()
    seq.tick(loop.last_sample)
    seq.tick(loop.last_sample)
    assert loop.stops == [] and link.sent == []
    assert loop.events == [(5.0, "WARNING", "duration reached: the pilot has the vehicle (no mode is switched "
                                            "by the companion); the flight ends when it is disarmed")]


def in_the_mission():
    """rig() taken through OFFBOARD and arm (both ACCEPTED) to the mission, in the air."""
    link, loop, seq, state, tick = rig()
    while not link.sent:
        tick()
    link.sent[0][3].answer(0)
    tick()
    link.sent[1][3].answer(0)
    state["armed"], state["landed"] = True, False
    tick()                                                      # the mission starts
    assert loop.starts == 1
    return link, loop, seq, state, tick


def test_after_the_autopilots_failsafe_the_sequencer_waits_for_its_disarm():
    link, loop, seq, state, tick = in_the_mission()
    loop.takeover = "failsafe: autopilot switched to AUTO.LAND"
    for _ in range(10):                                         # armed, the autopilot lands it
        tick()
    assert loop.stops == [] and len(link.sent) == 2             # no command to the autopilot
    state["armed"], state["landed"] = False, True
    tick()
    assert loop.events[-1][1:] == ("INFO", "autopilot landed and disarmed after the failsafe")
    assert loop.stops == ["failsafe: autopilot switched to AUTO.LAND"] and len(link.sent) == 2


def test_without_any_sample_the_failure_is_logged_at_vehicle_time_zero(monkeypatch):
    clock = FakeTime(mono_ns=100_000_000_000)
    monkeypatch.setattr(sequencers_module, "time", clock)
    link, loop, seq, state, tick = rig()
    for _ in range(3):                                          # 60 s of wall time without a sample
        seq.tick(None)
        clock.mono_ns += 30_000_000_000
    why = "no state samples: could not stream setpoints before OFFBOARD"
    assert loop.stops == [why] and loop.events == [(0.0, "ERROR", why)] and link.sent == []


def test_an_abort_during_the_mission_sends_auto_land():
    link, loop, seq, state, tick = in_the_mission()
    loop.abort_requested.set()                                  # Ctrl-C or the duration reached
    tick()
    # DO_SET_MODE: custom mode, PX4 main mode AUTO (4), sub mode LAND (6)
    assert [s[:3] for s in link.sent[2:]] == [(176, (1, 4, 6), 0)]


def test_an_abort_before_arming_ends_as_interrupted_and_in_the_air_without_a_sample_at_zero():
    link, loop, seq = pilot_rig()
    loop.last_sample = SimpleNamespace(t_s=1.0, armed=False)
    loop.abort_requested.set()
    seq.tick(loop.last_sample)
    assert loop.stops == ["interrupted"]                        # no end reason given: "interrupted"
    link, loop, seq = pilot_rig()
    seq.armed, loop.end_reason = True, "interrupted (Ctrl-C)"
    seq.finish_after_abort()                                    # no sample yet: vehicle time 0
    assert loop.events[-1][:2] == (0.0, "WARNING")
