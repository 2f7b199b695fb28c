"""Three-axis attitude controller in closed loop with a simulated rigid body (decoupled axes)."""
import dataclasses
import math

import pytest

from companion.control import AttitudeSetpoint, AxisState3, make_attitude_controller
from companion.control.eso import wrap_pi
from test_control_params import example_params

J = (2.28, 2.28, 3.857)


def fly(ctl, sp, dist_nm=(0.0, 0.0, 0.0), T=0.004, seconds=3.0, start=(0.0, 0.0, 0.0), gain=(1, 1, 1)):
    """Per-axis rigid body J w' = gain*tau + dist, exact integration over each held period."""
    ang, rate = list(start), [0.0, 0.0, 0.0]
    hist = []
    for k in range(int(seconds / T)):
        att = AxisState3(wrap_pi(ang[0]), wrap_pi(ang[1]), wrap_pi(ang[2]), *rate)
        cmd = ctl.step(att, sp, T)
        for i in range(3):
            a = (gain[i] * cmd.torque_nm[i] + dist_nm[i]) / J[i]
            ang[i] += rate[i] * T + 0.5 * a * T * T
            rate[i] += a * T
        hist.append((k * T, list(ang), cmd))
    return hist


@pytest.mark.parametrize("name", ["adrc", "nneso-adrc", "frbfnn-adrc"])
def test_tracks_step_under_constant_disturbance(name):
    ctl = make_attitude_controller(name, example_params())
    sp = AttitudeSetpoint(0.2, -0.1, 0.5)
    hist = fly(ctl, sp, dist_nm=(20.0, -15.0, 1.0), seconds=6.0)
    t, ang, cmd = hist[-1]
    assert ang[0] == pytest.approx(0.2, abs=2e-3)
    assert ang[1] == pytest.approx(-0.1, abs=2e-3)
    assert ang[2] == pytest.approx(0.5, abs=5e-3)
    # the observer's f estimate equals the disturbance acceleration d/J
    assert cmd.diag[0].f_hat == pytest.approx(20.0 / 2.28, rel=0.02)
    assert abs(cmd.torque_nm[0] + 20.0) < 0.5
    if name == "adrc":
        assert all(c.diag[i].nn == 0.0 for _, _, c in hist for i in range(3))
        return
    # The observer alone meets the tolerances above, so check the network's own part (issue 12):
    # residual fusion f^ = z3 + gamma at every step, the network acting during the transient
    # (|gamma| > 1 rad/s^2 on roll and pitch, where d/J = 8.8 and 6.6 rad/s^2) and learning only
    # the residual: once z3 holds the constant d/J, nothing is left and gamma -> 0.
    for _, _, c in hist:
        for d in c.diag:
            assert d.f_hat == pytest.approx(d.z3 + d.nn, rel=1e-12, abs=1e-12)
    assert max(abs(c.diag[0].nn) for _, _, c in hist) > 1.0
    assert max(abs(c.diag[1].nn) for _, _, c in hist) > 1.0
    assert all(abs(d.nn) < 1e-3 for d in cmd.diag)
    # and it changed the flight: not the observer-only trajectory
    ref = fly(make_attitude_controller("adrc", example_params()), sp, dist_nm=(20.0, -15.0, 1.0), seconds=1.0)
    assert max(abs(a[0] - b[0]) for (_, a, _), (_, b, _) in zip(hist, ref)) > 1e-4


def _blend_axis(lam, fusion="blend", gamma=0.4):
    from companion.control.attitude import AxisController
    from companion.control.frbfnn import RbfNetwork
    net = RbfNetwork([[0.0, 0.0, 0.0, 0.0]], (1, 1, 1, 1), width=1.0, weights=[0.0], bias=gamma)
    return AxisController(g0=1 / 2.28, settle_time_s=0.5, k_eso=5.0, torque_max_nm=100.0, network=net,
                          fusion=fusion, blend_lambda=lam, online=False, gamma_limit=20.0)


@pytest.mark.parametrize("lam", [0.25, 0.8])
def test_blend_fusion_weights_observer_by_lambda_and_network_by_one_minus_lambda(lam):
    # A network with zero weights outputs its bias: gamma = 0.4 rad/s^2 at every step.
    # Blend: f^ = lambda z3 + (1 - lambda) gamma. First step: the observer starts at z3 = 0, so
    # f^ = (1 - lambda) 0.4 (0.3 for lambda 0.25, 0.08 for 0.8).
    ax = _blend_axis(lam)
    _, d = ax.step(0.0, 0.0, 0.1, 0.004)
    assert d.z3 == 0.0 and d.nn == 0.4
    assert d.f_hat == pytest.approx((1 - lam) * 0.4, rel=1e-12)
    for _ in range(50):                       # the observer moves: z3 != 0
        _, d = ax.step(0.01, 0.1, 0.1, 0.004)
    assert abs(d.z3) > 1e-3
    assert d.f_hat == pytest.approx(lam * d.z3 + (1 - lam) * 0.4, rel=1e-12)
    # residual fusion for contrast: f^ = z3 + gamma
    _, r = _blend_axis(lam, "residual").step(0.0, 0.0, 0.1, 0.004)
    assert r.f_hat == pytest.approx(0.4, rel=1e-12)


def test_adrc_settles_near_configured_time():
    ctl = make_attitude_controller("adrc", example_params())       # T_settle 0.5 s roll
    hist = fly(ctl, AttitudeSetpoint(0.1, 0.0, 0.0), seconds=1.5)
    at = {round(t, 3): a for t, a, _ in hist}
    assert abs(at[0.3][0] - 0.1) > 0.005          # still moving well before T_settle
    assert abs(at[0.8][0] - 0.1) < 0.002          # settled after it


def test_observer_sees_saturated_torque():
    ctl = make_attitude_controller("adrc", example_params())
    hist = fly(ctl, AttitudeSetpoint(0.0, 0.0, 2.5), seconds=8.0)     # large yaw step: 4 N m limit
    assert any(abs(c.diag[2].u_unsat) > 4.0 for _, _, c in hist)
    assert all(abs(c.torque_nm[2]) <= 4.0 for _, _, c in hist)
    # anti-windup: no disturbance, so z3 stays small even while saturated
    assert max(abs(c.diag[2].z3) for _, _, c in hist) < 0.2
    assert wrap_pi(hist[-1][1][2] - 2.5) == pytest.approx(0.0, abs=0.01)


def test_yaw_takes_short_way_through_pi():
    ctl = make_attitude_controller("adrc", example_params())
    hist = fly(ctl, AttitudeSetpoint(0.0, 0.0, -3.0), start=(0.0, 0.0, 3.0), seconds=6.0)
    # short way from +3.0 to -3.0 is +0.28 rad through pi: yaw never goes below 3.0 - small overshoot
    assert min(a[2] for _, a, _ in hist) > 2.95
    assert wrap_pi(hist[-1][1][2] + 3.0) == pytest.approx(0.0, abs=0.01)


@pytest.mark.parametrize("law", ["backstepping", "backstepping-sound"])
def test_backstepping_laws_stabilise(law):
    p = example_params()
    p = dataclasses.replace(p, attitude=dataclasses.replace(p.attitude, law=law))
    ctl = make_attitude_controller("adrc", p)
    hist = fly(ctl, AttitudeSetpoint(0.1, 0.0, 0.0), dist_nm=(5.0, 0.0, 0.0), seconds=8.0)
    final = hist[-1][1][0]
    if law == "backstepping-sound":
        assert final == pytest.approx(0.1, abs=2e-3)
    else:
        # Eq. 60 leaves -(k3/k2) f uncancelled: steady offset e1 = (k3/k2) f / c, c = 2 k1^2 - k1 k3/k2
        k1, k2, k3 = 8.0, 8.0, 1.0
        f = 5.0 / 2.28
        offset = -(k3 / k2) * f / (2 * k1 * k1 - k1 * k3 / k2)
        assert final - 0.1 == pytest.approx(offset, abs=5e-4)


def test_unstable_backstepping_gains_refused():
    p = example_params()
    bs = dataclasses.replace(p.attitude.backstepping, k3=(40.0, 40.0, 40.0))
    p = dataclasses.replace(p, attitude=dataclasses.replace(p.attitude, law="backstepping", backstepping=bs))
    with pytest.raises(ValueError, match="unstable"):
        make_attitude_controller("adrc", p)


def test_names():
    assert make_attitude_controller("px4", example_params()) is None
    with pytest.raises(ValueError, match="unknown attitude controller"):
        make_attitude_controller("pid", example_params())
    with pytest.raises(ValueError, match="fusion"):
        make_attitude_controller("frbfnn-adrc", example_params(fusion="off"))


def test_normalised_output():
    ctl = make_attitude_controller("adrc", example_params())
    cmd = ctl.step(AxisState3(0.5, 0.0, 0.0, 0.0, 0.0, 0.0), AttitudeSetpoint(-0.5, 0.0, 1.0), 0.004)
    n = ctl.normalised(cmd)
    assert n[0] == pytest.approx(cmd.torque_nm[0] / 125.6)
    assert n[2] == 1.0 and cmd.torque_nm[2] == 4.0


def test_gamma_limit_bounds_a_diverging_network():
    p = example_params(gamma_limit=3.0, online=False)
    ctl = make_attitude_controller("frbfnn-adrc", p)
    for ax in ctl.axes:
        ax.network.weights = [900.0] * len(ax.network.weights)   # large, inside weight_limit 1000
    cmd = ctl.step(AxisState3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), AttitudeSetpoint(0.0, 0.0, 0.0), 0.004)
    for d in cmd.diag:
        assert d.nn == 3.0 and d.f_hat == pytest.approx(d.z3 + 3.0)
    assert ctl.take_network_faults() == []


@pytest.mark.parametrize("weights, bias, words", [
    (1001.0, 0.0, "weights beyond 1000"),      # one past the bound
    (0.0, -1e4, "weights beyond 1000"),        # the bias counts too
    (math.nan, 0.0, "output nan"),             # non-finite output
    (math.inf, 0.0, "output"),
])
def test_a_network_past_its_bounds_switches_its_axis_to_the_plain_observer(weights, bias, words):
    ctl = make_attitude_controller("frbfnn-adrc", example_params(gamma_limit=3.0, online=True))
    net = ctl.axes[1].network
    net.weights = [0.0] * (len(net.weights) - 1) + [weights]
    net.bias = bias
    att, sp = AxisState3(0.1, 0.05, 0.0, 0.0, 0.0, 0.0), AttitudeSetpoint(0.0, 0.0, 0.0)
    for _ in range(3):
        cmd = ctl.step(att, sp, 0.004)
        d = cmd.diag[1]
        assert d.nn == 0.0 and d.f_hat == d.z3       # pitch: the observer alone
        assert math.isfinite(cmd.torque_nm[1])
    faults = ctl.take_network_faults()
    assert [a for a, _ in faults] == ["pitch"] and words in faults[0][1]
    assert ctl.take_network_faults() == []           # reported once
    assert not ctl.axes[0].network_fault and not ctl.axes[2].network_fault


def test_online_residual_network_learns_periodic_disturbance():
    """1.7 Hz disturbance: the online residual network lowers the tracking error of plain adrc."""
    def rms(name):
        ctl = make_attitude_controller(name, example_params(step=0.1, step_frac=0.1))
        ang, rate, T, se, n = 0.0, 0.0, 0.001, 0.0, 0
        for k in range(8000):
            att = AxisState3(ang, 0.0, 0.0, rate, 0.0, 0.0)
            u = ctl.step(att, AttitudeSetpoint(0.0, 0.0, 0.0), T).torque_nm[0]
            for j in range(5):
                a = (u + 40.0 * math.sin(2 * math.pi * 1.7 * (k * T + j * T / 5))) / 2.28
                ang += rate * T / 5 + 0.5 * a * (T / 5) ** 2
                rate += a * T / 5
            if k > 4000:
                se += ang * ang
                n += 1
        return math.sqrt(se / n)
    assert rms("frbfnn-adrc") < 0.8 * rms("adrc")
