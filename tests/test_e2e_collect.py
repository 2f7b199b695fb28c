"""companion collect end to end (a real plant process, real UDP, real MCAP), the seeded plan,
and the shipped trained models that frbfnn-adrc and nneso-adrc load by default."""
import json

import numpy as np
import pytest

from companion.config import ConfigError, load_config, parse_config
from companion.control import make_attitude_controller
from companion.control.excitation import excitation_from_config, excitation_rad
from companion.control.model_file import SHIPPED_MODELS, load_model, resolve_model_file
from companion.config import build_control_params
from companion.experiment.collect import collect, manifest_logs
from companion.experiment.plan import collection_plan
from companion.flightlog import open_log


def test_plan_is_seeded_and_covers_the_conditions():
    a, b = collection_plan(1, (10.0, 30.0)), collection_plan(1, (10.0, 30.0))
    assert a == b and a != collection_plan(2, (10.0, 30.0))
    assert [s.condition for s in a].count("normal") == 2 and [s.condition for s in a].count("payload") == 3
    faults = [f for s in a for f in s.faults]
    assert {(f["kind"], len(f["motors"])) for f in faults} >= {(k, n) for k in ("gain", "bias", "loe") for n in (1, 2)}
    assert all(10.0 <= f["t"] <= 30.0 for f in faults)
    assert all(0.0 <= s.payload_kg <= 8.0 for s in a) and max(s.payload_kg for s in a) == 8.0
    assert {s.excitation["kind"] for s in a} == {"doublet", "chirp"}
    assert len({s.plant_seed for s in a}) == len(a)


def test_collect_flies_a_flight_with_its_excitation_and_writes_the_manifest(tmp_path):
    # a short path (1 m at 1 m altitude) instead of the paper's square: one ~12 s flight
    base = parse_config({"mission": {"waypoints_ned": [[0, 0, -1.0], [1.0, 0, -1.0]]}})
    m = collect(tmp_path, seed=3, base_cfg=base, limit=1, progress=False)
    doc = json.loads((tmp_path / "manifest.json").read_text())
    assert doc == json.loads(json.dumps(m)) and doc["seed"] == 3 and len(doc["flights"]) == 1
    f = doc["flights"][0]
    assert f["name"] == collection_plan(3, tuple(doc["fault_window_s"]))[0].name
    assert f["exit_code"] == 0, f
    assert (tmp_path / f["scenario_file"]).exists()
    (log_path,) = manifest_logs(tmp_path / "manifest.json")
    log = open_log(log_path)
    assert log.complete and log.metadata["run"]["controller"] == "adrc"
    assert log.metadata["run"]["loop_rate_hz"] == "250.0"
    sp = log.arrays("/setpoint", ["roll_d", "pitch_d", "phase"])
    (t0,) = [t for t, e in log.messages("/events") if e["message"].startswith("mission starts")]
    p = excitation_from_config(parse_config(None, {f"excitation.{k}": v for k, v in f["excitation"].items()})
                               .section("excitation"))
    ex = np.array([excitation_rad(t - t0, p) for t in sp["t"]])
    ex[sp["phase"] != "path"] = 0.0
    assert np.count_nonzero(ex[:, 0]) > 100
    # the doublet rides on the position loop's setpoint: regression slope ~1 (the position loop
    # answers the motion it causes, ~1.2 here), ~0 without the excitation
    for i, key in enumerate(("roll_d", "pitch_d")):
        slope = np.dot(sp[key], ex[:, i]) / np.dot(ex[:, i], ex[:, i])
        assert 0.6 < slope < 1.5, (key, slope)


def test_model_file_default_is_the_shipped_model_of_the_controllers_rule():
    assert resolve_model_file("default", "frbfnn-adrc") == str(SHIPPED_MODELS["frbfnn"])
    assert resolve_model_file("default", "nneso-adrc") == str(SHIPPED_MODELS["rbfnn"])
    assert resolve_model_file("my.json", "nneso-adrc") == "my.json"
    assert resolve_model_file(None, "frbfnn-adrc") is None
    assert resolve_model_file("default", "adrc") is None
    assert load_config(None).get("network.model_file") == "default"   # the shipped model by default
    # rates mode: the network's u input is a body rate, the shipped models were trained on torque
    assert resolve_model_file("default", "frbfnn-adrc", "rates") is None
    assert resolve_model_file("my.json", "frbfnn-adrc", "rates") == "my.json"
    assert load_config(None, {"network.model_file": "default"}).get("network.model_file") == "default"
    with pytest.raises(ConfigError, match="network.model_file"):
        load_config(None, {"network.model_file": 3})
    for kind in ("frbfnn", "rbfnn"):
        m = load_model(str(SHIPPED_MODELS[kind]))
        p = m.provenance
        assert p["input_set"] == "project" and p["split"].startswith("38:1") and p["sample_count"] > 10_000
        assert len(p["source_logs"]) >= 10 and all(any(w != 0 for w in a.weights) for a in m.axes.values())


@pytest.mark.parametrize("controller, kind", [("frbfnn-adrc", "frbfnn"), ("nneso-adrc", "rbfnn")])
def test_controllers_load_the_shipped_model_and_keep_adapting(controller, kind):
    cfg = load_config(None, {"network.model_file": "default", "controller.name": controller})
    ctl = make_attitude_controller(controller, build_control_params(cfg))
    m = load_model(str(SHIPPED_MODELS[kind]))
    assert ctl.axes[0].network.weights == list(m.axes["roll"].weights)
    assert ctl.axes[0].online                                 # network.online: adapts in flight
    n = cfg.section("network")
    assert ctl.axes[0].network.step == (n["classical_step"] if controller == "nneso-adrc" else n["step"])


def test_rates_mode_starts_untrained_from_default_and_refuses_a_torque_model_file():
    cfg = load_config(None, {"output.mode": "rates"})              # model_file: default
    ctl = make_attitude_controller("frbfnn-adrc", build_control_params(cfg), rate_loop=cfg.rate_loop)
    assert all(w == 0.0 for ax in ctl.axes for w in ax.network.weights)
    cfg = load_config(None, {"output.mode": "rates", "network.model_file": str(SHIPPED_MODELS["frbfnn"])})
    with pytest.raises(ValueError, match="rates mode starts from an untrained network"):
        make_attitude_controller("frbfnn-adrc", build_control_params(cfg), rate_loop=cfg.rate_loop)
