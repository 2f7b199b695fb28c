"""The plant's command timing in lockstep: a command read before a tick's emit and one read with
that tick's setpoint (after the emit) take effect at the same autopilot step and get the same
answer. The endpoint in-process over real UDP, the tick driven by hand in SimLoop's order
(poll -> emit -> wait: poll until the setpoint -> autopilot step)."""
import select

import pytest

from sitl_plant.airframe import load_airframe
from sitl_plant.autopilot import modes
from sitl_plant.autopilot.endpoint import MavlinkEndpoint
from sitl_plant.autopilot.flight_controller import FlightController
from sitl_plant.autopilot.mav import force_mavlink2, mavlink, mavutil, open_link
from sitl_plant.scenario import load_scenario
from sitl_plant.vehicle import Vehicle

DT = 0.004


class Plant:
    def __init__(self):
        self.gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=191)
        force_mavlink2(self.gcs)
        port = self.gcs.port.getsockname()[1]
        af = load_airframe()
        self.vehicle = Vehicle(af, load_scenario("hover"))
        self.fc = FlightController(af)
        self.ep = MavlinkEndpoint(open_link(f"udpout:127.0.0.1:{port}"), self.fc)
        self.acks = []
        self.ep.statustext(6, "hello")      # the GCS socket learns where to send
        self.ep.flush()
        select.select([self.gcs.port], [], [], 1.0)
        self.gcs.recv()

    def close(self):
        self.gcs.close()
        self.ep.conn.close()

    def _arrive(self):
        select.select([self.ep.conn.port], [], [], 0.5)

    def send_setpoint(self, t):
        self.gcs.mav.set_actuator_control_target_send(int(round(t * 1e6)), 0, 1, 1,
                                                      [0, 0, 0, 0.1, 0, 0, 0, 0])

    def send_arm(self):
        self.gcs.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)

    def tick(self, t, landed, command_before_emit=False, command_with_setpoint=False):
        """One lockstep tick at t with the vehicle's landed flag as given; the arm command
        arrives before the emit or with the setpoint. -> the autopilot's armed state after its step."""
        if command_before_emit:
            self.send_arm()
            self._arrive()
        self.ep.poll(t)
        meas = self.vehicle.measure()
        self.ep.emit(t, meas, landed)
        if command_with_setpoint:
            self.send_arm()
        self.send_setpoint(t)
        for _ in range(20):
            if self.ep.latest_setpoint_ms >= int(round(t * 1000)):
                break
            self._arrive()
            self.ep.poll(t)
        assert self.ep.latest_setpoint_ms >= int(round(t * 1000)), "the setpoint never arrived"
        self.fc.step(t, DT, meas.quat, meas.rates_frd, meas.pos_ned, meas.vel_ned, landed,
                     self.vehicle.total_mass)
        self._read_acks()
        return self.fc.armed

    def _read_acks(self):
        while select.select([self.gcs.port], [], [], 0.05)[0]:
            for m in self.gcs.mav.parse_buffer(self.gcs.recv()) or ():
                if m.get_type() == "COMMAND_ACK":
                    self.acks.append(m.result)


@pytest.mark.parametrize("before", [True, False])
def test_an_arm_read_before_or_after_the_emit_is_checked_against_the_same_landed_state(before):
    # the land detector flips between the last step (in the air) and this tick's emit (landed):
    # arming needs "landed"; read before the emit or with the setpoint, the answer is the same
    p = Plant()
    try:
        for i in range(3):
            p.tick(i * DT, landed=False)
        armed = p.tick(3 * DT, landed=True, command_before_emit=before, command_with_setpoint=not before)
        assert p.acks == [mavlink.MAV_RESULT_TEMPORARILY_REJECTED] and not armed
    finally:
        p.close()


def test_an_arm_read_before_the_emit_or_with_the_setpoint_takes_effect_at_the_same_step():
    outs = []
    for before in (True, False):
        p = Plant()
        try:
            armed = [p.tick(i * DT, landed=True, command_before_emit=before and i == 5,
                            command_with_setpoint=not before and i == 5) for i in range(10)]
            outs.append((armed, p.acks, list(p.fc.out_throttle)))
        finally:
            p.close()
    assert outs[0] == outs[1]
    armed, acks, _ = outs[0]
    assert armed.index(True) == 5 and acks == [modes.RESULT_ACCEPTED]
