"""The control tick as a pure state machine (no I/O, no clock, no threads).

`FlightTick.step(sample, stopping, aborting) -> TickOutput(setpoint, record, events)` once per
state sample; the sample's own vehicle time is the clock, so the tick runs identically in lockstep
SITL and on the aircraft. It owns what one tick decides:

- the period: the samples' time difference; a gap longer than max_sample_age_s restarts the
  observers and networks from the measured state instead of integrating over it;
- mission start (`start_mission()`, asked by the offboard sequence once armed in OFFBOARD): the
  mission is flown from where the vehicle stands (control/mission.py), the ground contact starts
  there (control/ground.py); a vehicle already airborne (the land detector says in the air, or
  it was armed before us without a land detector: a restart in flight) gets no take-off: the laws
  start from the measured state (control/handover.py) and flight.on_start_in_air holds that
  point or lands;
- touchdown (control/touchdown.py), decided every tick: zero thrust only once down. The
  mission's end above the ground, or the in-air start's landing, continues as a descent at a
  safe speed until touchdown is detected; before the mission an airborne vehicle is streamed
  setpoints that track it (its attitude and measured thrust), never the idle zero thrust;
- the watch on the autopilot: leaving OFFBOARD on its own during the mission is a take-over
  (failsafe), after which the tick sends neutral setpoints and never asks for control back;
  with flight.autonomous off, the pilot's switch to OFFBOARD engages (control/handover.py) and
  any other mode yields;
- the laws: position loop -> attitude setpoint (+ excitation in the path phase) -> attitude
  controller (or, in attitude output, the autopilot's attitude loop), and the setpoint in the
  output mode's units (companion/setpoint.py);
- the checks: tilt beyond LOST_CONTROL_TILT_RAD is lost control, flight.duration_s reached lands.

The shell (companion/loop.py `FlightLoop`) sends the setpoint, logs the record and applies the
events: `Log` lines (stamped with the sample's time), `Land` (hand over to AUTO.LAND),
`EndReason` (the flight's end reason unless it has one), `MissionDone` (set or cleared).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from companion.control import AttitudeSetpoint, AxisState3, GroundContact, TorqueOutput, euler_to_quat
from companion.control.applied_torque import MotorOutputModel, is_fresh
from companion.control.excitation import ExcitationParams, excitation_rad
from companion.control.ground import LIFTOFF_CONFIRM_S
from companion.control.handover import HoldHere, vertical_integrator_for
from companion.control.touchdown import ContactRamp, Descent, Touchdown
from companion.offboard_sequence import Log
from companion.setpoint import Setpoint
from companion.vehicle_state import PX4_MAIN_OFFBOARD, StateSample, mode_name

LOST_CONTROL_TILT_RAD = math.radians(60.0)   # |roll| or |pitch| beyond this while flying: lost control
FAILSAFE_PREFIX = "failsafe"                 # end reasons of an autopilot take-over
MAV_STATE_CRITICAL = 5                       # MAVLink common.xml MAV_STATE
_RAD2DEG = 180.0 / math.pi
_ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TickParams:
    """What the tick reads of the configuration (built by companion.config.build_loop_params)."""
    rate_hz: float                 # loop.rate_hz: the nominal period is 1 / rate_hz
    max_sample_age_s: float        # link.max_sample_age_s: a longer gap between samples restarts the observers
    duration_s: float              # flight.duration_s: mission time after which the vehicle lands; 0: none
    output_mode: str               # output.mode: torque | rates | attitude
    observer_input: str            # attitude.observer_input: motors | command
    excitation: ExcitationParams   # excitation: (kind none: nothing added)
    on_start_in_air: str = "land"  # flight.on_start_in_air: land | hold, for a vehicle airborne at the start


@dataclass(frozen=True)
class Land:
    """Hand the vehicle to the autopilot's AUTO.LAND (the sequence lands and disarms)."""
    reason: str


@dataclass(frozen=True)
class EndReason:
    """The flight's end reason, unless it already has one."""
    reason: str


@dataclass(frozen=True)
class MissionDone:
    done: bool     # True: the mission is complete; False: a new engagement starts one


class TickRecord(NamedTuple):
    """What the flight log's tick holds of this step, SI units, NED/FRD."""
    t_s: float                 # the sample's vehicle time
    sample: StateSample
    ref_pos_ned: tuple         # the mission's reference position, m
    ref_vel_ned: tuple         # its velocity, m/s
    phase: str                 # idle | pilot | autopilot | the mission's phase
    attitude_sp: AttitudeSetpoint   # rad
    thrust_n: float            # collective thrust, N
    command: tuple             # the law's output: torque N m (torque, px4: applied or 0) or body rates rad/s
    diag: tuple | None         # AxisDiag per axis, or None when no attitude law ran
    setpoint: Setpoint         # what is sent


class TickOutput(NamedTuple):
    setpoint: Setpoint
    record: TickRecord
    events: tuple              # Log / Land / EndReason / MissionDone


def _thrust_norm(thrust_n: float, thrust_max_n: float) -> float:
    x = thrust_n / thrust_max_n
    return 0.0 if x < 0.0 else 1.0 if x > 1.0 else x


class FlightTick:
    """One flight's tick. controller: AttitudeController or None (px4: the autopilot's attitude
    loop, attitude output only); position: PositionController; mission: Mission; vehicle: the
    control core's VehicleParams; autonomous False: the pilot engages by switching to OFFBOARD."""

    def __init__(self, params: TickParams, vehicle, controller, position, mission, autonomous: bool):
        self.output_mode = params.output_mode
        if self.output_mode != "attitude" and controller is None:
            raise ValueError(f"{self.output_mode} output needs an attitude controller (px4 flies "
                             f"attitude output)")
        self.controller, self.position, self.autonomous = controller, position, autonomous
        self.plan = self.mission = mission      # the configured mission; `mission` is the one flown
        self.nominal_dt = 1.0 / params.rate_hz
        self.max_sample_age_s = params.max_sample_age_s
        self.duration_s = params.duration_s
        self.excitation = params.excitation if params.excitation.kind != "none" else None
        self.thrust_max_n = float(vehicle.thrust_max_n)
        self.mass_kg = float(vehicle.mass_kg + vehicle.payload_kg)
        self.gravity = float(vehicle.gravity_mps2)
        self.torque_output = TorqueOutput(vehicle.torque_max_nm)
        self.outputs = MotorOutputModel(vehicle.mixer, self.thrust_max_n / 4.0)   # measured thrust, torque
        # the observer's input: the torque rebuilt from the motor outputs, or our own command
        # (rates mode: our rate command, the rate loop's input)
        self.observe_motors = params.observer_input == "motors" and self.output_mode != "rates"
        self.observer_input_counts = {"motors": 0, "command": 0}
        self.ground = GroundContact()
        self.on_start_in_air = params.on_start_in_air
        self.thrust_min_n = float(position.p.thrust_min_n)
        self.touchdown = Touchdown(self.mass_kg * self.gravity, self.thrust_min_n)
        self.ground_down_m = None      # NED z of the ground the mission started on (None: unknown)
        self.started_in_air = False    # the mission began with the vehicle airborne
        self._descent = None           # Descent: the landing continues until touchdown
        self._touched = False          # touchdown detected in the landing: zero thrust from now
        self._ramp = ContactRamp(self.thrust_min_n)   # the landing's thrust in ground contact
        self._armed_first = None       # armed at the first sample: armed before us
        self._thrusts = None           # this tick's four motor thrusts (N), None when stale
        self.t0 = None                 # vehicle time the mission (engagement) started, s
        self.first_t = None            # vehicle time of the first step, s
        self.last_t = None
        self.last_thrust_n = 0.0       # the thrust estimate a hold keeps, N
        self.mission_done = False
        self.takeover = ""             # why the autopilot took control from us ('' if it did not)
        self.lost_control = False
        self.max_tilt_rad = 0.0
        self.engagements = 0           # switches to OFFBOARD by the pilot
        self.phase = "idle"
        self._start = False
        self._was_offboard = False     # the autopilot was in OFFBOARD during the mission
        self._duration_reached = False
        self._events = []

    @property
    def down(self) -> bool:
        """The vehicle is down (control/touchdown.py): the only state that allows a disarm."""
        return self.touchdown.down

    def start_mission(self) -> None:
        """Armed in OFFBOARD: the mission clock starts at the next sample."""
        self._start = True

    # --------------------------------------------------------------- one tick
    def step(self, s: StateSample, stopping: bool, aborting: bool) -> TickOutput:
        """One tick for state sample s. stopping: the flight is ending (no new engagement, no
        duration landing); aborting: we asked for AUTO.LAND (that mode change is no take-over)."""
        self._events = []
        t = s.t_s
        dt, resume = self._period(t)
        if self.first_t is None:
            self.first_t = t
            self._armed_first = s.armed
        self._update_touchdown(s, t)
        if not self.autonomous:
            self._pilot_watch(s, t, stopping)
        if self._start and self.t0 is None:
            self._begin(s, t)
        if self.t0 is not None and not self.takeover and self.autonomous:
            self._watch_mode(s, aborting)
        if self.t0 is None:
            if not self.autonomous:
                law = self._pilot(s)
            elif s.armed and not self.touchdown.down:   # airborne before our mission: never thrust 0
                law = self._pilot(s, "idle")
            else:
                law = self._idle(s)
        else:
            law = self._fly(s, t, dt, resume)
            self._check(s, t, stopping)
        self.phase = law[2]
        sp = self.setpoint(s.t_ms, law[3], law[4], law[5])
        return TickOutput(sp, TickRecord(t, s, *law, sp), tuple(self._events))

    def setpoint(self, t_ms: int, att_sp, thrust_n: float, command) -> Setpoint:
        """The output mode's setpoint: normalised torque, the law's body rates, or the attitude."""
        thrust = _thrust_norm(thrust_n, self.thrust_max_n)
        if self.output_mode == "torque":
            return Setpoint("torque", t_ms, self.torque_output.normalise(command), thrust)
        if self.output_mode == "rates":
            return Setpoint("rates", t_ms, command, thrust)
        return Setpoint("attitude", t_ms, euler_to_quat(att_sp[0], att_sp[1], att_sp[2]), thrust)

    def hold_setpoint(self, s: StateSample) -> Setpoint:
        """Stale state: level at the last sample's yaw, zero torque, the current thrust estimate
        (zero once down at the mission's end: a hold must not lift a landed vehicle)."""
        thrust = 0.0 if self._touched else _thrust_norm(self.last_thrust_n, self.thrust_max_n)
        if self.output_mode == "torque":
            return Setpoint("torque", s.t_ms, _ZERO3, thrust)
        return Setpoint("attitude", s.t_ms, euler_to_quat(0.0, 0.0, s.euler[2]), thrust)

    def _log(self, level: str, text: str) -> None:
        self._events.append(Log(level, text))

    def _period(self, t: float) -> tuple:
        """(dt, resume): a gap in the samples' own (vehicle) time: start the observers and networks
        from the measured state, integrate nothing over the gap. A wall-clock stall with contiguous
        stamps (a slow lockstep plant) lost nothing: no re-init."""
        last, self.last_t = self.last_t, t
        if last is None:
            return self.nominal_dt, False
        dt = t - last
        resume = dt > self.max_sample_age_s
        if resume:
            self._log("WARNING", f"state samples back after a {dt:.3f} s gap: observers and "
                                 f"networks re-initialised from the measured state")
        return (dt if dt > 0.0 and not resume else self.nominal_dt), resume

    def _begin(self, s: StateSample, t: float) -> None:
        """The mission starts: from where the vehicle stands (control/mission.py)."""
        self.t0 = t
        self.position.reset()
        if self.controller is not None:
            self.controller.reset()
        self.ground = GroundContact(s.pos_ned[2], liftoff_confirm_s=LIFTOFF_CONFIRM_S)
        x, y, z = s.pos_ned
        # the land detector decides only here; later it clears on thrust alone (control/ground.py)
        if s.landed_flag is False or (s.landed_flag is None and self._armed_first):
            self._start_in_air(s)
            return
        self.ground_down_m = s.pos_ned[2]
        self.mission = self.mission.from_home(s.pos_ned)
        self._log("INFO", f"mission starts from ({x:.2f}, {y:.2f}, {z:.2f}) m NED; "
                          f"mission time {self.mission.duration_s:.1f} s")

    def _start_in_air(self, s: StateSample) -> None:
        """Airborne at the mission start (a companion restarted in flight): no take-off, no home at
        this height; from the measured state, hold here or descend until touchdown."""
        self.started_in_air = True
        self.ground_down_m = None
        land = self.on_start_in_air == "land"
        self.mission = HoldHere(s.pos_ned, s.euler[2])
        if land:
            self._descent = Descent(s.pos_ned, s.euler[2])
        thrust_n, tau = self._measured_outputs(s)
        self._from_measured_state(s, thrust_n, tau, self._descent.speed_mps if land else 0.0)
        x, y, z = s.pos_ned
        what = (f"landing: descending at {self._descent.speed_mps:g} m/s until touchdown" if land
                else "holding this point until stopped")
        self._log("WARNING", f"started with the vehicle in the air at ({x:.2f}, {y:.2f}, {z:.2f}) m NED "
                             f"(thrust {thrust_n:.0f} N): no take-off; in control from the measured state, "
                             f"{what} (flight.on_start_in_air: {self.on_start_in_air})")

    def _from_measured_state(self, s: StateSample, thrust_n: float, tau, vel_sp_down_mps: float) -> None:
        """In the air, the laws take over bumplessly (control/handover.py): the vertical integrator
        gives the measured thrust at the velocity setpoint vel_sp_down_mps (m/s), torque-mode
        observers start at the disturbance the applied torque was holding (f = -g0 u_applied)."""
        self.ground.on_ground = False
        p = self.position.p
        self.position.iz = vertical_integrator_for(
            thrust_n, math.cos(s.euler[0]) * math.cos(s.euler[1]), s.vel_ned[2] - vel_sp_down_mps,
            self.mass_kg, self.gravity, p.kp_vel[1], p.integ_max_z_mps2)
        if self.controller is not None and self.output_mode == "torque":
            for ax, u in zip(self.controller.axes, tau):
                ax.z3_start = -ax.g0 * u
                ax.u_applied = u

    def _watch_mode(self, s: StateSample, aborting: bool) -> None:
        """The autopilot leaving OFFBOARD on its own during the mission (offboard-loss failsafe,
        a pilot's mode switch): stop the mission, never ask for OFFBOARD again (PX4 does not hand
        control back by itself, and a companion must not take it back from a failsafe)."""
        if s.main_mode == PX4_MAIN_OFFBOARD:
            self._was_offboard = True
            return
        if not self._was_offboard or aborting:
            return      # our own AUTO.LAND (duration, Ctrl-C) is no take-over
        if self.mission_done and (s.landed or not s.armed):
            return      # nor is a mode change at the mission's end, on the ground; in the air it is
        critical = s.system_status == MAV_STATE_CRITICAL
        self.takeover = (f"{FAILSAFE_PREFIX}: autopilot switched to {mode_name(s.main_mode, s.sub_mode)}"
                         + (" (system_status CRITICAL)" if critical else ""))
        self._log("ERROR", f"{self.takeover}; mission stopped, not re-requesting OFFBOARD, "
                           f"waiting for the autopilot to land and disarm")
        self._events.append(EndReason(self.takeover))

    # --------------------------------------------------------------- the laws
    def _idle(self, s: StateSample) -> tuple:
        """Pre-flight stream: level at the vehicle's yaw, zero thrust, nothing integrates."""
        return s.pos_ned, _ZERO3, "idle", AttitudeSetpoint(0.0, 0.0, s.euler[2]), 0.0, _ZERO3, None

    def _pilot(self, s: StateSample, phase: str = "pilot") -> tuple:
        """The pilot (or, before our mission, the autopilot) flies: setpoints that track what the
        vehicle does (its attitude, the measured thrust; the applied torque, or in rates output
        the measured body rates)."""
        thrust_n, tau = self._measured_outputs(s)
        command = s.rates_frd if self.output_mode == "rates" else tau
        return s.pos_ned, _ZERO3, phase, AttitudeSetpoint(*s.euler), thrust_n, command, None

    def _fly(self, s: StateSample, t: float, dt: float, resume: bool) -> tuple:
        tm = t - self.t0
        if self.takeover:     # the autopilot flies (failsafe): no mission, neutral setpoints
            return (s.pos_ned, _ZERO3, "autopilot", AttitudeSetpoint(0.0, 0.0, s.euler[2]),
                    self.last_thrust_n, _ZERO3, None)
        ref = self._descent.reference(s.pos_ned) if self._descent else self.mission.reference(tm)
        if ref[3] == "done" or self._descent is not None:
            if self._touched or self.touchdown.down:   # down: zero thrust and, after it, the disarm
                self._touched = True
                if not self.mission_done:
                    self.mission_done = True
                    self._events.append(MissionDone(True))
                    self._log("INFO", f"mission complete at mission time {tm:.2f} s")
                return ref[0], _ZERO3, "done", AttitudeSetpoint(0.0, 0.0, ref[2]), 0.0, _ZERO3, None
            if self._descent is None:   # the mission ended, the vehicle is not down: land on
                self._descent = Descent(ref[0], ref[2])
                self._log("INFO", f"mission's end at mission time {tm:.2f} s, not down: descending at "
                                  f"{self._descent.speed_mps:g} m/s until touchdown")
                ref = self._descent.reference(s.pos_ned)
        phase = ref[3]
        g = self.ground
        was_on_ground = g.on_ground
        on_ground = g.update(s.landed_flag, s.pos_ned[2], s.vel_ned[2], t)
        if was_on_ground and not on_ground:
            self._log("INFO", f"lift-off at mission time {tm:.2f} s")
        roll, pitch, yaw = s.euler
        att_sp, thrust_n = self.position.step(s.pos_ned, s.vel_ned, yaw, ref, dt, on_ground)
        if self._descent is not None:   # in ground contact the thrust ramps down
            thrust_n = self._ramp.update(t, s.landed_flag, self._height_m(s), s.vel_ned[2], thrust_n)
        if self.excitation is not None and phase == "path":   # data collection: doublets, chirps
            ex = excitation_rad(tm, self.excitation)
            att_sp = AttitudeSetpoint(att_sp[0] + ex[0], att_sp[1] + ex[1], att_sp[2] + ex[2])
        command, diag = _ZERO3, None
        if self.controller is not None:
            if self.observe_motors:
                self._feed_applied_torque(s)
            p, q, r = s.rates_frd
            cmd = self.controller.step(AxisState3(roll, pitch, yaw, p, q, r), att_sp, dt,
                                       on_ground or resume)
            command, diag = cmd.torque_nm, cmd.diag
            for axis, why in self.controller.take_network_faults():
                self._log("ERROR", f"{axis} network switched off, flying on the plain observer "
                                   f"estimate: {why}")
        self.last_thrust_n = thrust_n
        return ref[0], ref[1], phase, att_sp, thrust_n, command, diag

    def _height_m(self, s: StateSample):
        """Height above the ground the mission started on (m), None where that is unknown."""
        return None if self.ground_down_m is None else self.ground_down_m - s.pos_ned[2]

    def _update_touchdown(self, s: StateSample, t: float) -> None:
        """This tick's motor thrusts (`_thrusts`: read once, used by every part of the tick), and
        down or not (control/touchdown.py) on the measured collective thrust (the motor outputs;
        our last command where they are stale)."""
        f = self._thrusts = (self.outputs.thrusts(s.motors)
                             if is_fresh(s.motors_t_s, s.t_s, self.nominal_dt) else None)
        thrust_n = self.last_thrust_n if f is None else f[0] + f[1] + f[2] + f[3]
        self.touchdown.update(t, s.landed_flag, self._height_m(s), s.vel_ned[2], thrust_n)

    def _check(self, s: StateSample, t: float, stopping: bool) -> None:
        """Lost control (tilt) and the flight's duration, on mission time."""
        roll, pitch = abs(s.euler[0]), abs(s.euler[1])
        tilt = roll if roll > pitch else pitch
        if tilt > self.max_tilt_rad:
            self.max_tilt_rad = tilt
        if tilt > LOST_CONTROL_TILT_RAD and not self.lost_control:
            self.lost_control = True
            self._log("ERROR", f"lost control: tilt {tilt * _RAD2DEG:.1f} deg")
        if (self.duration_s > 0 and t - self.t0 >= self.duration_s and not self._duration_reached
                and not stopping and not self.takeover):
            self._duration_reached = True   # once: the tick goes on while the vehicle lands
            self._log("INFO", f"flight duration {self.duration_s:g} s reached: landing")
            self._events.append(Land("duration reached"))

    def _feed_applied_torque(self, s: StateSample) -> None:
        """Observer input (control/applied_torque.py): the torque the mixer applied over the last
        period, from this tick's motor outputs; the controller's own command if they are stale
        or not throttles."""
        f = self._thrusts
        if f is None:
            self.observer_input_counts["command"] += 1
        else:
            self.controller.set_applied_torque(self.outputs.torque_of(f))
            self.observer_input_counts["motors"] += 1

    # --------------------------------------------------------------- the pilot's flight
    def _measured_outputs(self, s: StateSample) -> tuple:
        """(collective thrust N, applied torque N m) from this tick's motor outputs; the last
        thrust estimate and zero torque when they are stale or not throttles."""
        f = self._thrusts
        if f is None:
            return self.last_thrust_n, _ZERO3
        self.last_thrust_n = f[0] + f[1] + f[2] + f[3]
        return self.last_thrust_n, self.outputs.torque_of(f)

    def _pilot_watch(self, s: StateSample, t: float, stopping: bool) -> None:
        """flight.autonomous off: in control exactly while the autopilot is armed in OFFBOARD (the
        pilot's switch); from the measured state at the switch, yielding at the first sample
        that shows another mode (control/handover.py)."""
        engaged = s.main_mode == PX4_MAIN_OFFBOARD and s.armed
        if engaged and self.t0 is None and not stopping:
            self._engage(s, t)
        elif not engaged and self.t0 is not None:
            self.t0 = None
            why = mode_name(s.main_mode, s.sub_mode) if s.armed else "disarmed"
            self._log("INFO", f"pilot took control ({why}): companion yields, streaming setpoints "
                              f"that track the vehicle")

    def _engage(self, s: StateSample, t: float) -> None:
        """The pilot's switch to OFFBOARD: on the ground, fly the mission from there; in the air,
        hold this point from the measured thrust (control/handover.py)."""
        thrust_n, tau = self._measured_outputs(s)
        self.t0 = t
        self.engagements += 1
        self.mission_done = False
        self._events.append(MissionDone(False))
        self.position.reset()
        on_ground = s.landed_flag is not False and s.landed
        self.ground = GroundContact(s.pos_ned[2], liftoff_confirm_s=LIFTOFF_CONFIRM_S)
        self._descent, self._touched = None, False
        self._ramp = ContactRamp(self.thrust_min_n)
        if self.controller is not None:
            self.controller.reset()
        if on_ground:
            self.ground_down_m = s.pos_ned[2]
            self.mission = self.plan.from_home(s.pos_ned)
        else:
            self.ground_down_m = None
            self.mission = HoldHere(s.pos_ned, s.euler[2])
            self._from_measured_state(s, thrust_n, tau, 0.0)
        x, y, z = s.pos_ned
        self._log("INFO", f"pilot switched to OFFBOARD: companion in control from the measured "
                          f"state at ({x:.2f}, {y:.2f}, {z:.2f}) m NED, thrust {thrust_n:.0f} N, "
                          + ("flying the mission" if on_ground else "holding this point"))
