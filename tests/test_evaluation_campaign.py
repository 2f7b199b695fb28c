"""The campaign's pure parts: config hash, plan, mean +- std table, envelope sweep and reading."""
import json
import math

import pytest

from companion.config import load_config
from companion.evaluation import envelope as env
from companion.evaluation.campaign import FlightSpec, campaign_plan, flight_hash, plant_args_for
from companion.evaluation.results import (aggregate, logs_stopped_text, markdown_table, max_touchdown,
                                          max_touchdown_text, mean_std, per_flight)


def _rec(scenario, controller, seed, error=None, in_control=True, **metrics):
    return {"hash": f"{scenario}{controller}{seed}", "scenario": scenario, "controller": controller,
            "seed": seed, "group": "campaign", "error": error, "in_control": in_control,
            "metrics": metrics}


def test_mean_std_is_the_sample_std_over_finite_values():
    assert mean_std([1.0, 2.0, 3.0]) == (2.0, 1.0, 3)
    assert mean_std([4.0, None, math.nan]) == (4.0, 0.0, 1)
    m, s, n = mean_std([])
    assert math.isnan(m) and math.isnan(s) and n == 0


def test_aggregate_groups_by_scenario_and_controller_and_leaves_out_unflown_flights():
    recs = [_rec("s1", "adrc", 0, rms_roll_err_deg=1.0), _rec("s1", "adrc", 1, rms_roll_err_deg=3.0),
            _rec("s1", "adrc", 2, error="not flown: not connected"),
            _rec("s1", "px4", 0, in_control=False, rms_roll_err_deg=10.0),
            _rec("s2", "adrc", 0, rms_roll_err_deg=0.5)]
    rows = aggregate(recs)
    assert [(r["scenario"], r["controller"]) for r in rows] == [("s1", "adrc"), ("s1", "px4"),
                                                                  ("s2", "adrc")]
    a = rows[0]
    assert a["flights"] == 2 and a["in_control"] == 2 and a["seeds"] == [0, 1]
    assert a["metrics"]["rms_roll_err_deg"] == {"mean": 2.0, "std": pytest.approx(math.sqrt(2)), "n": 2}
    assert a["metrics"]["max_tilt_deg"] == {"mean": None, "std": None, "n": 0}
    assert rows[1]["in_control"] == 0 and rows[1]["flights"] == 1      # lost control still counts
    md = markdown_table(rows)
    assert "| s1 | adrc | 2/2 | 2.000 ± 1.414 |" in md and "| s1 | px4 | 0/1 | 10.000 |" in md  # one flight: no "± 0"
    assert " – " in md                       # a metric no flight has
    json.dumps(rows)                         # JSON-ready


def test_touchdown_column_and_the_max_over_the_flights():
    recs = [_rec("s1", "adrc", 0, touchdown_speed_mps=0.31), _rec("s1", "adrc", 1, touchdown_speed_mps=0.45),
            _rec("s2", "px4", 0, touchdown_speed_mps=0.28),
            _rec("s2", "px4", 1, error="not flown: not connected", touchdown_speed_mps=9.0)]
    md = markdown_table(aggregate(recs))
    assert "touchdown m/s" in md.splitlines()[0]
    assert "| 0.38 ± 0.10 |" in md                       # mean 0.38, std 0.0990 over seeds 0 and 1
    v, r = max_touchdown(recs)
    assert v == 0.45 and r["seed"] == 1                  # the unflown record's 9.0 does not count
    assert max_touchdown_text(recs) == "max touchdown over 3 flights: 0.45 m/s (s1 adrc seed 1)"
    assert max_touchdown([]) == (None, None) and max_touchdown_text([]) == ""


def test_a_flight_whose_log_stopped_is_counted_from_the_loops_record_and_listed():
    stopped = _rec("s1", "adrc", 1, rms_roll_err_deg=3.0, results_from="loop", log_stopped=True,
                   log_stopped_t_s=12.5)
    recs = [_rec("s1", "adrc", 0, rms_roll_err_deg=1.0, results_from="log"), stopped]
    md = markdown_table(aggregate(recs))
    assert "| s1 | adrc | 2/2 (1 from the loop's own record: log stopped) | 2.000 ± 1.414 |" in md
    assert logs_stopped_text(recs) == ("- s1 adrc seed 1: log stopped at t=12.500 s: results from "
                                       "the loop's own record")
    rows = per_flight([dict(r, wall_s=1.0) for r in recs])
    assert [r["log_stopped"] for r in rows] == [None, "log stopped at t=12.500 s: results from "
                                                      "the loop's own record"]


def test_flight_hash_is_stable_and_changes_with_what_decides_the_flight(tmp_path):
    cfg = load_config(None)
    base = FlightSpec("scenario1", "adrc", 0, (), None, plant_args_for(cfg, 0))
    assert flight_hash(base) == flight_hash(FlightSpec("scenario1", "adrc", 0, (), None,
                                                       plant_args_for(cfg, 0)))
    others = [FlightSpec("scenario2", "adrc", 0, (), None, plant_args_for(cfg, 0)),
              FlightSpec("scenario1", "px4", 0, (), None, plant_args_for(cfg, 0)),
              FlightSpec("scenario1", "adrc", 1, (), None, plant_args_for(cfg, 1)),
              FlightSpec("scenario1", "adrc", 0, (("loop.rate_hz", 250.0),), None, plant_args_for(cfg, 0))]
    hashes = {flight_hash(s) for s in [base] + others}
    assert len(hashes) == 5
    # how the lockstep waits spin changes a flight's speed, not its numbers: not part of it either
    assert flight_hash(FlightSpec("scenario1", "adrc", 0, (("loop.lockstep_spin_s", 0.0),), None,
                                  plant_args_for(cfg, 0))) == flight_hash(base)
    # the log directory is not part of it; the model file's bytes are
    assert flight_hash(FlightSpec("scenario1", "adrc", 0, (("log.dir", "elsewhere"),), None,
                                  plant_args_for(cfg, 0))) == flight_hash(base)
    model = tmp_path / "m.json"
    model.write_text("a")
    with_model = FlightSpec("scenario1", "frbfnn-adrc", 0, (("network.model_file", str(model)),),
                            None, plant_args_for(cfg, 0))
    h1 = flight_hash(with_model)
    model.write_text("b")
    assert flight_hash(with_model) != h1
    # adrc flies without the network: its flights do not depend on the model file
    assert flight_hash(FlightSpec("scenario1", "adrc", 0, (("network.model_file", str(model)),),
                                  None, plant_args_for(cfg, 0))) == flight_hash(base)
    # 'default' (the shipped model) is hashed with that file's bytes, not as a missing file
    import companion.evaluation.campaign as campaign
    digests = []
    real = campaign._file_digest
    campaign._file_digest = lambda p: digests.append(str(p)) or real(p)
    try:
        for ctl, kind in (("frbfnn-adrc", "frbfnn"), ("nneso-adrc", "rbfnn")):
            by_name = FlightSpec("scenario1", ctl, 0, (("network.model_file", "default"),), None,
                                 plant_args_for(cfg, 0))
            untrained = FlightSpec("scenario1", ctl, 0, (("network.model_file", None),), None,
                                   plant_args_for(cfg, 0))
            assert flight_hash(by_name) != flight_hash(untrained)
            assert digests[-1].endswith(f"models/{kind}_default.json")
            assert real(digests[-1]) != "missing"
    finally:
        campaign._file_digest = real
    # a scenario file's bytes too
    sc = tmp_path / "s.yaml"
    sc.write_text("name: a\n")
    spec = FlightSpec(str(sc), "adrc", 0, (), None, ())
    h2 = flight_hash(spec)
    sc.write_text("name: b\n")
    assert flight_hash(spec) != h2


def test_plan_is_scenarios_x_controllers_x_seeds_and_each_seed_goes_to_the_plant():
    cfg = load_config(None)
    plan = campaign_plan(cfg, scenarios=["a", "b"], controllers=["adrc", "px4"], seeds=3)
    assert len(plan) == 12 and {(s.scenario, s.controller, s.seed) for s in plan} == {
        (a, c, k) for a in "ab" for c in ("adrc", "px4") for k in range(3)}
    args = plant_args_for(cfg, 2)
    assert args[:2] == ("--seed", "2") and "--sensor-noise" in args and "--start-spread-m" in args
    noise = args[args.index("--sensor-noise") + 1]
    assert "attitude_rad=0.0035" in noise and "pos_m=0.02" in noise
    assert len(campaign_plan(cfg)) == 3 * 4 * 5          # the config's default campaign


def test_envelope_alphas_and_motor_sets():
    assert env.alphas(0.25) == [1.0, 0.75, 0.5, 0.25, 0.0]
    assert env.alphas(0.1)[-1] == 0.0 and len(env.alphas(0.1)) == 11
    assert env.alphas(0.3) == [1.0, 0.7, 0.4, 0.1]
    assert env.parse_motor_set("2,3") == (2, 3)
    for bad in ("0", "5", "1,1", "x"):
        with pytest.raises(ValueError):
            env.parse_motor_set(bad)


def test_envelope_survived_to_is_the_last_alpha_of_an_unbroken_run_from_one():
    def r(ctl, a, ok, error=None):
        return {"group": "envelope", "case": ["1", a, 8.0], "controller": ctl, "seed": 0,
                "in_control": ok, "error": error}
    recs = [r("adrc", 1.0, True), r("adrc", 0.75, True), r("adrc", 0.5, False), r("adrc", 0.25, True),
            r("px4", 1.0, True), r("px4", 0.75, False), r("px4", 0.5, False), r("px4", 0.25, False),
            r("nneso-adrc", 1.0, False), r("nneso-adrc", 0.75, True), r("nneso-adrc", 0.5, True),
            r("nneso-adrc", 0.25, True)]
    feas = {("1", 1.0, 8.0): {"balanced_margin_n": 139.0, "rp_only_margin_n": None},
            ("1", 0.75, 8.0): {"balanced_margin_n": 18.0, "rp_only_margin_n": 80.0,
                               "allocation_margin_n": 18.0, "mixer_margin_n": -1.0},
            ("1", 0.5, 8.0): {"balanced_margin_n": -101.0, "rp_only_margin_n": 19.0},
            ("1", 0.25, 8.0): {"balanced_margin_n": -221.0, "rp_only_margin_n": -41.0}}
    (row,) = env.envelope_rows(recs, feas)
    # adrc survives 1 and 0.75, fails 0.5: 0.75 (0.25 surviving after a failure does not count)
    assert row["survived_to"] == {"adrc": 0.75, "px4": 1.0, "nneso-adrc": None}
    assert row["feasible_balanced_to"] == 0.75 and row["feasible_rp_only_to"] == 0.5
    # the output stage's bounds; a case without them (1.0 here) falls back on the balanced margin
    assert row["feasible_allocation_to"] == 0.75 and row["feasible_mixer_to"] == 1.0
    md = env.envelope_markdown([row])
    assert "| 1 | 8 | 0.75 | 1.00 | none | 0.75 | 0.50 | 0.75 | 1.00 |" in md
    assert md.splitlines()[0].endswith("| feasible to α (PX4 ≥ 1.14 allocation) | feasible to α (≤ 1.13 mixer) |")


def test_envelope_case_file_and_feasibility_from_the_plants_report(tmp_path):
    p = env.write_case(tmp_path, (1,), 0.5, 8.0, 6.0)
    f = env.feasibility(p)
    # docs/plant.md: 8 kg, motor 1 at alpha 0.5 -> balanced 240 N vs 341.04 N; rp-only +18.96 N
    # and the output stage: PX4's allocation keeps yaw (240 N, as balanced), the old mixer sheds it,
    # F(1 + 3 alpha) = 300 N: -41.04 N (docs/plant.md "Feasibility")
    assert f == {"balanced_margin_n": pytest.approx(-101.04), "rp_only_margin_n": pytest.approx(18.96),
                 "allocation_margin_n": pytest.approx(-101.04), "mixer_margin_n": pytest.approx(-41.04)}
    healthy = env.feasibility(env.write_case(tmp_path, (2, 3), 1.0, 0.0, 6.0))
    assert healthy["balanced_margin_n"] > 0 and healthy["rp_only_margin_n"] is None


def test_a_scenario_the_plant_refuses_stops_the_campaign_before_anything_flies(tmp_path):
    """A typo (`--scenarios scenaro3`) used to fly, and fail, every flight of the campaign."""
    from cli_table import run_main

    from companion.cli import main
    out = tmp_path / "ev"
    code, stdout, err = run_main(main, ["evaluate", "--scenarios", "scenario3", "scenaro3",
                                        "--controllers", "adrc", "--seeds", "1", "--out", str(out)])
    assert code == 2 and stdout == ""
    assert err.startswith("companion: error: scenario 'scenaro3': sitl-plant: error: scenaro3: no "
                          "such scenario file (shipped: "), err
    assert err.rstrip().endswith("; nothing was flown") and len(err.strip().splitlines()) == 1
    assert not list(out.glob("flights/*"))
    assert env.scenario_problem("scenario3") is None


def test_a_ray_address_with_nothing_listening_is_refused_at_once_naming_the_fix():
    """`--ray 127.0.0.1:6379` with no cluster used to hang in ray.init for minutes."""
    import socket

    from companion.evaluation.campaign import ray_unreachable
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    assert ray_unreachable(f"127.0.0.1:{port}") == (
        f"no Ray cluster at 127.0.0.1:{port} (Connection refused): start one with `ray start --head` "
        f"or use --ray local")                                  # bound, not listening
    s.listen()
    try:
        assert ray_unreachable(f"127.0.0.1:{port}") is None     # something answers
        assert ray_unreachable(f"ray://127.0.0.1:{port}") is None
    finally:
        s.close()
    assert ray_unreachable("local") is None and ray_unreachable("auto") is None
    assert ray_unreachable("nohost") == "--ray 'nohost': expected HOST:PORT, ray://HOST:PORT, local or auto"
