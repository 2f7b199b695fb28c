"""Offline training (training/train.py, training/run.py): the numpy bank against RbfNetwork and
hand numbers; training on generated logs lowers the test MSE; model files with provenance."""
import json
import math

import numpy as np
import pytest

from companion.config import load_config
from companion.control.frbfnn import RbfNetwork, default_centres
from companion.control.frbfnn import fractional_power as scalar_power
from companion.control.model_file import load_model
from companion.flightlog import FlightLogWriter, run_metadata
from companion.training.run import TrainingInputError, find_logs, train_command
from companion.training.train import (NetworkBank, activations, fractional_power, frbfnn_rule,
                                      rbfnn_rule, segment_order)


@pytest.mark.parametrize("nw", ["abs", "real-part", "sign"])
def test_fractional_power_matches_the_controllers(nw):
    w = np.array([-2.0, -1e-4, 0.0, 1e-5, 0.3, 4.0])
    for expo in (0.0, 0.1, 0.5):
        got = fractional_power(w, np.float64(expo), nw, 1e-3)
        assert got.tolist() == pytest.approx([scalar_power(x, expo, nw, 1e-3) for x in w], rel=1e-15)


def test_one_classical_step_by_hand():
    # gamma = 0.5*1 + 0.25*2 + b(0.1) = 1.1; e = 2 - 1.1 = 0.9; w += h e phi; b += h e (h = 0.1)
    bank = NetworkBank([rbfnn_rule(0.1)], 1, 2, weights=[[[1.0, 2.0]]], bias=[[0.1]])
    bank.step(np.array([[0.5, 0.25]]), np.array([2.0]))
    assert bank.W[0, 0].tolist() == pytest.approx([1.0 + 0.1 * 0.9 * 0.5, 2.0 + 0.1 * 0.9 * 0.25])
    assert bank.b[0, 0] == pytest.approx(0.1 + 0.09)


def test_one_fractional_step_by_hand():
    # q = 0.5, h = h_nu = 0.1, nu = 0.5: w=4 -> P = 2; e = 1 - 4*0.5 = -1
    # w += e (0.05 + 0.05*2) phi = -0.15*0.5; b = 0 -> P(0) floored 0 -> b += e*0.05
    bank = NetworkBank([frbfnn_rule(0.1, 0.5, 0.5)], 1, 1, weights=[[[4.0]]], bias=[[0.0]])
    bank.step(np.array([[0.5]]), np.array([1.0]))
    assert bank.W[0, 0, 0] == pytest.approx(4.0 - 0.075) and bank.b[0, 0] == pytest.approx(-0.05)


def test_bank_trains_exactly_as_the_controllers_network():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(60, 1, 4)) * np.array([0.2, 1.0, 5.0, 50.0])
    y = np.sin(X[:, :, 0] * 3) + 0.01 * X[:, :, 3]
    scale = np.array([[0.5, 2.0, 20.0, 125.6]])
    c = np.array(default_centres(10, 4))
    phi = activations(X, c, scale, 1.0)
    rules = [frbfnn_rule(0.05, 0.5, 0.9), rbfnn_rule(0.05)]
    bank = NetworkBank(rules, 1, 10, "abs", 1e-3)
    bank.epoch(phi, y, range(60))
    for v, r in enumerate(rules):
        net = RbfNetwork(c.tolist(), scale[0].tolist(), 1.0, **r.as_update("abs", 1e-3))
        for k in range(60):
            e = y[k, 0] - net.forward(X[k, 0].tolist())
            net.update(e)
        assert bank.W[v, 0].tolist() == pytest.approx(net.weights, rel=1e-12, abs=1e-15)
        assert bank.b[v, 0] == pytest.approx(net.bias, rel=1e-12)
        assert bank.predict(phi[:1])[v, 0, 0] == pytest.approx(net.forward(X[0, 0].tolist()), rel=1e-12)


def test_segment_order_keeps_each_segment_in_time_order():
    seg = np.array([0, 0, 0, 1, 1, 2, 2, 2])
    o = segment_order(seg, np.random.default_rng(0))
    assert sorted(o.tolist()) == list(range(8))
    for s in (0, 1, 2):
        pos = [o.tolist().index(i) for i in np.flatnonzero(seg == s)]
        assert pos == list(range(pos[0], pos[0] + len(pos)))


def _flight_log(path, seed, n=3000, dt=0.004):
    """A generated log whose plant has a disturbance the observer misses, learnable from the
    angle: roll acceleration = g0 u + f, f = 3 sin(8 angle); z3 = 0.2 f (a slow observer)."""
    rng = np.random.default_rng(seed)
    g0 = np.array([1 / 2.28, 1 / 2.28, 1 / 3.857])
    w = FlightLogWriter(path, run_metadata("gen", "adrc", "x: 1\n"), {}, flush_interval_s=0.01)
    ang = np.zeros(3); rate = np.zeros(3)
    u = np.zeros(3)
    for k in range(n):
        t = 1.0 + dt * k
        f = 3.0 * np.sin(8.0 * ang)
        w.vehicle_state(t, (1, 0, 0, 0), tuple(rate), (0, 0, -2), (0, 0, 0), tuple(ang))
        ax = {a: {"z1": ang[i], "z2": rate[i], "z3": 0.2 * f[i] + 1e-9, "nn": 0.0, "u": u[i], "u_sat": u[i],
                  "x_d": 0.0} for i, a in enumerate(("roll", "pitch", "yaw"))}
        w.control_axes(t, ax)
        w.command(t, tuple(u), 0.0, (0.0, 0.0, 0.0, 0.0), "torque")   # u_sat: as the loop logs it
        # next step: a PD-ish command with noise moves the angle around +-0.3 rad
        u = -20.0 * ang - 5.0 * rate + rng.normal(0, 3.0, 3)
        rate = rate + dt * (g0 * u + f)
        ang = ang + dt * rate
    w.close()


def test_training_on_generated_logs_lowers_the_test_mse(tmp_path):
    for i in range(3):
        _flight_log(tmp_path / f"log{i}.mcap", i)
    cfg = load_config(None)
    text = train_command([tmp_path], tmp_path / "out", cfg, epochs=2, seed=0, sweep=(0.1, 50.0),
                         progress=False)
    doc = json.loads((tmp_path / "out" / "training.json").read_text())
    res = doc["input_sets"]["project"]
    assert "paper" not in doc["input_sets"] and "paper input set skipped" in text   # no /motors
    assert res["segments"]["test"] >= 1 and res["samples"]["test"] > 0
    for name in ("frbfnn@0.01", "rbfnn@0.01", "frbfnn@0.1", "rbfnn@0.1"):
        mse = res["variants"][name]["test_mse"]
        assert mse[-1][0] < 0.7 * mse[0][0], name           # roll: learned a good part of f - z3
    # a step far too large diverges: reported as such (JSON null), never chosen as the best
    assert None in res["variants"]["rbfnn@50"]["test_mse"][-1]
    assert res["best"]["rbfnn"] != "rbfnn@50" and res["best"]["frbfnn"] != "frbfnn@50"
    for f in ("fig7_mse_project.png", "fig8_prediction_project.png", "fig9_error_project.png"):
        assert (tmp_path / "out" / f).stat().st_size > 10_000
    m = load_model(str(tmp_path / "out" / "frbfnn.json"))
    p = m.provenance
    assert sorted(p["source_logs"]) == ["log0.mcap", "log1.mcap", "log2.mcap"]
    assert p["split"].startswith("38:1 by 1 s segment") and p["samples"]["test"] == res["samples"]["test"]
    assert p["settings"]["step"] == float(res["best"]["frbfnn"].split("@")[1]) and p["mse"]["test"][0] > 0
    assert m.update["q"] == 0.5 and load_model(str(tmp_path / "out" / "rbfnn.json")).update["q"] == 1.0
    assert any(abs(w) > 1e-3 for w in m.axes["roll"].weights)


def test_train_input_errors(tmp_path):
    with pytest.raises(TrainingInputError, match="no such file"):
        find_logs([tmp_path / "missing.mcap"])
    with pytest.raises(TrainingInputError, match="no .mcap"):
        find_logs([tmp_path])
    (tmp_path / "junk.mcap").write_bytes(b"not mcap")
    with pytest.raises(TrainingInputError, match="no usable log"):
        train_command([tmp_path / "junk.mcap"], tmp_path / "o", load_config(None), progress=False)
