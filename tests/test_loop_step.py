"""FlightLoop.step / hold / resend_last / the pilot's hand-over / the mode watch, by what they send
and log (issue 12, third pass). Small local fakes: a link that records what is sent, a writer that
records every call; the loop's clock is replaced by a fake one where step timing is checked, so
the figures are exact hand values, not measurements. Modes are PX4's (px4_custom_mode.h: main
mode 6 OFFBOARD, 4 AUTO with sub mode 6 LAND, 2 ALTCTL, 3 POSCTL)."""
import math

import pytest

import companion.loop as loop_module
from companion.config import build_control_params, parse_config
from companion.control import Mission, PositionController, make_attitude_controller
from companion.control.output import euler_to_quat as quat_from_euler
from companion.link import LinkEvent
from companion.vehicle_state import StateSample
from companion.loop import LOST_CONTROL_TILT_RAD, FlightLoop, LockstepPacer
from companion.mav import mavlink

THRUST_MAX_N = 480.0          # default.yaml vehicle: 4 x 120 N


class Link:
    """Records every setpoint sent; serves samples from a list; hands out queued link events."""

    def __init__(self, samples=()):
        self.samples = list(samples)
        self.sent = []
        self.events = []

    def send_actuator_controls(self, t_usec, roll, pitch, yaw, thrust):
        self.sent.append(("act", t_usec, (roll, pitch, yaw, thrust)))

    def send_attitude_target(self, t_ms, q, thrust):
        self.sent.append(("att", t_ms, (tuple(q), thrust)))

    def send_rates_target(self, t_ms, rates, thrust):
        self.sent.append(("rates", t_ms, (tuple(rates), thrust)))

    def drain_events(self):
        out, self.events = self.events, []
        return out

    def rx_age_s(self):
        return 0.0

    def latest(self):
        return self.samples[-1] if self.samples else None

    def wait_sample(self, after_seq, timeout_s):
        return next((s for s in self.samples if s.seq > after_seq), None)


class Writer:
    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        return lambda *a: self.calls.append((name, a))

    def of(self, name):
        return [a for n, a in self.calls if n == name]

    def events(self):
        return [(a[0], a[1], a[2]) for a in self.of("event")]


def sample(seq, t_ms, euler=(0.0, 0.0, 0.0), pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), landed_state=1,
           armed=False, main_mode=0, sub_mode=0, status=3, motors=(0.0,) * 4, motors_t_ms=None,
           rates=(0.0, 0.0, 0.0)):
    return StateSample(seq=seq, t_ms=t_ms, t_s=t_ms / 1000, euler=euler, rates_frd=rates,
                       quat_wxyz=quat_from_euler(*euler), pos_ned=pos, vel_ned=vel, pos_t_s=t_ms / 1000,
                       motors=motors, motors_t_s=(t_ms if motors_t_ms is None else motors_t_ms) / 1000,
                       armed=armed, main_mode=main_mode, sub_mode=sub_mode, system_status=status,
                       landed_state=landed_state, rx_ns=0)


def air(seq, t_ms, **kw):
    """Flying in OFFBOARD, armed, 2 m up."""
    kw = {"pos": (0.0, 0.0, -2.0), "landed_state": 2, "armed": True, "main_mode": 6, "status": 4, **kw}
    return sample(seq, t_ms, **kw)


def make(controller="adrc", autonomous=True, link=None, **over):
    cfg = parse_config({}, {"controller.name": controller, "loop.rate_hz": 250, **over})
    p = build_control_params(cfg)
    ctl = None if controller == "px4" else make_attitude_controller(controller, p)
    w = Writer()
    lp = FlightLoop(link or Link(), ctl, PositionController(p), Mission.hover_step(), w, cfg,
                    autonomous=autonomous)
    return lp, w


class FakeTime:
    """companion.loop's `time`: perf_counter_ns advances `step_ns` at every read."""

    def __init__(self, step_ns):
        self.ns = 0
        self.step_ns = step_ns

    def perf_counter_ns(self):
        self.ns += self.step_ns
        return self.ns

    def monotonic_ns(self):
        return self.ns


# ----------------------------------------------------------------- the step's clock
def test_step_timing_compute_period_and_missed_deadlines(monkeypatch):
    lp, w = make(**{"loop.deadline_fraction": 1.0})          # deadline 4 ms at 250 Hz
    monkeypatch.setattr(loop_module, "time", FakeTime(3_000_000))   # 3 ms per clock read
    lp.step(sample(1, 1000))
    lp.step(sample(2, 1004))
    # each step reads the clock twice: compute 3 ms, steps 6 ms apart; the first has no period
    assert w.of("timing") == [(1.0, 0.0, pytest.approx(0.003), 0), (1.004, pytest.approx(0.006), pytest.approx(0.003), 0)]
    monkeypatch.setattr(loop_module, "time", FakeTime(5_000_000))   # 5 ms > 4 ms: missed
    lp.step(sample(3, 1008))
    lp.step(sample(4, 1012))
    assert lp.missed == 2 and [a[3] for a in w.of("timing")] == [0, 0, 1, 2]
    assert lp.steps == 4 and lp.compute_s == pytest.approx([0.003, 0.003, 0.005, 0.005])


def test_the_step_period_is_the_samples_own_time_difference():
    lp, _ = make()
    lp.start_mission()
    lp.step(air(1, 1000))
    lp.step(air(2, 1008))                        # 8 ms on: the observers integrate 8 ms
    assert [ax.eso.period_s for ax in lp.controller.axes] == pytest.approx([0.008] * 3)
    lp.step(air(3, 1008))                        # the same stamp again: the nominal 4 ms
    assert lp.controller.axes[0].eso.period_s == pytest.approx(0.004)
    lp.step(air(4, 1050))                        # 42 ms, under max_sample_age_s (0.1 s): no re-init
    assert lp.controller.axes[0].eso.period_s == pytest.approx(0.042)


# ----------------------------------------------------------------- what is sent, what is logged
def test_idle_step_logs_state_setpoint_command_and_motors_as_given():
    lp, w = make()
    s = sample(1, 2000, euler=(0.01, -0.02, 0.5), pos=(1.0, 2.0, -0.1), vel=(0.1, 0.2, 0.3),
               motors=(0.1, 0.2, 0.3, 0.4))
    lp.step(s)
    assert w.of("vehicle_state") == [(2.0, s.quat_wxyz, s.rates_frd, s.pos_ned, s.vel_ned, s.euler)]
    # idle: level at the vehicle's yaw, zero thrust, the reference is where it stands
    assert w.of("setpoint") == [(2.0, 0.0, 0.0, 0.5, 0.0, (1.0, 2.0, -0.1), (0.0, 0.0, 0.0), "idle")]
    assert w.of("command") == [(2.0, (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0, 0.0), "torque")]
    assert w.of("motors") == [(2.0, (0.1, 0.2, 0.3, 0.4))]
    assert lp.link.sent == [("act", 2_000_000, (0.0, 0.0, 0.0, 0.0))]
    assert lp.phase == "idle" and lp.first_t == 2.0 and lp.last_sample is s


def test_attitude_output_sends_the_level_yaw_quaternion_and_logs_its_vector_part():
    lp, w = make("px4", **{"output.mode": "attitude"})
    lp.step(sample(1, 2000, euler=(0.3, 0.2, 1.0)))
    kind, t_ms, (q, thrust) = lp.link.sent[-1]
    c, s = math.cos(0.5), math.sin(0.5)
    assert kind == "att" and t_ms == 2000 and thrust == 0.0
    assert q == pytest.approx((c, 0.0, 0.0, s))           # level, yaw 1 rad
    assert w.of("command")[-1][3] == pytest.approx((0.0, 0.0, s, 0.0))   # (qx, qy, qz, thrust)


def test_rates_output_sends_the_laws_body_rates():
    lp, w = make("adrc", **{"output.mode": "rates"})
    lp.start_mission()
    for k in range(1, 6):
        lp.step(air(k, 1000 + 4 * k, euler=(0.1, -0.05, 0.0)))
    kind, t_ms, (rates, thrust) = lp.link.sent[-1]
    cmd = w.of("command")[-1]
    assert kind == "rates" and t_ms == 1020 and cmd[4] == "rates"
    assert rates == cmd[1]                                 # the law's command is the rate setpoint
    assert rates[0] < 0.0 and rates[1] > 0.0               # against the roll and pitch errors
    assert cmd[3] == (rates[0], rates[1], rates[2], thrust) and thrust == pytest.approx(cmd[2] / THRUST_MAX_N)


def test_rates_or_torque_output_without_an_attitude_controller_is_refused():
    for mode in ("torque", "rates"):
        cfg = parse_config({}, {"controller.name": "adrc", "loop.rate_hz": 250, "output.mode": mode})
        p = build_control_params(cfg)
        with pytest.raises(ValueError, match=f"{mode} output needs an attitude controller"):
            FlightLoop(Link(), None, PositionController(p), Mission.hover_step(), None, cfg)


def test_a_flying_step_logs_the_thrust_it_sends_and_the_setpoint_it_flies():
    lp, w = make()
    lp.start_mission()
    for k in range(1, 40):
        lp.step(air(k, 1000 + 4 * k))
    t, sr, sp_, sy, thrust_n, ref_pos, ref_vel, phase = w.of("setpoint")[-1]
    ct, torque, c_thrust_n, normalized, mode = w.of("command")[-1]
    assert thrust_n == c_thrust_n and 100.0 < thrust_n < THRUST_MAX_N
    assert normalized[3] == pytest.approx(thrust_n / THRUST_MAX_N)
    assert lp.link.sent[-1][2] == normalized and lp.link.sent[-1][1] == (1000 + 4 * 39) * 1000
    axes = w.of("control_axes")[-1][1]
    assert (axes["roll"]["x_d"], axes["pitch"]["x_d"], axes["yaw"]["x_d"]) == (sr, sp_, sy)
    assert (axes["roll"]["u_sat"], axes["pitch"]["u_sat"], axes["yaw"]["u_sat"]) == torque


# ----------------------------------------------------------------- mission start, end, lift-off
def test_the_mission_starts_where_the_vehicle_stands_and_says_so():
    lp, w = make()
    lp.start_mission()
    lp.step(sample(1, 3000, pos=(1.25, -2.5, -0.05)))
    assert lp.t0 == 3.0 and lp.ground.on_ground is True
    assert lp.ground.start_down_m == -0.05 and lp.ground.liftoff_confirm_s == loop_module.LIFTOFF_CONFIRM_S
    ev = w.events()
    assert ev == [(3.0, "INFO", f"mission starts from (1.25, -2.50, -0.05) m NED; mission time "
                                f"{lp.mission.duration_s:.1f} s")]
    ref_pos = w.of("setpoint")[-1][5]
    assert ref_pos[0] == pytest.approx(1.25) and ref_pos[1] == pytest.approx(-2.5)


def test_started_in_the_air_there_is_no_ground_to_hold():
    lp, _ = make()
    lp.start_mission()
    lp.step(air(1, 3000))
    assert lp.ground.on_ground is False
    lp2, _ = make()
    lp2.start_mission()
    lp2.step(sample(1, 3000, landed_state=0))             # undefined: the kinematic test decides
    assert lp2.ground.on_ground is True


def test_lift_off_and_mission_end_are_logged_at_their_vehicle_time():
    lp, w = make()
    lp.start_mission()
    lp.step(sample(1, 1000))                                   # on the ground
    z = 0.0
    k = 2
    while lp.ground.on_ground and k < 2000:                    # climb at 1 m/s, in the air
        z -= 0.004
        lp.step(sample(k, 1000 + 4 * (k - 1), pos=(0.0, 0.0, z), vel=(0.0, 0.0, -1.0), landed_state=2))
        k += 1
    lifts = [e for e in w.events() if e[2].startswith("lift-off")]
    assert len(lifts) == 1 and lifts[0][1] == "INFO"
    t_lift = lifts[0][0]
    assert lifts[0][2] == f"lift-off at mission time {t_lift - 1.0:.2f} s"
    end_ms = 1000 + int(lp.mission.duration_s * 1000) + 8
    lp.step(sample(k, end_ms, pos=(0.0, 0.0, z)))
    lp.step(sample(k + 1, end_ms + 4, pos=(0.0, 0.0, z)))
    done = [e for e in w.events() if e[2].startswith("mission complete")]
    assert done == [(end_ms / 1000, "INFO", f"mission complete at mission time {end_ms / 1000 - 1.0:.2f} s")]
    assert lp.mission_done.is_set() and lp.link.sent[-1][2] == (0.0, 0.0, 0.0, 0.0)
    assert w.of("setpoint")[-1][1:5] == (0.0, 0.0, lp.mission.reference(0.0)[2], 0.0)   # level, no thrust


def test_lost_control_is_beyond_60_degrees_of_tilt_and_said_once():
    lp, w = make()
    lp.start_mission()
    lp.step(air(1, 1000, euler=(LOST_CONTROL_TILT_RAD, 0.0, 0.0)))       # exactly 60 deg: not yet
    assert not lp.lost_control and lp.max_tilt_rad == LOST_CONTROL_TILT_RAD
    lp.step(air(2, 1004, euler=(0.1, -1.1, 0.0)))                         # pitch 63.0 deg
    lp.step(air(3, 1008, euler=(-1.2, 0.0, 0.0)))
    assert lp.lost_control and lp.max_tilt_rad == 1.2
    assert [e for e in w.events() if "lost control" in e[2]] == [(1.004, "ERROR", "lost control: tilt 63.0 deg")]


# ----------------------------------------------------------------- hold and resend
def test_a_hold_before_any_thrust_sends_zero_thrust_and_says_so():
    lp, w = make()
    lp.step(sample(1, 1000, euler=(0.0, 0.0, 0.7)))
    lp.link.sent.clear()
    lp.hold(0.25)
    lp.hold(0.5)                                             # the same episode: said once
    assert lp.link.sent == [("act", 1_000_000, (0.0, 0.0, 0.0, 0.0))] * 2
    assert w.events() == [(1.0, "WARNING", "state stale (0.25 s without a sample): holding level at thrust 0 N")]
    assert lp.holds == 1 and lp.holding


def test_a_hold_in_attitude_output_keeps_the_yaw_level_at_the_thrust_estimate():
    lp, w = make("px4", **{"output.mode": "attitude"})
    lp.start_mission()
    for k in range(1, 30):
        lp.step(air(k, 1000 + 4 * k, euler=(0.2, 0.1, -0.6)))
    thrust_n = lp._last_thrust_n
    lp.hold(0.3)
    kind, t_ms, (q, thrust) = lp.link.sent[-1]
    assert kind == "att" and t_ms == 1000 + 4 * 29
    assert q == pytest.approx((math.cos(-0.3), 0.0, 0.0, math.sin(-0.3)))
    assert thrust == pytest.approx(thrust_n / THRUST_MAX_N) and thrust > 0.2
    assert w.events()[-1][2] == f"state stale (0.30 s without a sample): holding level at thrust {thrust_n:.0f} N"


def test_a_hold_clamps_the_normalised_thrust_to_one():
    lp, _ = make()
    lp.step(sample(1, 1000))
    lp._last_thrust_n = 600.0             # above the 480 N of the four motors
    lp.hold(0.5)
    assert lp.link.sent[-1] == ("act", 1_000_000, (0.0, 0.0, 0.0, 1.0))


def test_resend_last_repeats_each_kind_of_setpoint_with_its_stamp():
    lp, _ = make()
    lp.resend_last()                                      # nothing sent yet: nothing resent
    assert lp.link.sent == []
    lp.step(sample(1, 1000))
    lp.resend_last()
    assert lp.link.sent[-1] == lp.link.sent[-2] == ("act", 1_000_000, (0.0, 0.0, 0.0, 0.0))
    lp, _ = make("adrc", **{"output.mode": "rates"})
    lp.start_mission()
    lp.step(air(1, 1000, euler=(0.1, 0.0, 0.0)))
    lp.resend_last()
    assert lp.link.sent[-1] == lp.link.sent[-2] and lp.link.sent[-1][0] == "rates"
    lp, _ = make("px4", **{"output.mode": "attitude"})
    lp.step(sample(1, 1000, euler=(0.0, 0.0, 0.4)))
    lp.resend_last()
    assert lp.link.sent[-1] == lp.link.sent[-2] and lp.link.sent[-1][0] == "att" and lp.link.sent[-1][1] == 1000


# ----------------------------------------------------------------- the autopilot takes over
def test_a_take_over_is_said_once_with_the_mode_and_the_critical_status():
    lp, w = make()
    lp.start_mission()
    for k in range(1, 20):
        lp.step(air(k, 1000 + 4 * k))
    thrust_n = lp._last_thrust_n
    lp.step(air(20, 1080, main_mode=4, sub_mode=6, status=mavlink.MAV_STATE_CRITICAL))
    lp.step(air(21, 1084, main_mode=2))
    assert lp.takeover == "failsafe: autopilot switched to AUTO.LAND (system_status CRITICAL)"
    assert lp.end_reason == lp.takeover
    ev = [e for e in w.events() if "failsafe" in e[2]]
    assert ev == [(1.08, "ERROR", "failsafe: autopilot switched to AUTO.LAND (system_status CRITICAL); "
                                  "mission stopped, not re-requesting OFFBOARD, waiting for the autopilot "
                                  "to land and disarm")]
    # the autopilot flies: neutral setpoints at the last thrust estimate, the reference where it is
    assert lp.link.sent[-1] == ("act", 1_084_000, (0.0, 0.0, 0.0, thrust_n / THRUST_MAX_N))
    assert w.of("setpoint")[-1] == (1.084, 0.0, 0.0, 0.0, thrust_n, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), "autopilot")


def test_a_take_over_without_critical_status_and_the_end_reason_kept():
    lp, _ = make()
    lp.start_mission()
    lp.step(air(1, 1000))
    lp.stop("stop requested")
    lp.step(air(2, 1004, main_mode=3))
    assert lp.takeover == "failsafe: autopilot switched to POSCTL" and lp.end_reason == "stop requested"


def test_no_take_over_before_offboard_or_after_the_mission():
    lp, _ = make()
    lp.step(air(1, 1000))                      # OFFBOARD before the mission: not yet watched
    lp.step(air(2, 1004, main_mode=3))
    lp.start_mission()
    lp.step(air(3, 1008, main_mode=3))         # never seen in OFFBOARD during the mission
    assert lp.takeover == "" and lp.end_reason == ""
    lp.step(air(4, 1012))
    lp.mission_done.set()                      # the mission's end on the ground, then a mode change
    lp.step(air(5, 1016, main_mode=4, sub_mode=6, landed_state=1))     # landed, armed: no take-over
    lp.step(air(6, 1020, main_mode=4, sub_mode=6, landed_state=2, armed=False))   # disarmed: none
    assert lp.takeover == "" and lp.end_reason == ""


def test_a_failsafe_after_the_mission_ends_in_the_air_is_a_take_over():
    # the mission is over but the vehicle is still armed and not landed: the autopilot switching
    # to AUTO.LAND now flies it, so the sequence must not disarm it (offboard_sequence's test)
    lp, _ = make()
    lp.start_mission()
    lp.step(air(1, 1000))
    lp.mission_done.set()
    lp.step(air(2, 1004, main_mode=4, sub_mode=6))
    assert lp.takeover == "failsafe: autopilot switched to AUTO.LAND" and lp.end_reason == lp.takeover


# ----------------------------------------------------------------- the pilot's flight
def test_pilot_flight_tracks_the_vehicle_until_the_switch():
    lp, w = make(autonomous=False)
    m = (0.6, 0.6, 0.6, 0.6)
    lp.step(sample(1, 1000, euler=(0.1, -0.1, 0.3), pos=(1.0, 2.0, -3.0), landed_state=2, armed=True,
                   main_mode=2, motors=m))
    # the measured thrust: 4 x 120 (0.809093 * 0.6 + 0.190907)^2 = 4 x 53.90 N (mixer of default.yaml)
    f = 120.0 * (0.809093 * 0.6 + 0.190907) ** 2
    sp = w.of("setpoint")[-1]
    assert sp[1:4] == (0.1, -0.1, 0.3) and sp[4] == pytest.approx(4 * f, rel=1e-5)
    assert sp[5:] == ((1.0, 2.0, -3.0), (0.0, 0.0, 0.0), "pilot")
    assert w.of("command")[-1][1] == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)   # equal outputs: no torque
    assert lp.t0 is None and lp.engagements == 0
    # stale outputs (last tick's): the last thrust estimate, zero torque
    lp.step(sample(2, 1004, euler=(0.1, -0.1, 0.3), landed_state=2, armed=True, main_mode=2,
                   motors=(0.9, 0.1, 0.9, 0.1), motors_t_ms=1000))
    assert w.of("setpoint")[-1][4] == pytest.approx(4 * f, rel=1e-5)
    assert w.of("command")[-1][1] == (0.0, 0.0, 0.0)


def test_the_pilots_switch_to_offboard_in_the_air_holds_that_point_then_yields():
    lp, w = make(autonomous=False)
    m = (0.6, 0.6, 0.6, 0.6)
    lp.step(sample(1, 1000, pos=(1.0, 2.0, -3.0), landed_state=2, armed=True, main_mode=2, motors=m))
    lp.step(sample(2, 1004, euler=(0.0, 0.0, 0.25), pos=(1.0, 2.0, -3.0), vel=(0.0, 0.0, 0.5),
                   landed_state=2, armed=True, main_mode=6, motors=m))
    thrust_n = 4 * 120.0 * (0.809093 * 0.6 + 0.190907) ** 2
    assert lp.t0 == 1.004 and lp.engagements == 1 and lp.ground.on_ground is False
    ref = lp.mission.reference(0.0)
    assert tuple(ref[0]) == (1.0, 2.0, -3.0) and ref[2] == 0.25 and ref[3] == "hold"
    # the vertical integrator that makes the first thrust the measured one (control/handover.py):
    # g - kp_vel_z (0 - vz) - T cos(tilt) / m = 9.8 + 3 * 0.5 - T / 26.8; then this tick's position
    # step integrates ki_vel_z (0 - vz) dt = 1.0 * -0.5 * 0.004 = -0.002 m/s^2
    assert lp.position.iz == pytest.approx(9.8 + 3.0 * 0.5 - thrust_n / 26.8 - 0.002, rel=1e-5)
    tau = lp._outputs.torque(m)
    assert [ax.u_applied for ax in lp.controller.axes] == pytest.approx(list(tau))
    assert [ax.z3_start for ax in lp.controller.axes] == pytest.approx([-ax.g0 * u for ax, u in
                                                                        zip(lp.controller.axes, tau)])
    ev = w.events()
    assert ev[-1] == (1.004, "INFO", f"pilot switched to OFFBOARD: companion in control from the measured "
                                     f"state at (1.00, 2.00, -3.00) m NED, thrust {thrust_n:.0f} N, "
                                     f"holding this point")
    lp.step(sample(3, 1008, pos=(1.0, 2.0, -3.0), landed_state=2, armed=True, main_mode=3, motors=m))
    assert lp.t0 is None
    assert w.events()[-1] == (1.008, "INFO", "pilot took control (POSCTL): companion yields, streaming "
                                             "setpoints that track the vehicle")
    lp.step(sample(4, 1012, landed_state=1, armed=True, main_mode=6, motors=m))
    assert lp.engagements == 2 and lp.t0 == 1.012
    lp.step(sample(5, 1016, landed_state=1, armed=False, main_mode=6, motors=m))
    assert w.events()[-1][2].startswith("pilot took control (disarmed)")


def test_the_pilots_switch_on_the_ground_flies_the_mission_from_there():
    lp, w = make(autonomous=False)
    lp.step(sample(1, 1000, pos=(4.0, 5.0, 0.0), landed_state=1, armed=True, main_mode=6))
    assert lp.t0 == 1.0 and lp.ground.on_ground is True and lp.mission is not lp._plan
    # zero outputs are the idle speed: 4 x 120 (0.190907)^2 = 17.5 N
    assert w.events()[-1][2].endswith("(4.00, 5.00, 0.00) m NED, thrust 17 N, flying the mission")
    assert all(ax.z3_start == 0.0 for ax in lp.controller.axes)
    ref = lp.mission.reference(0.0)
    assert ref[0][0] == pytest.approx(4.0) and ref[0][1] == pytest.approx(5.0)
    lp2, _ = make(autonomous=False)
    lp2.stop("interrupted")
    lp2.step(sample(1, 1000, landed_state=1, armed=True, main_mode=6))    # stopping: not engaged
    assert lp2.t0 is None and lp2.engagements == 0


# ----------------------------------------------------------------- run and the end record
def test_run_forwards_link_events_and_reports_the_observer_input():
    link = Link([sample(k, 1000 + 4 * k) for k in range(1, 4)])
    link.events = [LinkEvent(0.5, "WARNING", "link: something")]
    lp, w = make(link=link)

    class StopAfter(LockstepPacer):
        def wait(self, last_seq):
            s = super().wait(last_seq)
            if s is None:
                lp.stop("samples exhausted")
            return s

    lp.observer_input_counts["motors"] = 3
    assert lp.run(StopAfter(link, 0.01)) == "samples exhausted"
    assert lp._lockstep is True
    ev = w.events()
    assert (0.5, "WARNING", "link: something") in ev
    assert (1.012, "INFO", "observer input: motor outputs 3 steps, own command 0") in ev


@pytest.mark.parametrize("reason, level", [("mission complete", "INFO"), ("duration reached", "INFO"),
                                           ("disarmed after the pilot's flight", "INFO"),
                                           ("link lost", "ERROR"), ("", "ERROR")])
def test_record_end_names_the_reason_and_its_level(reason, level):
    lp, w = make()
    lp.step(sample(1, 1500))
    lp.end_reason = reason
    lp.record_end()
    assert w.events()[-1] == (1.5, level, "flight end: " + (reason or "stopped"))


def test_attitude_output_logs_the_vector_part_it_sends_in_flight():
    lp, w = make("px4", **{"output.mode": "attitude"})
    lp.start_mission()
    for k in range(1, 30):                       # moving north at 0.5 m/s: the loop pitches back
        lp.step(air(k, 1000 + 4 * k, vel=(0.5, 0.0, 0.0)))
    kind, _, (q, thrust) = lp.link.sent[-1]
    assert kind == "att" and abs(q[2]) > 1e-3 and abs(q[1]) < abs(q[2])
    assert w.of("command")[-1][3] == (q[1], q[2], q[3], thrust)


def test_lift_off_is_the_height_test_held_for_the_confirm_time():
    lp, w = make()
    lp.start_mission()
    lp.step(sample(1, 1000))                                   # mission time 0 on the ground
    for k in range(1, 30):                                     # 8 mm every 8 ms up, no climb rate
        lp.step(sample(k + 1, 1000 + 8 * k, pos=(0.0, 0.0, -0.008 * k), landed_state=2))
    # 0.05 m above the start is passed at k = 7 (0.056 m, t = 1.056 s); held LIFTOFF_CONFIRM_S =
    # 0.1 s: lift-off at the first tick 0.1 s later, k = 20 (t = 1.160 s)
    lifts = [e for e in w.events() if e[2].startswith("lift-off")]
    assert lifts == [(1.16, "INFO", "lift-off at mission time 0.16 s")]


def test_excitation_is_added_to_the_setpoint_in_the_path_phase_only():
    # started 2 m up, the hover-step mission has no climb: path from 3.0 to 7.875 s mission time
    ex = {"excitation.kind": "doublet", "excitation.amplitude_rad": [0.1, 0.05, 0.02], "excitation.start_s": 3.0,
          "excitation.period_s": 3.0, "excitation.pulse_s": 0.4}
    plain, wp = make()
    excited, we = make(**ex)
    for lp in (plain, excited):
        lp.start_mission()
    for k in range(1, 2200):                                   # 8.8 s at 250 Hz
        s = air(k, 4 * k)
        plain.step(s)
        excited.step(s)
    seen = set()
    phases = set()
    for a, b in zip(wp.of("setpoint"), we.of("setpoint")):
        t, phase = a[0], a[7]
        phases.add(phase)
        d = (b[1] - a[1], b[2] - a[2], b[3] - a[3])
        tm = t - 0.004                                         # mission time: t0 is the first sample
        want = [0.0, 0.0, 0.0]
        if phase == "path":       # from start_s, a doublet (+a for 0.4 s, -a for 0.4 s) per axis in its third
            r = math.fmod(tm - 3.0, 3.0)
            for i, amp in enumerate((0.1, 0.05, 0.02)):
                u = r - 1.0 * i
                want[i] = amp if 0.0 <= u < 0.4 else -amp if 0.4 <= u < 0.8 else 0.0
            seen.add(tuple(x != 0.0 for x in want))
        assert d == pytest.approx(tuple(want), abs=1e-12), (t, phase)
    assert phases == {"takeoff", "path", "done"}                # no excitation outside the path
    assert {(True, False, False), (False, True, False), (False, False, True)} <= seen


def test_a_network_switched_off_is_logged_as_an_error():
    lp, w = make("frbfnn-adrc")

    class Reporting:
        """The real controller, reporting a network fault once (as AttitudeController does)."""
        def __init__(self, inner):
            self.inner, self.said = inner, False

        def take_network_faults(self):
            if self.said:
                return []
            self.said = True
            return [("pitch", "weights not finite")]

        def __getattr__(self, name):
            return getattr(self.inner, name)

    lp.controller = Reporting(lp.controller)
    lp.start_mission()
    lp.step(air(1, 1000))
    lp.step(air(2, 1004))
    assert [e for e in w.events() if "network" in e[2]] == [
        (1.0, "ERROR", "pitch network switched off, flying on the plain observer estimate: weights not finite")]


# ----------------------------------------------------------------- fifth pass (issue 12): run(), pilot, ground
class RunClock:
    """companion.loop's `time` for run(): monotonic_ns set by the script (the samples' ages are
    exact values); perf_counter_ns 1 us per read (step timing is not what these tests check)."""

    def __init__(self):
        self.mono_ns = 0
        self.perf_ns = 0

    def perf_counter_ns(self):
        self.perf_ns += 1000
        return self.perf_ns

    def monotonic_ns(self):
        return self.mono_ns


class ScriptedPacer:
    """A realtime pacer that hands out (monotonic ns, sample or None) items and stops the loop
    with its last item; `missed` as a MonotonicPacer would count them."""
    kind = "realtime"

    def __init__(self, lp, clock, script, missed=0):
        self.lp, self.clock, self.script, self.missed = lp, clock, list(script), missed
        self.done_calls = 0

    def wait(self, last_seq):
        ns, s = self.script.pop(0)
        if not self.script:
            self.lp.stop("script done")
        self.clock.mono_ns = ns
        return s

    def done(self):
        self.done_calls += 1


def _arrived(s, ns):
    s.rx_ns = ns
    return s


def _on_a_run_clock(monkeypatch, **make_kw):
    """A loop (make(**make_kw)) whose mission has started, on a RunClock: (clock, loop, writer)."""
    clock = RunClock()
    monkeypatch.setattr(loop_module, "time", clock)
    lp, w = make(**make_kw)
    lp.start_mission()
    return clock, lp, w


def test_run_holds_stale_state_says_stalled_once_and_resumed_and_keeps_the_pacers_misses(monkeypatch):
    clock, lp, w = _on_a_run_clock(monkeypatch)
    a, b = 1_000_000_000, 1_050_000_000                # the two samples' arrival, ns
    pacer = ScriptedPacer(lp, clock, [
        (a, _arrived(air(1, 1000), a)),
        (b, _arrived(air(2, 1004), b)),
        (b + 250_000_000, None),                       # 0.25 s old > max_sample_age_s 0.1 s: hold
        (b + 600_000_000, None),                       # 0.6 s > link.sample_timeout_s 0.5 s: stalled
        (b + 700_000_000, None),                       # still stalled: said once
        (b + 800_000_000, _arrived(air(3, 1008), b + 800_000_000))], missed=3)
    assert lp.run(pacer) == "script done"
    thrust = lp.link.sent[1][2][3]
    assert thrust > 0.2                                # it carries the vehicle
    # three holds of one episode: level, no torque, the thrust estimate; then the step at 1.008
    assert lp.link.sent[2:5] == [("act", 1_004_000, (0.0, 0.0, 0.0, thrust))] * 3
    assert lp.link.sent[5][1] == 1_008_000 and lp.holds == 1 and not lp.holding
    ev = [e for e in w.events() if not e[2].startswith("mission starts")]
    assert ev == [
        (1.004, "WARNING", f"state stale (0.25 s without a sample): holding level at thrust "
                           f"{thrust * THRUST_MAX_N:.0f} N"),
        (1.004, "WARNING", "no state sample for 0.5 s (link stalled)"),
        (1.008, "INFO", "state samples resumed"),
        (1.008, "INFO", "observer input: motor outputs 3 steps, own command 0")]
    # the end-of-flight report's "missed deadlines" adds the pacer's; the reads are given back
    assert lp.pacer_missed == 3 and pacer.done_calls == 1


def test_after_a_take_over_stale_state_is_no_hold_the_last_setpoint_is_repeated(monkeypatch):
    clock, lp, w = _on_a_run_clock(monkeypatch)
    a = 1_000_000_000
    pacer = ScriptedPacer(lp, clock, [
        (a, _arrived(air(1, 1000), a)),
        (a + 4_000_000, _arrived(air(2, 1004, main_mode=3), a + 4_000_000)),   # POSCTL: take-over
        (a + 300_000_000, None)])
    lp.run(pacer)
    assert lp.takeover == "failsafe: autopilot switched to POSCTL"
    assert lp.holds == 0 and lp.link.sent[-1] == lp.link.sent[-2]      # resent, not held
    assert not [e for e in w.events() if "stale" in e[2]]


def test_an_interrupted_run_still_keeps_the_pacers_misses_and_gives_the_reads_back(monkeypatch):
    """Ctrl-C twice (companion/flight.py): run() raises; the report still reads pacer_missed."""
    clock = RunClock()
    monkeypatch.setattr(loop_module, "time", clock)
    lp, _ = make()

    class Interrupting:
        kind, missed = "realtime", 2

        def __init__(self):
            self.samples, self.done_calls = [sample(1, 1000), sample(2, 1004)], 0

        def wait(self, last_seq):
            if not self.samples:
                raise KeyboardInterrupt
            return self.samples.pop(0)

        def done(self):
            self.done_calls += 1

    pacer = Interrupting()
    with pytest.raises(KeyboardInterrupt):
        lp.run(pacer)
    assert lp.steps == 2 and lp.pacer_missed == 2 and pacer.done_calls == 1


def test_a_fresh_loop_shows_phase_idle_on_the_status_line():
    from companion.status_line import StatusLine
    lp, _ = make()
    st = StatusLine(lp, stream=None)
    # before the first sample (the status line runs while the link waits for it)
    assert st.text(now=st._last[0] + 1.0) == "vehicle time    0.0 s, phase idle, 0.00x real time"


@pytest.mark.parametrize("mode", ["rates", "torque"])
def test_the_pilots_flight_sends_the_measured_rates_or_logs_the_applied_torque(mode):
    lp, w = make("adrc", autonomous=False, **{"output.mode": mode})
    m = (0.55, 0.75, 0.72, 0.5)
    lp.step(sample(1, 1000, rates=(0.25, -0.5, 0.125), landed_state=2, armed=True, main_mode=2, motors=m))
    # by hand, default.yaml's mixer: F = 120 (0.809093 s + 0.190907)^2 = 48.53, 76.37, 71.75, 42.55 N
    f = [120.0 * (0.809093 * x + 0.190907) ** 2 for x in m]
    thrust = sum(f) / THRUST_MAX_N
    cmd = w.of("command")[-1]
    if mode == "rates":       # tracking the pilot: the rate setpoint is the measured body rate
        assert cmd[1] == (0.25, -0.5, 0.125) and cmd[4] == "rates"
        kind, t_ms, (rates, th) = lp.link.sent[-1]
        assert (kind, t_ms, rates) == ("rates", 1000, (0.25, -0.5, 0.125)) and th == pytest.approx(thrust)
    else:                     # the torque the motors apply: roll = l (F2 + F3 - F1 - F4) = 29.85 N m
        assert cmd[1][0] == pytest.approx(0.523259 * (f[1] + f[2] - f[0] - f[3]), rel=1e-6)
        assert cmd[1][0] == pytest.approx(29.85, abs=0.02) and cmd[4] == "torque"
        assert lp.link.sent[-1][0] == "act" and lp.link.sent[-1][2][3] == pytest.approx(thrust)


def test_on_the_ground_and_after_a_gap_the_observers_are_held_at_the_measured_state():
    lp, _ = make("adrc")
    lp.start_mission()
    for k in range(1, 11):                 # standing on its legs, pitched 0.05 rad, rate 0.2 rad/s,
        lp.step(sample(k, 1000 + 4 * k, euler=(0.0, 0.05, 0.0), rates=(0.0, 0.2, 0.0),
                       vel=(0.1, -0.1, 0.0)))  # a drifting horizontal velocity estimate
        assert lp.ground.on_ground
        pitch = lp.controller.axes[1].eso
        assert (pitch.z1, pitch.z2, pitch.z3) == (0.05, 0.2, 0.0)      # held, nothing integrated
        assert (lp.position.ix, lp.position.iy) == (0.0, 0.0)          # the ground stops any correction
    lp2, w2 = make("adrc")
    lp2.start_mission()
    for k in range(1, 51):
        lp2.step(air(k, 1000 + 4 * k))
    # 0.4 s without a sample (> max_sample_age_s): restarted from the measured angle and rate
    lp2.step(air(51, 1200 + 400, euler=(0.0, -0.1, 0.0), rates=(0.0, 0.3, 0.0)))
    pitch = lp2.controller.axes[1].eso
    assert (pitch.z1, pitch.z2, pitch.z3) == (-0.1, 0.3, 0.0)
    assert w2.events()[-1] == (1.6, "WARNING", "state samples back after a 0.400 s gap: observers and "
                                               "networks re-initialised from the measured state")


def test_the_pilots_take_off_from_the_ground_waits_the_lift_off_confirm_time():
    lp, w = make(autonomous=False)
    lp.step(sample(1, 1000, landed_state=1, armed=True, main_mode=6))      # engaged on the ground
    assert lp.t0 == 1.0 and lp.ground.on_ground
    for k in range(1, 30):                                     # 8 mm every 8 ms up, no climb rate
        lp.step(sample(k + 1, 1000 + 8 * k, pos=(0.0, 0.0, -0.008 * k), landed_state=2, armed=True,
                       main_mode=6))
    # 0.05 m passed at k = 7 (t = 1.056 s), held LIFTOFF_CONFIRM_S = 0.1 s: k = 20, t = 1.160 s
    assert [e for e in w.events() if e[2].startswith("lift-off")] == [(1.16, "INFO", "lift-off at mission time 0.16 s")]


class WaitLink(Link):
    """Link that records the timeout each lockstep wait is given, and the loop's own reads."""

    def __init__(self, samples=(), rx_age_s=0.0):
        super().__init__(samples)
        self.timeouts, self.reads, self.age = [], [], rx_age_s

    def wait_sample(self, after_seq, timeout_s):
        self.timeouts.append(timeout_s)
        return super().wait_sample(after_seq, timeout_s)

    def rx_age_s(self):
        return self.age


class StopWhenDry(LockstepPacer):
    def wait(self, last_seq):
        s = super().wait(last_seq)
        if s is None:
            self.loop.stop("samples exhausted")
        return s


def test_in_lockstep_the_wait_wakes_up_in_time_to_hold_and_stalled_is_the_pacers_timeout(monkeypatch):
    link = WaitLink([_arrived(air(1, 1000), 0)])
    clock, lp, w = _on_a_run_clock(monkeypatch, link=link)
    pacer = StopWhenDry(link, 0.3)                  # link.sample_timeout_s as flight.py gives it
    pacer.loop = lp
    clock.mono_ns = 400_000_000                     # the dry wait: 0.4 s after the sample
    lp.run(pacer)
    # the wait is cut to max_sample_age_s (0.1 s), so a stale state is held in time
    assert pacer.timeout_s == 0.1 and link.timeouts == [0.1, 0.1]
    assert (1.0, "WARNING", "no state sample for 0.3 s (link stalled)") in w.events()
    assert (1.0, "WARNING", "state stale (0.40 s without a sample): holding level at thrust "
                            f"{lp._last_thrust_n:.0f} N (lockstep: nothing sent, the plant waits for "
                            "us or has taken over)") in w.events()


def test_a_sample_exactly_max_sample_age_old_is_not_stale_yet(monkeypatch):
    clock, lp, _ = _on_a_run_clock(monkeypatch)
    a = 1_000_000_000
    lp.run(ScriptedPacer(lp, clock, [(a, _arrived(air(1, 1000), a)),
                                     (a + 100_000_000, None)]))     # 0.1 s: "older than" 0.1 s, not yet
    assert lp.holds == 0 and lp.link.sent[-1] == lp.link.sent[-2]   # the last setpoint repeated


def test_nothing_from_the_autopilot_for_link_loss_s_stops_the_flight_as_link_lost():
    link = WaitLink([air(1, 1500)], rx_age_s=3.5)  # link.link_loss_s: 3 s
    lp, w = make(link=link)
    assert lp.run(LockstepPacer(link, 0.5)) == "link lost"        # it stops by itself
    assert link.timeouts == [0.1, 0.1]                  # at the first wait without a sample
    assert (1.5, "ERROR", "link lost: nothing from the autopilot for 3.0 s") in w.events()


def test_a_run_whose_only_sample_is_at_vehicle_time_zero_stamps_its_summary_zero():
    link = Link([air(1, 0)])
    lp, w = make(link=link)
    lp.start_mission()
    pacer = StopWhenDry(link, 0.01)
    pacer.loop = lp
    lp.run(pacer)
    assert w.events()[-1] == (0.0, "INFO", "observer input: motor outputs 1 steps, own command 0")


def test_the_lockstep_pacer_reads_itself_only_with_a_spin_budget_and_a_link_that_can():
    class ReadingLink(Link):
        def __init__(self):
            super().__init__([sample(1, 1000)])
            self.reads = []

        def read_sample(self, after_seq, timeout_s, spin):
            self.reads.append((after_seq, timeout_s, spin))
            return self.samples[0]
    own = ReadingLink()
    pacer = LockstepPacer(own, 0.2, spin_s=0.001)
    assert pacer.wait(0) is own.samples[0] and own.reads == [(0, 0.2, pacer.spin)]
    plain = WaitLink([sample(1, 1000)])              # a link without read_sample: the hand-over
    assert LockstepPacer(plain, 0.2, spin_s=0.001).wait(0).seq == 1 and plain.timeouts == [0.2]
    assert LockstepPacer(own, 0.2).wait(0).seq == 1 and len(own.reads) == 1     # spin 0: hand-over


def test_the_per_step_compute_times_kept_are_bounded():
    lp, _ = make()
    lp._keep_compute = 3
    for k in range(1, 6):
        lp.step(sample(k, 1000 + 4 * k))
    assert lp.steps == 5 and len(lp.compute_s) == 3


def test_the_pilots_switch_in_the_air_starts_each_observer_from_the_applied_torque():
    lp, w = make(autonomous=False)
    m = (0.55, 0.75, 0.72, 0.5)                           # unequal outputs: a torque is applied
    lp.step(sample(1, 1000, pos=(1.0, 2.0, -3.0), landed_state=2, armed=True, main_mode=2, motors=m))
    lp.step(sample(2, 1004, euler=(0.1, -0.05, 0.25), pos=(1.0, 2.0, -3.0), vel=(0.0, 0.0, 0.5),
                   landed_state=2, armed=True, main_mode=6, motors=m))
    tau = lp._outputs.torque(m)
    assert tau[0] == pytest.approx(29.85, abs=0.02)      # by hand: l (F2 + F3 - F1 - F4)
    # steady before the switch: f = -g0 u_applied, so z3 starts at -g0 tau per axis
    assert [ax.eso.z3 for ax in lp.controller.axes] == pytest.approx([-ax.g0 * u for ax, u in
                                                                      zip(lp.controller.axes, tau)])
    f = [120.0 * (0.809093 * x + 0.190907) ** 2 for x in m]
    # g - kp_vel_z (0 - vz) - T cos(roll) cos(pitch) / m, then this tick's -0.002 m/s^2 (as above)
    assert lp.position.iz == pytest.approx(9.8 + 3.0 * 0.5 - sum(f) * math.cos(0.1) * math.cos(-0.05) / 26.8
                                           - 0.002, rel=1e-5)
    lp2, _ = make(autonomous=False)                       # the land detector has not said: not on the ground
    lp2.step(sample(1, 1000, pos=(1.0, 2.0, -3.0), landed_state=0, armed=True, main_mode=6, motors=m))
    assert lp2.ground.on_ground is False and lp2.mission.reference(0.0)[3] == "hold"


def test_each_stale_episode_is_counted():
    lp, w = make()
    lp.step(sample(1, 1000))
    lp.hold(0.25)
    lp.step(sample(2, 1004))                              # fresh again
    lp.hold(0.3)
    assert lp.holds == 2 and len([e for e in w.events() if "state stale" in e[2]]) == 2


def test_the_sequencer_is_stepped_with_the_sample_before_its_setpoint_is_sent():
    lp, _ = make()
    seen = []

    class Recording:
        def tick(self, s):
            seen.append((s, len(lp.link.sent)))
    lp.sequencer = Recording()
    s1, s2 = sample(1, 1000), sample(2, 1004)
    lp.step(s1)
    lp.step(s2)
    assert seen == [(s1, 0), (s2, 1)]                     # its commands leave before this tick's setpoint


def test_link_events_are_forwarded_every_64_iterations_and_at_once_without_a_sample():
    link = WaitLink([sample(k, 1000 + 4 * k) for k in range(1, 101)])
    link.events = [LinkEvent(1.0, "INFO", "mode MODE0 -> POSCTL")]
    lp, w = make(link=link)
    seen = []

    class Watching(StopWhenDry):
        def wait(self, last_seq):
            seen.append(len(w.of("event")))
            return super().wait(last_seq)
    pacer = Watching(link, 0.5)
    pacer.loop = lp
    lp.run(pacer)
    # forwarded after the 64th step: the 65th wait is the first to see it in the log
    assert seen.index(1) == 64


def test_every_run_iteration_calls_on_tick_with_the_loop():
    """The service's systemd watchdog and health (companion/service): once per iteration."""
    link = Link([sample(k, 1000 + 4 * k) for k in range(1, 4)])
    lp, _ = make(link=link)
    ticks = []
    lp.on_tick = ticks.append
    pacer = StopWhenDry(link, 0.01)
    pacer.loop = lp
    lp.run(pacer)
    assert ticks == [lp] * 4                              # three samples and the empty wait


def test_defaults_a_user_reads_stop_reason_end_before_any_sample_and_px4_torque():
    lp, w = make()
    lp.stop()
    assert lp.end_reason == "stop requested"
    lp.record_end()                                       # no sample ever: vehicle time 0
    assert w.events() == [(0.0, "ERROR", "flight end: stop requested")]
    lp, w = make("px4", **{"output.mode": "attitude"})    # the autopilot's attitude loop: no torque
    lp.start_mission()
    lp.step(air(1, 1000))
    assert w.of("command")[-1][1] == (0.0, 0.0, 0.0)
    lp, w = make()                                        # the per-axis log carries the step's time
    lp.start_mission()
    lp.step(air(1, 1000))
    assert [a[0] for a in w.of("control_axes")] == [1.0]
