"""companion/flight_tick.py FlightTick, tested directly: no link, no thread, no clock. Each step is
a state sample in, a TickOutput (setpoint, record, events) out; every expected value is written by
hand. Modes are PX4's (px4_custom_mode.h: main mode 6 OFFBOARD, 4 AUTO with sub mode 6 LAND,
2 ALTCTL, 3 POSCTL); the vehicle is default.yaml's (4 x 120 N, mixer arm 0.523259 m, idle speed
fraction 0.190907)."""
import math

import pytest
from conftest import air, sample

import companion.flight_tick as flight_tick
from companion.config import build_control_params, build_loop_params, parse_config
from companion.control import Mission, PositionController, make_attitude_controller
from companion.control.ground import LIFTOFF_CONFIRM_S
from companion.flight_tick import (LOST_CONTROL_TILT_RAD, EndReason, FlightTick, Land, MissionDone,
                                   TickParams)
from companion.mav import mavlink
from companion.offboard_sequence import Log
from companion.setpoint import Setpoint

THRUST_MAX_N = 480.0          # default.yaml vehicle: 4 x 120 N
ZERO3 = (0.0, 0.0, 0.0)


def motor_thrust_n(sigma):
    """default.yaml's motor: 120 N ((1 - r) sigma + r)^2, r = 0.190907."""
    return 120.0 * (0.809093 * sigma + 0.190907) ** 2


class Rig:
    """A FlightTick (controller, 250 Hz, the hover-step mission) and what its steps gave: the
    events stamped with their sample's time, the records."""

    def __init__(self, controller="adrc", autonomous=True, **over):
        cfg = parse_config({}, {"controller.name": controller, "loop.rate_hz": 250, **over})
        p = build_control_params(cfg)
        ctl = None if controller == "px4" else make_attitude_controller(controller, p)
        self.tick = FlightTick(build_loop_params(cfg).tick, p.vehicle, ctl, PositionController(p),
                               Mission.hover_step(), autonomous)
        self.events, self.records = [], []

    def step(self, s, stopping=False, aborting=False):   # the flight neither ending nor landing
        out = self.tick.step(s, stopping, aborting)
        assert out.record.setpoint is out.setpoint and out.record.sample is s and out.record.t_s == s.t_s
        self.records.append(out.record)
        self.events += [(s.t_s, e) for e in out.events]
        return out

    def logs(self, word=""):
        return [(t, e.level, e.text) for t, e in self.events if isinstance(e, Log) and word in e.text]

    def actions(self):
        return [(t, e) for t, e in self.events if not isinstance(e, Log)]

    @property
    def sp(self):
        return self.records[-1].setpoint


def started(controller="adrc", **over):
    rig = Rig(controller, **over)
    rig.tick.start_mission()
    return rig


# ----------------------------------------------------------------- the period
def test_the_period_is_the_samples_own_time_difference():
    rig = started()
    rig.step(air(1, 1000))
    axes = rig.tick.controller.axes
    assert all(ax._started for ax in axes)     # the first sample is no gap: the observers run on
    rig.step(air(2, 1008))                        # 8 ms on: the observers integrate 8 ms
    assert [ax.eso.period_s for ax in axes] == pytest.approx([0.008] * 3)
    rig.step(air(3, 1008))                        # the same stamp again: the nominal 4 ms
    assert axes[0].eso.period_s == pytest.approx(0.004)
    rig.step(air(4, 1007))                        # a step back in time: the nominal 4 ms
    assert axes[0].eso.period_s == pytest.approx(0.004)
    rig = started()
    rig.step(air(1, 100))
    rig.step(air(2, 200))                         # exactly max_sample_age_s (0.2 - 0.1 == 0.1): no re-init
    assert rig.tick.controller.axes[0].eso.period_s == 0.1 and rig.logs("gap") == []


def test_a_gap_in_vehicle_time_restarts_the_observers_from_the_measured_state():
    rig = started()
    for k in range(1, 51):
        rig.step(air(k, 1000 + 4 * k))
    pitch = rig.tick.controller.axes[1].eso
    # 0.4 s without a sample (> max_sample_age_s): restarted from the measured angle and rate
    rig.step(air(51, 1600, euler=(0.0, -0.1, 0.0), rates=(0.0, 0.3, 0.0)))
    assert (pitch.z1, pitch.z2, pitch.z3) == (-0.1, 0.3, 0.0)
    assert pitch.period_s == pytest.approx(0.004)           # the gap was not used as a step
    assert rig.logs("gap") == [(1.6, "WARNING", "state samples back after a 0.400 s gap: observers and "
                                           "networks re-initialised from the measured state")]
    rig.step(air(52, 1604))                                 # the next step integrates again
    assert pitch.z1 != -0.1


def test_on_the_ground_the_observers_are_held_at_the_measured_state():
    rig = started()
    for k in range(1, 11):                 # standing on its legs, pitched 0.05 rad, rate 0.2 rad/s,
        rig.step(sample(k, 1000 + 4 * k, euler=(0.0, 0.05, 0.0), rates=(0.0, 0.2, 0.0),
                        vel=(0.1, -0.1, 0.0)))   # a drifting horizontal velocity estimate
        assert rig.tick.ground.on_ground
        pitch = rig.tick.controller.axes[1].eso
        assert (pitch.z1, pitch.z2, pitch.z3) == (0.05, 0.2, 0.0)      # held, nothing integrated
        assert (rig.tick.position.ix, rig.tick.position.iy) == (0.0, 0.0)


# ----------------------------------------------------------------- before the mission
def test_the_pre_flight_stream_is_level_at_the_vehicles_yaw_with_zero_thrust():
    rig = Rig()
    s = sample(1, 2000, euler=(0.01, -0.02, 0.5), pos=(1.0, 2.0, -0.1), vel=(0.1, 0.2, 0.3))
    out = rig.step(s)
    r = out.record
    assert (r.ref_pos_ned, r.ref_vel_ned, r.phase) == ((1.0, 2.0, -0.1), ZERO3, "idle")
    assert (tuple(r.attitude_sp), r.thrust_n, r.command, r.diag) == ((0.0, 0.0, 0.5), 0.0, ZERO3, None)
    assert out.setpoint == Setpoint("torque", 2000, ZERO3, 0.0) and out.events == ()
    assert rig.tick.phase == "idle" and rig.tick.first_t == 2.0 and rig.tick.t0 is None
    rig.step(sample(2, 2004))
    assert rig.tick.first_t == 2.0 and rig.tick.last_t == 2.004


def test_attitude_output_sends_the_level_yaw_quaternion():
    rig = Rig("px4", **{"output.mode": "attitude"})
    sp = rig.step(sample(1, 2000, euler=(0.3, 0.2, 1.0))).setpoint
    c, s = math.cos(0.5), math.sin(0.5)
    assert sp.mode == "attitude" and sp.t_ms == 2000 and sp.thrust == 0.0
    assert sp.value == pytest.approx((c, 0.0, 0.0, s))           # level, yaw 1 rad


def test_rates_or_torque_output_without_an_attitude_controller_is_refused():
    for mode in ("torque", "rates"):
        cfg = parse_config({}, {"controller.name": "adrc", "loop.rate_hz": 250, "output.mode": mode})
        p = build_control_params(cfg)
        with pytest.raises(ValueError, match=f"^{mode} output needs an attitude controller \\(px4 "
                                             f"flies attitude output\\)$"):
            FlightTick(build_loop_params(cfg).tick, p.vehicle, None, PositionController(p),
                       Mission.hover_step(), True)


def test_a_fresh_tick_is_idle_on_the_ground_with_nothing_said():
    tick = Rig().tick
    assert (tick.t0, tick.first_t, tick.last_t, tick.takeover, tick.phase) == (None, None, None, "", "idle")
    assert tick.mission_done is False and tick.lost_control is False and tick.max_tilt_rad == 0.0
    assert tick.ground.on_ground is True and tick.engagements == 0 and tick.last_thrust_n == 0.0
    assert tick.excitation is None and tick.mass_kg == 26.8 and tick.gravity == 9.8
    assert Rig(**{"vehicle.payload_kg": 2.5}).tick.mass_kg == 26.8 + 2.5      # airframe + payload


def test_the_tick_params_are_the_configs_values():
    cfg = parse_config({}, {"loop.rate_hz": 500, "link.max_sample_age_s": 0.25, "flight.duration_s": 7.5,
                            "output.mode": "rates", "attitude.observer_input": "command"})
    p = build_loop_params(cfg).tick
    assert p == TickParams(500.0, 0.25, 7.5, "rates", "command", p.excitation)
    assert p.excitation.kind == "none"


# ----------------------------------------------------------------- the mission
def test_the_mission_starts_where_the_vehicle_stands_and_says_so():
    rig = started()
    out = rig.step(sample(1, 3000, pos=(1.25, -2.5, -0.05)))
    g = rig.tick.ground
    assert rig.tick.t0 == 3.0 and g.on_ground is True
    assert g.start_down_m == -0.05 and g.liftoff_confirm_s == LIFTOFF_CONFIRM_S
    assert rig.logs() == [(3.0, "INFO", f"mission starts from (1.25, -2.50, -0.05) m NED; mission time "
                                        f"{rig.tick.mission.duration_s:.1f} s")]
    assert out.record.ref_pos_ned[:2] == pytest.approx((1.25, -2.5))
    rig.step(sample(2, 3004))                                  # started once
    assert rig.tick.t0 == 3.0 and len(rig.logs("mission starts")) == 1


def test_the_mission_start_resets_the_laws():
    rig = Rig()
    rig.tick.position.ix = 0.5
    rig.tick.controller.axes[0].u_applied = 3.0
    rig.tick.start_mission()
    rig.step(air(1, 1000))
    assert rig.tick.position.ix == 0.0 and rig.tick.controller.axes[0].u_applied != 3.0


def test_started_in_the_air_there_is_no_ground_to_hold():
    rig = started()
    rig.step(air(1, 3000))
    assert rig.tick.ground.on_ground is False
    rig2 = started()
    rig2.step(sample(1, 3000, landed_state=0))             # undefined: the kinematic test decides
    assert rig2.tick.ground.on_ground is True


def test_a_flying_step_sends_the_thrust_and_logs_the_setpoint_it_flies():
    rig = started()
    rig.step(sample(0, 1000))                      # the mission starts on the ground
    for k in range(1, 40):
        rig.step(air(k, 1000 + 4 * k))
    r = rig.records[-1]
    assert 100.0 < r.thrust_n < THRUST_MAX_N and rig.tick.last_thrust_n == r.thrust_n
    assert r.setpoint.thrust == pytest.approx(r.thrust_n / THRUST_MAX_N) and r.setpoint.t_ms == 1156
    assert r.setpoint.value == rig.tick.torque_output.normalise(r.command)
    assert len(r.diag) == 3 and r.phase == "takeoff" and r.ref_vel_ned[2] <= 0.0


def test_roll_error_gives_an_opposite_normalised_roll_command():
    rig = started()
    for k in range(1, 30):
        rig.step(air(k, 4 * k, euler=(0.1, 0.0, 0.0)))
    assert -1.0 <= rig.sp.value[0] < 0.0


def test_rates_output_sends_the_laws_body_rates():
    rig = started("adrc", **{"output.mode": "rates"})
    for k in range(1, 6):
        rig.step(air(k, 1000 + 4 * k, euler=(0.1, -0.05, 0.0)))
    r = rig.records[-1]
    assert r.setpoint.mode == "rates" and r.setpoint.t_ms == 1020
    assert r.setpoint.value == r.command                    # the law's command is the rate setpoint
    assert r.command[0] < 0.0 and r.command[1] > 0.0       # against the roll and pitch errors
    assert r.setpoint.thrust == pytest.approx(r.thrust_n / THRUST_MAX_N)


def test_attitude_output_flies_the_position_loops_attitude():
    rig = started("px4", **{"output.mode": "attitude"})
    for k in range(1, 30):                       # moving north at 0.5 m/s: the loop pitches back
        rig.step(air(k, 1000 + 4 * k, vel=(0.5, 0.0, 0.0)))
    r = rig.records[-1]
    q = r.setpoint.value
    assert q == pytest.approx(flight_tick.euler_to_quat(*r.attitude_sp))
    assert abs(q[2]) > 1e-3 and abs(q[1]) < abs(q[2]) and r.command == ZERO3 and r.diag is None
    assert r.setpoint.thrust == pytest.approx(r.thrust_n / THRUST_MAX_N) and r.thrust_n > 0.0


def test_lift_off_and_mission_end_are_said_at_their_vehicle_time():
    rig = started()
    rig.step(sample(1, 1000))                                  # on the ground
    z, k = 0.0, 2
    while rig.tick.ground.on_ground and k < 2000:              # climb at 1 m/s, in the air
        z -= 0.004
        rig.step(sample(k, 1000 + 4 * (k - 1), pos=(0.0, 0.0, z), vel=(0.0, 0.0, -1.0), landed_state=2))
        k += 1
    lifts = rig.logs("lift-off")
    assert len(lifts) == 1 and lifts[0][1] == "INFO"
    assert lifts[0][2] == f"lift-off at mission time {lifts[0][0] - 1.0:.2f} s"
    end_ms = 1000 + int(rig.tick.mission.duration_s * 1000) + 8
    assert not rig.tick.mission_done and rig.actions() == []
    for i, t_ms in enumerate(range(end_ms - 200, end_ms, 4)):   # back on the ground, motors idle
        rig.step(sample(k + i, t_ms))
    assert not rig.tick.touchdown.down and rig.actions() == []  # down for 0.196 s: not yet
    k += 50
    rig.step(sample(k, end_ms))                                 # 0.2 s: down, and the mission is over
    rig.step(sample(k + 1, end_ms + 4))
    assert rig.logs("mission complete") == [(end_ms / 1000, "INFO",
                                             f"mission complete at mission time {end_ms / 1000 - 1.0:.2f} s")]
    assert rig.actions() == [(end_ms / 1000, MissionDone(True))] and rig.tick.mission_done
    r = rig.records[-1]
    assert r.setpoint == Setpoint("torque", end_ms + 4, ZERO3, 0.0) and r.phase == "done"
    assert tuple(r.attitude_sp) == (0.0, 0.0, rig.tick.mission.reference(0.0)[2]) and r.thrust_n == 0.0
    assert r.ref_pos_ned == rig.tick.mission.reference(1e9)[0] and r.ref_vel_ned == ZERO3 and r.diag is None


def test_without_a_position_the_land_detectors_in_the_air_releases_the_ground():
    rig = started()
    rig.step(sample(1, 1000))                                  # on the ground, landed
    nan = float("nan")
    rig.step(sample(2, 1004, pos=(0.0, 0.0, nan), landed_state=2))   # in the air, no position
    assert rig.tick.ground.on_ground is False


def test_lift_off_is_the_height_test_held_for_the_confirm_time():
    rig = started()
    rig.step(sample(1, 1000))                                  # mission time 0 on the ground
    for k in range(1, 30):                                     # 8 mm every 8 ms up, no climb rate
        rig.step(sample(k + 1, 1000 + 8 * k, pos=(0.0, 0.0, -0.008 * k), landed_state=2))
    # 0.05 m above the start is passed at k = 7 (0.056 m, t = 1.056 s); held LIFTOFF_CONFIRM_S =
    # 0.1 s: lift-off at the first tick 0.1 s later, k = 20 (t = 1.160 s)
    assert rig.logs("lift-off") == [(1.16, "INFO", "lift-off at mission time 0.16 s")]


def test_excitation_is_added_to_the_setpoint_in_the_path_phase_only():
    # started on a ground 2 m up, the hover-step mission has no climb: path from 3.0 to 7.875 s
    # mission time; then it ends 2 m up in the air: a descent
    ex = {"excitation.kind": "doublet", "excitation.amplitude_rad": [0.1, 0.05, 0.02], "excitation.start_s": 3.0,
          "excitation.period_s": 3.0, "excitation.pulse_s": 0.4}
    plain, excited = started(), started(**ex)
    for k in range(1, 2200):                                   # 8.8 s at 250 Hz
        s = air(k, 4 * k) if k > 1 else sample(k, 4 * k, pos=(0.0, 0.0, -2.0))
        plain.step(s)
        excited.step(s)
    seen, phases = set(), set()
    for a, b in zip(plain.records, excited.records):
        phases.add(a.phase)
        d = tuple(y - x for x, y in zip(a.attitude_sp, b.attitude_sp))
        tm = a.t_s - 0.004                                     # mission time: t0 is the first sample
        want = [0.0, 0.0, 0.0]
        if a.phase == "path":     # from start_s, a doublet (+a for 0.4 s, -a for 0.4 s) per axis in its third
            r = math.fmod(tm - 3.0, 3.0)
            for i, amp in enumerate((0.1, 0.05, 0.02)):
                u = r - 1.0 * i
                want[i] = amp if 0.0 <= u < 0.4 else -amp if 0.4 <= u < 0.8 else 0.0
            seen.add(tuple(x != 0.0 for x in want))
        assert d == pytest.approx(tuple(want), abs=1e-12), (a.t_s, a.phase)
    assert phases == {"takeoff", "path", "land"}                # no excitation outside the path
    assert {(True, False, False), (False, True, False), (False, False, True)} <= seen


def test_a_network_switched_off_is_said_as_an_error():
    rig = started("frbfnn-adrc")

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

    rig.tick.controller = Reporting(rig.tick.controller)
    rig.step(air(1, 1000))
    rig.step(air(2, 1004))
    assert rig.logs("network") == [
        (1.0, "ERROR", "pitch network switched off, flying on the plain observer estimate: weights not finite")]


# ----------------------------------------------------------------- the observer's input
def test_the_observer_is_fed_the_torque_rebuilt_from_fresh_motor_outputs():
    rig = started()
    m = (0.55, 0.75, 0.72, 0.5)
    f = [motor_thrust_n(x) for x in m]      # 48.53, 76.37, 71.75, 42.55 N
    # roll = l (F2 + F3 - F1 - F4), pitch = l (F1 + F3 - F2 - F4), yaw = k (F1 + F2 - F3 - F4)
    tau = (0.523259 * (f[1] + f[2] - f[0] - f[3]), 0.523259 * (f[0] + f[2] - f[1] - f[3]),
           0.044967 * (f[0] + f[1] - f[2] - f[3]))
    assert tau[0] == pytest.approx(29.85, abs=0.02)
    for k in range(1, 7):                     # 5 and 6: last tick's outputs, 4 ms old: stale
        rig.step(air(k, 3000 + 4 * k, motors=m, motors_t_ms=3000 + 4 * k - (4 if k >= 5 else 2)))
    # step 1 starts the observers; steps 2..4 use the outputs of their own tick (2 ms: fresh)
    for r in rig.records[1:4]:
        assert tuple(d.u_obs for d in r.diag) == pytest.approx(tau, rel=1e-5)
    assert rig.tick.observer_input_counts == {"motors": 4, "command": 2}
    # stale outputs: the observer is fed the controller's own (box-saturated) command
    assert rig.records[4].diag[0].u_obs == pytest.approx(rig.records[3].command[0])


def test_outputs_that_are_not_throttles_feed_the_own_command():
    rig = started()
    rig.step(air(1, 1000, motors=(0.5, 0.5, 0.5)))            # three: not the four throttles
    rig.step(air(2, 1004, motors=(0.5, 0.5, 0.5, 2.0)))       # beyond full throttle
    assert rig.tick.observer_input_counts == {"motors": 0, "command": 2}


@pytest.mark.parametrize("over", [{"attitude.observer_input": "command"}, {"output.mode": "rates"}])
def test_the_own_command_or_rates_output_ignore_the_motor_outputs(over):
    rig = started(**over)
    for k in range(1, 4):
        rig.step(air(k, 3000 + 4 * k, motors=(0.55, 0.75, 0.72, 0.5)))
    assert rig.tick.observer_input_counts == {"motors": 0, "command": 0}
    if "output.mode" not in over:
        assert rig.records[2].diag[0].u_obs == pytest.approx(rig.records[1].command[0])


# ----------------------------------------------------------------- the checks
def test_lost_control_is_beyond_60_degrees_of_tilt_and_said_once():
    rig = started()
    rig.step(air(1, 1000, euler=(LOST_CONTROL_TILT_RAD, 0.0, 0.0)))       # exactly 60 deg: not yet
    assert not rig.tick.lost_control and rig.tick.max_tilt_rad == LOST_CONTROL_TILT_RAD
    rig.step(air(2, 1004, euler=(0.1, -1.1, 0.0)))                         # pitch 63.0 deg
    rig.step(air(3, 1008, euler=(-1.2, 0.0, 0.0)))
    rig.step(air(4, 1012, euler=(0.0, 0.3, 0.0)))
    assert rig.tick.lost_control and rig.tick.max_tilt_rad == 1.2
    assert rig.logs("lost control") == [(1.004, "ERROR", "lost control: tilt 63.0 deg")]
    assert LOST_CONTROL_TILT_RAD == math.radians(60.0)


def test_tilt_is_not_watched_before_the_mission():
    rig = Rig()
    rig.step(sample(1, 1000, euler=(1.2, 0.0, 0.0)))
    assert not rig.tick.lost_control and rig.tick.max_tilt_rad == 0.0


def test_the_duration_reached_lands_once_at_its_vehicle_time():
    rig = started(**{"flight.duration_s": 1.0})
    rig.step(air(1, 0))
    rig.step(air(2, 999))
    assert rig.actions() == []
    for k in range(3, 50):                    # from exactly 1 s on; said once, not at every step
        rig.step(air(k, 1000 + 4 * (k - 3)), aborting=k > 3)
    assert rig.actions() == [(1.0, Land("duration reached"))]
    assert rig.logs("duration") == [(1.0, "INFO", "flight duration 1 s reached: landing")]


def test_the_duration_is_not_reached_while_stopping_after_a_take_over_or_without_one():
    rig = started(**{"flight.duration_s": 0.5})
    rig.step(air(1, 1000))
    rig.step(air(2, 1600), stopping=True)
    assert rig.actions() == []
    rig.step(air(3, 1604))                    # no longer stopping: reached now
    assert rig.actions() == [(1.604, Land("duration reached"))]
    rig = started(**{"flight.duration_s": 0.5})
    rig.step(air(1, 1000))
    rig.step(air(2, 1600, main_mode=3))       # taken over in this very step
    assert [e for _, e in rig.actions()] == [EndReason("failsafe: autopilot switched to POSCTL")]
    rig = started()                           # duration_s 0: the mission's end decides
    rig.step(sample(1, 1000))
    rig.step(sample(2, 500_000))
    assert [e for _, e in rig.actions()] == [MissionDone(True)]


# ----------------------------------------------------------------- the autopilot takes over
def test_a_take_over_is_said_once_with_the_mode_and_the_critical_status():
    rig = started()
    for k in range(1, 20):
        rig.step(air(k, 1000 + 4 * k))
    thrust_n = rig.tick.last_thrust_n
    rig.step(air(20, 1080, main_mode=4, sub_mode=6, status=mavlink.MAV_STATE_CRITICAL))
    rig.step(air(21, 1084, main_mode=2, pos=(1.0, 2.0, -3.0), euler=(0.1, 0.2, 0.3)))
    why = "failsafe: autopilot switched to AUTO.LAND (system_status CRITICAL)"
    assert rig.tick.takeover == why and rig.actions() == [(1.08, EndReason(why))]
    assert rig.logs("failsafe") == [(1.08, "ERROR", f"{why}; mission stopped, not re-requesting OFFBOARD, "
                                                    f"waiting for the autopilot to land and disarm")]
    # the autopilot flies: neutral setpoints at the last thrust estimate, the reference where it is
    r = rig.records[-1]
    assert r.setpoint == Setpoint("torque", 1084, ZERO3, thrust_n / THRUST_MAX_N)
    assert (r.ref_pos_ned, r.ref_vel_ned, r.phase) == ((1.0, 2.0, -3.0), ZERO3, "autopilot")
    assert (tuple(r.attitude_sp), r.thrust_n, r.command, r.diag) == ((0.0, 0.0, 0.3), thrust_n, ZERO3, None)
    assert rig.tick.phase == "autopilot" and rig.tick.last_thrust_n == thrust_n


def test_the_critical_status_is_mavlinks():
    assert flight_tick.MAV_STATE_CRITICAL == mavlink.MAV_STATE_CRITICAL


def test_a_take_over_without_critical_status():
    rig = started()
    rig.step(air(1, 1000))
    rig.step(air(2, 1004, main_mode=3, status=mavlink.MAV_STATE_CRITICAL - 1))
    assert rig.tick.takeover == "failsafe: autopilot switched to POSCTL"


def test_no_take_over_before_offboard_after_the_mission_or_on_our_own_landing():
    rig = Rig()
    rig.step(air(1, 1000))                     # OFFBOARD before the mission: not yet watched
    rig.step(air(2, 1004, main_mode=3))
    rig.tick.start_mission()
    rig.step(air(3, 1008, main_mode=3))        # never seen in OFFBOARD during the mission
    assert rig.tick.takeover == ""
    rig.step(air(4, 1012))
    rig.step(air(5, 1016, main_mode=4, sub_mode=6), aborting=True)    # our own AUTO.LAND
    assert rig.tick.takeover == ""
    rig.tick.mission_done = True               # the mission's end on the ground, then a mode change
    rig.step(air(6, 1020, main_mode=4, sub_mode=6, landed_state=1))   # landed, armed: no take-over
    rig.step(air(7, 1024, main_mode=4, sub_mode=6, landed_state=2, armed=False))   # disarmed: none
    assert rig.tick.takeover == "" and rig.actions() == []


def test_a_failsafe_after_the_mission_ends_in_the_air_is_a_take_over():
    # the mission is over but the vehicle is still armed and not landed: the autopilot switching
    # to AUTO.LAND now flies it, so the sequence must not disarm it (offboard_sequence's test)
    rig = started()
    rig.step(air(1, 1000))
    rig.tick.mission_done = True
    rig.step(air(2, 1004, main_mode=4, sub_mode=6))
    assert rig.tick.takeover == "failsafe: autopilot switched to AUTO.LAND"


def test_the_pilots_flight_has_no_take_over_watch():
    rig = Rig(autonomous=False)
    rig.step(air(1, 1000))                     # engaged by the pilot's switch
    rig.step(air(2, 1004, main_mode=3))        # the pilot's POSCTL: a yield, not a failsafe
    assert rig.tick.takeover == "" and rig.tick.t0 is None


# ----------------------------------------------------------------- the pilot's flight
def test_pilot_flight_tracks_the_vehicle_until_the_switch():
    rig = Rig(autonomous=False)
    m = (0.6, 0.6, 0.6, 0.6)
    rig.step(sample(1, 1000, euler=(0.1, -0.1, 0.3), pos=(1.0, 2.0, -3.0), landed_state=2, armed=True,
                    main_mode=2, motors=m))
    f = motor_thrust_n(0.6)             # 53.90 N a motor
    r = rig.records[-1]
    assert tuple(r.attitude_sp) == (0.1, -0.1, 0.3) and r.thrust_n == pytest.approx(4 * f, rel=1e-5)
    assert (r.ref_pos_ned, r.ref_vel_ned, r.phase) == ((1.0, 2.0, -3.0), ZERO3, "pilot")
    assert r.command == pytest.approx(ZERO3, abs=1e-9) and r.diag is None   # equal outputs: no torque
    assert r.setpoint.thrust == pytest.approx(4 * f / THRUST_MAX_N)
    assert rig.tick.t0 is None and rig.tick.engagements == 0 and rig.events == []
    # stale outputs (last tick's): the last thrust estimate, zero torque
    rig.step(sample(2, 1004, euler=(0.1, -0.1, 0.3), landed_state=2, armed=True, main_mode=2,
                    motors=(0.9, 0.1, 0.9, 0.1), motors_t_ms=1000))
    assert rig.records[-1].thrust_n == pytest.approx(4 * f, rel=1e-5) and rig.records[-1].command == ZERO3


@pytest.mark.parametrize("mode", ["rates", "torque"])
def test_the_pilots_flight_sends_the_measured_rates_or_the_applied_torque(mode):
    rig = Rig("adrc", autonomous=False, **{"output.mode": mode})
    m = (0.55, 0.75, 0.72, 0.5)
    rig.step(sample(1, 1000, rates=(0.25, -0.5, 0.125), landed_state=2, armed=True, main_mode=2, motors=m))
    f = [motor_thrust_n(x) for x in m]
    r = rig.records[-1]
    assert r.setpoint.thrust == pytest.approx(sum(f) / THRUST_MAX_N)
    if mode == "rates":       # tracking the pilot: the rate setpoint is the measured body rate
        assert r.command == (0.25, -0.5, 0.125) and r.setpoint.value == (0.25, -0.5, 0.125)
    else:                     # the torque the motors apply: roll = l (F2 + F3 - F1 - F4) = 29.85 N m
        assert r.command[0] == pytest.approx(0.523259 * (f[1] + f[2] - f[0] - f[3]), rel=1e-6)
        assert r.setpoint.mode == "torque"


def test_the_pilots_switch_to_offboard_in_the_air_holds_that_point_then_yields():
    rig = Rig(autonomous=False)
    tick = rig.tick
    m = (0.6, 0.6, 0.6, 0.6)
    rig.step(sample(1, 1000, pos=(1.0, 2.0, -3.0), landed_state=2, armed=True, main_mode=2, motors=m))
    rig.step(sample(2, 1004, euler=(0.0, 0.0, 0.25), pos=(1.0, 2.0, -3.0), vel=(0.0, 0.0, 0.5),
                    landed_state=2, armed=True, main_mode=6, motors=m))
    thrust_n = 4 * motor_thrust_n(0.6)
    assert tick.t0 == 1.004 and tick.engagements == 1 and tick.ground.on_ground is False
    ref = tick.mission.reference(0.0)
    assert tuple(ref[0]) == (1.0, 2.0, -3.0) and ref[2] == 0.25 and ref[3] == "hold"
    # the vertical integrator that makes the first thrust the measured one (control/handover.py):
    # g - kp_vel_z (0 - vz) - T cos(tilt) / m = 9.8 + 3 * 0.5 - T / 26.8; then this tick's position
    # step integrates ki_vel_z (0 - vz) dt = 1.0 * -0.5 * 0.004 = -0.002 m/s^2
    assert tick.position.iz == pytest.approx(9.8 + 3.0 * 0.5 - thrust_n / 26.8 - 0.002, rel=1e-5)
    tau = tick.outputs.torque(m)
    assert [ax.u_applied for ax in tick.controller.axes] == pytest.approx(list(tau))
    assert rig.actions() == [(1.004, MissionDone(False))]
    assert rig.logs() == [(1.004, "INFO", f"pilot switched to OFFBOARD: companion in control from the "
                                          f"measured state at (1.00, 2.00, -3.00) m NED, thrust "
                                          f"{thrust_n:.0f} N, holding this point")]
    rig.step(sample(3, 1008, pos=(1.0, 2.0, -3.0), landed_state=2, armed=True, main_mode=3, motors=m))
    assert tick.t0 is None and rig.records[-1].phase == "pilot"
    assert rig.logs()[-1] == (1.008, "INFO", "pilot took control (POSCTL): companion yields, streaming "
                                             "setpoints that track the vehicle")
    rig.step(sample(4, 1012, landed_state=1, armed=True, main_mode=6, motors=m))
    assert tick.engagements == 2 and tick.t0 == 1.012
    rig.step(sample(5, 1016, landed_state=1, armed=False, main_mode=6, motors=m))
    assert rig.logs()[-1][2].startswith("pilot took control (disarmed): ")
    rig.step(sample(6, 1020, landed_state=1, armed=True, main_mode=6, motors=m))
    rig.step(sample(7, 1024, landed_state=1, armed=True, main_mode=4, sub_mode=6, motors=m))
    assert rig.logs()[-1][2].startswith("pilot took control (AUTO.LAND): ")


def test_the_pilots_switch_in_the_air_starts_each_observer_from_the_applied_torque():
    rig = Rig(autonomous=False)
    m = (0.55, 0.75, 0.72, 0.5)                           # unequal outputs: a torque is applied
    rig.step(sample(1, 1000, pos=(1.0, 2.0, -3.0), landed_state=2, armed=True, main_mode=2, motors=m))
    rig.step(sample(2, 1004, euler=(0.1, -0.05, 0.25), pos=(1.0, 2.0, -3.0), vel=(0.0, 0.0, 0.5),
                    landed_state=2, armed=True, main_mode=6, motors=m))
    tick = rig.tick
    tau = tick.outputs.torque(m)
    assert tau[0] == pytest.approx(29.85, abs=0.02)      # by hand: l (F2 + F3 - F1 - F4)
    # steady before the switch: f = -g0 u_applied, so z3 starts at -g0 tau per axis
    assert [ax.eso.z3 for ax in tick.controller.axes] == pytest.approx(
        [-ax.g0 * u for ax, u in zip(tick.controller.axes, tau)])
    f = [motor_thrust_n(x) for x in m]
    # g - kp_vel_z (0 - vz) - T cos(roll) cos(pitch) / m, then this tick's -0.002 m/s^2 (as above)
    assert tick.position.iz == pytest.approx(9.8 + 3.0 * 0.5 - sum(f) * math.cos(0.1) * math.cos(-0.05) / 26.8
                                             - 0.002, rel=1e-5)
    rig2 = Rig(autonomous=False)                          # the land detector has not said: not on the ground
    rig2.step(sample(1, 1000, pos=(1.0, 2.0, -3.0), landed_state=0, armed=True, main_mode=6, motors=m))
    assert rig2.tick.ground.on_ground is False and rig2.tick.mission.reference(0.0)[3] == "hold"


def test_the_networks_first_target_after_the_switch_takes_the_applied_torque():
    # observer input "command": the motors feed the observer nothing; the switch still primes
    # u_applied with the measured torque, which the online network's first target reads
    rig = Rig("frbfnn-adrc", autonomous=False, **{"attitude.observer_input": "command"})
    m = (0.55, 0.75, 0.72, 0.5)
    rig.step(sample(1, 1000, landed_state=2, armed=True, main_mode=2, motors=m))
    rig.step(sample(2, 1004, landed_state=2, armed=True, main_mode=6, motors=m))
    assert rig.tick.engagements == 1 and len(rig.records[-1].diag) == 3


def test_the_pilots_switch_in_the_air_in_rates_output_leaves_the_observers_unprimed():
    rig = Rig(autonomous=False, **{"output.mode": "rates"})
    m = (0.55, 0.75, 0.72, 0.5)
    rig.step(sample(1, 1000, landed_state=2, armed=True, main_mode=6, motors=m))
    assert all(ax.u_applied == 0.0 for ax in rig.tick.controller.axes)


def test_the_pilots_switch_on_the_ground_flies_the_mission_from_there():
    rig = Rig(autonomous=False)
    rig.tick.controller.axes[0].z3_start = 0.0
    rig.step(sample(1, 1000, pos=(4.0, 5.0, -0.25), landed_state=1, armed=True, main_mode=6))
    tick = rig.tick
    assert tick.t0 == 1.0 and tick.ground.on_ground is True and tick.mission is not tick.plan
    assert tick.ground.liftoff_confirm_s == LIFTOFF_CONFIRM_S and tick.ground.start_down_m == -0.25
    # zero outputs are the idle speed: 4 x 120 (0.190907)^2 = 17.5 N
    assert rig.logs()[-1][2].endswith("(4.00, 5.00, -0.25) m NED, thrust 17 N, flying the mission")
    assert all(ax.z3_start == 0.0 and ax.u_applied == 0.0 for ax in tick.controller.axes)
    ref = tick.mission.reference(0.0)
    assert ref[0][0] == pytest.approx(4.0) and ref[0][1] == pytest.approx(5.0) and ref[3] == "takeoff"
    rig2 = Rig(autonomous=False)
    rig2.step(sample(1, 1000, landed_state=1, armed=True, main_mode=6), stopping=True)   # not engaged
    assert rig2.tick.t0 is None and rig2.tick.engagements == 0
    rig3 = Rig(autonomous=False)
    rig3.step(sample(1, 1000, landed_state=1, armed=False, main_mode=6))   # disarmed: not engaged
    assert rig3.tick.t0 is None


def test_the_pilots_take_off_from_the_ground_waits_the_lift_off_confirm_time():
    rig = Rig(autonomous=False)
    rig.step(sample(1, 1000, landed_state=1, armed=True, main_mode=6))      # engaged on the ground
    assert rig.tick.t0 == 1.0 and rig.tick.ground.on_ground
    for k in range(1, 30):                                     # 8 mm every 8 ms up, no climb rate
        rig.step(sample(k + 1, 1000 + 8 * k, pos=(0.0, 0.0, -0.008 * k), landed_state=2, armed=True,
                        main_mode=6))
    assert rig.logs("lift-off") == [(1.16, "INFO", "lift-off at mission time 0.16 s")]


def test_a_new_engagement_starts_a_new_mission():
    rig = Rig(autonomous=False)
    rig.step(sample(1, 1000, landed_state=1, armed=True, main_mode=6))
    rig.step(sample(2, 500_000, landed_state=1, armed=True, main_mode=6))   # the mission is done
    assert rig.tick.mission_done
    rig.step(sample(3, 500_004, landed_state=1, armed=True, main_mode=3))   # yields
    rig.step(sample(4, 500_008, landed_state=1, armed=True, main_mode=6))   # engages again
    assert rig.tick.mission_done is False and rig.records[-1].phase == "takeoff"
    assert [e for _, e in rig.actions()] == [MissionDone(False), MissionDone(True), MissionDone(False)]


# ----------------------------------------------------------------- the hold
def test_a_hold_before_any_thrust_is_level_with_zero_thrust():
    rig = Rig()
    s = sample(1, 1000, euler=(0.1, 0.2, 0.7))
    rig.step(s)
    assert rig.tick.hold_setpoint(s) == Setpoint("torque", 1000, ZERO3, 0.0)


def test_a_hold_in_attitude_output_keeps_the_yaw_level_at_the_thrust_estimate():
    rig = started("px4", **{"output.mode": "attitude"})
    for k in range(1, 30):
        rig.step(air(k, 1000 + 4 * k, euler=(0.2, 0.1, -0.6)))
    thrust_n = rig.tick.last_thrust_n
    sp = rig.tick.hold_setpoint(air(29, 1116, euler=(0.2, 0.1, -0.6)))
    assert sp.mode == "attitude" and sp.t_ms == 1116 and thrust_n > 0.2 * THRUST_MAX_N
    assert sp.value == pytest.approx((math.cos(-0.3), 0.0, 0.0, math.sin(-0.3)))
    assert sp.thrust == pytest.approx(thrust_n / THRUST_MAX_N)


def test_rates_output_holds_on_the_attitude():
    rig = Rig(**{"output.mode": "rates"})
    assert rig.tick.hold_setpoint(sample(1, 1000)).mode == "attitude"


@pytest.mark.parametrize("thrust_n, norm", [(600.0, 1.0), (480.0, 1.0), (-5.0, 0.0), (0.0, 0.0), (120.0, 0.25)])
def test_the_normalised_thrust_is_clamped_to_zero_and_one(thrust_n, norm):
    rig = Rig()
    rig.tick.last_thrust_n = thrust_n
    assert rig.tick.hold_setpoint(sample(1, 1000)).thrust == norm
    assert rig.tick.setpoint(1000, (0.0, 0.0, 0.0), thrust_n, ZERO3).thrust == norm


# ----------------------------------------------------------------- airborne: never thrust 0 in the air
HALF_THRUST_N = 4 * motor_thrust_n(0.5)        # 170.2 N from four motors at 0.5
MOTORS_HALF = (0.5,) * 4


def test_an_airborne_start_lands_from_the_measured_thrust_without_a_take_off():
    rig = started()
    out = rig.step(air(1, 3000, pos=(1.0, 2.0, -5.6), euler=(0.0, 0.0, 0.3), motors=MOTORS_HALF))
    t = rig.tick
    assert t.started_in_air and t.ground_down_m is None and t.ground.on_ground is False
    assert rig.logs() == [(3.0, "WARNING", "started with the vehicle in the air at (1.00, 2.00, -5.60) m NED "
                                           "(thrust 170 N): no take-off; in control from the measured state, "
                                           "landing: descending at 0.4 m/s until touchdown "
                                           "(flight.on_start_in_air: land)")]
    r = out.record
    assert r.phase == "land" and r.ref_pos_ned == (1.0, 2.0, -5.6) and r.ref_vel_ned == (0.0, 0.0, 0.4)
    # bumpless: iz = g - kp_vel_z (0.4 - vz) - T/m = 9.8 - 1.2 - 170.2/26.8, so the first thrust
    # is T; after it the step integrated ki_vel_z 0.4 m/s 4 ms = 0.0016 m/s^2
    assert t.position.iz == pytest.approx(9.8 - 1.2 - HALF_THRUST_N / 26.8 + 0.0016)
    assert r.thrust_n == pytest.approx(HALF_THRUST_N)
    for k in range(2, 500):       # 2 s: no phase of a mission, never zero thrust
        r = rig.step(air(k, 3000 + 4 * k, pos=(1.0, 2.0, -5.6 + 0.0016 * k), vel=(0.0, 0.0, 0.4),
                         motors=MOTORS_HALF)).record
        assert r.phase == "land" and r.setpoint.thrust > 0.0 and r.ref_vel_ned == (0.0, 0.0, 0.4)
    assert not t.mission_done and rig.actions() == []


def test_an_airborne_start_with_hold_holds_the_point_for_ever():
    rig = started(**{"flight.on_start_in_air": "hold"})
    out = rig.step(air(1, 3000, pos=(1.0, 2.0, -5.6), motors=MOTORS_HALF))
    assert rig.logs()[0][2].endswith("holding this point until stopped (flight.on_start_in_air: hold)")
    r = out.record
    assert r.phase == "hold" and r.ref_pos_ned == (1.0, 2.0, -5.6) and r.ref_vel_ned == ZERO3
    assert rig.tick.position.iz == pytest.approx(9.8 - HALF_THRUST_N / 26.8)   # setpoint 0: no kp term
    assert r.thrust_n == pytest.approx(HALF_THRUST_N)
    r = rig.step(air(2, 1_000_000, pos=(1.0, 2.0, -5.6), motors=MOTORS_HALF)).record
    assert r.phase == "hold" and r.setpoint.thrust > 0.0 and not rig.tick.mission_done


def test_armed_before_us_without_a_land_detector_is_taken_as_airborne():
    rig = Rig()
    rig.step(sample(1, 1000, armed=True, landed_state=0, pos=(0.0, 0.0, -3.0), motors=MOTORS_HALF))
    rig.tick.start_mission()
    assert rig.step(sample(2, 1004, armed=True, landed_state=0, pos=(0.0, 0.0, -3.0),
                           motors=MOTORS_HALF)).record.phase == "land"
    assert rig.tick.started_in_air
    rig = Rig()                   # disarmed at first, armed by us: an ordinary take-off
    rig.step(sample(1, 1000, landed_state=0))
    rig.tick.start_mission()
    assert rig.step(sample(2, 1004, armed=True, landed_state=0)).record.phase == "takeoff"


def test_before_the_mission_an_airborne_vehicle_is_streamed_its_own_thrust_not_zero():
    rig = Rig()
    r = rig.step(air(1, 1000, euler=(0.05, -0.02, 0.3), motors=MOTORS_HALF)).record
    assert r.phase == "idle" and r.thrust_n == pytest.approx(HALF_THRUST_N)
    assert r.setpoint.thrust == pytest.approx(HALF_THRUST_N / THRUST_MAX_N)
    assert tuple(r.attitude_sp) == (0.05, -0.02, 0.3)
    r = Rig().step(sample(1, 1000, motors=MOTORS_HALF)).record      # disarmed on the ground: idle zero
    assert r.phase == "idle" and r.setpoint.thrust == 0.0


def _mission_end_ms(rig):
    return 1000 + int(rig.tick.mission.duration_s * 1000) + 4


def test_a_mission_ending_in_the_air_descends_on_until_touchdown_then_sends_zero_thrust():
    rig = started()
    rig.step(sample(1, 1000))                                  # starts on the ground at z = 0
    end_ms = _mission_end_ms(rig)
    k, t_ms, z = 2, end_ms, -1.5                               # the end: still 1.5 m up
    out = rig.step(air(k, t_ms, pos=(1.0, 0.0, z), motors=MOTORS_HALF))
    assert out.record.phase == "land" and out.record.ref_vel_ned == (0.0, 0.0, 0.4)
    assert rig.logs("not down") == [(t_ms / 1000, "INFO", f"mission's end at mission time "
                                    f"{t_ms / 1000 - 1.0:.2f} s, not down: descending at 0.4 m/s until touchdown")]
    while z < 0.0:                                             # descending, in the air: thrust kept
        k, t_ms, z = k + 1, t_ms + 4, z + 0.0016
        r = rig.step(air(k, t_ms, pos=(1.0, 0.0, min(z, 0.0)), vel=(0.0, 0.0, 0.4), motors=MOTORS_HALF)).record
        assert r.phase == "land" and r.thrust_n >= 20.0 and r.setpoint.thrust > 0.0
    # on its legs, still, the land detector agrees: the thrust ramps down from its value at contact
    r0 = rig.step(sample(k + 1, t_ms + 4, pos=(1.0, 0.0, 0.0), armed=True, main_mode=6,
                         motors=MOTORS_HALF)).record
    contact_n = r0.thrust_n
    for i in range(2, 126):                                    # 0.496 s into the contact
        r = rig.step(sample(k + i, t_ms + 4 * i, pos=(1.0, 0.0, 0.0), armed=True, main_mode=6,
                            motors=MOTORS_HALF)).record
        assert r.phase == "land" and 20.0 <= r.thrust_n <= contact_n
    assert r.thrust_n == pytest.approx(contact_n * (1.0 - 0.496))  # linear to 0 in RAMP_S = 1 s
    assert not rig.tick.down                                   # the motors still give 170 N
    k, t_ms = k + 126, t_ms + 4 * 126
    for i in range(50):                                        # the motors follow: 17.5 N, 0.2 s
        r = rig.step(sample(k + i, t_ms + 4 * i, pos=(1.0, 0.0, 0.0), armed=True, main_mode=6)).record
        assert r.phase == "land" and r.thrust_n >= 20.0
    r = rig.step(sample(k + 50, t_ms + 200, pos=(1.0, 0.0, 0.0), armed=True, main_mode=6)).record
    assert rig.tick.down and r.phase == "done" and r.thrust_n == 0.0 and r.setpoint.thrust == 0.0
    assert [e for _, e in rig.actions()] == [MissionDone(True)]


def test_a_bounce_in_the_contact_gives_the_position_loop_its_thrust_back():
    rig = started()
    rig.step(sample(1, 1000))
    t_ms = _mission_end_ms(rig)
    for i in range(100):                                       # 0.4 s on the legs, thrust high
        r = rig.step(sample(2 + i, t_ms + 4 * i, armed=True, main_mode=6, motors=MOTORS_HALF)).record
    capped = r.thrust_n
    r = rig.step(air(200, t_ms + 400, pos=(1.0, 0.0, -0.05), vel=(0.0, 0.0, -0.3), motors=MOTORS_HALF)).record
    assert r.phase == "land" and r.thrust_n > capped           # no contact: the loop's own thrust


def test_a_hold_after_touchdown_sends_zero_thrust_not_the_last_flying_thrust():
    rig = started()
    rig.step(sample(1, 1000))
    t_ms = _mission_end_ms(rig)
    rig.step(air(2, t_ms - 4, pos=(1.0, 0.0, -0.5), motors=MOTORS_HALF))     # flying: thrust kept
    assert rig.tick.hold_setpoint(rig.records[-1].sample).thrust > 0.0
    for i in range(60):                                        # on the ground, idle motors: down
        rig.step(sample(3 + i, t_ms + 4 * i, armed=True, main_mode=6))
    assert rig.records[-1].phase == "done" and rig.tick.last_thrust_n > 20.0
    assert rig.tick.hold_setpoint(rig.records[-1].sample).thrust == 0.0
