"""The shells of the flight's two sequences, stepped by the control loop (companion/loop.py)
once per state sample: `OffboardSequencer` around the pure PX4 offboard sequence
(companion/offboard_sequence.py: setpoints stream first (>= link.offboard_prestream_s), then
DO_SET_MODE OFFBOARD (ACK checked, retried), then arm (ACK checked); after the mission and the
autopilot's "landed", disarm), and `PilotSequencer` for flight.autonomous off (the pilot arms and
switches; the companion sends no command). Commands leave before that tick's setpoint and are
never waited for, so they never stall the setpoint stream and in lockstep take effect at the
same plant step every run.
"""
from __future__ import annotations

import time

from companion.config import build_loop_params
from companion.flightlog.events import PILOT_END
from companion.link import LinkError
from companion.offboard_sequence import (Log, OffboardSequence, Send, StartMission, Stop,
                                         lockstep_wall_cap, realtime_wall_cap)
from companion.vehicle_state import StateSample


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
    loop.start_mission() -> the mission's end -> down -> disarm -> loop.stop(). On
    loop.abort() (Ctrl-C, duration reached) AUTO.LAND and disarm once down; "down" is the loop's
    touchdown decision (companion/control/touchdown.py), never the land detector alone; after the
    autopilot's failsafe take-over no command at all. A failure is logged and stops the flight
    (`error` says why).
    """

    def __init__(self, link, loop, cfg):
        self.link, self.loop = link, loop
        p = build_loop_params(cfg)
        self.core = OffboardSequence(
            p.offboard_prestream_s, p.command_timeout_s, p.command_retries, p.disarm_timeout_s,
            wall_cap=lockstep_wall_cap if p.lockstep else realtime_wall_cap)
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
            bool(last is not None and last.armed), bool(last is not None and loop.down),
            loop.mission_done.is_set(), loop.takeover, loop.abort_requested.is_set(), ack)
        if actions:
            self._apply(actions)

    def _apply(self, actions) -> None:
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
    mode or arming command at all (FlightTick._pilot_watch engages and yields on the pilot's
    switches). The flight ends once the vehicle, armed at some point, is disarmed again (by the
    pilot, or by the autopilot after landing). An abort (Ctrl-C, duration reached) changes
    nothing in the air: the pilot has the vehicle; on the ground it ends the flight at once.
    Stepped by the loop once per state sample, as OffboardSequencer."""

    def __init__(self, link, loop, cfg):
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
