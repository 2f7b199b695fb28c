"""`companion evaluate` end to end: a 2-flight campaign in the local pool (the CLI, a separate
process; each flight its own plant process on real UDP, real MCAP logs read back), then the same
2 flights as Ray tasks on a local Ray instance, whose numbers must equal the local pool's.
Short: hover-step at 250 Hz, 2 s of mission."""
import json
import os
import subprocess
import sys

import pytest

from companion.config import load_config
from companion.evaluation.campaign import campaign_plan, flight_hash, run_campaign
from companion.flightlog import open_log

FLIGHT = ["--mission", "hover-step", "--rate-hz", "250", "--duration", "2"]
OVERRIDES = {"flight.mission": "hover-step", "loop.rate_hz": 250.0, "flight.duration_s": 2.0}
BAD = "no-such-scenario.yaml"
# metrics of the computer that flew, not of the flight (wall-clock: they differ run to run)
COMPUTER_METRICS = {"compute_median_ms", "compute_p99_ms", "period_median_ms", "missed_deadlines",
                    "stale_holds", "events"}


def _evaluate(out):
    # hover x adrc x seeds 0, 1
    return subprocess.run([sys.executable, "-m", "companion", "evaluate", "--scenarios", "hover",
                           "--controllers", "adrc", "--seeds", "2", *FLIGHT,
                           "--out", str(out), "--no-progress"], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def local_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign")
    return out, _evaluate(out)


def test_local_pool_flies_both_seeds_and_writes_table_json_and_figures(local_campaign):
    out, p = local_campaign
    assert p.returncode == 0, p.stdout + p.stderr
    assert "2 flights: 2 flown now, 0 from earlier runs, 0 could not be flown" in p.stdout
    assert p.stderr.count("hover adrc seed ") == 2 and "in control" in p.stderr
    records = [json.loads(f.read_text()) for f in sorted((out / "flights").glob("*.json"))]
    records = [r for r in records if r["scenario"] == "hover"]
    assert sorted(r["seed"] for r in records) == [0, 1]
    for r in records:
        assert r["error"] is None and r["in_control"] and r["exit_code"] == 0
        assert os.path.exists(r["log_path"]) and r["log_path"].startswith(str(out / "logs" / r["hash"]))
        flown_vehicle_s = r["metrics"]["duration_s"]   # vehicle time in the log, not wall-clock
        assert len(r["trace"]["t"]) > 50 and flown_vehicle_s > 2.0
    # a seed changes the flight (sensor noise and start): the two seeds' errors differ
    assert records[0]["metrics"]["rms_roll_err_deg"] != records[1]["metrics"]["rms_roll_err_deg"]
    # the plant was told both: the seed's noise and its start spread
    plant = open_log(records[0]["log_path"]).metadata["run"]["plant_command"]
    assert "--seed " in plant and "--sensor-noise attitude_rad=" in plant and "--start-spread-m" in plant
    res = json.loads((out / "results.json").read_text())
    (row,) = res["rows"]
    assert row["scenario"] == "hover" and row["controller"] == "adrc"
    assert row["flights"] == 2 and row["in_control"] == 2 and row["seeds"] == [0, 1]
    vals = sorted(r["metrics"]["rms_pitch_err_deg"] for r in records)
    stat = row["metrics"]["rms_pitch_err_deg"]
    assert stat["mean"] == pytest.approx(sum(vals) / 2)
    assert stat["std"] == pytest.approx(abs(vals[1] - vals[0]) / 2 ** 0.5)
    md = (out / "results.md").read_text()
    assert "| hover | adrc | 2/2 |" in md and " ± " in md
    for name in ("hover_path.png", "hover_angles.png"):
        assert (out / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_flight_that_cannot_be_flown_is_reported_and_the_campaign_goes_on(tmp_path, capsys):
    # the CLI refuses a scenario the plant refuses before anything flies (test_evaluation_campaign);
    # the campaign runner itself, handed one, reports its flights and goes on
    cfg = load_config(None, OVERRIDES)
    plan = campaign_plan(cfg, overrides=OVERRIDES, scenarios=[str(tmp_path / BAD), "hover"],
                         controllers=["adrc"], seeds=1)
    res = run_campaign(plan, tmp_path, progress=False)
    assert res.flown == 2 and len(res.failures) == 1
    bad, good = res.records
    assert bad["scenario"].endswith(BAD) and bad["error"] and "Traceback" not in bad["error"]
    assert good["error"] is None and good["in_control"]


def test_rerun_flies_nothing_and_a_log_without_record_is_read_not_reflown(local_campaign):
    out, _ = local_campaign
    rec_files = sorted(f for f in (out / "flights").glob("*.json")
                       if json.loads(f.read_text())["scenario"] == "hover")
    lost = json.loads(rec_files[0].read_text())
    rec_files[0].unlink()                 # killed after the flight, before its record was written
    p = _evaluate(out)
    # nothing is flown again
    assert ("2 flights: 0 flown now, 1 read from a log left without a record or with older metrics, "
            "1 from earlier runs, "
            "0 could not be flown") in p.stdout, p.stdout + p.stderr
    again = json.loads(rec_files[0].read_text())
    assert again["log_path"] == lost["log_path"]          # the same log: read back, not flown
    assert "exit_code" not in again and again["metrics"] == lost["metrics"]
    assert len(list((out / "logs" / lost["hash"]).glob("*.mcap"))) == 1


def test_the_same_two_flights_on_a_local_ray_instance_give_the_same_numbers(local_campaign, tmp_path):
    if not os.environ.get("CI"):
        pytest.importorskip("ray")       # CI installs the cluster extra: there it must run
    out, _ = local_campaign
    cfg = load_config(None, OVERRIDES)
    plan = campaign_plan(cfg, overrides=OVERRIDES, scenarios=["hover"], controllers=["adrc"], seeds=2)
    res = run_campaign(plan, tmp_path, ray_address="local", progress=False)
    assert res.flown == 2 and not res.failures
    local = {json.loads(f.read_text())["hash"]: json.loads(f.read_text())
             for f in (out / "flights").glob("*.json")}
    for spec, r in zip(plan, res.records):
        assert r["hash"] == flight_hash(spec) and r["hash"] in local
        assert r["in_control"] and os.path.exists(r["log_path"])
        assert r["log_path"].startswith(str(tmp_path))
        assert r["spec"]["plant_args"] == list(local[r["hash"]]["spec"]["plant_args"])
        # the same flight to the digit: in lockstep a flight is a function of (config,
        # scenario, seed, plant options), whichever process pool flies it (docs/results.md).
        # Every metric, less those that time the computer (step compute time and period,
        # missed deadlines, stale-state holds and the events that say so)
        mine, theirs = r["metrics"], local[r["hash"]]["metrics"]
        assert mine.keys() == theirs.keys()
        flight = [k for k in mine if k not in COMPUTER_METRICS]
        assert len(flight) > 20 and "rms_roll_err_deg" in flight and "fault_windows" in flight
        assert {k: mine[k] for k in flight} == {k: theirs[k] for k in flight}
