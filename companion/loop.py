"""The companion's control loop: the thin shell around the pure tick (companion/flight_tick.py).

One step (`FlightLoop.step(sample)`): `FlightTick.step` decides (mission start, the watch on the
autopilot and the pilot, ground contact, the position and attitude laws, tilt and duration
checks) -> its events are applied (log lines, landing, end reason) -> the sequencer ticks (its
commands leave before this tick's setpoint) -> `link.send_setpoint` -> the tick's record goes to
the flight log. The step takes the state sample's vehicle time as its clock, so it runs
identically in lockstep SITL and on the aircraft; the wall clock only times the step and ages
the samples (a stale state is held level at the thrust estimate). Pacing is separate
(`LockstepPacer`: once per new state sample; `MonotonicPacer`: a fixed rate on the monotonic
clock). The PX4 offboard sequence's shell is companion/sequencers.py.
"""
from __future__ import annotations

import math
import threading
import time

from companion.config import build_control_params, build_loop_params
from companion.flightlog.events import END_EVENT_PREFIX, NORMAL_ENDS
from companion.flight_summary import FlightSummary
from companion.flight_tick import EndReason, FlightTick, Land, MissionDone
from companion.offboard_sequence import Log
from companion.vehicle_state import StateSample
from mavwire.spin_wait import SpinBudget


_NAN3 = (math.nan, math.nan, math.nan)


# ----------------------------------------------------------------------------- pacers
class LockstepPacer:
    """Step once per new state sample (the autopilot's tick, closed by its ATTITUDE).

    spin_s (config loop.lockstep_spin_s) > 0: the loop thread reads its own socket
    (CompanionLink.read_sample: no reader-thread hand-over), busy-polling up to an adaptive
    budget of at most spin_s (mavwire/spin_wait.py) before it blocks. 0 (the default): the
    reader thread hands each sample over (docs/mavlink.md "Lockstep waits": own reads lost here
    when the cores were shared)."""
    kind = "lockstep"

    def __init__(self, link, timeout_s: float, spin_s: float = 0.0):
        self.link = link
        self.timeout_s = timeout_s
        self.missed = 0   # lockstep never misses a deadline: the plant waits for us
        self.spin = SpinBudget(spin_s)
        # None: the reader thread's hand-over (spin 0, or a link without own reads)
        self._read = getattr(link, "read_sample", None) if spin_s > 0 else None

    def wait(self, last_seq: int) -> StateSample | None:
        """The next sample after last_seq, or None after timeout_s wall seconds."""
        if self._read is None:
            return self.link.wait_sample(last_seq, self.timeout_s)
        return self._read(last_seq, self.timeout_s, self.spin)

    def done(self) -> None:
        """The loop stopped waiting: the link's reader thread takes the socket back at once."""
        release = getattr(self.link, "release_reads", None)
        if release is not None:
            release()


class MonotonicPacer:
    """Fixed-rate pacing on a monotonic clock: sleep until ~spin_s before each deadline, then spin.

    `wait_deadline()` returns once the next deadline has passed. Deadlines that passed before the
    call (the previous step overran) count as `missed`; only the latest of them is run, at once,
    instead of bursting to catch up. `clock_ns` and
    `sleep` are injectable for tests (defaults: time.perf_counter_ns, time.sleep).
    """
    kind = "realtime"

    def __init__(self, rate_hz: float, spin_s: float = 1e-4, clock_ns=time.perf_counter_ns,
                 sleep=time.sleep):
        self.period_ns = int(round(1e9 / rate_hz))
        self.spin_ns = int(spin_s * 1e9)
        self.clock_ns = clock_ns
        self.sleep = sleep
        self.next_ns = None
        self.missed = 0                # steps whose compute time exceeded the deadline
        self.pacer_missed = 0          # realtime deadlines that passed before the loop got there
        self._last_seq = 0

    def wait_deadline(self) -> int:
        """Block until the next deadline; returns the deadline (ns on clock_ns)."""
        now = self.clock_ns()
        if self.next_ns is None:
            self.next_ns = now + self.period_ns
        elif now > self.next_ns:   # the step overran: those deadlines are missed; run the last now
            late = (now - self.next_ns) // self.period_ns + 1
            self.missed += late
            self.next_ns += (late - 1) * self.period_ns
        deadline = self.next_ns
        remaining = deadline - now
        if remaining > self.spin_ns:
            self.sleep((remaining - self.spin_ns) * 1e-9)
        while self.clock_ns() < deadline:
            pass
        self.next_ns = deadline + self.period_ns
        return deadline


class RealtimeSampler:
    """Realtime pacing with a link: at each deadline, the newest sample (None if none is newer)."""
    kind = "realtime"

    def __init__(self, link, pacer: MonotonicPacer):
        self.link = link
        self.pacer = pacer

    @property
    def missed(self) -> int:
        return self.pacer.missed

    def wait(self, last_seq: int) -> StateSample | None:
        self.pacer.wait_deadline()
        s = self.link.latest()
        return s if s is not None and s.seq > last_seq else None


# ----------------------------------------------------------------------------- the loop
def _from_tick(name: str, doc: str) -> property:
    return property(lambda self: getattr(self.tick, name), doc=doc)


class FlightLoop:
    """Runs one flight. link: CompanionLink; controller: AttitudeController or None (px4);
    position: PositionController; mission: Mission; writer: FlightLogWriter (or None);
    cfg: CompanionConfig; vehicle: the control core's VehicleParams (default: from cfg).
    `run(pacer)` blocks until the flight ends; `stop()` ends it, `abort()` lands first."""

    def __init__(self, link, controller, position, mission, writer, cfg, vehicle=None,
                 autonomous: bool = True):
        if vehicle is None:   # the control core's VehicleParams, built from the config as the CLI does
            vehicle = build_control_params(cfg).vehicle
        self.params = build_loop_params(cfg)
        self.tick = FlightTick(self.params.tick, vehicle, controller, position, mission, autonomous)
        self.link, self.writer = link, writer
        self.deadline_s = self.params.deadline_fraction * self.tick.nominal_dt
        self.max_sample_age_s = self.params.tick.max_sample_age_s
        self.holding = False           # stale state: level at the thrust estimate, until fresh samples
        self.holds = 0                 # hold episodes this flight
        self._lockstep = False         # set by run(): the plant waits for us
        # flight state the sequencer reads on its tick (Events: Flight's Ctrl-C path sets them too)
        self.stop_requested = threading.Event()
        self.abort_requested = threading.Event()   # Ctrl-C: the sequencer lands, the loop keeps ticking
        self.mission_done = threading.Event()
        self.last_sample: StateSample | None = None
        self.end_reason = ""
        self.steps = 0
        self.missed = 0                # steps whose compute time exceeded the deadline
        self.pacer_missed = 0          # realtime deadlines that passed before the loop got there
        self._last_seq = 0
        self._last_step_ns = None
        self._last_setpoint = None
        self.compute_s = []            # per-step compute times (bench/report), bounded below
        self._keep_compute = 200_000
        self.on_tick = None            # called with the loop once per run() iteration (service watchdog, health)
        self.sequencer = None          # OffboardSequencer / PilotSequencer: stepped once per sample (tick)
        # the loop's own record of the flight (O(1) memory): the results when the log stops
        self.summary = FlightSummary()
        self._summary_lock = threading.Lock()   # events come from other threads too

    controller = _from_tick("controller", "the attitude controller (None: px4)")
    t0 = _from_tick("t0", "vehicle time the mission started, s (None before it, or while the pilot flies)")
    first_t = _from_tick("first_t", "vehicle time of the first step, s")
    _last_t = _from_tick("last_t", "vehicle time of the last step, s (None before the first)")
    phase = _from_tick("phase", "mission phase of the last step (the CLI's status line)")
    takeover = _from_tick("takeover", "why the autopilot took control from us ('' if it did not)")
    down = _from_tick("down", "the vehicle is down: land detector and own ground contact agree")
    lost_control = _from_tick("lost_control", "tilt went beyond LOST_CONTROL_TILT_RAD in flight")
    observer_input_counts = _from_tick("observer_input_counts", "steps fed the motors' or our own torque")

    # --------------------------------------------------------------- control from other threads
    def start_mission(self) -> None:
        """Called once armed in OFFBOARD: the mission clock starts at the next sample."""
        self.tick.start_mission()

    def abort(self, reason: str) -> None:
        """Interrupt the mission: the sequencer hands over to AUTO.LAND; the loop keeps streaming."""
        if not self.end_reason:
            self.end_reason = reason
        self.abort_requested.set()

    def stop(self, reason: str = "stop requested") -> None:
        if not self.end_reason:
            self.end_reason = reason
        self.stop_requested.set()

    @property
    def streamed_s(self) -> float:
        """Vehicle seconds of setpoints streamed so far."""
        if self.first_t is None or self.last_sample is None:
            return 0.0
        return self.last_sample.t_s - self.first_t

    @property
    def active(self) -> bool:
        return self.t0 is not None

    # --------------------------------------------------------------- one step
    def step(self, s: StateSample) -> None:
        """One control step for state sample s (its t_s is the step's clock)."""
        t0_ns = time.perf_counter_ns()
        self.holding = False
        self.last_sample = s
        out = self.tick.step(s, self.stop_requested.is_set(), self.abort_requested.is_set())
        self._apply(out.events, s.t_s)
        if self.sequencer is not None:   # its commands leave before this tick's setpoint
            self.sequencer.tick(s)
        self.link.send_setpoint(out.setpoint)   # the sample's own time stamps it: lockstep contract
        self._last_setpoint = out.setpoint
        compute_s = (time.perf_counter_ns() - t0_ns) * 1e-9
        period_s = (t0_ns - self._last_step_ns) * 1e-9 if self._last_step_ns is not None else 0.0
        self._last_step_ns = t0_ns
        if compute_s > self.deadline_s:
            self.missed += 1
        self._summarise(out.record)
        if self.writer is not None:
            self._write(out.record, period_s, compute_s)
        self.steps += 1
        if len(self.compute_s) < self._keep_compute:
            self.compute_s.append(compute_s)

    def _apply(self, events, t: float) -> None:
        """The tick's events: log lines at the sample's time, landing, end reason, mission done."""
        for e in events:
            if isinstance(e, Log):
                self._event(t, e.level, e.text)
            elif isinstance(e, Land):
                self.abort(e.reason)             # the sequencer lands and disarms
            elif isinstance(e, EndReason):
                if not self.end_reason:
                    self.end_reason = e.reason
            elif isinstance(e, MissionDone):
                (self.mission_done.set if e.done else self.mission_done.clear)()

    def _summarise(self, r) -> None:
        """The tick into the loop's own record: what the log's tick holds of state, setpoint and
        motors (companion/flight_summary.py)."""
        s, sp, ref = r.sample, r.attitude_sp, r.ref_pos_ned
        ref = _NAN3 if ref is None else ref
        q, e, p = s.quat_wxyz, s.euler, s.pos_ned
        with self._summary_lock:
            m = self.summary
            m.state(r.t_s, e[0], e[1], q[1], q[2], p[0], p[1], p[2], s.vel_ned[2])
            m.setpoint(r.t_s, sp[0], sp[1], ref[0], ref[1], ref[2], r.phase)
            if s.motors is not None:       # as the log: no outputs yet, no motor sample
                m.motors(r.t_s, s.motors)

    def own_record(self) -> dict:
        """The results row and in-control verdict from the loop's own record of every tick
        (FlightSummary.result()), whatever became of the log."""
        with self._summary_lock:
            return self.summary.result("no vehicle state reached the loop")

    def _write(self, r, period_s: float, compute_s: float) -> None:
        """The tick's record into the flight log (O(1) calls onto the writer's queue)."""
        w, t, s, sp, u = self.writer, r.t_s, r.sample, r.attitude_sp, r.command
        w.vehicle_state(t, s.quat_wxyz, s.rates_frd, s.pos_ned, s.vel_ned, s.euler)
        w.setpoint(t, sp[0], sp[1], sp[2], r.thrust_n, r.ref_pos_ned, r.ref_vel_ned, r.phase)
        if r.diag is not None:
            w.control_axes(t, {
                name: {"z1": d.z1, "z2": d.z2, "z3": d.z3, "nn": d.nn, "u": d.u_unsat,
                       "u_sat": u[i], "u_obs": d.u_obs, "x_d": sp[i]}
                for i, (name, d) in enumerate(zip(("roll", "pitch", "yaw"), r.diag))})
        w.command(t, u, r.thrust_n, r.setpoint.normalized, self.tick.output_mode)
        w.motors(t, s.motors)
        w.timing(t, period_s, compute_s, self.missed)

    def sample_age_s(self) -> float:
        """Wall seconds since the newest state sample arrived (inf before the first)."""
        s = self.last_sample
        return math.inf if s is None else (time.monotonic_ns() - s.rx_ns) * 1e-9

    def hold(self, age_s: float) -> None:
        """Stale state: send the safe output (level attitude, zero torque, the current thrust
        estimate) and re-initialise the observers from the measured state when samples return."""
        s = self.last_sample
        if s is None:
            return
        if not self.holding:
            self.holding = True
            self.holds += 1
            self._event(s.t_s, "WARNING", f"state stale ({age_s:.2f} s without a sample): holding "
                                          f"level at thrust {self.tick.last_thrust_n:.0f} N"
                                          + (" (lockstep: nothing sent, the plant waits for us or "
                                             "has taken over)" if self._lockstep else ""))
        if self._lockstep:
            # the plant is waiting for this tick's setpoint, already sent: a second one stamped
            # with the same tick could replace it; if the link is cut, nothing arrives anyway
            return
        self.link.send_setpoint(self.tick.hold_setpoint(s))

    def record_end(self) -> None:
        """Write the end reason into the log (`flight end: REASON`, read by the evaluation)."""
        reason = self.end_reason or "stopped"
        self._event(self._last_t or 0.0, "INFO" if reason in NORMAL_ENDS else "ERROR",
                    END_EVENT_PREFIX + reason)

    def resend_last(self) -> None:
        """Repeat the last setpoint (realtime pacing with no new sample) to keep the stream alive."""
        if self._last_setpoint is not None:
            self.link.send_setpoint(self._last_setpoint)

    def _event(self, t: float, level: str, text: str) -> None:
        with self._summary_lock:
            self.summary.event(t, level, text)
        if self.writer is not None:
            self.writer.event(t, level, text)

    def _forward_link_events(self) -> None:
        for e in self.link.drain_events():   # stamped by the link with the vehicle time it arrived at
            self._event(e.t_s, e.level, e.text)

    # --------------------------------------------------------------- the run loop
    def run(self, pacer) -> str:
        """Step until stop(); returns the end reason. Link events are forwarded to the log."""
        try:
            return self._run(pacer)
        finally:   # also when interrupted (Ctrl-C twice): the report reads pacer_missed
            if hasattr(pacer, "done"):
                pacer.done()
            self.pacer_missed = getattr(pacer, "missed", 0)

    def _run(self, pacer) -> str:
        last_seq = self._last_seq
        self._lockstep = pacer.kind == "lockstep"
        link_loss_s = self.params.link_loss_s
        stalled_s = pacer.timeout_s if pacer.kind == "lockstep" else self.params.sample_timeout_s
        if pacer.kind == "lockstep":    # wake up in time to hold when samples stop
            pacer.timeout_s = min(pacer.timeout_s, self.max_sample_age_s)
        stalled = False
        n = 0
        on_tick = self.on_tick
        while not self.stop_requested.is_set():
            s = pacer.wait(last_seq)
            if s is None:
                if self.sequencer is not None:   # no sample: only its wall caps advance
                    self.sequencer.tick(None)
                age = self.sample_age_s()
                if age > self.max_sample_age_s and self.t0 is not None and not self.takeover:
                    self.hold(age)
                elif pacer.kind == "realtime":
                    self.resend_last()
                if not stalled and age > stalled_s and self.last_sample is not None:
                    stalled = True
                    self._event(self._last_t or 0.0, "WARNING",
                                f"no state sample for {stalled_s} s (link stalled)")
            else:
                if stalled:
                    stalled = False
                    self._event(s.t_s, "INFO", "state samples resumed")
                last_seq = self._last_seq = s.seq
                self.step(s)
            if on_tick is not None:
                on_tick(self)
            n += 1
            if n % 64 == 0 or s is None:
                self._forward_link_events()
                # lost = nothing at all from the autopilot (a slow lockstep plant sends its 1 Hz
                # sim-time HEARTBEAT rarely in wall time, but its samples keep coming)
                if self.link.rx_age_s() > link_loss_s:
                    self._event(self._last_t or 0.0, "ERROR",
                                f"link lost: nothing from the autopilot for {link_loss_s} s")
                    self.stop("link lost")
        n = self.observer_input_counts
        if n["motors"] or n["command"]:
            self._event(self._last_t or 0.0, "INFO",
                        f"observer input: motor outputs {n['motors']} steps, own command {n['command']}")
        self._forward_link_events()
        return self.end_reason
