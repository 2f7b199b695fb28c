"""Suite-wide test settings, and the fakes the control loop's unit tests share."""
from hypothesis import settings

from companion.control.output import euler_to_quat
from companion.vehicle_state import StateSample

# The suite shares 2 cores with the separate plant/companion processes of the end-to-end tests:
# Hypothesis's per-example deadline (200 ms) then fails pure-logic property tests at random.
# Speed is measured in bench/, never asserted here, so no test has a deadline.
# derandomize: the same examples on every run, so a CI result is reproducible (issue 12).
settings.register_profile("suite", deadline=None, derandomize=True)
settings.load_profile("suite")


# ----------------------------------------------------------------------------- shared fakes
# The control loop's unit tests (test_flight_tick, test_loop_step, test_link_loop,
# test_loop_sequencer_shell, test_flightlog_recover) share these: `from conftest import ...`.
class FakeLink:
    """Stands in for CompanionLink: records every Setpoint sent (`sent`), serves samples from a
    list, hands out queued link events; rx_age_s is what the test sets (`age`)."""

    def __init__(self, samples=(), rx_age_s=0.0):
        self.samples = list(samples)
        self.sent, self.events, self.timeouts = [], [], []
        self.age = rx_age_s

    def send_setpoint(self, sp):
        self.sent.append(sp)

    def drain_events(self):
        out, self.events = self.events, []
        return out

    def rx_age_s(self):
        return self.age

    def heartbeat_age_s(self):
        return 0.0

    def latest(self):
        return self.samples[-1] if self.samples else None

    def wait_sample(self, after_seq, timeout_s):
        self.timeouts.append(timeout_s)
        return next((s for s in self.samples if s.seq > after_seq), None)


class RecordingWriter:
    """Stands in for FlightLogWriter: records every call as (name, args)."""

    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        return lambda *a: self.calls.append((name, a))

    def of(self, name):
        return [a for n, a in self.calls if n == name]

    def events(self):
        return [(a[0], a[1], a[2]) for a in self.of("event")]


class FakeTime:
    """Stands in for a module's `time`: perf_counter_ns advances perf_step_ns at every read;
    monotonic_ns / monotonic read mono_ns, which the test sets."""

    def __init__(self, perf_step_ns=1000, mono_ns=0):
        self.perf_ns, self.perf_step_ns, self.mono_ns = 0, perf_step_ns, mono_ns

    def perf_counter_ns(self):
        self.perf_ns += self.perf_step_ns
        return self.perf_ns

    def monotonic_ns(self):
        return self.mono_ns

    def monotonic(self):
        return self.mono_ns / 1e9      # correctly rounded: whole ns give exact seconds where they can


class PacerClock:
    """MonotonicPacer's injectable clock_ns and sleep: every read costs 1 us, a sleep passes."""

    def __init__(self):
        self.ns = 1_000_000_000
        self.sleeps = []

    def clock(self):
        self.ns += 1_000
        return self.ns

    def sleep(self, s):
        self.sleeps.append(s)
        self.ns += int(s * 1e9)


def sample(seq, t_ms, euler=(0.0, 0.0, 0.0), pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), landed_state=1,
           armed=False, main_mode=0, sub_mode=0, status=3, motors=(0.0,) * 4, motors_t_ms=None,
           rates=(0.0, 0.0, 0.0), rx_ns=0):
    """A state sample at t_ms (vehicle ms); on the ground, disarmed, mode 0 unless told."""
    return StateSample(seq=seq, t_ms=t_ms, t_s=t_ms / 1000, euler=euler, rates_frd=rates,
                       quat_wxyz=euler_to_quat(*euler), pos_ned=pos, vel_ned=vel, pos_t_s=t_ms / 1000,
                       motors=motors, motors_t_s=(t_ms if motors_t_ms is None else motors_t_ms) / 1000,
                       armed=armed, main_mode=main_mode, sub_mode=sub_mode, system_status=status,
                       landed_state=landed_state, rx_ns=rx_ns)


def air(seq, t_ms, **kw):
    """Flying in OFFBOARD (PX4 main mode 6), armed, 2 m up."""
    kw = {"pos": (0.0, 0.0, -2.0), "landed_state": 2, "armed": True, "main_mode": 6, "status": 4, **kw}
    return sample(seq, t_ms, **kw)

