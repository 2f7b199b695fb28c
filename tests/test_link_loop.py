"""The control loop's pacing and its run over a flight's samples (companion/loop.py), with the
shared fakes of tests/conftest.py (unit tests; the e2e tests use real processes)."""
import pytest
from conftest import FakeLink, PacerClock, RecordingWriter, air, sample

from companion.config import build_control_params, parse_config
from companion.control import Mission, PositionController, make_attitude_controller
from companion.loop import FlightLoop, LockstepPacer, MonotonicPacer, RealtimeSampler


def make_loop(controller="adrc", link=None, **over):
    cfg = parse_config({}, {"controller.name": controller, "loop.rate_hz": 250, **over})
    p = build_control_params(cfg)
    ctl = make_attitude_controller(controller, p)
    writer = RecordingWriter()
    loop = FlightLoop(link or FakeLink(), ctl, PositionController(p), Mission.hover_step(), writer, cfg)
    return loop, writer


# ----------------------------------------------------------------- MonotonicPacer
def test_monotonic_pacer_sleeps_to_spin_margin_then_hits_each_deadline():
    fc = PacerClock()
    pacer = MonotonicPacer(1000.0, spin_s=1e-4, clock_ns=fc.clock, sleep=fc.sleep)
    d1 = pacer.wait_deadline()
    d2 = pacer.wait_deadline()
    d3 = pacer.wait_deadline()
    assert d2 - d1 == 1_000_000 and d3 - d2 == 1_000_000
    assert fc.ns >= d3 and fc.ns - d3 <= 2_000            # spun to the deadline, not slept past it
    # Every clock read costs 1 us. First call: now = t0, deadline t0 + 1 ms, remaining 1 ms,
    # sleep 1 ms - 100 us spin = 900 us; the spin then reads the clock up to the deadline exactly.
    # Later calls read the clock once (1 us) after the previous deadline: remaining 999 us,
    # sleep 899 us.
    assert fc.sleeps == pytest.approx([900e-6, 899e-6, 899e-6], rel=1e-9, abs=0)
    assert pacer.missed == 0


def test_monotonic_pacer_skips_and_counts_missed_periods_after_an_overrun():
    fc = PacerClock()
    pacer = MonotonicPacer(1000.0, spin_s=1e-4, clock_ns=fc.clock, sleep=fc.sleep)
    d1 = pacer.wait_deadline()
    fc.ns += 3_500_000                                    # the step overran by 3.5 periods
    d2 = pacer.wait_deadline()
    assert pacer.missed == 3
    # the deadlines d1 + 1, + 2, + 3 ms passed; only the latest, d1 + 3 ms, is run (at once)
    assert d2 - d1 == 3_000_000 and fc.sleeps[1:] == []
    d3 = pacer.wait_deadline()
    assert d3 - d2 == 1_000_000
    fc.ns += 2_500_000                                    # overran again: d3 + 1, + 2 ms missed
    assert pacer.wait_deadline() - d3 == 2_000_000 and pacer.missed == 5


def test_monotonic_pacer_a_call_exactly_at_its_deadline_is_on_time():
    fc = PacerClock()
    pacer = MonotonicPacer(1000.0, spin_s=1e-4, clock_ns=fc.clock, sleep=fc.sleep)
    d1 = pacer.wait_deadline()
    fc.ns = d1 + 1_000_000 - 1_000          # the next read (+1 us) is the next deadline itself
    d2 = pacer.wait_deadline()
    assert d2 - d1 == 1_000_000 and pacer.missed == 0 and fc.sleeps[1:] == []


def test_realtime_sampler_returns_only_newer_samples():
    fc = PacerClock()
    link = FakeLink([sample(1, 10)])
    rs = RealtimeSampler(link, MonotonicPacer(500.0, clock_ns=fc.clock, sleep=fc.sleep))
    assert rs.wait(0).seq == 1
    assert rs.wait(1) is None


def test_lockstep_pacer_waits_for_the_next_sample():
    link = FakeLink([sample(1, 0), sample(2, 4)])
    pacer = LockstepPacer(link, 0.1)
    assert pacer.wait(0).seq == 1 and pacer.wait(1).seq == 2 and pacer.wait(2) is None



# ----------------------------------------------------------------- FlightLoop.run, stale state
def test_run_steps_each_sample_once_and_returns_the_end_reason():
    link = FakeLink([sample(k, 4 * k) for k in range(1, 6)])
    loop, _ = make_loop(link=link)

    class StopAfter(LockstepPacer):
        def wait(self, last_seq):
            s = super().wait(last_seq)
            if s is None:
                loop.stop("samples exhausted")
            return s

    assert loop.run(StopAfter(link, 0.01)) == "samples exhausted"
    assert loop.steps == 5 and [sp.t_ms for sp in link.sent] == [4 * k for k in range(1, 6)]


def _airborne(seq, t_ms, euler=(0.0, 0.0, 0.0)):
    return air(seq, t_ms, euler=euler)


def _fly_to(loop, n, t_ms0=1000, period_ms=4, **kw):
    for k in range(n):
        loop.step(_airborne(k + 1, t_ms0 + k * period_ms, **kw))


def test_stale_state_holds_level_at_the_thrust_estimate_then_resumes_from_the_measured_state():
    loop, writer = make_loop("frbfnn-adrc")
    loop.start_mission()
    loop.step(sample(0, 996))                                 # the mission starts on the ground
    _fly_to(loop, 200, euler=(0.05, 0.0, 0.0))
    thrust_n = loop.tick.last_thrust_n
    assert thrust_n > 100.0                                   # it carries the vehicle
    loop.hold(0.5)
    sp = loop.link.sent[-1]
    assert sp.mode == "torque" and sp.value == (0.0, 0.0, 0.0)   # no torque: level, whatever the law held
    assert sp.thrust == pytest.approx(thrust_n / 480.0)          # the thrust estimate, normalised
    assert loop.holding and loop.holds == 1
    # samples come back 1.5 s later with the vehicle rolled 0.2 rad: the observers restart there
    loop.step(_airborne(500, 1000 + 200 * 4 + 1500, euler=(0.2, 0.0, 0.0)))
    ax = loop.controller.axes[0]
    assert ax.eso.z1 == pytest.approx(0.2) and ax.eso.z3 == 0.0
    assert not loop.holding
    events = [a[2] for n, a in writer.calls if n == "event"]
    assert any("holding level" in e for e in events)
    assert any("re-initialised from the measured state" in e for e in events)


def test_in_lockstep_a_stall_sends_nothing_and_contiguous_stamps_keep_the_observers():
    """A slow lockstep plant (wall-clock stall, stamps contiguous) lost no state: the hold only
    logs (a second setpoint stamped with the waiting tick could replace the real one), and the
    next sample continues the observers instead of re-initialising them."""
    loop, writer = make_loop("frbfnn-adrc", **{"attitude.observer_input": "command"})   # z3 moves
    loop._lockstep = True
    loop.start_mission()
    _fly_to(loop, 200, euler=(0.05, 0.0, 0.0))
    sent = len(loop.link.sent)
    ax = loop.controller.axes[0]
    z3 = ax.eso.z3
    loop.hold(0.5)
    assert len(loop.link.sent) == sent and loop.holds == 1
    loop.step(_airborne(201, 1000 + 200 * 4, euler=(0.05, 0.0, 0.0)))     # the next tick, 4 ms on
    assert ax.eso.z3 != 0.0 and ax.eso.z3 == pytest.approx(z3, abs=1.0)
    events = [a[2] for n, a in writer.calls if n == "event"]
    assert any("lockstep: nothing sent" in e for e in events)
    assert not any("re-initialised" in e for e in events)
