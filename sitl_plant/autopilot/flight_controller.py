"""The plant's autopilot core: mode/arming state, offboard signal and failsafe, built-in controllers,
mixer. Pure: no I/O and no clock; the sim loop passes simulated time and the vehicle state.

step() order per tick: failsafe checks -> pick the behaviour of the mode -> normalised
(roll, pitch, yaw, thrust) -> output stage -> 4 throttles (all zero when disarmed).
Output stage (SYS_CTRL_ALLOC): PX4 >= 1.14 control allocation (allocation.RotorAllocation, CA_METHOD,
MC_AIRMODE) or the <= 1.13 mixer (mixer.QuadXMixer). With CA_FAILURE_MODE 1 the first motor the
failure detector (failure_detector.py, from the ESC reports passed to step) flags is removed from the
allocation (ControlAllocator.cpp check_for_motor_failures); a new allocation only.
"""
from __future__ import annotations

import math
from . import modes
from .attitude_control import AttitudeController
from .allocation import RotorAllocation
from .failsafe import LevelDescent, OffboardSignal
from .failure_detector import MotorFailureDetector
from .hover_thrust import HoverThrustEstimator
from .mixer import QuadXMixer
from .params import AutopilotParams
from .position_control import PositionHold
from .quaternion import from_euler, to_euler
from .setpoints import ActuatorSetpoint, AttitudeSetpoint

SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6   # MAV_SEVERITY
HTE_PERIOD_S = 0.01     # hover-thrust fusion period: EKF2's vehicle_local_position rate, ~100 Hz


class FlightController:
    def __init__(self, airframe, params: AutopilotParams | None = None):
        self.params = params or AutopilotParams()
        p = self.params
        if p.SYS_CTRL_ALLOC:
            self.mixer = RotorAllocation(airframe, method=0 if p.CA_METHOD == 0 else 1, airmode=p.MC_AIRMODE,
                                         torque_units="px4" if p.SIM_TORQUE_NORM else "contract")
        else:
            self.mixer = QuadXMixer(airframe)
        self.failure_detector = MotorFailureDetector(4, p.FD_ACT_MOT_THR, p.FD_ACT_MOT_C2T,
                                                     p.FD_ACT_MOT_TOUT / 1000.0)
        self.handled_motor_failure_mask = 0
        self.sm = modes.ModeStateMachine()
        self.signal = OffboardSignal(self.params.COM_OF_LOSS_T)
        self.att = AttitudeController(self.params.gains)
        self.descent = LevelDescent(self.params)
        self.hte = HoverThrustEstimator(0.5, p.HTE_HT_NOISE, p.HTE_ACC_GATE, p.HTE_HT_ERR_INIT, p.HTE_VZ_THR)
        self._hte_armed = False         # the estimate restarts from the nominal at each arming
        self._hte_dt = 0.0              # time since the last fusion, s
        self.home_z_ned = None          # PX4's home: the position at arming (commander), NED m
        self.hold = PositionHold(tilt_max_rad=math.radians(self.params.MPC_TILTMAX_AIR))
        self.g = float(airframe.gravity_m_s2)
        self.f_max = float(airframe.max_thrust_n)
        self.events: list[tuple[int, str]] = []       # STATUSTEXT queue (severity, text), drained by the endpoint
        self.sp_actuator: ActuatorSetpoint | None = None
        self.sp_attitude: AttitudeSetpoint | None = None
        self.last_offboard_kind = None                # 'actuator' | 'attitude'
        self._att_thrust = 0.0
        self._landed_since = None
        self._t = 0.0
        # the land detector's state at the last step (None before the first): what a command
        # between two steps is checked against, wherever in the tick it was read (docs/mavlink.md)
        self.step_landed = None
        self._q = (1.0, 0.0, 0.0, 0.0)
        self._pos = (0.0, 0.0, 0.0)
        # what the controller did on the last step (for ATTITUDE_TARGET / ACTUATOR_OUTPUT_STATUS)
        self.out_q_sp = None
        self.out_rate_sp = (0.0, 0.0, 0.0)
        self.out_controls = (0.0, 0.0, 0.0, 0.0)
        self.out_throttle = [0.0, 0.0, 0.0, 0.0]

    # ---- inputs from the link -------------------------------------------------------------
    def on_actuator_setpoint(self, t: float, sp: ActuatorSetpoint) -> None:
        self.sp_actuator, self.last_offboard_kind = sp, "actuator"
        self.signal.received(t)

    def on_attitude_setpoint(self, t: float, sp: AttitudeSetpoint) -> None:
        self.sp_attitude, self.last_offboard_kind = sp, "attitude"
        if sp.thrust is not None:
            self._att_thrust = sp.thrust
        self.signal.received(t)

    def request_mode(self, mode: modes.FlightMode) -> tuple[int, str]:
        before = self.sm.mode
        res, text = self.sm.request_mode(mode, self.signal.present(self._t))
        if res == modes.RESULT_ACCEPTED and mode != before:
            self._enter_behaviour()
        return res, text

    def request_arm(self, arm: bool, force: bool, landed: bool) -> tuple[int, str]:
        res, text = self.sm.request_arm(arm, force, landed, self.signal.present(self._t))
        if res == modes.RESULT_ACCEPTED and arm:
            self.att.reset()
            self._enter_behaviour()
            self._landed_since = None
            self.home_z_ned = self._pos[2]
        return res, text

    def prearm_ok(self, landed: bool) -> bool:
        """Pre-arm checks pass now (or already armed): SYS_STATUS PREARM_CHECK health."""
        return self.sm.armed or not self.sm.arming_denied(landed, self.signal.present(self._t))

    # ---- derived status --------------------------------------------------------------------
    @property
    def mode(self) -> modes.FlightMode:
        return self.sm.mode

    @property
    def armed(self) -> bool:
        return self.sm.armed

    @property
    def failsafe(self) -> bool:
        return self.sm.failsafe

    def offboard_attitude(self) -> bool:
        return self.sm.mode.main == modes.MAIN_OFFBOARD and self.last_offboard_kind == "attitude"

    def hover_thrust(self, total_mass_kg: float) -> float:
        return total_mass_kg * self.g / (4.0 * self.f_max)

    # ---- the control step -------------------------------------------------------------------
    def step(self, t: float, dt: float, q, rates, pos_ned, vel_ned, landed: bool, total_mass_kg: float,
             esc_reports=None, accel_frd=None, dist_bottom_m=None):
        """One control tick -> 4 throttles sigma in [0, 1]. esc_reports: per motor (time s, current A)
        or None (no ESC telemetry: the failure detector sees nothing). accel_frd: the IMU's specific
        force (m/s^2, body FRD) for the hover-thrust estimator, None: the nominal hover thrust.
        dist_bottom_m: the distance sensor's height above the ground (m), None without one."""
        self._t, self._q, self._pos = t, q, pos_ned
        self.step_landed = landed
        sm = self.sm
        if sm.armed:
            if landed:
                self._landed_since = t if self._landed_since is None else self._landed_since
            else:
                self._landed_since = None
                sm.airborne_since_arming = True
            if (sm.mode.behaviour() == "offboard" and not sm.failsafe and self.signal.lost(t)):
                sm.enter_failsafe()
                self.descent.reset(to_euler(q)[2], pos_ned)
                self.att.reset()
                self.events.append((SEV_CRITICAL, "Failsafe: offboard signal lost, descending to land"))
            landed_for = 0.0 if self._landed_since is None else t - self._landed_since
            must_disarm = landed_for >= self.params.COM_DISARM_LAND and (
                sm.airborne_since_arming or sm.mode.behaviour() == "land")
            if must_disarm:
                was_failsafe = sm.failsafe
                sm.disarm()
                self.events.append((SEV_CRITICAL if was_failsafe else SEV_INFO, "Landing detected, disarmed"))
        if not sm.armed:
            self._hte_armed = False
            self.out_q_sp, self.out_rate_sp = None, (0.0, 0.0, 0.0)
            self.out_controls = (0.0, 0.0, 0.0, 0.0)
            self.out_throttle = [0.0, 0.0, 0.0, 0.0]
            return self.out_throttle
        ht = self._hover_thrust_estimate(dt, q, vel_ned, landed, total_mass_kg, accel_frd)
        behaviour = sm.mode.behaviour()
        if behaviour == "offboard" and self.last_offboard_kind == "actuator" and self.sp_actuator is not None:
            sp = self.sp_actuator
            roll, pitch, yaw, thrust = sp.roll, sp.pitch, sp.yaw, sp.thrust
            self.out_q_sp, self.out_rate_sp = None, (0.0, 0.0, 0.0)
        else:
            if behaviour == "offboard" and self.sp_attitude is not None:
                sp = self.sp_attitude
                thrust = self._att_thrust
                if sp.q is not None:
                    yaw_ff = sp.rates[2] if sp.rates is not None and sp.rates[2] is not None else 0.0
                    roll, pitch, yaw = self.att.step_attitude(q, rates, sp.q, dt, yaw_ff, landed)
                    self.out_q_sp = sp.q
                else:
                    rate_sp = tuple(0.0 if r is None else r for r in sp.rates) if sp.rates else (0.0, 0.0, 0.0)
                    roll, pitch, yaw = self.att.step_rates(rates, rate_sp, dt, landed)
                    self.out_q_sp = None
            else:
                if behaviour == "land" or behaviour == "offboard":   # offboard with no setpoint yet: descend
                    q_sp, thrust = self.descent.step(q, vel_ned, ht, dt, pos_ned, self.home_z_ned,
                                                     dist_bottom_m)
                elif behaviour == "loiter":
                    q_sp, thrust = self.hold.step(q, pos_ned, vel_ned, ht, dt)
                else:   # "level": no RC, so hold level at the held yaw and hover thrust
                    q_sp, thrust = self.descent_level_q(), ht
                roll, pitch, yaw = self.att.step_attitude(q, rates, q_sp, dt, landed=landed)
                self.out_q_sp = q_sp
            self.out_rate_sp = self.att.last_rate_sp
        self.out_controls = (roll, pitch, yaw, thrust)
        if esc_reports is not None:
            self._check_motor_failures(t, esc_reports)
        self.out_throttle = self.mixer.mix(roll, pitch, yaw, thrust)
        return self.out_throttle

    def _hover_thrust_estimate(self, dt, q, vel_ned, landed, total_mass_kg, accel_frd) -> float:
        """MulticopterHoverThrustEstimator: from the nominal m g / (4 F_max) at arming, fused in the
        air with the vertical acceleration and last tick's vertical thrust (hover_thrust.py)."""
        if not self._hte_armed:
            self.hte.reset(self.hover_thrust(total_mass_kg))
            self._hte_armed = True
        if accel_frd is None:
            return self.hover_thrust(total_mass_kg)
        self._hte_dt += dt
        if not landed and self._hte_dt >= HTE_PERIOD_S - 1e-9:
            w, x, y, z = q
            r20, r21, r22 = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
            acc_up = -(r20 * accel_frd[0] + r21 * accel_frd[1] + r22 * accel_frd[2]) - self.g
            self.hte.update(self._hte_dt, acc_up, self.out_controls[3] * r22, vel_ned[2])
        if landed or self._hte_dt >= HTE_PERIOD_S - 1e-9:
            self._hte_dt = 0.0
        return self.hte.hover_thrust

    def _check_motor_failures(self, t: float, esc_reports) -> None:
        """FailureDetector::updateMotorStatus on last tick's motor commands, then
        ControlAllocator::check_for_motor_failures (REMOVE_FIRST_FAILING_MOTOR)."""
        p = self.params
        if not p.FD_ACT_EN or not isinstance(self.mixer, RotorAllocation):
            return
        mask = self.failure_detector.update(t, self.sm.armed, self.mixer.last_actuator, esc_reports)
        if p.CA_FAILURE_MODE == 0 or mask == self.handled_motor_failure_mask:
            return
        if mask and self.handled_motor_failure_mask == 0 and bin(mask).count("1") == 1:
            self.handled_motor_failure_mask = mask
            self.mixer.alloc.remove_motors(mask)
            self.events.append((SEV_CRITICAL, f"Motor {mask.bit_length()} failure: removed from allocation"))
        elif not mask:
            self.handled_motor_failure_mask = 0
            self.mixer.alloc.remove_motors(0)
            self.events.append((SEV_WARNING, "Motor failure cleared: all motors restored"))

    def descent_level_q(self):
        if self.descent.yaw_hold is None:
            self.descent.yaw_hold = to_euler(self._q)[2]
        return from_euler(0.0, 0.0, self.descent.yaw_hold)

    def _enter_behaviour(self) -> None:
        yaw = to_euler(self._q)[2]
        self.descent.reset(yaw, self._pos)
        self.hold.reset(self._pos, yaw)
