"""companion/setpoint.py Setpoint (one tick's output in its mode's units) and
CompanionLink.send_setpoint, which encodes it as its mode's message (the three senders
themselves are checked on the wire in test_link.py)."""
import pytest

from companion.link import CompanionLink
from companion.setpoint import MODES, Setpoint


@pytest.mark.parametrize("sp, normalized", [
    (Setpoint("torque", 1000, (0.25, -0.5, 0.125), 0.5), (0.25, -0.5, 0.125, 0.5)),
    (Setpoint("rates", 1000, (1.5, -0.75, 0.5), 0.25), (1.5, -0.75, 0.5, 0.25)),
    # attitude: the quaternion's vector part (x, y, z), then the thrust
    (Setpoint("attitude", 1000, (0.5, -0.5, 0.5, -0.5), 0.75), (-0.5, 0.5, -0.5, 0.75))])
def test_the_logged_numbers_of_each_mode(sp, normalized):
    assert sp.normalized == normalized and sp.mode in MODES


class Senders:
    """The three senders CompanionLink.send_setpoint chooses from, recorded."""

    def __init__(self):
        self.sent = []

    def send_actuator_controls(self, t_usec, roll, pitch, yaw, thrust):
        self.sent.append(("actuator", t_usec, (roll, pitch, yaw), thrust))

    def send_rates_target(self, t_ms, rates, thrust):
        self.sent.append(("rates", t_ms, rates, thrust))

    def send_attitude_target(self, t_ms, q, thrust):
        self.sent.append(("attitude", t_ms, q, thrust))


def test_the_link_encodes_each_mode_as_its_message_stamped_with_the_sample_time():
    rec = Senders()
    CompanionLink.send_setpoint(rec, Setpoint("torque", 2504, (0.25, -0.5, 0.125), 0.5))
    CompanionLink.send_setpoint(rec, Setpoint("rates", 2508, (1.5, -0.75, 0.5), 0.25))
    CompanionLink.send_setpoint(rec, Setpoint("attitude", 2512, (1.0, 0.0, 0.0, 0.0), 0.75))
    assert rec.sent == [("actuator", 2_504_000, (0.25, -0.5, 0.125), 0.5),   # time_usec
                        ("rates", 2508, (1.5, -0.75, 0.5), 0.25),
                        ("attitude", 2512, (1.0, 0.0, 0.0, 0.0), 0.75)]
