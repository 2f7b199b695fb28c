"""The lockstep plant's first tick (sitl_plant/sim.py): simulated time does not start before the
partner's first setpoint. It waits there up to start_timeout_s wall seconds, not the in-flight
lockstep_timeout_s, sending the tick's streams again every START_REPEAT_S; once the partner has
answered, a missing setpoint free-runs after lockstep_timeout_s and nothing is repeated.
A slow-starting companion then flies the same flight (the CI failure this pins: a companion that
took 2.015 s to send its first setpoint flew a flight 15 ticks short)."""
from __future__ import annotations

from types import SimpleNamespace

from sitl_plant.sim import START_REPEAT_S, SimLoop


class Clock:
    """A wall clock that moves `step` seconds at every reading."""

    def __init__(self, step=0.01):
        self.now, self.step = 0.0, step

    def __call__(self):
        self.now += self.step
        return self.now


class Endpoint:
    """The SimLoop's view of the MAVLink endpoint; `answer(t_wall, t_sim)` -> the stamp (ms) of the
    setpoint the partner has sent by then, or -1."""

    def __init__(self, clock, answer):
        self.clock, self.answer = clock, answer
        self.conn = SimpleNamespace()            # no fd: the loop sleeps 1 ms per wait
        self.counters = {"setpoints_received": 0, "lockstep_timeouts": 0}
        self.latest_setpoint_ms = -1
        self.repeats, self.texts = [], []

    def poll(self, t):
        stamp = self.answer(self.clock.now, t)
        if stamp > self.latest_setpoint_ms:
            self.latest_setpoint_ms = stamp
            self.counters["setpoints_received"] += 1

    def emit(self, t, meas, landed):
        return True                              # every tick closes a sample

    def closing_stream(self):
        return 30

    def repeat_tick(self):
        self.repeats.append(self.clock.now)

    def statustext(self, severity, text):
        self.texts.append(text)

    def flush(self):
        pass


class Vehicle:
    def __init__(self):
        self.t, self.landed, self.total_mass = 0.0, True, 1.0
        self.faults = SimpleNamespace(history=[])
        self.ground_events = []

    def measure(self):
        return SimpleNamespace(quat=None, rates_frd=None, pos_ned=None, vel_ned=None)

    def set_armed(self, armed):
        pass

    def set_throttle(self, throttle):
        pass

    def advance(self, dt):
        self.t = round(self.t + dt, 9)


def fly(answer, ticks=3, lockstep_timeout_s=0.5, start_timeout_s=5.0):
    clock = Clock()
    ep = Endpoint(clock, answer)
    fc = SimpleNamespace(step=lambda *a: None, armed=False, out_controls=(0.0, 0.0, 0.0, 0.0))
    loop = SimLoop(Vehicle(), fc, ep, rate_hz=1000.0, lockstep=True, clock=clock,
                   lockstep_timeout_s=lockstep_timeout_s, start_timeout_s=start_timeout_s)
    stats = loop.run(duration_s=ticks / 1000.0)
    return loop, ep, stats


def test_before_the_first_setpoint_the_plant_waits_for_the_start_timeout_repeating_its_first_tick():
    loop, ep, stats = fly(lambda wall, t: -1)
    assert ep.counters["lockstep_timeouts"] == 1
    assert ep.texts[0] == "lockstep: no setpoint 5 s, free-running"      # not 0.5 s
    # the first tick again about every START_REPEAT_S, until the start timeout
    assert len(ep.repeats) == 4
    gaps = [b - a for a, b in zip(ep.repeats, ep.repeats[1:])]
    assert all(START_REPEAT_S <= g < START_REPEAT_S + 0.1 for g in gaps)
    assert loop.free_running and stats.ticks == 3


def test_a_partner_answering_after_the_lockstep_timeout_still_starts_the_flight_at_the_first_tick():
    # the first setpoint comes 2.0 wall s after the plant's first emit (a slow start), then at once
    loop, ep, stats = fly(lambda wall, t: (int(round(t * 1000)) if wall > 2.0 else -1))
    assert ep.counters["lockstep_timeouts"] == 0 and not ep.texts
    assert len(ep.repeats) == 1                  # at 1 s
    assert not loop.free_running and stats.exchanges == 3 and stats.ticks == 3


def test_once_the_partner_has_answered_a_missing_setpoint_free_runs_after_the_lockstep_timeout():
    # the partner answers the first tick at once, then goes silent
    loop, ep, _ = fly(lambda wall, t: 0 if wall > 0.05 else -1)
    assert ep.counters["lockstep_timeouts"] == 1
    assert ep.texts == ["lockstep: no setpoint 0.5 s, free-running"]
    assert ep.repeats == []                      # nothing repeated once the partner is known
    assert loop.free_running
