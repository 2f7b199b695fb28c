"""The PX4 offboard take-off/landing sequence as a pure state machine (no I/O, no clock, no threads).

The control loop steps it once per state sample with that sample's vehicle time and what it
knows (companion/sequencers.py `OffboardSequencer`); it returns what to do this tick: commands to send
(before this tick's setpoint, so in lockstep the autopilot handles them before its next physics
step), log lines, "start the mission", "stop the flight". One command is outstanding at a time;
its ACK, when the link has one, comes back as `ack` on a later step. Waits count vehicle time;
while no sample comes (vehicle time stands still: a dead link) they also end after
`wall_cap(vehicle_s)` wall seconds without one, so a dead link never hangs the sequence. In lockstep the flight is then a function of vehicle time
alone; in realtime vehicle time ~ wall time and the sequence behaves as one on the wall clock.

    stream >= prestream_s of setpoints -> DO_SET_MODE OFFBOARD (resent while rejected, retry_wait_s
    apart) -> arm -> start the mission -> mission done -> down -> disarm -> stop "mission complete"
    abort (Ctrl-C, duration reached): AUTO.LAND -> down -> disarm -> stop
    the autopilot took over (failsafe): no mode or arming command; stop once it has disarmed

"down" (the step's `landed`) is the loop's touchdown decision (companion/control/touchdown.py:
the land detector and the companion's own ground contact agree). The sequence disarms only
then, and never with the forced disarm (21196): a vehicle that is not down after
disarm_timeout_s / land_timeout_s is said to be (ERROR) and waited for, still descending; an
autopilot that lands and disarms it by itself (COM_DISARM_LAND) ends the wait.

Each command is resent (confirmation + 1) after ack_timeout_s without an ACK, `retries` times.
"""
from __future__ import annotations

from dataclasses import dataclass

# MAVLink numbers (common.xml), here so that the core needs no pymavlink
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_RESULT_ACCEPTED = 0
PX4_MAIN_OFFBOARD, PX4_MAIN_AUTO, PX4_AUTO_LAND = 6, 4, 6
FORCE_DISARM_MAGIC = 21196.0          # PX4's param2 of a forced (dis)arm
NO_ACK = "no ack"                     # a command's outcome after all resends went unanswered


@dataclass(frozen=True)
class Send:
    """Send COMMAND_LONG `command` with `params` (confirmation: 0, then +1 per resend)."""
    name: str
    command: int
    params: tuple
    confirmation: int = 0


@dataclass(frozen=True)
class Log:
    level: str
    text: str


@dataclass(frozen=True)
class StartMission:
    """Armed in OFFBOARD: the mission clock starts at the next sample."""


@dataclass(frozen=True)
class Stop:
    """End the flight; `reason` is the end reason unless the loop already has one."""
    reason: str


def offboard_command() -> Send:
    return Send("OFFBOARD", MAV_CMD_DO_SET_MODE,
                (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_OFFBOARD, 0))


def arm_command(arm: bool, force: bool = False) -> Send:
    return Send("arm" if arm else "disarm", MAV_CMD_COMPONENT_ARM_DISARM,
                (1.0 if arm else 0.0, FORCE_DISARM_MAGIC if force else 0.0))


def land_command() -> Send:
    return Send("AUTO.LAND", MAV_CMD_DO_SET_MODE,
                (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_AUTO, PX4_AUTO_LAND))


def lockstep_wall_cap(vehicle_s: float) -> float:
    """Wall seconds allowed for a wait of vehicle_s in lockstep: a loaded machine runs the plant
    well below real time (0.3x seen), so vehicle time decides; the cap only ends a dead link."""
    return 5.0 * vehicle_s + 5.0


def realtime_wall_cap(vehicle_s: float) -> float:
    """Realtime: vehicle time runs with the wall clock; a wait is as long on both."""
    return vehicle_s


_NOTHING = ()


class OffboardSequence:
    """step(...) once per state sample (and on loop iterations without one, with t_s None) ->
    a tuple of Send / Log / StartMission / Stop. `error` says why the sequence failed ('' if
    not); `armed` is True from our arm's ACK to our disarm's (or the autopilot's disarm after
    a failsafe)."""

    def __init__(self, prestream_s: float, ack_timeout_s: float, retries: int,
                 disarm_timeout_s: float, *, retry_wait_s: float = 0.5,
                 takeover_timeout_s: float = 120.0, land_timeout_s: float = 60.0,
                 no_samples_wall_s: float = 60.0, wall_cap=lockstep_wall_cap):
        self.prestream_s = float(prestream_s)
        self.ack_timeout_s = float(ack_timeout_s)
        self.retries = int(retries)
        self.disarm_timeout_s = float(disarm_timeout_s)
        self.retry_wait_s = float(retry_wait_s)
        self.takeover_timeout_s = float(takeover_timeout_s)
        self.land_timeout_s = float(land_timeout_s)
        self.no_samples_wall_s = float(no_samples_wall_s)
        self.wall_cap = wall_cap
        self.state = "prestream"
        self.error = ""
        self.armed = False
        self.done = False
        # the outstanding command: what, when sent (vehicle, wall), which resend, what follows
        self._cmd: Send | None = None
        self._cmd_t = self._cmd_wall = 0.0
        self._then = None                 # callable(cmd, result) -> list of actions
        # the current wait: started at (vehicle time, _frozen_s), lasting vehicle_s
        self._wait_t = self._wait_wall = None
        self._wait_s = 0.0
        self._offboard_tries = 0
        self._abort_said = False
        self._late_said = False           # the ERROR of a wait for touchdown past its time is said
        self._takeover = ""
        self._t = None                    # last vehicle time seen
        self._wall = None                 # wall clock at the last step
        self._sample_wall = None          # ... at the last new sample
        self._frozen_s = 0.0              # wall seconds spent in steps without a new sample

    # ------------------------------------------------------------------ helpers
    def _start_wait(self, vehicle_s: float) -> None:
        self._wait_t, self._wait_wall, self._wait_s = self._t, self._frozen_s, float(vehicle_s)

    def _waited_out(self) -> bool:
        """The current wait has lasted its vehicle seconds, or its wall cap."""
        if self._wait_wall is None:
            self._start_wait(self._wait_s)
        if self._t is not None:
            if self._wait_t is None:
                self._wait_t = self._t
            if self._t - self._wait_t >= self._wait_s:
                return True
        return self._frozen_s - self._wait_wall >= self.wall_cap(self._wait_s)

    def _send(self, cmd: Send, then) -> list:
        self._cmd, self._then = cmd, then
        self._cmd_t, self._cmd_wall = self._t, self._frozen_s
        return [cmd]

    def fail(self, text: str) -> list:
        """The shell could not do what a step asked (a send raised): the sequence ends."""
        self._cmd = self._then = None
        return self._fail(text)

    def _fail(self, text: str) -> list:
        self.error = text
        self.state, self.done = "failed", True
        return [Log("ERROR", text), Stop(text)]

    def _finish(self, reason: str) -> list:
        self.state, self.done = "done", True
        return [Stop(reason)]

    def _command_outcome(self, ack):
        """The outstanding command's result this step: a MAV_RESULT, NO_ACK, or None (waiting;
        a resend is then in `self._resend`)."""
        self._resend = None
        if ack is not None:
            return ack
        c = self._cmd
        if self._cmd_t is None and self._t is not None:
            self._cmd_t = self._t         # sent before the first sample: its vehicle time starts now
        timed_out = ((self._t is not None and self._t - self._cmd_t >= self.ack_timeout_s)
                     or self._frozen_s - self._cmd_wall >= self.wall_cap(self.ack_timeout_s))
        if not timed_out:
            return None
        if c.confirmation >= self.retries:
            return NO_ACK
        self._resend = Send(c.name, c.command, c.params, c.confirmation + 1)
        return None

    def _no_ack_text(self, cmd: Send) -> str:
        return (f"no COMMAND_ACK for command {cmd.command} after {self.retries + 1} tries "
                f"({self.ack_timeout_s} s each)")

    # ------------------------------------------------------------------ the step
    def step(self, t_s, wall_s: float, streamed_s: float, armed: bool, landed: bool,
             mission_done: bool, takeover: str, abort: bool, ack=None):
        """One step. t_s: vehicle time of this sample (None: no new sample, only the wall caps
        advance); wall_s: a monotonic wall clock, s; streamed_s: vehicle seconds of setpoints
        streamed; armed, landed: the sample's; mission_done, abort: the loop's; takeover: why
        the autopilot took control ('' if it did not); ack: the MAV_RESULT of the outstanding
        command if its COMMAND_ACK has arrived."""
        if self.done:
            return _NOTHING
        if t_s is not None:
            self._t = t_s
            self._sample_wall = wall_s
        elif self._wall is not None:
            self._frozen_s += wall_s - self._wall     # wall time without a new sample
        self._wall = wall_s
        out = None
        if self._cmd is not None:
            result = self._command_outcome(ack)
            if result is None:
                if self._resend is not None:
                    return self._send(self._resend, self._then)
                return _NOTHING
            cmd, then = self._cmd, self._then
            self._cmd = self._then = None
            out = then(cmd, result)
            if self.done or self._cmd is not None:
                return out
        more = self._advance(streamed_s, armed, landed, mission_done, takeover, abort)
        if out is None:
            return more
        return out + list(more)

    def _advance(self, streamed_s, armed, landed, mission_done, takeover, abort):
        st = self.state
        if st in ("takeover",):
            return self._in_takeover(armed, landed, abort)
        if abort and st in ("prestream", "offboard_retry", "mission", "wait_landed"):
            return self._land(armed, landed)
        if st == "prestream":
            if self._sample_wall is None:
                self._sample_wall = self._wall
            if streamed_s >= self.prestream_s:
                return self._request_offboard()
            if self._wall - self._sample_wall >= self.no_samples_wall_s:   # since the last sample
                return self._fail("no state samples: could not stream setpoints before OFFBOARD")
            return _NOTHING
        if st == "offboard_retry":
            if self._waited_out():
                self._wait_t = self._wait_wall = None
                return self._request_offboard()
            return _NOTHING
        if st in ("mission", "wait_landed") and takeover:
            # the autopilot flies (failsafe), also after the mission's end before touchdown: no
            # disarm of ours, least of all the forced one of a landing that never reports landed
            self.state = "takeover"
            self._takeover = takeover
            self._start_wait(self.takeover_timeout_s)
            return _NOTHING
        if st == "mission":
            if mission_done:
                self.state = "wait_landed"
                self._start_wait(self.disarm_timeout_s)
                return self._wait_landed(armed, landed)
            return _NOTHING
        if st == "wait_landed":
            return self._wait_landed(armed, landed)
        if st == "landing":
            return self._await_down(armed, landed, "interrupted",
                                    f"AUTO.LAND: not down {self.land_timeout_s:g} s after the request")
        return _NOTHING

    def _await_down(self, armed, landed, reason: str, late: str):
        """Disarm once down; the autopilot's own disarm ends the flight too. Past the wait, say so
        once (ERROR) and go on waiting: a disarm in the air drops the vehicle."""
        if landed:
            return self._disarm(reason)
        if not armed:
            self.armed = False
            return [Log("INFO", "the autopilot landed and disarmed")] + self._finish(reason)
        if not self._late_said and self._waited_out():
            self._late_said = True
            return [Log("ERROR", f"{late}: no disarm in the air; waiting for touchdown")]
        return _NOTHING

    # ------------------------------------------------------------------ take-off
    def _request_offboard(self):
        self.state = "offboard"
        self._offboard_tries += 1
        return self._send(offboard_command(), self._on_offboard)

    def _on_offboard(self, cmd, result):
        if result == NO_ACK:
            return self._fail(self._no_ack_text(cmd))
        if result != MAV_RESULT_ACCEPTED:
            if self._offboard_tries > self.retries:
                return self._fail(f"autopilot refused OFFBOARD (result {result})")
            self.state = "offboard_retry"
            self._start_wait(self.retry_wait_s)
            return [Log("WARNING", f"OFFBOARD rejected (result {result}), retrying")]
        self.state = "arming"
        out = [Log("INFO", "OFFBOARD accepted")]
        return out + self._send(arm_command(True), self._on_arm)

    def _on_arm(self, cmd, result):
        if result == NO_ACK:
            return self._fail(self._no_ack_text(cmd))
        if result != MAV_RESULT_ACCEPTED:
            return self._fail(f"autopilot refused to arm (result {result})")
        self.armed = True
        self.state = "mission"
        return [Log("INFO", "arm accepted; mission starts"), StartMission()]

    # ------------------------------------------------------------------ landing
    def _wait_landed(self, armed, landed):
        return self._await_down(armed, landed, "mission complete",
                                f"mission done but not down after {self.disarm_timeout_s:g} s")

    def _disarm(self, then_reason: str):
        self.state = "disarming"

        def done(cmd, result):
            if result == NO_ACK:
                out = [Log("ERROR", f"disarm: {self._no_ack_text(cmd)}")]
            elif result == MAV_RESULT_ACCEPTED:
                self.armed = False
                out = [Log("INFO", "disarmed")]
            else:
                out = [Log("ERROR", f"disarm refused (result {result})")]
            return out + self._finish(then_reason)
        return self._send(arm_command(False), done)

    def _land(self, armed, landed):
        """Abort (Ctrl-C, duration reached): the autopilot's AUTO.LAND lands; disarm on touchdown.
        If AUTO.LAND is refused, stop: the loop stops streaming and the offboard-loss failsafe lands."""
        if not armed and not self.armed:
            return self._finish("interrupted")
        if landed:
            return self._disarm("interrupted")
        self.state = "land_request"

        def on_land(cmd, result):
            if result != MAV_RESULT_ACCEPTED:
                why = f"no answer: {self._no_ack_text(cmd)}" if result == NO_ACK else result
                return ([Log("ERROR", f"interrupted: AUTO.LAND refused ({why}); stopping setpoints so "
                                      f"the autopilot's offboard-loss failsafe lands")]
                        + self._finish("interrupted"))
            self.state = "landing"
            self._late_said = False
            self._start_wait(self.land_timeout_s)
            return [Log("WARNING", "interrupted: AUTO.LAND accepted, waiting for touchdown")]
        return self._send(land_command(), on_land)

    def _in_takeover(self, armed, landed, abort):
        """The autopilot flies (failsafe): no mode or arming command while it lands, also not on
        an abort; the flight ends once it has disarmed (PX4 disarms itself, COM_DISARM_LAND)."""
        out = []
        if abort and not self._abort_said:
            self._abort_said = True
            out.append(Log("WARNING", "interrupted during the autopilot's failsafe: it keeps the "
                                      "vehicle; waiting for it to land and disarm"))
        if not armed:
            self.armed = False
            return out + [Log("INFO", "autopilot landed and disarmed after the failsafe")] + \
                self._finish(self._takeover)
        if self._waited_out():
            if landed:
                return out + [Log("WARNING", "landed after the failsafe but still armed: disarming")] + \
                    self._disarm(self._takeover)
            return out + [Log("ERROR", f"the autopilot's failsafe did not land and disarm in "
                                       f"{self.takeover_timeout_s:g} s")] + self._finish(self._takeover)
        return out or _NOTHING
