"""companion/loop.py FlightLoop, the shell around the pure tick (companion/flight_tick.py, tested
directly in test_flight_tick.py): what it sends and logs per step, how it applies the tick's
events, the step's timing, the hold and the resend, run() with its pacers and link watch. The
fakes (a link that records each Setpoint, a writer that records every call, a clock whose
values the test sets) are tests/conftest.py's, so the figures are exact hand values."""
import math

import pytest
from conftest import FakeLink, FakeTime, RecordingWriter, air, sample

import companion.loop as loop_module
from companion.config import build_control_params, parse_config
from companion.control import Mission, PositionController, make_attitude_controller
from companion.link import LinkEvent
from companion.loop import FlightLoop, LockstepPacer
from companion.mav import mavlink
from companion.setpoint import Setpoint

THRUST_MAX_N = 480.0          # default.yaml vehicle: 4 x 120 N
ZERO3 = (0.0, 0.0, 0.0)


def make(controller="adrc", autonomous=True, link=None, **over):
    cfg = parse_config({}, {"controller.name": controller, "loop.rate_hz": 250, **over})
    p = build_control_params(cfg)
    ctl = None if controller == "px4" else make_attitude_controller(controller, p)
    w = RecordingWriter()
    lp = FlightLoop(link or FakeLink(), ctl, PositionController(p), Mission.hover_step(), w, cfg,
                    autonomous=autonomous)
    return lp, w


# ----------------------------------------------------------------- the step's clock
def test_step_timing_compute_period_and_missed_deadlines(monkeypatch):
    lp, w = make(**{"loop.deadline_fraction": 1.0})          # deadline 4 ms at 250 Hz
    monkeypatch.setattr(loop_module, "time", FakeTime(3_000_000))   # 3 ms per clock read
    lp.step(sample(1, 1000))
    lp.step(sample(2, 1004))
    # each step reads the clock twice: compute 3 ms, steps 6 ms apart; the first has no period
    assert w.of("timing") == [(1.0, 0.0, pytest.approx(0.003), 0), (1.004, pytest.approx(0.006), pytest.approx(0.003), 0)]
    monkeypatch.setattr(loop_module, "time", FakeTime(5_000_000))   # 5 ms > 4 ms: missed
    lp.step(sample(3, 1008))
    lp.step(sample(4, 1012))
    assert lp.missed == 2 and [a[3] for a in w.of("timing")] == [0, 0, 1, 2]
    assert lp.steps == 4 and lp.compute_s == pytest.approx([0.003, 0.003, 0.005, 0.005])
    monkeypatch.setattr(loop_module, "time", FakeTime(4_000_000))   # exactly the deadline: on time
    lp.step(sample(5, 1016))
    assert lp.missed == 2


def test_the_loop_params_are_the_configs_values():
    from companion.config import LoopParams, build_loop_params
    cfg = parse_config({}, {"loop.mode": "realtime", "loop.deadline_fraction": 0.5, "link.sample_timeout_s": 0.75,
                            "link.link_loss_s": 2.5, "link.offboard_prestream_s": 1.25,
                            "link.command_timeout_s": 0.25, "link.command_retries": 5,
                            "flight.disarm_timeout_s": 12.0})
    p = build_loop_params(cfg)
    assert p == LoopParams(p.tick, False, 0.5, 0.75, 2.5, 1.25, 0.25, 5, 12.0)
    assert build_loop_params(parse_config({}, {"loop.mode": "lockstep"})).lockstep is True


# ----------------------------------------------------------------- what is sent, what is logged
def test_idle_step_sends_the_ticks_setpoint_and_logs_state_setpoint_command_and_motors():
    lp, w = make()
    s = sample(1, 2000, euler=(0.01, -0.02, 0.5), pos=(1.0, 2.0, -0.1), vel=(0.1, 0.2, 0.3),
               motors=(0.1, 0.2, 0.3, 0.4))
    lp.step(s)
    assert w.of("vehicle_state") == [(2.0, s.quat_wxyz, s.rates_frd, s.pos_ned, s.vel_ned, s.euler)]
    # idle: level at the vehicle's yaw, zero thrust, the reference is where it stands
    assert w.of("setpoint") == [(2.0, 0.0, 0.0, 0.5, 0.0, (1.0, 2.0, -0.1), (0.0, 0.0, 0.0), "idle")]
    assert w.of("command") == [(2.0, (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0, 0.0), "torque")]
    assert w.of("motors") == [(2.0, (0.1, 0.2, 0.3, 0.4))]
    assert w.of("control_axes") == []                   # no law ran
    assert lp.link.sent == [Setpoint("torque", 2000, ZERO3, 0.0)]
    assert lp.phase == "idle" and lp.first_t == 2.0 and lp._last_t == 2.0 and lp.last_sample is s
    assert not lp.active and lp.streamed_s == 0.0
    lp.step(sample(2, 2004))
    assert lp.streamed_s == pytest.approx(0.004)


def test_a_flying_step_logs_the_axes_the_command_and_the_setpoint_it_flies():
    lp, w = make()
    lp.start_mission()
    for k in range(1, 40):
        lp.step(air(k, 1000 + 4 * k))
    assert lp.active and lp.t0 == 1.004 and lp.phase == "land"     # airborne at the start: it lands
    t, sr, sp_, sy, thrust_n, ref_pos, ref_vel, phase = w.of("setpoint")[-1]
    ct, torque, c_thrust_n, normalized, mode = w.of("command")[-1]
    assert t == ct == 1.156 and thrust_n == c_thrust_n and 100.0 < thrust_n < THRUST_MAX_N and mode == "torque"
    sent = lp.link.sent[-1]
    assert sent.mode == "torque" and sent.t_ms == 1156 and normalized == sent.normalized
    assert normalized[3] == pytest.approx(thrust_n / THRUST_MAX_N)
    t_ax, axes = w.of("control_axes")[-1]
    assert t_ax == 1.156 and set(axes) == {"roll", "pitch", "yaw"}
    assert set(axes["roll"]) == {"z1", "z2", "z3", "nn", "u", "u_sat", "u_obs", "x_d"}
    assert (axes["roll"]["x_d"], axes["pitch"]["x_d"], axes["yaw"]["x_d"]) == (sr, sp_, sy)
    assert (axes["roll"]["u_sat"], axes["pitch"]["u_sat"], axes["yaw"]["u_sat"]) == torque
    eso = lp.controller.axes[0].eso
    assert (axes["roll"]["z1"], axes["roll"]["z2"], axes["roll"]["z3"]) == (eso.z1, eso.z2, eso.z3)


def test_the_log_carries_the_law_diagnostics_by_name():
    lp, w = make()
    lp.start_mission()
    out = None

    def spy(s, stopping, aborting, step=lp.tick.step):
        nonlocal out
        out = step(s, stopping, aborting)
        return out
    lp.tick.step = spy
    lp.step(air(1, 1000))
    d = out.record.diag
    axes = w.of("control_axes")[-1][1]
    for i, name in enumerate(("roll", "pitch", "yaw")):
        assert axes[name] == {"z1": d[i].z1, "z2": d[i].z2, "z3": d[i].z3, "nn": d[i].nn, "u": d[i].u_unsat,
                              "u_sat": out.record.command[i], "u_obs": d[i].u_obs,
                              "x_d": out.record.attitude_sp[i]}


@pytest.mark.parametrize("mode, controller", [("attitude", "px4"), ("rates", "adrc")])
def test_the_command_log_names_the_output_mode_and_holds_the_setpoints_numbers(mode, controller):
    lp, w = make(controller, **{"output.mode": mode})
    lp.start_mission()
    for k in range(1, 30):
        lp.step(air(k, 1000 + 4 * k, vel=(0.5, 0.0, 0.0)))
    sent = lp.link.sent[-1]
    assert sent.mode == mode and w.of("command")[-1][3:] == (sent.normalized, mode)


def test_rates_or_torque_output_without_an_attitude_controller_is_refused():
    cfg = parse_config({}, {"controller.name": "adrc", "loop.rate_hz": 250, "output.mode": "rates"})
    p = build_control_params(cfg)
    with pytest.raises(ValueError, match="rates output needs an attitude controller"):
        FlightLoop(FakeLink(), None, PositionController(p), Mission.hover_step(), None, cfg)


def test_without_a_writer_the_loop_steps_and_sends():
    cfg = parse_config({}, {"controller.name": "px4", "loop.rate_hz": 250})
    p = build_control_params(cfg)
    lp = FlightLoop(FakeLink(), None, PositionController(p), Mission.hover_step(), None, cfg)
    lp.step(sample(1, 1000))
    lp.hold(0.5)
    lp.record_end()
    assert [sp.mode for sp in lp.link.sent] == ["attitude", "attitude"] and lp.steps == 1


# ----------------------------------------------------------------- the tick's events
def test_the_mission_start_and_its_log_line_go_through_the_tick():
    lp, w = make()
    lp.start_mission()
    lp.step(sample(1, 3000, pos=(1.25, -2.5, -0.05)))
    assert lp.t0 == 3.0 and w.events() == [(3.0, "INFO", f"mission starts from (1.25, -2.50, -0.05) m NED; "
                                                        f"mission time {lp.tick.mission.duration_s:.1f} s")]


def test_the_duration_reached_aborts_the_flight_and_the_loop_keeps_ticking():
    lp, w = make(**{"flight.duration_s": 1.0})
    lp.start_mission()
    lp.step(air(1, 0))
    lp.step(air(2, 500))
    assert not lp.abort_requested.is_set()
    lp.step(air(3, 1000))
    assert lp.abort_requested.is_set() and lp.end_reason == "duration reached"
    assert not lp.stop_requested.is_set()   # the loop keeps ticking while the autopilot lands
    lp.step(air(4, 1004, main_mode=4, sub_mode=6))   # our own AUTO.LAND: no take-over (aborting)
    assert lp.takeover == ""
    assert [e for e in w.events() if "duration" in e[2]] == [(1.0, "INFO", "flight duration 1 s reached: landing")]


def test_a_take_over_sets_the_end_reason_unless_the_flight_has_one():
    lp, w = make()
    lp.start_mission()
    lp.step(air(1, 1000))
    lp.step(air(2, 1004, main_mode=4, sub_mode=6, status=mavlink.MAV_STATE_CRITICAL))
    assert lp.takeover == "failsafe: autopilot switched to AUTO.LAND (system_status CRITICAL)"
    assert lp.end_reason == lp.takeover and lp.phase == "autopilot"
    lp, _ = make()
    lp.start_mission()
    lp.step(air(1, 1000))
    lp.stop("stop requested")
    lp.step(air(2, 1004, main_mode=3))
    assert lp.takeover == "failsafe: autopilot switched to POSCTL" and lp.end_reason == "stop requested"


def test_mission_done_is_set_at_the_missions_end_and_cleared_by_a_new_engagement():
    lp, _ = make(autonomous=False)
    lp.step(sample(1, 1000, landed_state=1, armed=True, main_mode=6))
    lp.step(sample(2, 500_000, landed_state=1, armed=True, main_mode=6))
    assert lp.mission_done.is_set()
    lp.step(sample(3, 500_004, landed_state=1, armed=True, main_mode=3))
    assert lp.mission_done.is_set()               # yielding does not clear it
    lp.step(sample(4, 500_008, landed_state=1, armed=True, main_mode=6))
    assert not lp.mission_done.is_set()


def test_stopping_keeps_the_pilot_from_engaging():
    lp, _ = make(autonomous=False)
    lp.stop("interrupted")
    lp.step(sample(1, 1000, landed_state=1, armed=True, main_mode=6))
    assert lp.t0 is None and lp.tick.engagements == 0


def test_the_loop_shows_the_ticks_state():
    lp, _ = make()
    lp.start_mission()
    lp.step(air(1, 1000, euler=(1.2, 0.0, 0.0)))
    assert lp.lost_control and lp.controller is lp.tick.controller
    assert lp.observer_input_counts is lp.tick.observer_input_counts


# ----------------------------------------------------------------- hold and resend
def test_a_hold_before_any_thrust_sends_zero_thrust_and_says_so():
    lp, w = make()
    lp.hold(0.25)                                            # no sample yet: nothing to hold
    assert lp.link.sent == [] and lp.holds == 0 and w.events() == []
    lp.step(sample(1, 1000, euler=(0.0, 0.0, 0.7)))
    lp.link.sent.clear()
    lp.hold(0.25)
    lp.hold(0.5)                                             # the same episode: said once
    assert lp.link.sent == [Setpoint("torque", 1000, ZERO3, 0.0)] * 2
    assert w.events() == [(1.0, "WARNING", "state stale (0.25 s without a sample): holding level at thrust 0 N")]
    assert lp.holds == 1 and lp.holding


def test_a_hold_in_attitude_output_keeps_the_yaw_level_at_the_thrust_estimate():
    lp, w = make("px4", **{"output.mode": "attitude"})
    lp.start_mission()
    for k in range(1, 30):
        lp.step(air(k, 1000 + 4 * k, euler=(0.2, 0.1, -0.6)))
    thrust_n = lp.tick.last_thrust_n
    lp.hold(0.3)
    sp = lp.link.sent[-1]
    assert sp.mode == "attitude" and sp.t_ms == 1000 + 4 * 29
    assert sp.value == pytest.approx((math.cos(-0.3), 0.0, 0.0, math.sin(-0.3)))
    assert sp.thrust == pytest.approx(thrust_n / THRUST_MAX_N) and sp.thrust > 0.2
    assert w.events()[-1][2] == f"state stale (0.30 s without a sample): holding level at thrust {thrust_n:.0f} N"


def test_each_stale_episode_is_counted():
    lp, w = make()
    lp.step(sample(1, 1000))
    lp.hold(0.25)
    lp.step(sample(2, 1004))                              # fresh again
    assert not lp.holding
    lp.hold(0.3)
    assert lp.holds == 2 and len([e for e in w.events() if "state stale" in e[2]]) == 2


def test_resend_last_repeats_the_last_setpoint_with_its_stamp():
    lp, _ = make()
    lp.resend_last()                                      # nothing sent yet: nothing resent
    assert lp.link.sent == []
    lp.step(sample(1, 1000))
    lp.hold(0.5)                                          # a hold is not the setpoint repeated
    lp.resend_last()
    assert lp.link.sent[-1] == lp.link.sent[0] == Setpoint("torque", 1000, ZERO3, 0.0)
    assert len(lp.link.sent) == 3


# ----------------------------------------------------------------- run and the end record
def test_run_forwards_link_events_and_reports_the_observer_input():
    link = FakeLink([sample(k, 1000 + 4 * k) for k in range(1, 4)])
    link.events = [LinkEvent(0.5, "WARNING", "link: something")]
    lp, w = make(link=link)

    class StopAfter(LockstepPacer):
        def wait(self, last_seq):
            s = super().wait(last_seq)
            if s is None:
                lp.stop("samples exhausted")
            return s

    lp.observer_input_counts["motors"] = 3
    assert lp.run(StopAfter(link, 0.01)) == "samples exhausted"
    assert lp._lockstep is True
    ev = w.events()
    assert (0.5, "WARNING", "link: something") in ev
    assert (1.012, "INFO", "observer input: motor outputs 3 steps, own command 0") in ev




@pytest.mark.parametrize("reason, level", [("mission complete", "INFO"), ("duration reached", "INFO"),
                                           ("disarmed after the pilot's flight", "INFO"),
                                           ("link lost", "ERROR"), ("", "ERROR")])
def test_record_end_names_the_reason_and_its_level(reason, level):
    lp, w = make()
    lp.step(sample(1, 1500))
    lp.end_reason = reason
    lp.record_end()
    assert w.events()[-1] == (1.5, level, "flight end: " + (reason or "stopped"))




class ScriptedPacer:
    """A realtime pacer that hands out (monotonic ns, sample or None) items and stops the loop
    with its last item; `missed` as a MonotonicPacer would count them."""
    kind = "realtime"

    def __init__(self, lp, clock, script, missed=0):
        self.lp, self.clock, self.script, self.missed = lp, clock, list(script), missed
        self.done_calls = 0

    def wait(self, last_seq):
        ns, s = self.script.pop(0)
        if not self.script:
            self.lp.stop("script done")
        self.clock.mono_ns = ns
        return s

    def done(self):
        self.done_calls += 1


def _arrived(s, ns):
    s.rx_ns = ns
    return s


def _on_a_run_clock(monkeypatch, **make_kw):
    """A loop (make(**make_kw)) whose mission has started, on a FakeTime clock: (clock, loop, writer)."""
    clock = FakeTime()
    monkeypatch.setattr(loop_module, "time", clock)
    lp, w = make(**make_kw)
    lp.start_mission()
    return clock, lp, w




def test_run_holds_stale_state_says_stalled_once_and_resumed_and_keeps_the_pacers_misses(monkeypatch):
    clock, lp, w = _on_a_run_clock(monkeypatch)
    a, b = 1_000_000_000, 1_050_000_000                # the two samples' arrival, ns
    pacer = ScriptedPacer(lp, clock, [
        (a, _arrived(air(1, 1000), a)),
        (b, _arrived(air(2, 1004), b)),
        (b + 250_000_000, None),                       # 0.25 s old > max_sample_age_s 0.1 s: hold
        (b + 600_000_000, None),                       # 0.6 s > link.sample_timeout_s 0.5 s: stalled
        (b + 700_000_000, None),                       # still stalled: said once
        (b + 800_000_000, _arrived(air(3, 1008), b + 800_000_000))], missed=3)
    assert lp.run(pacer) == "script done"
    thrust = lp.link.sent[1].thrust
    assert thrust > 0.2                                # it carries the vehicle
    # three holds of one episode: level, no torque, the thrust estimate; then the step at 1.008
    assert lp.link.sent[2:5] == [Setpoint("torque", 1004, ZERO3, thrust)] * 3
    assert lp.link.sent[5].t_ms == 1008 and lp.holds == 1 and not lp.holding
    ev = [e for e in w.events() if not e[2].startswith("started with the vehicle in the air")]
    assert ev == [
        (1.004, "WARNING", f"state stale (0.25 s without a sample): holding level at thrust "
                           f"{thrust * THRUST_MAX_N:.0f} N"),
        (1.004, "WARNING", "no state sample for 0.5 s (link stalled)"),
        (1.008, "INFO", "state samples resumed"),
        (1.008, "INFO", "observer input: motor outputs 3 steps, own command 0")]
    # the end-of-flight report's "missed deadlines" adds the pacer's; the reads are given back
    assert lp.pacer_missed == 3 and pacer.done_calls == 1


def test_after_a_take_over_stale_state_is_no_hold_the_last_setpoint_is_repeated(monkeypatch):
    clock, lp, w = _on_a_run_clock(monkeypatch)
    a = 1_000_000_000
    pacer = ScriptedPacer(lp, clock, [
        (a, _arrived(air(1, 1000), a)),
        (a + 4_000_000, _arrived(air(2, 1004, main_mode=3), a + 4_000_000)),   # POSCTL: take-over
        (a + 300_000_000, None)])
    lp.run(pacer)
    assert lp.takeover == "failsafe: autopilot switched to POSCTL"
    assert lp.holds == 0 and lp.link.sent[-1] == lp.link.sent[-2]      # resent, not held
    assert not [e for e in w.events() if "stale" in e[2]]


def test_an_interrupted_run_still_keeps_the_pacers_misses_and_gives_the_reads_back(monkeypatch):
    """Ctrl-C twice (companion/flight.py): run() raises; the report still reads pacer_missed."""
    clock = FakeTime()
    monkeypatch.setattr(loop_module, "time", clock)
    lp, _ = make()

    class Interrupting:
        kind, missed = "realtime", 2

        def __init__(self):
            self.samples, self.done_calls = [sample(1, 1000), sample(2, 1004)], 0

        def wait(self, last_seq):
            if not self.samples:
                raise KeyboardInterrupt
            return self.samples.pop(0)

        def done(self):
            self.done_calls += 1

    pacer = Interrupting()
    with pytest.raises(KeyboardInterrupt):
        lp.run(pacer)
    assert lp.steps == 2 and lp.pacer_missed == 2 and pacer.done_calls == 1




def test_a_fresh_loop_shows_phase_idle_on_the_status_line():
    from companion.status_line import StatusLine
    lp, _ = make()
    st = StatusLine(lp, stream=None)
    # before the first sample (the status line runs while the link waits for it)
    assert st.text(now=st._last[0] + 1.0) == "vehicle time    0.0 s, phase idle, 0.00x real time"




class StopWhenDry(LockstepPacer):
    def wait(self, last_seq):
        s = super().wait(last_seq)
        if s is None:
            self.loop.stop("samples exhausted")
        return s


def test_in_lockstep_the_wait_wakes_up_in_time_to_hold_and_stalled_is_the_pacers_timeout(monkeypatch):
    link = FakeLink([_arrived(air(1, 1000), 0)])
    clock, lp, w = _on_a_run_clock(monkeypatch, link=link)
    pacer = StopWhenDry(link, 0.3)                  # link.sample_timeout_s as flight.py gives it
    pacer.loop = lp
    clock.mono_ns = 400_000_000                     # the dry wait: 0.4 s after the sample
    lp.run(pacer)
    # the wait is cut to max_sample_age_s (0.1 s), so a stale state is held in time
    assert pacer.timeout_s == 0.1 and link.timeouts == [0.1, 0.1]
    assert (1.0, "WARNING", "no state sample for 0.3 s (link stalled)") in w.events()
    assert (1.0, "WARNING", "state stale (0.40 s without a sample): holding level at thrust "
                            f"{lp.tick.last_thrust_n:.0f} N (lockstep: nothing sent, the plant waits for "
                            "us or has taken over)") in w.events()


def test_a_sample_exactly_max_sample_age_old_is_not_stale_yet(monkeypatch):
    clock, lp, _ = _on_a_run_clock(monkeypatch)
    a = 1_000_000_000
    lp.run(ScriptedPacer(lp, clock, [(a, _arrived(air(1, 1000), a)),
                                     (a + 100_000_000, None)]))     # 0.1 s: "older than" 0.1 s, not yet
    assert lp.holds == 0 and lp.link.sent[-1] == lp.link.sent[-2]   # the last setpoint repeated


def test_nothing_from_the_autopilot_for_link_loss_s_stops_the_flight_as_link_lost():
    link = FakeLink([air(1, 1500)], rx_age_s=3.5)  # link.link_loss_s: 3 s
    lp, w = make(link=link)
    assert lp.run(LockstepPacer(link, 0.5)) == "link lost"        # it stops by itself
    assert link.timeouts == [0.1, 0.1]                  # at the first wait without a sample
    assert (1.5, "ERROR", "link lost: nothing from the autopilot for 3.0 s") in w.events()


def test_a_run_whose_only_sample_is_at_vehicle_time_zero_stamps_its_summary_zero():
    link = FakeLink([air(1, 0)])
    lp, w = make(link=link)
    lp.start_mission()
    pacer = StopWhenDry(link, 0.01)
    pacer.loop = lp
    lp.run(pacer)
    assert w.events()[-1] == (0.0, "INFO", "observer input: motor outputs 1 steps, own command 0")


def test_the_lockstep_pacer_reads_itself_only_with_a_spin_budget_and_a_link_that_can():
    class ReadingLink(FakeLink):
        def __init__(self):
            super().__init__([sample(1, 1000)])
            self.reads = []

        def read_sample(self, after_seq, timeout_s, spin):
            self.reads.append((after_seq, timeout_s, spin))
            return self.samples[0]
    own = ReadingLink()
    pacer = LockstepPacer(own, 0.2, spin_s=0.001)
    assert pacer.wait(0) is own.samples[0] and own.reads == [(0, 0.2, pacer.spin)]
    plain = FakeLink([sample(1, 1000)])              # a link without read_sample: the hand-over
    assert LockstepPacer(plain, 0.2, spin_s=0.001).wait(0).seq == 1 and plain.timeouts == [0.2]
    assert LockstepPacer(own, 0.2).wait(0).seq == 1 and len(own.reads) == 1     # spin 0: hand-over




def test_the_per_step_compute_times_kept_are_bounded():
    lp, _ = make()
    lp._keep_compute = 3
    for k in range(1, 6):
        lp.step(sample(k, 1000 + 4 * k))
    assert lp.steps == 5 and len(lp.compute_s) == 3




def test_the_sequencer_is_stepped_with_the_sample_before_its_setpoint_is_sent():
    lp, _ = make()
    seen = []

    class Recording:
        def tick(self, s):
            seen.append((s, len(lp.link.sent)))
    lp.sequencer = Recording()
    s1, s2 = sample(1, 1000), sample(2, 1004)
    lp.step(s1)
    lp.step(s2)
    assert seen == [(s1, 0), (s2, 1)]                     # its commands leave before this tick's setpoint


def test_link_events_are_forwarded_every_64_iterations_and_at_once_without_a_sample():
    link = FakeLink([sample(k, 1000 + 4 * k) for k in range(1, 101)])
    link.events = [LinkEvent(1.0, "INFO", "mode MODE0 -> POSCTL")]
    lp, w = make(link=link)
    seen = []

    class Watching(StopWhenDry):
        def wait(self, last_seq):
            seen.append(len(w.of("event")))
            return super().wait(last_seq)
    pacer = Watching(link, 0.5)
    pacer.loop = lp
    lp.run(pacer)
    # forwarded after the 64th step: the 65th wait is the first to see it in the log
    assert seen.index(1) == 64


def test_every_run_iteration_calls_on_tick_with_the_loop():
    """The service's systemd watchdog and health (companion/service): once per iteration."""
    link = FakeLink([sample(k, 1000 + 4 * k) for k in range(1, 4)])
    lp, _ = make(link=link)
    ticks = []
    lp.on_tick = ticks.append
    pacer = StopWhenDry(link, 0.01)
    pacer.loop = lp
    lp.run(pacer)
    assert ticks == [lp] * 4                              # three samples and the empty wait


def test_defaults_a_user_reads_stop_reason_end_before_any_sample_and_px4_torque():
    lp, w = make()
    lp.stop()
    assert lp.end_reason == "stop requested"
    lp.record_end()                                       # no sample ever: vehicle time 0
    assert w.events() == [(0.0, "ERROR", "flight end: stop requested")]
    lp, w = make("px4", **{"output.mode": "attitude"})    # the autopilot's attitude loop: no torque
    lp.start_mission()
    lp.step(air(1, 1000))
    assert w.of("command")[-1][1] == (0.0, 0.0, 0.0)
    lp, w = make()                                        # the per-axis log carries the step's time
    lp.start_mission()
    lp.step(air(1, 1000))
    assert [a[0] for a in w.of("control_axes")] == [1.0]
