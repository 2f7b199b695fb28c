"""The clocked sim loop (thin shell): owns the Vehicle, the autopilot and the MAVLink endpoint.

Per tick at simulated time t (dt = 1/rate_hz):
  read the link -> emit the streams due at t (ATTITUDE last) -> [lockstep: if that closed a state
  sample, wait for a setpoint stamped >= t] -> autopilot step -> Vehicle.advance(dt).
Lockstep waits busy-poll the non-blocking link for an adaptive budget of at most spin_s
(mavwire.spin_wait.SpinBudget; 0 = never), then block in select() (never in a blocking recv_match),
keep handling commands while waiting, and after lockstep_timeout_s wall seconds
without an answer reports it (STATUSTEXT) and runs free at real-time pace until setpoints return.
Simulated time does not start before the partner does: until its first setpoint the plant waits at
the first tick for up to start_timeout_s wall seconds (a companion that loads slowly on a busy
machine then flies the very same flight), sending that tick's streams again every
START_REPEAT_S wall seconds so that a partner started after the plant still gets its first sample.
Lockstep waits only at ticks that closed a sample: with ATTITUDE at 250 Hz and rate_hz 1000 the
physics makes 4 steps per exchange (set ATTITUDE's interval to the tick for a 1:1 lockstep).
With ATTITUDE switched off, ATTITUDE_QUATERNION closes samples (the companion's choice: one
state message per tick); with both off there is no sample to wait on: lockstep paces in real time.
Realtime: ticks paced by the wall clock, the latest setpoint is used.
"""
from __future__ import annotations

import select
import time
from dataclasses import dataclass

from mavwire.spin_wait import SpinBudget

from .autopilot.endpoint import MavlinkEndpoint
from .autopilot.flight_controller import SEV_CRITICAL, SEV_INFO, SEV_WARNING, FlightController

MAX_REALTIME_LAG_S = 0.5   # realtime pacing: if this far behind the wall clock, stop trying to catch up
START_REPEAT_S = 1.0       # lockstep before the first setpoint: the first tick's streams again this often (wall s)


@dataclass
class RunStats:
    sim_s: float = 0.0
    wall_s: float = 0.0
    ticks: int = 0
    exchanges: int = 0

    @property
    def speed(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0


@dataclass
class AirborneRecord:
    """The plant's own record of what must never happen in the air, kept per tick from the truth
    (the vehicle's ground contact, height -z above the ground plane z = 0) and the autopilot's
    output: the highest height at which the vehicle was disarmed while not on the ground, and the
    ticks on which it was armed in the air with zero collective thrust commanded (by a setpoint
    or by the autopilot itself)."""
    highest_disarm_m: float | None = None   # None: never disarmed off the ground
    zero_thrust_ticks: int = 0
    was_armed: bool = False

    def update(self, armed: bool, landed: bool, thrust: float, height_m) -> None:
        """One tick: armed after the autopilot's step, landed before it, the commanded collective
        thrust (0..1) and height_m() (m, called only when needed)."""
        if not landed:
            if self.was_armed and not armed:
                h = height_m()
                if self.highest_disarm_m is None or h > self.highest_disarm_m:
                    self.highest_disarm_m = h
            elif armed and thrust <= 0.0:
                self.zero_thrust_ticks += 1
        self.was_armed = armed

    def summary(self) -> str:
        d = self.highest_disarm_m
        return (f"highest disarm off the ground {'none' if d is None else f'{d:.2f} m'}, "
                f"{self.zero_thrust_ticks} ticks armed in the air at zero thrust")


class SimLoop:
    def __init__(self, vehicle, fc: FlightController, endpoint: MavlinkEndpoint, rate_hz: float = 1000.0,
                 lockstep: bool = True, lockstep_timeout_s: float = 2.0, clock=time.monotonic,
                 pilot=None, spin_s: float = 0.0, start_timeout_s: float = 30.0):
        self.vehicle, self.fc, self.ep = vehicle, fc, endpoint
        self.pilot = pilot                      # PilotSchedule (sitl_plant/pilot.py) or None
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.lockstep = lockstep
        self.lockstep_timeout_s = float(lockstep_timeout_s)
        self.start_timeout_s = float(start_timeout_s)   # the wait for the partner's first setpoint
        self.clock = clock
        self.stop_requested = False
        self.free_running = not lockstep
        self.stats = RunStats()
        self.airborne = AirborneRecord()
        self.spin = SpinBudget(spin_s)          # lockstep: busy-poll this long before select()
        self._fd = getattr(endpoint.conn, "fd", None)
        self._faults_seen = len(vehicle.faults.history)
        self._ground_seen = 0

    def _pilot_acts(self, t: float) -> None:
        """The scenario's RC pilot: arm / mode switch through the same checks as the commands."""
        for a in self.pilot.due(t):
            if a.kind == "arm":
                res, _ = self.fc.request_arm(a.value, False, self.vehicle.landed)
                what = "arm" if a.value else "disarm"
            else:
                res, _ = self.fc.request_mode(a.value)
                what = f"mode {a.value.name}"
            self.ep.statustext(SEV_INFO if res == 0 else SEV_WARNING,
                               f"RC pilot: {what} {'accepted' if res == 0 else f'refused ({res})'}")

    def _announce_faults(self) -> None:
        """Scenario faults are physics, not something PX4 would detect: the simulator announces
        each one (STATUSTEXT "SIM: ...") so that flight logs carry the ground truth."""
        history = self.vehicle.faults.history
        for t, motor, kind, magnitude in history[self._faults_seen:]:
            size = "" if magnitude is None else f" {magnitude:g}"
            self.ep.statustext(SEV_WARNING, f"SIM: motor {motor} fault {kind}{size} at {t:.2f} s")
        self._faults_seen = len(history)

    def _announce_ground(self) -> None:
        """Hard landings and a tip-over are physics too: said as "SIM: ..." like faults."""
        events = self.vehicle.ground_events
        for t, kind, sink, tilt in events[self._ground_seen:]:
            if kind != "touchdown":
                sev = SEV_CRITICAL if kind == "tip-over" else SEV_WARNING
                self.ep.statustext(sev, f"SIM: {kind} {sink:.2f} m/s tilt {tilt:.0f} deg at {t:.2f} s")
        self._ground_seen = len(events)

    def request_stop(self, *_args) -> None:
        self.stop_requested = True

    def _wait_io(self, timeout_s: float) -> None:
        if timeout_s <= 0.0:
            return
        if self._fd is None:
            time.sleep(min(timeout_s, 0.001))
            return
        try:
            select.select([self._fd], [], [], timeout_s)
        except (OSError, ValueError):
            time.sleep(min(timeout_s, 0.001))

    def _wait_for_setpoint(self, t: float) -> bool:
        """Lockstep: poll for the spin budget, then block (handling all traffic either way) until a
        setpoint stamped >= t ms. False on timeout: lockstep_timeout_s, or start_timeout_s before
        the partner's first setpoint (then the tick's streams go out again every START_REPEAT_S)."""
        ep = self.ep
        t_ms = int(round(t * 1000.0))
        clock, spin = self.clock, self.spin
        start = clock()
        first = ep.counters["setpoints_received"] == 0
        timeout_s = self.start_timeout_s if first else self.lockstep_timeout_s
        next_repeat = start + START_REPEAT_S
        spin_end = start + spin.begin(start)
        spun_ok = True
        while not self.stop_requested:
            if ep.latest_setpoint_ms >= t_ms:
                spin.end(clock(), spun_ok)
                return True
            now = clock()
            if now < spin_end:       # busy-poll: the reply is usually a step of the companion away
                ep.poll(t)
                continue
            spun_ok = False
            left = timeout_s - (now - start)
            if left <= 0.0:
                spin.end(now, False)
                return False
            if first and now >= next_repeat:   # no partner yet: the first sample again
                ep.repeat_tick()
                next_repeat = now + START_REPEAT_S
            self._wait_io(min(left, 0.05))
            ep.poll(t)
        return True

    def run(self, duration_s: float | None = None, report=None, report_period_s: float = 5.0) -> RunStats:
        """Run until duration_s simulated seconds pass (None = until stopped). report(stats) is
        called about every report_period_s wall seconds."""
        v, fc, ep, dt = self.vehicle, self.fc, self.ep, self.dt
        wall0 = self.clock()
        pace_wall0, pace_t0 = wall0, v.t
        t_end = None if not duration_s else v.t + duration_s
        stats = self.stats
        resume_mark = ep.counters["setpoints_received"]
        next_report = wall0 + report_period_s
        while not self.stop_requested:
            t = v.t
            if t_end is not None and t >= t_end - 1e-9:
                break
            ep.poll(t)
            if self.pilot is not None:
                self._pilot_acts(t)
            meas = v.measure()
            landed = v.landed
            closed = ep.emit(t, meas, landed)
            if self.lockstep and self.free_running and ep.counters["setpoints_received"] > resume_mark:
                self.free_running = False
                ep.statustext(SEV_INFO, "lockstep: setpoints back, lockstep resumed")
            if not self.free_running and ep.closing_stream() is not None:
                if closed:
                    stats.exchanges += 1
                    waited_s = (self.start_timeout_s if ep.counters["setpoints_received"] == 0
                                else self.lockstep_timeout_s)
                    if not self._wait_for_setpoint(t):
                        self.free_running = True
                        ep.counters["lockstep_timeouts"] += 1
                        resume_mark = ep.counters["setpoints_received"]
                        pace_wall0, pace_t0 = self.clock(), t
                        ep.statustext(SEV_WARNING, f"lockstep: no setpoint {waited_s:g} s, free-running")
            else:
                # real-time pacing (realtime mode, lockstep that lost its partner, or no sample stream)
                while not self.stop_requested:
                    lag = (pace_wall0 + (t - pace_t0)) - self.clock()
                    if lag <= 0.0:
                        if lag < -MAX_REALTIME_LAG_S:
                            pace_wall0, pace_t0 = self.clock(), t
                        break
                    self._wait_io(lag)
                    ep.poll(t)
            throttle = fc.step(t, dt, meas.quat, meas.rates_frd, meas.pos_ned, meas.vel_ned, landed,
                               v.total_mass)
            self.airborne.update(fc.armed, landed, fc.out_controls[3], lambda: -v.state.pos_ned[2])
            v.set_armed(fc.armed)
            v.set_throttle(throttle)
            v.advance(dt)
            if len(v.faults.history) > self._faults_seen:
                self._announce_faults()
            if len(v.ground_events) > self._ground_seen:
                self._announce_ground()
            stats.ticks += 1
            if report is not None and stats.ticks % 1024 == 0 and self.clock() >= next_report:
                next_report += report_period_s
                stats.wall_s, stats.sim_s = self.clock() - wall0, v.t
                report(stats)
        ep.flush()
        stats.wall_s = self.clock() - wall0
        stats.sim_s = v.t
        return stats
