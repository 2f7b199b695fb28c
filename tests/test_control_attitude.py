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


# ------------------------------------------------------------------ one axis by hand (issue 12)
# Round numbers: J = 2 kg m^2 (g0 = 0.5), T_settle = 1 s -> s_CL = -6, K_P = 36, K_D = 12,
# k_eso = 5 -> s_ESO = -30; torque limit 10 N m; period 0.01 s.
from companion.control.attitude import AxisController  # noqa: E402
from companion.control.backstepping import eq60_law, sound_law  # noqa: E402
from companion.control.eso import DiscreteEso, RateEso  # noqa: E402
from companion.control.frbfnn import RbfNetwork, default_centres  # noqa: E402

DT = 0.01


def axis(**kw):
    args = dict(g0=0.5, settle_time_s=1.0, k_eso=5.0, torque_max_nm=10.0, period_s=DT)
    args.update(kw)
    return AxisController(**args)


def one_neuron(weight=2.0, bias=0.5, **kw):
    """gamma(x) = bias + weight exp(-|x|^2): one Gaussian at the origin, unit scale and width."""
    return RbfNetwork([[0.0, 0.0, 0.0, 0.0]], (1.0, 1.0, 1.0, 1.0), 1.0, weights=[weight], bias=bias, **kw)


def test_first_step_is_the_law_on_the_measured_state():
    u, d = axis().step(0.1, 0.2, 0.3, DT)
    # z = (0.1, 0.2, 0); u = (36 * 0.2 - 12 * 0.2 - 0) / 0.5 = 9.6 N m
    assert u == pytest.approx(9.6) and d.u_unsat == pytest.approx(9.6)
    assert (d.z1, d.z2, d.z3, d.nn, d.f_hat, d.u_obs) == (0.1, 0.2, 0.0, 0.0, 0.0, 0.0)


def test_torque_saturates_both_ways_and_nan_gives_zero():
    u, d = axis().step(0.1, 0.2, 1.0, DT)       # (36 * 0.9 - 2.4) / 0.5 = 60
    assert u == 10.0 and d.u_unsat == pytest.approx(60.0)
    u, d = axis().step(0.1, 0.2, -1.0, DT)      # (36 * -1.1 - 2.4) / 0.5 = -84
    assert u == -10.0 and d.u_unsat == pytest.approx(-84.0)
    u, d = axis().step(math.nan, 0.0, 0.0, DT)     # a NaN law output commands no torque
    assert u == 0.0 and d.u_unsat == 0.0 and math.isnan(d.z1)


def test_second_step_runs_the_observer_on_the_saturated_torque():
    ax = axis()
    u1, _ = ax.step(0.1, 0.2, 1.0, DT)            # saturated: 10 N m
    u2, d = ax.step(0.12, 0.25, 1.0, DT)
    eso = DiscreteEso(0.5, -30.0, DT)
    eso.reset(0.1, 0.2, 0.0)
    eso.update(0.12, 10.0, 0.25)
    assert (d.z1, d.z2, d.z3) == pytest.approx((eso.z1, eso.z2, eso.z3), rel=1e-12)
    assert d.u_obs == 10.0 and d.f_hat == d.z3
    assert d.u_unsat == pytest.approx((36 * (1.0 - eso.z1) - 12 * eso.z2 - eso.z3) / 0.5, rel=1e-12)


def test_set_applied_feeds_the_observer_and_nan_is_ignored():
    def second(applied):
        ax = axis()
        ax.step(0.1, 0.2, 0.3, DT)                   # own command 9.6 N m
        for a in applied:
            ax.set_applied(a)
        return ax.step(0.12, 0.25, 0.3, DT)[1]
    eso = DiscreteEso(0.5, -30.0, DT)
    eso.reset(0.1, 0.2, 0.0)
    eso.update(0.12, 3.0, 0.25)
    d = second([3.0])
    assert d.u_obs == 3.0 and d.z3 == pytest.approx(eso.z3, rel=1e-12)
    assert second([3.0, math.nan]).u_obs == 3.0
    assert second([math.nan]).u_obs == pytest.approx(9.6)


def test_a_new_period_reaches_the_observer():
    ax = axis()
    ax.step(0.1, 0.2, 0.3, DT)
    d = ax.step(0.12, 0.25, 0.3, 0.02)[1]
    eso = DiscreteEso(0.5, -30.0, DT)
    eso.reset(0.1, 0.2, 0.0)
    eso.set_period(0.02)
    eso.update(0.12, 9.6, 0.25)
    assert (d.z1, d.z2, d.z3) == pytest.approx((eso.z1, eso.z2, eso.z3), rel=1e-12)


def test_rate_observer_is_used_when_asked_and_unknown_names_refused():
    ax = axis(observer="rate")
    ax.step(0.1, 0.2, 0.3, DT)
    d = ax.step(0.12, 0.25, 0.3, DT)[1]
    eso = RateEso(0.5, -30.0, DT)
    eso.reset(0.1, 0.2, 0.0)
    eso.update(0.12, 9.6, 0.25)
    assert (d.z1, d.z2, d.z3) == pytest.approx((eso.z1, eso.z2, eso.z3), rel=1e-12)
    with pytest.raises(ValueError, match="unknown observer 'kalman'"):
        axis(observer="kalman")
    with pytest.raises(ValueError, match="unknown law 'pid'"):
        axis(law="pid")


def test_on_ground_holds_the_observer_at_the_measured_state_every_step():
    ax = axis(network=one_neuron(), fusion="residual", online=True, gamma_limit=5.0)
    for angle, rate in ((0.1, 0.2), (0.15, -0.1), (0.05, 0.0)):
        u, d = ax.step(angle, rate, 0.3, DT, on_ground=True)
        assert (d.z1, d.z2, d.z3, d.nn) == (angle, rate, 0.0, 0.0)
        assert u == pytest.approx(min(10.0, (36 * (0.3 - angle) - 12 * rate) / 0.5))
    assert ax.network.weights == [2.0] and ax.network.bias == 0.5     # no adaptation on the ground
    u, d = ax.step(0.2, 0.1, 0.3, DT)              # first step in the air: from the measured state
    assert (d.z1, d.z2, d.z3) == (0.2, 0.1, 0.0)
    assert d.nn != 0.0 and d.f_hat == d.nn           # the network acts again


def test_reset_starts_the_next_step_from_the_measured_state():
    ax = axis()
    ax.step(0.1, 0.2, 0.3, DT)
    ax.step(0.12, 0.25, 0.3, DT)
    ax.reset()
    u, d = ax.step(-0.1, 0.05, 0.0, DT)
    assert (d.z1, d.z2, d.z3, d.u_obs) == (-0.1, 0.05, 0.0, 0.0)


def test_yaw_error_is_wrapped_only_when_asked():
    # x_d - z1 = -3 - 3 = -6 rad -> wrapped -6 + 2 pi = 0.2832 rad
    u, _ = axis(wrap=True, torque_max_nm=100.0).step(3.0, 0.0, -3.0, DT)
    assert u == pytest.approx(36 * (2 * math.pi - 6.0) / 0.5, rel=1e-12)
    u, _ = axis(torque_max_nm=1000.0).step(3.0, 0.0, -3.0, DT)
    assert u == pytest.approx(36 * -6.0 / 0.5)
    u, _ = axis(wrap=True, torque_max_nm=100.0).step(-3.0, 0.0, 3.0, DT)
    assert u == pytest.approx(36 * (6.0 - 2 * math.pi) / 0.5, rel=1e-12)


@pytest.mark.parametrize("law", ["backstepping", "backstepping-sound"])
def test_backstepping_laws_get_the_error_with_its_sign(law):
    ax = axis(law=law, bs_gains=(8.0, 8.0, 1.0), torque_max_nm=1e6)
    u, d = ax.step(0.1, 0.2, 0.3, DT)
    want = (eq60_law(8.0, 8.0, 1.0, 0.5, -0.2, 0.2, 0.0) if law == "backstepping"
            else sound_law(8.0, 8.0, 0.5, -0.2, 0.2, 0.0))
    assert u == pytest.approx(want, rel=1e-12)
    assert u != pytest.approx((36 * 0.2 - 12 * 0.2) / 0.5)


def test_residual_network_adds_its_clamped_output():
    # gamma = 0.5 + 2 exp(-(0.1^2 + 0.2^2)) = 0.5 + 2 e^-0.05 = 2.40246
    g = 0.5 + 2.0 * math.exp(-0.05)
    u, d = axis(network=one_neuron(), fusion="residual", gamma_limit=5.0).step(0.1, 0.2, 0.3, DT)
    assert d.nn == pytest.approx(g) and d.f_hat == pytest.approx(g)
    assert u == pytest.approx((36 * 0.2 - 12 * 0.2 - g) / 0.5)
    u, d = axis(network=one_neuron(), fusion="residual", gamma_limit=1.0).step(0.1, 0.2, 0.3, DT)
    assert d.nn == 1.0 and u == pytest.approx((36 * 0.2 - 12 * 0.2 - 1.0) / 0.5)
    u, d = axis(network=one_neuron(bias=-3.0), fusion="residual", gamma_limit=1.0).step(0.1, 0.2, 0.3, DT)
    assert d.nn == -1.0 and d.f_hat == -1.0
    u, d = axis(network=one_neuron(), fusion="residual", gamma_limit=g).step(0.1, 0.2, 0.3, DT)
    assert d.nn == g                                 # exactly at the limit: unchanged


def test_fusion_off_ignores_a_given_network():
    ax = axis(network=one_neuron(), fusion="off", online=True)
    u, d = ax.step(0.1, 0.2, 0.3, DT)
    assert ax.network is None and d.nn == 0.0 and u == pytest.approx(9.6)


def _online_oracle(fusion, steps, lam=0.5, cutoff=20.0):
    """The module doc's online rule by hand: f_meas = LPF(dr/dt - g0 u), target per fusion,
    update with e = target - gamma(previous step) on the previous step's activations."""
    net = one_neuron(q=1.0, step=0.1)
    eso = DiscreteEso(0.5, -30.0, DT)
    a = DT / (DT + 1.0 / (2 * math.pi * cutoff))
    out, f_filt, g_prev, z3_prev, rate_prev, u_prev = [], 0.0, 0.0, 0.0, None, 0.0
    for k, (angle, rate, ref) in enumerate(steps):
        if k == 0:
            eso.reset(angle, rate, 0.0)
            rate_prev = rate
        else:
            eso.update(angle, u_prev, rate)
        f_raw = (rate - rate_prev) / DT - 0.5 * u_prev
        f_filt += a * (f_raw - f_filt)
        target = f_filt - z3_prev if fusion == "residual" else f_filt
        net.update(target - g_prev)
        g = net.forward((angle, rate, eso.z3, u_prev))
        gamma = max(-5.0, min(5.0, g))
        f_hat = eso.z3 + gamma if fusion == "residual" else lam * eso.z3 + (1 - lam) * gamma
        u = (36 * (ref - eso.z1) - 12 * eso.z2 - f_hat) / 0.5
        u = max(-10.0, min(10.0, u))
        out.append((u, eso.z3, gamma, list(net.weights), net.bias))
        g_prev, z3_prev, rate_prev, u_prev = g, eso.z3, rate, u
    return out


@pytest.mark.parametrize("fusion", ["residual", "blend"])
def test_online_update_follows_the_documented_rule_step_by_step(fusion):
    steps = [(0.1, 0.2, 0.3), (0.11, 0.5, 0.3), (0.13, 0.9, 0.3), (0.16, 0.7, 0.2), (0.18, 0.1, 0.2)]
    want = _online_oracle(fusion, steps, lam=0.3)
    ax = axis(network=one_neuron(q=1.0, step=0.1), fusion=fusion, blend_lambda=0.3, online=True,
              gamma_limit=5.0, deriv_cutoff_hz=20.0)
    for (angle, rate, ref), (u, z3, gamma, w, b) in zip(steps, want):
        got, d = ax.step(angle, rate, ref, DT)
        assert got == pytest.approx(u, rel=1e-9, abs=1e-12)
        assert (d.z3, d.nn) == pytest.approx((z3, gamma), rel=1e-9, abs=1e-12)
        assert ax.network.weights == pytest.approx(w, rel=1e-9) and ax.network.bias == pytest.approx(b, rel=1e-9)
    assert ax.network.bias != 0.5                      # it did learn


def test_online_cutoff_changes_the_learning():
    steps = [(0.1, 0.2, 0.3), (0.11, 0.5, 0.3), (0.13, 0.9, 0.3)]
    want = _online_oracle("residual", steps, cutoff=5.0)
    ax = axis(network=one_neuron(q=1.0, step=0.1), fusion="residual", online=True, gamma_limit=5.0,
              deriv_cutoff_hz=5.0)
    for angle, rate, ref in steps:
        ax.step(angle, rate, ref, DT)
    assert ax.network.bias == pytest.approx(want[-1][4], rel=1e-9)


def test_offline_network_never_changes():
    ax = axis(network=one_neuron(q=1.0, step=0.1), fusion="residual", online=False, gamma_limit=5.0)
    for angle, rate in ((0.1, 0.2), (0.11, 0.5), (0.13, 0.9)):
        ax.step(angle, rate, 0.3, DT)
    assert ax.network.weights == [2.0] and ax.network.bias == 0.5


def test_weight_limit_is_inclusive_and_the_reason_is_worded():
    for w, b in ((1.5, 0.5), (-1.5, 0.5), (1.0, 1.5), (1.0, -1.5)):
        ax = axis(network=one_neuron(weight=w, bias=b), fusion="residual", gamma_limit=5.0, weight_limit=1.5)
        ax.step(0.1, 0.2, 0.3, DT)
        assert ax.network_fault == ""
    ax = axis(network=one_neuron(weight=2.0, bias=0.5), fusion="residual", gamma_limit=5.0, weight_limit=1.5)
    u, d = ax.step(0.1, 0.2, 0.3, DT)
    assert ax.network_fault == "network weights beyond 1.5 (bias 0.5, range 2..2)"
    assert d.nn == 0.0 and d.f_hat == 0.0 and u == pytest.approx(9.6)
    ax = axis(network=one_neuron(weight=-1.6, bias=0.5), fusion="residual", gamma_limit=5.0, weight_limit=1.5)
    ax.step(0.1, 0.2, 0.3, DT)
    assert "range -1.6..-1.6" in ax.network_fault
    ax = axis(network=one_neuron(weight=1.0, bias=-1.6), fusion="residual", gamma_limit=5.0, weight_limit=1.5)
    ax.step(0.1, 0.2, 0.3, DT)
    assert "bias -1.6" in ax.network_fault
    ax = axis(network=one_neuron(weight=0.0, bias=1e301), fusion="residual", gamma_limit=5.0, weight_limit=1e305)
    ax.step(0.1, 0.2, 0.3, DT)
    assert ax.network_fault == "network output 1e+301"
    ax = axis(network=one_neuron(weight=0.0, bias=-1e301), fusion="residual", gamma_limit=5.0, weight_limit=1e305)
    ax.step(0.1, 0.2, 0.3, DT)
    assert ax.network_fault == "network output -1e+301"
    ax = axis(network=one_neuron(weight=0.0, bias=9e299), fusion="residual", gamma_limit=5.0, weight_limit=1e305)
    ax.step(0.1, 0.2, 0.3, DT)
    assert ax.network_fault == ""


def test_a_faulted_network_stays_off_and_stops_learning():
    ax = axis(network=one_neuron(weight=2.0, bias=0.5, q=1.0, step=0.1), fusion="residual", online=True,
              gamma_limit=5.0, weight_limit=1.5)
    ax.step(0.1, 0.2, 0.3, DT)
    assert ax.network_fault
    ax.network.weights[0] = 1.0                       # back inside: still off for the flight
    for angle, rate in ((0.11, 0.5), (0.13, 0.9)):
        _, d = ax.step(angle, rate, 0.3, DT)
        assert d.nn == 0.0 and d.f_hat == d.z3
    assert ax.network.bias == 0.5


# ------------------------------------------------------------------ three axes, from the config
def test_three_axes_each_get_their_own_state_and_applied_torque():
    p = example_params()
    ctl = make_attitude_controller("adrc", p)
    att, sp = AxisState3(0.01, 0.02, 0.03, 0.1, 0.2, 0.03), AttitudeSetpoint(0.02, 0.04, 0.08)
    cmd = ctl.step(att, sp, 0.004)
    # K_P = (6/T)^2 = (144, 144, 9), K_D = 12/T = (24, 24, 6), u = (K_P e - K_D rate) J
    want = ((144 * 0.01 - 24 * 0.1) * 2.28, (144 * 0.02 - 24 * 0.2) * 2.28, (9 * 0.05 - 6 * 0.03) * 3.857)
    assert cmd.torque_nm == pytest.approx(want, rel=1e-12)
    assert [d.z2 for d in cmd.diag] == [0.1, 0.2, 0.03] and [d.z1 for d in cmd.diag] == [0.01, 0.02, 0.03]
    ctl.set_applied_torque((1.0, 2.0, 3.0))
    cmd = ctl.step(att, sp, 0.004)
    assert [d.u_obs for d in cmd.diag] == [1.0, 2.0, 3.0]
    ctl.reset()
    cmd = ctl.step(AxisState3(0.5, 0.6, 0.7, 0.0, 0.0, 0.0), sp, 0.004)
    assert [(d.z1, d.z3, d.u_obs) for d in cmd.diag] == [(0.5, 0.0, 0.0), (0.6, 0.0, 0.0), (0.7, 0.0, 0.0)]
    assert ctl.name == "adrc" and all(a.network is None for a in ctl.axes)


def test_only_yaw_wraps():
    ctl = make_attitude_controller("adrc", example_params())
    cmd = ctl.step(AxisState3(3.1, 3.1, 3.1, 0.0, 0.0, 0.0), AttitudeSetpoint(-3.1, -3.1, -3.1), 0.004)
    # roll/pitch: error -6.2 rad -> full negative torque; yaw: 2 pi - 6.2 = 0.083 rad -> 9 * 0.083 * 3.857
    assert cmd.torque_nm[:2] == (-125.6, -125.6)
    assert cmd.torque_nm[2] == pytest.approx(9 * (2 * math.pi - 6.2) * 3.857, rel=1e-9)


def test_ground_flag_reaches_every_axis():
    ctl = make_attitude_controller("frbfnn-adrc", example_params(online=True))
    for att in (AxisState3(0.01, 0.02, 0.03, 0.1, 0.2, 0.3), AxisState3(0.02, 0.03, 0.04, 0.0, 0.1, 0.2)):
        cmd = ctl.step(att, AttitudeSetpoint(0.0, 0.0, 0.0), 0.004, on_ground=True)
        assert [(d.z1, d.z2, d.z3, d.nn) for d in cmd.diag] == [(att[i], att[3 + i], 0.0, 0.0) for i in range(3)]


@pytest.mark.parametrize("name, q, step, step_frac, nu", [("nneso-adrc", 1.0, 0.1, 0.0, 1.0),
                                                          ("frbfnn-adrc", 0.5, 0.05, 0.05, 0.9)])
def test_each_network_gets_its_update_rule_and_scales(name, q, step, step_frac, nu):
    p = example_params(negative_weights="sign", weight_floor=2e-3, width=1.5, kernel="cosine", kappa=1e-5)
    ctl = make_attitude_controller(name, p)
    for i, ax in enumerate(ctl.axes):
        n = ax.network
        assert (n.q, n.step, n.step_frac, n.nu) == (q, step, step_frac, nu)
        assert (n.negative_weights, n.weight_floor, n.width, n.kernel, n.kappa) == ("sign", 2e-3, 1.5, "cosine", 1e-5)
        assert n.input_scale == pytest.approx([0.5, 2.0, 20.0, p.vehicle.torque_max_nm[i]])
        assert n.centres == default_centres(10, 4)
        assert (ax.fusion, ax.blend_lambda, ax.online, ax.cutoff_hz, ax.gamma_limit, ax.weight_limit) == \
            ("residual", 0.5, True, 20.0, 20.0, 1000.0)
        assert ax.wrap == (i == 2)


def test_config_errors_name_the_axis_and_the_choices():
    with pytest.raises(ValueError) as e:
        make_attitude_controller("pid", example_params())
    assert str(e.value) == "unknown attitude controller 'pid'; choose one of ['adrc', 'nneso-adrc', 'frbfnn-adrc', 'px4']"
    with pytest.raises(ValueError) as e:
        make_attitude_controller("nneso-adrc", example_params(fusion="off"))
    assert str(e.value) == "controller 'nneso-adrc' needs network.fusion 'residual' or 'blend', got 'off'"
    assert make_attitude_controller("adrc", example_params(fusion="off")) is not None
    p = example_params()
    bs = dataclasses.replace(p.attitude.backstepping, k3=(1.0, 1.0, 40.0))
    p = dataclasses.replace(p, attitude=dataclasses.replace(p.attitude, law="backstepping", backstepping=bs))
    with pytest.raises(ValueError, match=r"^yaw axis: "):
        make_attitude_controller("adrc", p)


def test_network_faults_are_handed_over_once_per_axis_in_axis_order():
    ctl = make_attitude_controller("frbfnn-adrc", example_params(online=False))
    for i in (2, 0):
        ctl.axes[i].network.bias = 5000.0
    ctl.step(AxisState3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), AttitudeSetpoint(0.0, 0.0, 0.0), 0.004)
    assert [a for a, _ in ctl.take_network_faults()] == ["roll", "yaw"]
    assert ctl.take_network_faults() == []
    ctl.axes[1].network.bias = -5000.0
    ctl.step(AxisState3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), AttitudeSetpoint(0.0, 0.0, 0.0), 0.004)
    assert ctl.take_network_faults() == [("pitch", "network weights beyond 1000 (bias -5e+03, range 0..0)")]


# ------------------------------------------------------------------ survivors of the attitude run (issue 12)
def test_axis_controller_keyword_defaults():
    ax = axis(network=one_neuron())                   # a network without a fusion is not used
    assert ax.network is None and ax.fusion == "off"
    ax = AxisController(g0=0.5, settle_time_s=1.0, k_eso=5.0, torque_max_nm=10.0)
    assert (ax.blend_lambda, ax.online, ax.cutoff_hz, ax.gamma_limit, ax.weight_limit, ax.wrap, ax.law) == \
        (0.5, False, 20.0, 1.0, 1000.0, False, "ladrc")
    assert ax.eso.period_s == 0.004 and not ax.eso.wrap
    ax = axis(network=one_neuron(q=1.0, step=0.1), fusion="residual", gamma_limit=5.0)   # offline unless asked
    for angle, rate in ((0.1, 0.2), (0.11, 0.5), (0.13, 0.9)):
        ax.step(angle, rate, 0.3, DT)
    assert not ax.online and ax.network.weights == [2.0] and ax.network.bias == 0.5


def test_network_output_bound_is_strict_at_1e300():
    for b, words in ((1e300, "network output 1e+300"), (-1e300, "network output -1e+300")):
        ax = axis(network=one_neuron(weight=0.0, bias=b), fusion="residual", gamma_limit=5.0, weight_limit=1e305)
        ax.step(0.1, 0.2, 0.3, DT)
        assert ax.network_fault == words


def test_yaw_observer_wraps_its_innovation():
    p = example_params()
    ctl = make_attitude_controller("adrc", p)
    assert [a.eso.wrap for a in ctl.axes] == [False, False, True]
    yaw = ctl.axes[2]
    yaw.step(3.1, 0.0, 3.1, 0.004)
    _, d = yaw.step(-3.1, 0.0, -3.1, 0.004)           # crossed +-pi: 0.083 rad, not -6.2 rad
    eso = DiscreteEso(1 / 3.857, 5.0 * -3.0, 0.004, wrap=True)
    eso.reset(3.1, 0.0, 0.0)
    eso.update(-3.1, d.u_obs, 0.0)
    assert (d.z1, d.z2, d.z3) == pytest.approx((eso.z1, eso.z2, eso.z3), rel=1e-9)
    assert abs(d.z2) < 20.0


def test_every_network_setting_reaches_the_axes_and_the_period_the_observers():
    p = example_params(blend_lambda=0.3, deriv_cutoff_hz=15.0, weight_limit=500.0, gamma_limit=7.0,
                       fusion="blend", online=False)
    ctl = make_attitude_controller("frbfnn-adrc", p, period_s=0.01)
    for ax in ctl.axes:
        assert (ax.fusion, ax.blend_lambda, ax.online, ax.cutoff_hz, ax.gamma_limit, ax.weight_limit) == \
            ("blend", 0.3, False, 15.0, 7.0, 500.0)
        assert ax.eso.period_s == 0.01
    assert all(a.eso.period_s == 0.004 for a in make_attitude_controller("adrc", p).axes)


@pytest.mark.parametrize("name, q, step, step_frac, nu", [("nneso-adrc", 1.0, 0.1, 0.0, 1.0),
                                                          ("frbfnn-adrc", 0.5, 0.05, 0.05, 0.9)])
def test_a_model_file_gives_each_axis_its_weights_and_the_config_its_update_rule(tmp_path, name, q, step,
                                                                                step_frac, nu):
    from companion.control.model_file import save_model
    nets = {a: RbfNetwork(default_centres(10, 4), (0.5, 2.0, 20.0, 4.0), 1.0,
                          weights=[0.01 * (k + 1) * (i + 1) for k in range(10)], bias=0.1 * (i + 1),
                          q=0.2, step=0.3, step_frac=0.4, nu=0.6)
            for i, a in enumerate(("roll", "pitch", "yaw"))}
    path = tmp_path / "model.json"
    save_model(str(path), nets, {"source_logs": ["a.mcap"], "dates": ["2026-12-13"], "sample_count": 1})
    ctl = make_attitude_controller(name, example_params(model_file=str(path)))
    for i, (ax, a) in enumerate(zip(ctl.axes, ("roll", "pitch", "yaw"))):
        n = ax.network
        assert n.weights == pytest.approx(nets[a].weights) and n.bias == pytest.approx(0.1 * (i + 1))
        assert (n.q, n.step, n.step_frac, n.nu) == (q, step, step_frac, nu)
        assert (n.negative_weights, n.weight_floor) == ("abs", 1e-3)
