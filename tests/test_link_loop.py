"""The control loop's step and pacing, with small local fakes (unit tests; the e2e tests use real processes)."""
import math

import pytest

from companion.config import build_control_params, parse_config
from companion.control import Mission, PositionController, make_attitude_controller
from companion.control.output import euler_to_quat as quat_from_euler
from companion.vehicle_state import StateSample
from companion.loop import FlightLoop, LockstepPacer, MonotonicPacer, RealtimeSampler


class FakeClock:
    def __init__(self):
        self.ns = 1_000_000_000
        self.sleeps = []

    def clock(self):
        self.ns += 1_000  # every read costs 1 us
        return self.ns

    def sleep(self, s):
        self.sleeps.append(s)
        self.ns += int(s * 1e9)


class FakeLink:
    """Records what the loop sends; serves samples from a list."""

    def __init__(self, samples=()):
        self.samples = list(samples)
        self.sent = []

    def send_actuator_controls(self, t_usec, roll, pitch, yaw, thrust):
        self.sent.append(("act", t_usec, (roll, pitch, yaw, thrust)))

    def send_attitude_target(self, t_ms, q, thrust):
        self.sent.append(("att", t_ms, (tuple(q), thrust)))

    def drain_events(self):
        return []

    def heartbeat_age_s(self):
        return 0.0

    def rx_age_s(self):
        return 0.0

    def latest(self):
        return self.samples[-1] if self.samples else None

    def wait_sample(self, after_seq, timeout_s):
        for s in self.samples:
            if s.seq > after_seq:
                return s
        return None


class RecordingWriter:
    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        return lambda *a: self.calls.append((name, a))


def sample(seq, t_ms, euler=(0.0, 0.0, 0.0), pos=(0.0, 0.0, 0.0), landed=True):
    return StateSample(seq=seq, t_ms=t_ms, t_s=t_ms / 1000, euler=euler, rates_frd=(0.0, 0.0, 0.0),
                       quat_wxyz=quat_from_euler(*euler), pos_ned=pos, vel_ned=(0.0, 0.0, 0.0), pos_t_s=t_ms / 1000,
                       motors=(0.0,) * 4, motors_t_s=t_ms / 1000, armed=False, main_mode=0, sub_mode=0, system_status=3,
                       landed_state=1 if landed else 2, rx_ns=0)


def make_loop(controller="adrc", link=None, **over):
    cfg = parse_config({}, {"controller.name": controller, "loop.rate_hz": 250, **over})
    p = build_control_params(cfg)
    ctl = make_attitude_controller(controller, p)
    writer = RecordingWriter()
    loop = FlightLoop(link or FakeLink(), ctl, PositionController(p), Mission.hover_step(), writer, cfg)
    return loop, writer


# ----------------------------------------------------------------- MonotonicPacer
def test_monotonic_pacer_sleeps_to_spin_margin_then_hits_each_deadline():
    fc = FakeClock()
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
    fc = FakeClock()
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
    fc = FakeClock()
    pacer = MonotonicPacer(1000.0, spin_s=1e-4, clock_ns=fc.clock, sleep=fc.sleep)
    d1 = pacer.wait_deadline()
    fc.ns = d1 + 1_000_000 - 1_000          # the next read (+1 us) is the next deadline itself
    d2 = pacer.wait_deadline()
    assert d2 - d1 == 1_000_000 and pacer.missed == 0 and fc.sleeps[1:] == []


def test_realtime_sampler_returns_only_newer_samples():
    fc = FakeClock()
    link = FakeLink([sample(1, 10)])
    rs = RealtimeSampler(link, MonotonicPacer(500.0, clock_ns=fc.clock, sleep=fc.sleep))
    assert rs.wait(0).seq == 1
    assert rs.wait(1) is None


def test_lockstep_pacer_waits_for_the_next_sample():
    link = FakeLink([sample(1, 0), sample(2, 4)])
    pacer = LockstepPacer(link, 0.1)
    assert pacer.wait(0).seq == 1 and pacer.wait(1).seq == 2 and pacer.wait(2) is None


# ----------------------------------------------------------------- FlightLoop.step
def test_prestream_steps_send_zero_thrust_stamped_with_the_sample_time():
    loop, writer = make_loop()
    loop.step(sample(1, 1000))
    loop.step(sample(2, 1004))
    kind, t_usec, controls = loop.link.sent[-1]
    assert kind == "act" and t_usec == 1_004_000 and controls == (0.0, 0.0, 0.0, 0.0)
    assert loop.streamed_s == pytest.approx(0.004) and not loop.active
    names = [c[0] for c in writer.calls]
    assert {"vehicle_state", "setpoint", "command", "motors", "timing"} <= set(names)
    assert "control_axes" not in names                    # controllers do not run before the mission
    assert [c for c in writer.calls if c[0] == "setpoint"][-1][1][-1] == "idle"


def test_mission_clock_starts_at_the_first_sample_after_start_mission():
    loop, writer = make_loop()
    loop.step(sample(1, 2000))
    loop.start_mission()
    loop.step(sample(2, 2004))
    assert loop.t0 == pytest.approx(2.004)
    for k in range(3, 60):
        loop.step(sample(k, 2004 + 4 * (k - 2)))
    _, _, (roll, pitch, yaw, thrust) = loop.link.sent[-1]
    assert thrust > 0.3                                   # take-off: thrust towards hover (~0.55)
    axes = [c for c in writer.calls if c[0] == "control_axes"][-1][1][1]
    assert set(axes) == {"roll", "pitch", "yaw"} and set(axes["roll"]) == {"z1", "z2", "z3", "nn", "u", "u_sat", "u_obs", "x_d"}
    sp = [c for c in writer.calls if c[0] == "setpoint"][-1][1]
    assert sp[-1] == "takeoff" and sp[6][2] < 0.0         # climbing reference velocity (NED down < 0)


def test_roll_error_gives_opposite_normalised_roll_command():
    loop, _ = make_loop()
    loop.start_mission()
    for k in range(1, 30):
        loop.step(sample(k, 4 * k, euler=(0.1, 0.0, 0.0), pos=(0.0, 0.0, -2.0), landed=False))
    _, _, (roll, pitch, yaw, thrust) = loop.link.sent[-1]
    assert roll < 0.0 and abs(roll) <= 1.0


def test_px4_controller_sends_attitude_targets():
    cfg = parse_config({}, {"controller.name": "px4", "loop.rate_hz": 250})
    p = build_control_params(cfg)
    loop = FlightLoop(FakeLink(), None, PositionController(p), Mission.hover_step(), None, cfg)
    loop.start_mission()
    for k in range(1, 10):
        loop.step(sample(k, 4 * k))
    kind, t_ms, (q, thrust) = loop.link.sent[-1]
    assert kind == "att" and t_ms == 36
    assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-9) and 0.0 < thrust <= 1.0


def test_mission_end_and_lost_control_are_flagged_and_logged():
    loop, writer = make_loop()
    loop.start_mission()
    loop.step(sample(1, 0))
    loop.step(sample(2, int(loop.mission.duration_s * 1000) + 100))
    assert loop.mission_done.is_set()
    assert loop.link.sent[-1][2][3] == 0.0               # done: zero thrust
    loop2, writer2 = make_loop()
    loop2.start_mission()
    loop2.step(sample(1, 0, euler=(math.radians(70), 0.0, 0.0)))
    assert loop2.lost_control
    assert any(c[0] == "event" and "lost control" in c[1][2] for c in writer2.calls)


def test_duration_limit_stops_the_loop():
    loop, writer = make_loop(**{"flight.duration_s": 1.0})
    loop.start_mission()
    loop.step(sample(1, 0))
    loop.step(sample(2, 500))
    assert not loop.abort_requested.is_set()
    loop.step(sample(3, 1000))
    assert loop.abort_requested.is_set() and loop.end_reason == "duration reached"
    assert not loop.stop_requested.is_set()   # the loop keeps ticking while the autopilot lands
    for k in range(4, 50):                    # ... and says "reached" once, not at every step
        loop.step(sample(k, 1000 + 4 * k))
    reached = [c for c in writer.calls if c[0] == "event" and "duration" in c[1][2]]
    assert [c[1] for c in reached] == [(1.0, "INFO", "flight duration 1 s reached: landing")]   # at its vehicle time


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
    assert loop.steps == 5 and [m[1] for m in link.sent] == [4000 * k for k in range(1, 6)]


def test_observer_is_fed_the_torque_rebuilt_from_fresh_motor_outputs():
    from companion.control.applied_torque import MotorOutputModel
    loop, writer = make_loop()
    loop.start_mission()
    outputs = (0.55, 0.75, 0.72, 0.5)
    # default.yaml's mixer and 480 N / 4 a motor
    from companion.control.params import MixerParams
    mixer = MixerParams(arm_m=0.523259, yaw_moment_per_thrust_m=0.044967, idle_speed_fraction=0.190907,
                        output_range=(0.0, 1.0))
    expected = MotorOutputModel(mixer, 120.0).torque(outputs)
    for k in range(1, 7):
        s = sample(k, 3000 + 4 * k, pos=(0.0, 0.0, -1.0), landed=False)
        s.motors = outputs
        if k >= 5:
            s.motors_t_s = s.t_s - 0.004          # last tick's outputs: stale (twice)
        loop.step(s)
    axes = [c[1][1] for c in writer.calls if c[0] == "control_axes"]
    # step 1 starts the observers; steps 2..4 use the outputs of their own tick
    for a in axes[1:4]:
        assert (a["roll"]["u_obs"], a["pitch"]["u_obs"], a["yaw"]["u_obs"]) == pytest.approx(expected)
    # by hand: F = 120 (0.809093 s + 0.190907)^2 = 48.53, 76.37, 71.75, 42.55 N;
    # roll = l (F2 + F3 - F1 - F4) = 0.523259 * 57.04 = 29.85 N m
    assert expected[0] == pytest.approx(29.85, abs=0.02)
    assert loop.observer_input_counts == {"motors": 4, "command": 2}
    # stale outputs: the observer is fed the controller's own (box-saturated) command
    assert axes[4]["roll"]["u_obs"] == pytest.approx(axes[3]["roll"]["u_sat"])


def test_observer_input_command_ignores_the_motor_outputs():
    loop, writer = make_loop(**{"attitude.observer_input": "command"})
    assert loop.motor_model is None
    loop.start_mission()
    for k in range(1, 4):
        s = sample(k, 3000 + 4 * k, pos=(0.0, 0.0, -1.0), landed=False)
        s.motors = (0.55, 0.75, 0.72, 0.5)
        loop.step(s)
    axes = [c[1][1] for c in writer.calls if c[0] == "control_axes"]
    assert axes[2]["roll"]["u_obs"] == pytest.approx(axes[1]["roll"]["u_sat"])


# ----------------------------------------------------------------- stale state, gaps, take-over
def _airborne(seq, t_ms, euler=(0.0, 0.0, 0.0), main_mode=6, status=4, armed=True):
    s = sample(seq, t_ms, euler=euler, pos=(0.0, 0.0, -2.0), landed=False)
    s.main_mode, s.system_status, s.armed = main_mode, status, armed
    return s


def _fly_to(loop, n, t_ms0=1000, period_ms=4, **kw):
    for k in range(n):
        loop.step(_airborne(k + 1, t_ms0 + k * period_ms, **kw))


def test_stale_state_holds_level_at_the_thrust_estimate_then_resumes_from_the_measured_state():
    loop, writer = make_loop("frbfnn-adrc")
    loop.start_mission()
    _fly_to(loop, 200, euler=(0.05, 0.0, 0.0))
    thrust_n = loop._last_thrust_n
    assert thrust_n > 100.0                                   # it carries the vehicle
    loop.hold(0.5)
    kind, _, (r, p, y, th) = loop.link.sent[-1]
    assert kind == "act" and (r, p, y) == (0.0, 0.0, 0.0)     # no torque: level, whatever the law held
    assert th == pytest.approx(thrust_n / 480.0)              # the thrust estimate, normalised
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


def test_a_gap_in_vehicle_time_alone_reinitialises_and_does_not_integrate_over_it():
    loop, writer = make_loop("adrc")
    loop.start_mission()
    _fly_to(loop, 100)
    ax = loop.controller.axes[1]
    loop.step(_airborne(101, 1000 + 100 * 4 + 400, euler=(0.0, -0.1, 0.0)))   # 0.4 s > 0.1 s
    assert ax.eso.z1 == pytest.approx(-0.1) and ax.eso.z3 == 0.0
    assert ax.eso.period_s == pytest.approx(0.004)           # the gap was not used as a step


def test_the_autopilot_leaving_offboard_stops_the_mission_and_nothing_asks_for_offboard():
    loop, writer = make_loop("adrc")
    loop.start_mission()
    _fly_to(loop, 50)
    assert not loop.takeover
    loop.step(_airborne(51, 1300, main_mode=4, status=mavlink_critical()))
    assert loop.takeover.startswith("failsafe: autopilot switched to AUTO.0")
    assert loop.end_reason == loop.takeover and loop.phase == "autopilot"
    # our own AUTO.LAND (duration reached) is no take-over
    loop2, _ = make_loop("adrc")
    loop2.start_mission()
    _fly_to(loop2, 50)
    loop2.abort("duration reached")
    loop2.step(_airborne(51, 1300, main_mode=4))
    assert not loop2.takeover


def mavlink_critical():
    from companion.mav import mavlink
    return mavlink.MAV_STATE_CRITICAL
