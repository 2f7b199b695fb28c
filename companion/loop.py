"""The companion's control loop (thin shell around the pure control core).

One step (`FlightLoop.step(sample)`): snapshot → mission reference → position loop → attitude
controller (or the autopilot's attitude loop in attitude-output mode) → send → log. The step takes
the state sample's vehicle time as its clock, so it runs identically in lockstep SITL and on the
aircraft. Pacing is separate (`LockstepPacer`: once per new state sample; `MonotonicPacer`: a
fixed rate on the monotonic clock). `OffboardSequencer` runs the PX4 offboard sequence
(companion/offboard_sequence.py, a pure state machine) stepped by the loop once per state sample
on vehicle time, its commands sent before that tick's setpoint and never waited for, so they
never stall the setpoint stream and in lockstep take effect at the same plant step every run:
setpoints stream first (≥ offboard_prestream_s), then DO_SET_MODE OFFBOARD (ACK checked,
retried), then arm (ACK checked); after the mission and the autopilot's "landed", disarm.
"""
from __future__ import annotations

import math
import threading
import time

from companion.link import LinkError
from companion.vehicle_state import PX4_MAIN_OFFBOARD, StateSample, mode_name
from companion.flightlog.events import END_EVENT_PREFIX, NORMAL_ENDS, PILOT_END
from companion.mav import mavlink
from companion.control.ground import LIFTOFF_CONFIRM_S

_RAD2DEG = 180.0 / math.pi
LOST_CONTROL_TILT_RAD = math.radians(60.0)   # |roll| or |pitch| beyond this while flying: lost control
MAV_RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
FAILSAFE_PREFIX = "failsafe"    # end reasons of an autopilot take-over


# ----------------------------------------------------------------------------- pacers
class LockstepPacer:
    """Step once per new state sample (the autopilot's tick, closed by its ATTITUDE).

    spin_s (config loop.lockstep_spin_s) > 0: the loop thread reads its own socket
    (CompanionLink.read_sample: no reader-thread hand-over), busy-polling up to an adaptive
    budget of at most spin_s (companion/spin_wait.py) before it blocks. 0 (the default): the
    reader thread hands each sample over (docs/mavlink.md "Lockstep waits": own reads lost here
    when the cores were shared)."""
    kind = "lockstep"

    def __init__(self, link, timeout_s: float, spin_s: float = 0.0):
        from companion.spin_wait import SpinBudget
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
class FlightLoop:
    """Runs one flight. link: CompanionLink; controller: AttitudeController or None (px4);
    position: PositionController; mission: Mission; writer: FlightLogWriter (or None);
    cfg: CompanionConfig. `run(pacer)` blocks until the flight ends; `stop()` ends it."""

    def __init__(self, link, controller, position, mission, writer, cfg, vehicle=None,
                 autonomous: bool = True):
        from companion.control import (AttitudeSetpoint, AxisState3, GroundContact, TorqueOutput,
                                       attitude_target)
        self._AxisState3, self._AttitudeSetpoint = AxisState3, AttitudeSetpoint
        self._GroundContact = GroundContact
        self.ground = GroundContact()
        self._attitude_target = attitude_target
        self.link, self.controller, self.position, self.mission = link, controller, position, mission
        self.writer = writer
        self.cfg = cfg
        if vehicle is None:   # the control core's VehicleParams, built from the config as the CLI does
            from companion.config import build_control_params
            vehicle = build_control_params(cfg).vehicle
        self.thrust_max_n = float(vehicle.thrust_max_n)
        self.torque_output = TorqueOutput(vehicle.torque_max_nm)
        self.output_mode = cfg.output_mode
        from companion.control.excitation import excitation_from_config, excitation_rad
        self.excitation = excitation_from_config(cfg.section("excitation"))   # data collection
        self._excitation_rad = excitation_rad if self.excitation.kind != "none" else None
        # the observer's input: the torque rebuilt from the autopilot's motor outputs, or our command
        self.motor_model = None
        # (rates mode: the observer's input is our rate command, the rate loop's input)
        if (controller is not None and cfg.get("attitude.observer_input") == "motors"
                and self.output_mode != "rates"):
            from companion.control.applied_torque import MotorOutputModel, is_fresh
            self.motor_model = MotorOutputModel(vehicle.mixer, self.thrust_max_n / 4.0)
            self._is_fresh = is_fresh
        self.observer_input_counts = {"motors": 0, "command": 0}
        # hand-over (control/handover.py): the pilot arms and selects OFFBOARD; we track until then
        self.autonomous = autonomous
        self._plan = mission                   # the configured mission (a ground engagement flies it)
        self.engagements = 0                   # switches to OFFBOARD by the pilot
        from companion.control.applied_torque import MotorOutputModel as _Mom, is_fresh as _fresh
        self._outputs = _Mom(vehicle.mixer, self.thrust_max_n / 4.0)   # measured thrust and torque
        self._outputs_fresh = _fresh
        self.mass_kg = float(vehicle.mass_kg + vehicle.payload_kg)
        self.gravity = float(vehicle.gravity_mps2)
        if self.output_mode in ("torque", "rates") and controller is None:
            raise ValueError(f"{self.output_mode} output needs an attitude controller (px4 flies "
                             f"attitude output)")
        self.rate_hz = float(cfg.get("loop.rate_hz"))
        self.nominal_dt = 1.0 / self.rate_hz
        self.deadline_s = cfg.get("loop.deadline_fraction") * self.nominal_dt
        self.duration_s = float(cfg.get("flight.duration_s"))
        self.max_sample_age_s = float(cfg.get("link.max_sample_age_s"))
        self.holding = False           # stale state: level at the thrust estimate, until fresh samples
        self.holds = 0                 # hold episodes this flight
        self._lockstep = False         # set by run(): the plant waits for us
        self._last_thrust_n = 0.0      # the thrust estimate a hold keeps
        self._was_offboard = False     # the autopilot was in OFFBOARD during the mission
        self.takeover = ""             # why the autopilot took control from us ('' if it did not)
        # flight state the sequencer reads on its tick (Events: Flight's Ctrl-C path sets them too)
        self.stop_requested = threading.Event()
        self.abort_requested = threading.Event()   # Ctrl-C: the sequencer lands, the loop keeps ticking
        self.mission_done = threading.Event()
        self._start_mission = False
        self.t0 = None                 # vehicle time the mission started (s)
        self.first_t = None            # vehicle time of the first step (s)
        self.last_sample: StateSample | None = None
        self.lost_control = False
        self.end_reason = ""
        self.steps = 0
        self.missed = 0                # steps whose compute time exceeded the deadline
        self.pacer_missed = 0          # realtime deadlines that passed before the loop got there
        self._last_seq = 0
        self.max_tilt_rad = 0.0
        self._duration_reached = False
        self.phase = "idle"            # mission phase of the last step
        self._last_t = None
        self._last_step_ns = None
        self._last_setpoint = None
        self.compute_s = []            # per-step compute times (bench/report), bounded below
        self._keep_compute = 200_000
        self.on_tick = None            # called with the loop once per run() iteration (service watchdog, health)
        self.sequencer = None          # OffboardSequencer / PilotSequencer: stepped once per sample (tick)

    # --------------------------------------------------------------- control from other threads
    def start_mission(self) -> None:
        """Called once armed in OFFBOARD: the mission clock starts at the next sample."""
        self._start_mission = True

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
        t = s.t_s
        dt = t - self._last_t if self._last_t is not None else self.nominal_dt
        # a gap in the samples' own (vehicle) time: start the observers and networks from the
        # measured state (the take-off path, on_ground), integrate nothing over the gap. A wall-
        # clock stall with contiguous stamps (a slow lockstep plant) lost nothing: no re-init.
        resume = dt > self.max_sample_age_s and self._last_t is not None
        if resume:
            self._event(t, "WARNING", f"state samples back after a {dt:.3f} s gap: observers and "
                                      f"networks re-initialised from the measured state")
        self.holding = False
        if resume or not dt > 0.0:
            dt = self.nominal_dt
        self._last_t = t
        if self.first_t is None:
            self.first_t = t
        self.last_sample = s
        roll, pitch, yaw = s.euler
        if not self.autonomous:
            self._pilot_watch(s, t)
        if self._start_mission and self.t0 is None:
            self.t0 = t
            self.position.reset()
            if self.controller is not None:
                self.controller.reset()
            # take off from where the vehicle stands (control/mission.py)
            self.mission = self.mission.from_home(s.pos_ned)
            self.ground = self._GroundContact(s.pos_ned[2], liftoff_confirm_s=LIFTOFF_CONFIRM_S)
            if s.landed_flag is False:   # started in the air: nothing to hold (the land detector
                self.ground.on_ground = False   # decides only here; later it clears on thrust alone)
            x, y, z = s.pos_ned
            self._event(t, "INFO", f"mission starts from ({x:.2f}, {y:.2f}, {z:.2f}) m NED; "
                                   f"mission time {self.mission.duration_s:.1f} s")
        w = self.writer

        if self.t0 is not None and not self.takeover and self.autonomous:
            self._watch_mode(s, t)
        if self.t0 is None and not self.autonomous:   # the pilot flies: track what the vehicle does
            ref_pos, ref_vel, phase = s.pos_ned, (0.0, 0.0, 0.0), "pilot"
            att_sp = self._AttitudeSetpoint(roll, pitch, yaw)
            thrust_n, tau = self._measured_outputs(s)
            torque = s.rates_frd if self.output_mode == "rates" else tau
            diag = None
        elif self.t0 is None:  # pre-flight stream: level, zero thrust, nothing integrates
            ref_pos, ref_vel, phase = s.pos_ned, (0.0, 0.0, 0.0), "idle"
            att_sp = self._AttitudeSetpoint(0.0, 0.0, yaw)
            thrust_n = 0.0
            torque = (0.0, 0.0, 0.0)
            diag = None
        else:
            tm = t - self.t0
            ref = self.mission.reference(tm)
            ref_pos, ref_vel, phase = ref[0], ref[1], ref[3]
            if self.takeover:   # the autopilot flies (failsafe): no mission, neutral setpoints
                ref_pos, ref_vel, phase = s.pos_ned, (0.0, 0.0, 0.0), "autopilot"
                att_sp = self._AttitudeSetpoint(0.0, 0.0, yaw)
                thrust_n, torque, diag = self._last_thrust_n, (0.0, 0.0, 0.0), None
            elif phase == "done":
                att_sp = self._AttitudeSetpoint(0.0, 0.0, ref[2])
                thrust_n, torque, diag = 0.0, (0.0, 0.0, 0.0), None
                if not self.mission_done.is_set():
                    self.mission_done.set()
                    self._event(t, "INFO", f"mission complete at mission time {tm:.2f} s")
            else:
                g = self.ground
                was_on_ground = g.on_ground
                on_ground = g.update(s.landed_flag, s.pos_ned[2], s.vel_ned[2], t)
                if was_on_ground and not on_ground:
                    self._event(t, "INFO", f"lift-off at mission time {tm:.2f} s")
                att_sp, thrust_n = self.position.step(s.pos_ned, s.vel_ned, yaw, ref, dt, on_ground)
                if self._excitation_rad is not None and phase == "path":   # collect: doublets/chirps
                    ex = self._excitation_rad(tm, self.excitation)
                    att_sp = self._AttitudeSetpoint(att_sp[0] + ex[0], att_sp[1] + ex[1], att_sp[2] + ex[2])
                if self.controller is not None:
                    if self.motor_model is not None:
                        self._feed_applied_torque(s)
                    p, q, r = s.rates_frd
                    cmd = self.controller.step(self._AxisState3(roll, pitch, yaw, p, q, r), att_sp, dt,
                                               on_ground or resume)
                    torque, diag = cmd.torque_nm, cmd.diag
                    for axis, why in self.controller.take_network_faults():
                        self._event(t, "ERROR", f"{axis} network switched off, flying on the plain "
                                                f"observer estimate: {why}")
                else:
                    torque, diag = (0.0, 0.0, 0.0), None
                self._last_thrust_n = thrust_n      # the estimate a hold keeps
            tilt = abs(roll) if abs(roll) > abs(pitch) else abs(pitch)
            if tilt > self.max_tilt_rad:
                self.max_tilt_rad = tilt
            if tilt > LOST_CONTROL_TILT_RAD and not self.lost_control:
                self.lost_control = True
                self._event(t, "ERROR", f"lost control: tilt {tilt * _RAD2DEG:.1f} deg")
            if (self.duration_s > 0 and tm >= self.duration_s and not self._duration_reached
                    and not self.stop_requested.is_set() and not self.takeover):
                self._duration_reached = True   # once: the loop keeps ticking while it lands
                self._event(t, "INFO", f"flight duration {self.duration_s:g} s reached: landing")
                self.abort("duration reached")   # the sequencer lands and disarms

        self.phase = phase             # read by the CLI's status line
        if self.sequencer is not None:   # its commands leave before this tick's setpoint
            self.sequencer.tick(s)
        # send (the sample's own time stamps the setpoint: lockstep contract)
        thrust_norm = thrust_n / self.thrust_max_n
        thrust_norm = 0.0 if thrust_norm < 0.0 else 1.0 if thrust_norm > 1.0 else thrust_norm
        if self.output_mode == "torque":
            nr, np_, ny = self.torque_output.normalise(torque)
            self.link.send_actuator_controls(s.t_ms * 1000, nr, np_, ny, thrust_norm)
            normalized = (nr, np_, ny, thrust_norm)
            self._last_setpoint = ("torque", normalized)
        elif self.output_mode == "rates":    # torque holds the law's body-rate command, rad/s
            self.link.send_rates_target(s.t_ms, torque, thrust_norm)
            normalized = (torque[0], torque[1], torque[2], thrust_norm)
            self._last_setpoint = ("rates", (torque, thrust_norm))
        else:
            quat, _ = self._attitude_target(att_sp[0], att_sp[1], att_sp[2], thrust_n, self.thrust_max_n)
            self.link.send_attitude_target(s.t_ms, quat, thrust_norm)
            normalized = (quat[1], quat[2], quat[3], thrust_norm)
            self._last_setpoint = ("attitude", (quat, thrust_norm))
        compute_s = (time.perf_counter_ns() - t0_ns) * 1e-9

        # log (O(1) calls onto the writer's queue)
        if w is not None:
            w.vehicle_state(t, s.quat_wxyz, s.rates_frd, s.pos_ned, s.vel_ned, s.euler)
            w.setpoint(t, att_sp[0], att_sp[1], att_sp[2], thrust_n, ref_pos, ref_vel, phase)
            if diag is not None:
                sp = att_sp
                w.control_axes(t, {
                    name: {"z1": d.z1, "z2": d.z2, "z3": d.z3, "nn": d.nn, "u": d.u_unsat,
                           "u_sat": torque[i], "u_obs": d.u_obs, "x_d": sp[i]}
                    for i, (name, d) in enumerate(zip(("roll", "pitch", "yaw"), diag))})
            w.command(t, torque, thrust_n, normalized, self.output_mode)
            w.motors(t, s.motors)
        period_s = (t0_ns - self._last_step_ns) * 1e-9 if self._last_step_ns is not None else 0.0
        self._last_step_ns = t0_ns
        if compute_s > self.deadline_s:
            self.missed += 1
        if w is not None:
            w.timing(t, period_s, compute_s, self.missed)
        self.steps += 1
        if len(self.compute_s) < self._keep_compute:
            self.compute_s.append(compute_s)

    def _measured_outputs(self, s: StateSample) -> tuple:
        """(collective thrust N, applied torque N m) from this tick's motor outputs; the last
        thrust estimate and zero torque when they are stale or not throttles."""
        f = self._outputs.thrusts(s.motors) if self._outputs_fresh(s.motors_t_s, s.t_s,
                                                                   self.nominal_dt) else None
        if f is None:
            return self._last_thrust_n, (0.0, 0.0, 0.0)
        self._last_thrust_n = f[0] + f[1] + f[2] + f[3]
        return self._last_thrust_n, self._outputs.torque(s.motors)

    def _pilot_watch(self, s: StateSample, t: float) -> None:
        """flight.autonomous off: in control exactly while the autopilot is armed in OFFBOARD (the
        pilot's switch); from the measured state at the switch, yielding at the first sample
        that shows another mode (control/handover.py)."""
        engaged = s.main_mode == PX4_MAIN_OFFBOARD and s.armed
        if engaged and self.t0 is None and not self.stop_requested.is_set():
            from companion.control.handover import HoldHere, vertical_integrator_for
            thrust_n, tau = self._measured_outputs(s)
            self.t0 = t
            self.engagements += 1
            self.mission_done.clear()
            self.position.reset()
            on_ground = s.landed_flag is not False and s.landed
            self.ground = self._GroundContact(s.pos_ned[2], liftoff_confirm_s=LIFTOFF_CONFIRM_S)
            if on_ground:
                self.mission = self._plan.from_home(s.pos_ned)
            else:
                self.ground.on_ground = False
                self.mission = HoldHere(s.pos_ned, s.euler[2])
                p = self.position.p
                roll, pitch = s.euler[0], s.euler[1]
                self.position.iz = vertical_integrator_for(
                    thrust_n, math.cos(roll) * math.cos(pitch), s.vel_ned[2], self.mass_kg,
                    self.gravity, p.kp_vel[1], p.integ_max_z_mps2)
            if self.controller is not None:
                self.controller.reset()
                if self.output_mode == "torque" and not on_ground:
                    for ax, u in zip(self.controller.axes, tau):   # steady: f = -g0 u_applied
                        ax.z3_start = -ax.g0 * u
                        ax.u_applied = u
            x, y, z = s.pos_ned
            self._event(t, "INFO", f"pilot switched to OFFBOARD: companion in control from the measured "
                                   f"state at ({x:.2f}, {y:.2f}, {z:.2f}) m NED, thrust {thrust_n:.0f} N, "
                                   + ("flying the mission" if on_ground else "holding this point"))
        elif not engaged and self.t0 is not None:
            self.t0 = None
            why = mode_name(s.main_mode, s.sub_mode) if s.armed else "disarmed"
            self._event(t, "INFO", f"pilot took control ({why}): companion yields, streaming setpoints "
                                   f"that track the vehicle")

    def _feed_applied_torque(self, s: StateSample) -> None:
        """Observer input (control/applied_torque.py): the torque the mixer applied over the last
        period, from this tick's motor outputs; the controller's own command if they are stale
        or not throttles."""
        tau = None
        if self._is_fresh(s.motors_t_s, s.t_s, self.nominal_dt):
            tau = self.motor_model.torque(s.motors)
        if tau is None:
            self.observer_input_counts["command"] += 1
        else:
            self.controller.set_applied_torque(tau)
            self.observer_input_counts["motors"] += 1

    def _watch_mode(self, s: StateSample, t: float) -> None:
        """The autopilot leaving OFFBOARD on its own during the mission (offboard-loss failsafe,
        a pilot's mode switch): stop the mission, never ask for OFFBOARD again (PX4 does not hand
        control back by itself, and a companion must not take it back from a failsafe)."""
        if s.main_mode == PX4_MAIN_OFFBOARD:
            self._was_offboard = True
            return
        if not self._was_offboard or self.abort_requested.is_set():
            return      # our own AUTO.LAND (duration, Ctrl-C) is no take-over
        if self.mission_done.is_set() and (s.landed or not s.armed):
            return      # nor is a mode change at the mission's end, on the ground; in the air it is
        critical = s.system_status == mavlink.MAV_STATE_CRITICAL
        self.takeover = (f"{FAILSAFE_PREFIX}: autopilot switched to {mode_name(s.main_mode, s.sub_mode)}"
                         + (" (system_status CRITICAL)" if critical else ""))
        self._event(t, "ERROR", f"{self.takeover}; mission stopped, not re-requesting OFFBOARD, "
                                f"waiting for the autopilot to land and disarm")
        if not self.end_reason:
            self.end_reason = self.takeover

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
                                          f"level at thrust {self._last_thrust_n:.0f} N"
                                          + (" (lockstep: nothing sent, the plant waits for us or "
                                             "has taken over)" if self._lockstep else ""))
        if self._lockstep:
            # the plant is waiting for this tick's setpoint, already sent: a second one stamped
            # with the same tick could replace it; if the link is cut, nothing arrives anyway
            return
        thrust = self._last_thrust_n / self.thrust_max_n
        thrust = 0.0 if thrust < 0.0 else 1.0 if thrust > 1.0 else thrust
        if self.output_mode == "torque":
            self.link.send_actuator_controls(s.t_ms * 1000, 0.0, 0.0, 0.0, thrust)
        else:
            quat, _ = self._attitude_target(0.0, 0.0, s.euler[2], self._last_thrust_n, self.thrust_max_n)
            self.link.send_attitude_target(s.t_ms, quat, thrust)

    def record_end(self) -> None:
        """Write the end reason into the log (`flight end: REASON`, read by the evaluation)."""
        reason = self.end_reason or "stopped"
        self._event(self._last_t or 0.0, "INFO" if reason in NORMAL_ENDS else "ERROR",
                    END_EVENT_PREFIX + reason)

    def resend_last(self) -> None:
        """Repeat the last setpoint (realtime pacing with no new sample) to keep the stream alive."""
        s = self.last_sample
        if self._last_setpoint is None or s is None:
            return
        kind, val = self._last_setpoint
        if kind == "torque":
            self.link.send_actuator_controls(s.t_ms * 1000, *val)
        elif kind == "rates":
            self.link.send_rates_target(s.t_ms, val[0], val[1])
        else:
            self.link.send_attitude_target(s.t_ms, val[0], val[1])

    def _event(self, t: float, level: str, text: str) -> None:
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
        link_loss_s = self.cfg.get("link.link_loss_s")
        stalled_s = pacer.timeout_s if pacer.kind == "lockstep" else self.cfg.get("link.sample_timeout_s")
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


# ----------------------------------------------------------------------------- PX4 offboard sequence
class OffboardSequencer:
    """The shell of companion/offboard_sequence.py: the loop steps it once per state sample
    (`tick`, before that tick's setpoint is sent, so in lockstep the autopilot handles a command
    before its next physics step and ACKs it before the next sample) and on iterations without
    one (`tick(None)`: only the wall caps advance). It sends the sequence's commands without
    blocking, hands back their ACKs and applies the rest to the loop. Waits count vehicle time
    (capped on the wall clock: lockstep 5 v + 5 s, realtime v), so in lockstep the flight does
    not depend on how fast either process runs.

    stream >= prestream_s of setpoints -> DO_SET_MODE OFFBOARD (retried while rejected) -> arm ->
    loop.start_mission() -> the mission's end -> "landed" -> disarm -> loop.stop(). On
    loop.abort() (Ctrl-C, duration reached) AUTO.LAND and disarm on touchdown; after the
    autopilot's failsafe take-over no command at all. A failure is logged and stops the flight
    (`error` says why).
    """

    def __init__(self, link, loop: FlightLoop, cfg):
        from companion.offboard_sequence import (OffboardSequence, lockstep_wall_cap,
                                                 realtime_wall_cap)
        self.link, self.loop = link, loop
        lockstep = cfg.get("loop.mode") == "lockstep"
        self.core = OffboardSequence(
            cfg.get("link.offboard_prestream_s"), cfg.get("link.command_timeout_s"),
            cfg.get("link.command_retries"), cfg.get("flight.disarm_timeout_s"),
            wall_cap=lockstep_wall_cap if lockstep else realtime_wall_cap)
        self._pending = None          # link.PendingCommand of the outstanding command

    @property
    def error(self) -> str:
        return self.core.error

    @property
    def armed(self) -> bool:
        return self.core.armed

    def start(self) -> "OffboardSequencer":
        """Attach to the loop: from now on every loop iteration steps the sequence."""
        self.loop.sequencer = self
        return self

    def tick(self, s: StateSample | None) -> None:
        loop = self.loop
        p = self._pending
        ack = None
        if p is not None and p.answered:
            ack = p.result
            self.link.forget(p)
            self._pending = None
        last = loop.last_sample
        actions = self.core.step(
            s.t_s if s is not None else None, time.monotonic(), loop.streamed_s,
            bool(last is not None and last.armed), bool(last is not None and last.landed),
            loop.mission_done.is_set(), loop.takeover, loop.abort_requested.is_set(), ack)
        if actions:
            self._apply(actions)

    def _apply(self, actions) -> None:
        from companion.offboard_sequence import Log, Send, StartMission, Stop
        loop = self.loop
        for a in actions:
            if isinstance(a, Send):
                if self._pending is not None:
                    self.link.forget(self._pending)
                    self._pending = None
                try:
                    self._pending = self.link.send_command(a.command, a.params, a.confirmation)
                except (LinkError, OSError) as exc:
                    self._apply(self.core.fail(f"link error: {a.name} not sent: {exc}"))
                    return
            elif isinstance(a, Log):
                s = loop.last_sample
                loop._event(s.t_s if s else 0.0, a.level, a.text)
            elif isinstance(a, StartMission):
                loop.start_mission()
            elif isinstance(a, Stop):
                loop.stop(a.reason)


# ----------------------------------------------------------------------------- the pilot's flight
class PilotSequencer:
    """flight.autonomous off: the pilot arms and switches modes on the RC; the companion sends no
    mode or arming command at all (FlightLoop._pilot_watch engages and yields on the pilot's
    switches). The flight ends once the vehicle, armed at some point, is disarmed again (by the
    pilot, or by the autopilot after landing). An abort (Ctrl-C, duration reached) changes
    nothing in the air: the pilot has the vehicle; on the ground it ends the flight at once.
    Stepped by the loop once per state sample, as OffboardSequencer."""

    def __init__(self, link, loop: FlightLoop, cfg):
        self.link, self.loop = link, loop
        self.error = ""
        self.armed = False
        self._abort_said = False

    def start(self) -> "PilotSequencer":
        self.loop._event(0.0, "INFO", "flight.autonomous off: waiting for the pilot to arm and select "
                                      "OFFBOARD; no mode or arming command will be sent")
        self.loop.sequencer = self
        return self

    def tick(self, s: StateSample | None) -> None:
        loop = self.loop
        last = loop.last_sample
        if last is None or loop.stop_requested.is_set():
            return
        if last.armed:
            self.armed = True
        elif self.armed:
            loop.stop(PILOT_END)
            return
        if loop.abort_requested.is_set():
            self.finish_after_abort()

    def finish_after_abort(self) -> None:
        if not self.armed:
            self.loop.stop(self.loop.end_reason or "interrupted")
        elif not self._abort_said:
            self._abort_said = True
            s = self.loop.last_sample
            self.loop._event(s.t_s if s else 0.0, "WARNING",
                             f"{self.loop.end_reason}: the pilot has the vehicle (no mode is switched "
                             f"by the companion); the flight ends when it is disarmed")
