"""params report: derived numbers and per-phase hover margins against hand computation."""

import pytest

from sitl_plant.airframe import load_airframe, with_changes
from sitl_plant.report import allocation_limit, balanced_limits, loe_alpha_bound, params_report, phase_table
from sitl_plant.scenario import load_scenario, scenario_from_mapping, scenario_names

AF = load_airframe()
CT = 120.0 / 360.07 ** 2


def test_report_prints_derived_and_hover_numbers():
    txt = params_report(AF, [])
    assert "9.2557e-04" in txt                    # c_T
    assert f"{4.162e-5 / CT:.5f}" in txt          # k
    assert "0.52326" in txt                       # l = 0.74/sqrt(2)
    assert "0.6783" in txt and "0.8058" in txt    # hover throttle empty / 8 kg
    assert "1.828" in txt and "1.407" in txt      # thrust-to-weight
    assert "125.58" in txt                        # 2 l F_max
    assert "10.79" in txt                         # 2 k F_max
    assert "rotor reaction torque -J_m dOmega_g/dt: on" in txt
    off = params_report(with_changes(AF, rotor_reaction_torque=False), [])
    assert "rotor reaction torque -J_m dOmega_g/dt: off (Eq. 2 as printed)" in off


def test_scenario3_phases_with_and_without_spray():
    rows = phase_table(AF, load_scenario("scenario3"))
    assert [(r["t0"], r["t1"]) for r in rows] == [(0.0, 35.0), (35.0, 60.0), (60.0, 95.0)]
    f_gain = CT * (0.8 * 291.33 + 68.74) ** 2                       # 84.31 N
    r = rows[1]
    assert r["liquid_kg"] == pytest.approx(8.0 - 0.04 * 35.0)
    assert r["fmax_n"][1] == pytest.approx(f_gain) and r["fmax_n"][0] == pytest.approx(120.0)
    w = (26.8 + 6.6) * 9.8
    assert r["balanced_margin_n"] == pytest.approx(4 * f_gain - w)
    assert r["balanced_margin_n"] > 0
    # without spraying the same phase is ~1 % short: no controller can hold hover
    dry = scenario_from_mapping({"duration_s": 95, "payload": {"liquid_kg": 8.0},
                                 "faults": [{"t": 35, "motors": [2, 3], "kind": "gain",
                                             "magnitude": 0.8}]})
    d = phase_table(AF, dry)[1]
    assert d["balanced_margin_n"] == pytest.approx(4 * f_gain - 34.8 * 9.8)
    assert -0.02 < d["balanced_margin_n"] / d["weight_n"] < -0.005
    assert "NO CONTROLLER CAN HOLD HOVER" in params_report(AF, ["scenario3"])


def test_negative_bias_shows_negative_margin():
    rows = phase_table(AF, load_scenario("scenario3_negative_bias"))
    f = CT * (0.8 * 291.33 + 68.74 - 0.1 * 291.33) ** 2
    assert rows[2]["fmax_n"][2] == pytest.approx(f)
    assert rows[2]["margin_n"][2] == pytest.approx(f - (26.8 + 8 - 0.04 * 60) * 9.8 / 4)
    assert rows[2]["balanced_margin_n"] < 0


def test_balanced_limits_roll_pitch_forces_pairs():
    full, rp, yaw = balanced_limits([120.0, 100.0, 90.0, 120.0], 0.045)
    assert full == 360.0                  # 4 * min
    assert rp == 2 * 100.0 + 2 * 90.0     # F1 = F2 <= 100, F3 = F4 <= 90
    assert yaw == pytest.approx(2 * 0.045 * 10.0)


def test_report_covers_every_shipped_scenario():
    txt = params_report(AF, scenario_names())
    for n in scenario_names():
        assert f"Scenario {n}:" in txt


# ---------------------------------------------------------------- output stage bounds (issue 19 item 7)
Y_MAX = AF.yaw_torque_limit_nm / (4.0 * AF.yaw_moment_per_thrust_m)   # the wire's yaw 1.0 per motor, 22.24 N


@pytest.mark.parametrize("alpha", [0.3, 0.5, 0.7, 1.0])
def test_old_mixer_bound_is_f_1_plus_3_alpha_and_px4_the_balanced_one(alpha):
    # <= 1.13: c1 = F, yaw shed to S = 0 -> a = alpha F, b = (1 + alpha) F/2, total F(1 + 3 alpha).
    # PX4: the balancing yaw split S = alpha F (1/alpha + 1 - 2) = (1 - alpha) F fits 4 Y_max = 88.95 N for
    # alpha >= 0.26, so it keeps yaw and gives thrust: 4 alpha F.
    fm = [alpha * 120.0, 120.0, 120.0, 120.0]
    assert allocation_limit(fm, 120.0, Y_MAX, "mixer") == pytest.approx(120.0 * (1 + 3 * alpha), rel=1e-9)
    assert allocation_limit(fm, 120.0, Y_MAX, "px4") == pytest.approx(480.0 * alpha, rel=1e-9)


def test_stopped_motor_bounds_by_hand():
    # motor 1 off: a = 0 and c1 free; mixer S = c1 - 2b >= 0 -> b = F/2, total F = 120 N.
    # PX4: no balance possible; saturated yaw cut at the 15 % margin, S = 4 * 18 N = 72 N: c1 = F,
    # F - 2b = 72 -> b = 24 N, total 48 N = 0.4 F (F(0.4 + 3 alpha) at alpha 0)
    fm = [0.0, 120.0, 120.0, 120.0]
    assert allocation_limit(fm, 120.0, Y_MAX, "mixer") == pytest.approx(120.0, rel=1e-9)
    assert allocation_limit(fm, 120.0, Y_MAX, "px4") == pytest.approx(48.0, rel=1e-9)


def test_the_issues_alpha_bounds_reproduce():
    # issue 19: the mixer bound 120 (1 + 3 alpha) = W gives alpha 0.40 (0 kg) and 0.61 (8 kg);
    # all balanced W/(4 F): 0.547, 0.711; yaw let go W/(2F) - 1: 0.094, 0.421
    for kg, want in ((0.0, (0.547, 0.094, 0.396, 0.547)), (8.0, (0.711, 0.421, 0.614, 0.711))):
        w = (AF.mass_kg + kg) * AF.gravity_m_s2
        got = [loe_alpha_bound(AF, w, b) for b in ("balanced", "yaw_free", "mixer", "px4")]
        assert got == pytest.approx(want, abs=5e-4)
    w0 = AF.mass_kg * AF.gravity_m_s2
    assert loe_alpha_bound(AF, w0, "mixer") == pytest.approx((w0 / 120.0 - 1.0) / 3.0, abs=1e-12)
    txt = params_report(AF, ["scenario3"])
    assert "<= 1.13 mixer" in txt and "PX4 >= 1.14 allocation" in txt and "output stage bound" in txt
