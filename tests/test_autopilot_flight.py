"""The autopilot core flying the real Vehicle in-process (no link): attitude step, failsafe, modes."""
import math

import pytest

from sitl_plant.airframe import load_airframe
from sitl_plant.autopilot import modes
from sitl_plant.autopilot.flight_controller import FlightController
from sitl_plant.autopilot.quaternion import from_euler
from sitl_plant.autopilot.setpoints import AttitudeSetpoint
from sitl_plant.scenario import load_scenario
from sitl_plant.vehicle import Vehicle

DT = 0.001


class Rig:
    def __init__(self, scenario="hover"):
        self.af = load_airframe()
        self.v = Vehicle(self.af, load_scenario(scenario))
        self.fc = FlightController(self.af)

    def attitude_sp(self, roll=0.0, pitch=0.0, thrust=None, rates=None, q=True):
        t = self.v.t
        th = self.fc.hover_thrust(self.v.total_mass) if thrust is None else thrust
        self.fc.on_attitude_setpoint(t, AttitudeSetpoint(from_euler(roll, pitch, 0.0) if q else None,
                                                         rates, th, int(t * 1000)))

    def altitude_thrust(self, z_sp):
        s = self.v.state
        e, vz = s.pos_ned[2] - z_sp, s.vel_ned[2]
        return self.fc.hover_thrust(self.v.total_mass) * (1 + (2.0 * e + 2.5 * vz) / 9.8) / (
            math.cos(s.roll) * math.cos(s.pitch))

    def step(self):
        m = self.v.measure()
        thr = self.fc.step(self.v.t, DT, m.quat, m.rates_frd, m.pos_ned, m.vel_ned, self.v.landed,
                           self.v.total_mass)
        self.v.set_armed(self.fc.armed)
        self.v.set_throttle(thr)
        self.v.advance(DT)

    def take_off_offboard(self, z_sp=-2.0, t_s=6.0):
        self.attitude_sp()
        self.step()
        self.attitude_sp()
        assert self.fc.request_mode(modes.OFFBOARD)[0] == modes.RESULT_ACCEPTED
        assert self.fc.request_arm(True, False, self.v.landed)[0] == modes.RESULT_ACCEPTED
        while self.v.t < t_s:
            self.attitude_sp(thrust=self.altitude_thrust(z_sp))
            self.step()


def test_hover_then_10deg_roll_step_no_overshoot_blowup():
    rig = Rig()
    rig.take_off_offboard()
    assert rig.v.state.pos_ned[2] == pytest.approx(-2.0, abs=0.2)
    t0, peak, late = rig.v.t, 0.0, []
    while rig.v.t < t0 + 3.0:
        rig.attitude_sp(roll=math.radians(10), thrust=rig.altitude_thrust(-2.0))
        rig.step()
        peak = max(peak, rig.v.state.roll)
        if rig.v.t > t0 + 1.5:
            late.append(rig.v.state.roll)
    assert peak < math.radians(12)                           # < 20 % overshoot
    assert all(abs(r - math.radians(10)) < math.radians(0.5) for r in late)


def test_body_rate_setpoint_tracks():
    rig = Rig()
    rig.take_off_offboard()
    t0 = rig.v.t
    while rig.v.t < t0 + 0.5:
        rig.attitude_sp(thrust=rig.altitude_thrust(-2.0), rates=(0.3, None, None), q=False)
        rig.step()
    assert rig.v.state.rates_frd[0] == pytest.approx(0.3, abs=0.03)


def test_offboard_loss_failsafe_descends_lands_disarms():
    rig = Rig()
    rig.take_off_offboard()
    t_loss = rig.v.t
    vz_seen = []
    while rig.fc.armed and rig.v.t < t_loss + 15.0:
        rig.step()                                           # no more setpoints
        if rig.fc.failsafe and not rig.v.landed and rig.v.t > t_loss + 2.5:
            vz_seen.append(rig.v.state.vel_ned[2])
    assert not rig.fc.armed and rig.v.landed
    assert rig.v.t - t_loss > 1.0                            # not before COM_OF_LOSS_T
    assert rig.fc.mode == modes.AUTO_LAND
    assert vz_seen and sum(vz_seen) / len(vz_seen) == pytest.approx(0.7, abs=0.1)
    assert any(sev == 2 for sev, _ in rig.fc.events)         # CRITICAL STATUSTEXT queued


def test_loiter_holds_position_and_land_mode_lands():
    rig = Rig()
    rig.take_off_offboard()
    assert rig.fc.request_mode(modes.AUTO_LOITER)[0] == modes.RESULT_ACCEPTED
    p0 = rig.v.state.pos_ned
    t0 = rig.v.t
    while rig.v.t < t0 + 5.0:
        rig.step()
    p1 = rig.v.state.pos_ned
    assert math.dist(p0, p1) < 0.3
    assert rig.fc.armed and not rig.fc.failsafe             # loiter: offboard loss is not a failsafe
    assert rig.fc.request_mode(modes.AUTO_LAND)[0] == modes.RESULT_ACCEPTED
    while rig.fc.armed and rig.v.t < t0 + 20.0:
        rig.step()
    assert rig.v.landed and not rig.fc.armed


def test_disarmed_motors_are_off():
    rig = Rig()
    assert rig.fc.step(0.0, DT, (1, 0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), True, 26.8) == [0.0] * 4


def test_hover_then_30deg_yaw_step_settles_with_rotor_reaction():
    """The plant's rotor spin-up reaction (on by default) makes yaw respond at once; the PX4-like
    yaw loop must still settle without oscillation and without disturbing altitude or tilt."""
    rig = Rig()
    assert rig.af.rotor_reaction_torque
    rig.take_off_offboard()
    t0, yaw_sp, peak, late, worst_z, worst_tilt = rig.v.t, math.radians(30), 0.0, [], 0.0, 0.0
    while rig.v.t < t0 + 6.0:
        t = rig.v.t
        rig.fc.on_attitude_setpoint(t, AttitudeSetpoint(from_euler(0.0, 0.0, yaw_sp), None,
                                                        rig.altitude_thrust(-2.0), int(t * 1000)))
        rig.step()
        s = rig.v.state
        peak = max(peak, s.yaw)
        worst_z = max(worst_z, abs(s.pos_ned[2] + 2.0))
        worst_tilt = max(worst_tilt, abs(s.roll), abs(s.pitch))
        if rig.v.t > t0 + 5.0:
            late.append(s.yaw)
    assert peak < yaw_sp * 1.1                                   # < 10 % overshoot
    assert all(abs(y - yaw_sp) < math.radians(1.5) for y in late)
    assert worst_z < 0.05 and worst_tilt < math.radians(1.0)


def test_one_setpoint_makes_offboard_available_as_px4():
    """MAVSDK's flow: one setpoint, then DO_SET_MODE OFFBOARD at once (same tick) is accepted,
    as PX4's OffboardChecks has it; with no setpoint, or one older than COM_OF_LOSS_T, refused."""
    rig = Rig()
    assert rig.fc.request_mode(modes.OFFBOARD)[0] == modes.RESULT_TEMPORARILY_REJECTED
    rig.attitude_sp()
    assert rig.fc.request_mode(modes.OFFBOARD)[0] == modes.RESULT_ACCEPTED
    assert rig.fc.request_arm(True, False, rig.v.landed)[0] == modes.RESULT_ACCEPTED

    late = Rig()
    late.attitude_sp()
    while late.v.t <= late.fc.params.COM_OF_LOSS_T:   # the autopilot's clock is its last step's t
        late.step()
    late.step()
    assert late.fc.request_mode(modes.OFFBOARD)[0] == modes.RESULT_TEMPORARILY_REJECTED
