"""One tick's output to the autopilot, in the output mode's own units (docs/architecture.md
"Normalised actuator interface"); the link encodes it (CompanionLink.send_setpoint):

    torque    SET_ACTUATOR_CONTROL_TARGET: value = normalised (roll, pitch, yaw) torque in [-1, 1]
    rates     SET_ATTITUDE_TARGET, rates only: value = body rates (p, q, r) FRD, rad/s
    attitude  SET_ATTITUDE_TARGET, attitude only: value = quaternion (w, x, y, z), body FRD -> NED

`thrust` is the collective thrust normalised to [0, 1] (1 = the four motors' full thrust) and
`t_ms` the state sample's time_boot_ms, the setpoint's stamp (the lockstep contract)."""
from __future__ import annotations

from typing import NamedTuple

MODES = ("torque", "rates", "attitude")


class Setpoint(NamedTuple):
    mode: str          # one of MODES
    t_ms: int          # the state sample's vehicle time, ms
    value: tuple       # torque: normalised (roll, pitch, yaw); rates: (p, q, r) rad/s; attitude: q (w, x, y, z)
    thrust: float      # collective, [0, 1]

    @property
    def normalized(self) -> tuple:
        """The four numbers the flight log's command record holds: (roll, pitch, yaw, thrust) for
        torque, (p, q, r, thrust) for rates, the quaternion's vector part (x, y, z, thrust) for
        attitude."""
        v = self.value
        if self.mode == "attitude":
            return (v[1], v[2], v[3], self.thrust)
        return (v[0], v[1], v[2], self.thrust)
