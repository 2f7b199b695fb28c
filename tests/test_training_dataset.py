"""Training data from logs (training/dataset.py) and the split by segment (training/split.py)."""
import math

import numpy as np
import pytest

from companion.flightlog import FlightLogWriter, open_log, run_metadata
from companion.training.dataset import (DatasetError, LogSamples, axis_targets, build_dataset,
                                        inputs, log_samples, lowpass, runs)
from companion.training.split import pick_test_segments, segment_ids, split_by_segment


def test_lowpass_by_hand():
    # tau = 1/(2 pi fc); fc = 1/(2 pi) -> tau = 1; dt = 1 -> a = 0.5; start at x0
    y = lowpass(np.array([2.0, 4.0, 0.0]), np.array([1.0, 1.0, 1.0]), 1.0 / (2 * math.pi))
    assert y.tolist() == [2.0, 3.0, 1.5]


def test_runs_break_at_invalid_steps_and_time_gaps():
    t = np.array([0, 1, 2, 3, 4, 5, 9, 10, 11], dtype=float)
    valid = np.array([1, 1, 0, 1, 1, 1, 1, 1, 1], dtype=bool)
    assert runs(t, valid) == [(0, 2), (3, 6), (6, 9)]
    assert runs(t[:3], np.array([0, 1, 0], dtype=bool)) == []     # a single step is no run


def _samples(n=40, dt=0.01):
    """Hand-made steps: rate r_k = 0.1 k on roll (derivative 10 rad/s^2), u_obs 2 N m, z3 1."""
    t = np.arange(n) * dt
    rate = np.zeros((n, 3)); rate[:, 0] = 0.1 * np.arange(n)
    angle = np.zeros((n, 3)); angle[:, 0] = 0.3
    z3 = np.ones((n, 3))
    u = np.full((n, 3), 2.0)
    motors = np.full((n, 4), 0.5)
    return LogSamples("hand", t, angle, rate, z3, u, motors)


def test_targets_residual_and_total_by_hand():
    s = _samples()
    g0 = np.array([0.5, 0.5, 0.25])
    idx, y, run = axis_targets(s, g0, 1e6, residual=True)     # near-unfiltered: f = 10 - 0.5*2 = 9
    # SETTLE_S = 0.1 s drops the first 10 input steps; the last step has no next one
    assert idx[0] == 10 and idx[-1] == 38 and set(run) == {0}
    assert y[:, 0] == pytest.approx(9.0 - 1.0, abs=1e-3)      # residual: f - z3_k
    assert y[:, 2] == pytest.approx(-0.5 - 1.0, abs=1e-3)     # yaw: 0 - 0.25*2 - 1
    _, y_total, _ = axis_targets(s, g0, 1e6, residual=False)
    assert y_total[:, 0] == pytest.approx(9.0, abs=1e-3)


def test_ground_steps_are_not_samples():
    s = _samples()
    s.z3[:20, 1] = 0.0          # the observer is held at z3 = 0 exactly on the ground
    idx, _, _ = axis_targets(s, np.ones(3), 20.0, True)
    assert idx.min() >= 20 + 10


def test_input_sets():
    s = _samples()
    x = inputs(s, np.array([5]), "project")
    assert x.shape == (1, 3, 4) and x[0, 0].tolist() == [0.3, 0.5, 1.0, 2.0]
    x = inputs(s, np.array([5]), "paper")
    assert x.shape == (1, 3, 10) and x[0, 1].tolist() == [0.3, 0, 0, 0.5, 0, 0, 0.5, 0.5, 0.5, 0.5]
    s.motors = None
    with pytest.raises(DatasetError, match="motors"):
        inputs(s, np.array([5]), "paper")


def _write_log(path, n=100, with_motors=True):
    w = FlightLogWriter(path, run_metadata("hand", "adrc", "x: 1\n"), {}, flush_interval_s=0.001)
    for k in range(n):
        t = 1.0 + 0.004 * k
        w.vehicle_state(t, (1, 0, 0, 0), (0.01 * k, 0.0, 0.0), (0, 0, -2), (0, 0, 0), (0.1, 0.0, 0.0))
        ax = {a: {"z1": 0.1, "z2": 0.0, "z3": 0.5, "nn": 0.0, "u": float(k), "u_sat": float(k),
                  "x_d": 0.0} for a in ("roll", "pitch", "yaw")}
        w.control_axes(t, ax)
        w.command(t, (float(k),) * 3, 0.0, (0.0, 0.0, 0.0, 0.0), "torque")   # u_sat: as the loop logs it
        if with_motors:
            w.motors(t, [0.5, 0.5, 0.5, 0.5])
    w.close()


def test_log_samples_rebuild_u_obs_when_the_log_lacks_it(tmp_path):
    _write_log(tmp_path / "a.mcap")
    s = log_samples(open_log(tmp_path / "a.mcap"))     # no motor model: the step before's u_sat
    assert len(s.t) == 100 and np.isnan(s.u_obs[0, 0]) and s.u_obs[5, 0] == 4.0
    assert s.motors.shape == (100, 4)

    class Model:        # motor outputs -> applied torque (control/applied_torque.MotorOutputModel)
        def torque(self, outputs):
            return (7.0, 8.0, 9.0)
    s = log_samples(open_log(tmp_path / "a.mcap"), motor_model=Model())
    assert s.u_obs[0].tolist() == [7.0, 8.0, 9.0]


def test_dataset_from_logs_without_motors_has_no_paper_set(tmp_path):
    _write_log(tmp_path / "b.mcap", with_motors=False)
    s = log_samples(open_log(tmp_path / "b.mcap"))
    assert s.motors is None
    ds = build_dataset([s], "project", [1, 1, 1], 20.0, True, (0.5, 2.0, 20.0), (100.0, 100.0, 4.0))
    assert ds.X.shape[1:] == (3, 4) and ds.input_scale[0].tolist() == [0.5, 2.0, 20.0, 100.0]
    with pytest.raises(DatasetError):
        build_dataset([s], "paper", [1, 1, 1], 20.0, True, (0.5, 2.0, 20.0), (100.0, 100.0, 4.0))


# ---------------------------------------------------------------------------- split by segment
def test_segment_ids_cut_runs_into_whole_seconds():
    t = np.array([0.0, 0.5, 1.0, 1.9, 5.0, 5.2, 6.1])
    run = np.array([0, 0, 0, 0, 1, 1, 1])
    assert segment_ids(t, run, 1.0).tolist() == [0, 0, 1, 1, 2, 2, 3]


def test_one_test_segment_in_each_39():
    test = pick_test_segments(39 * 3 + 10, seed=4)
    assert len(test) == 3                                  # 10 left over: round(10/39) = 0
    assert [int(s // 39) for s in test] == [0, 1, 2]
    assert len(pick_test_segments(5, seed=0)) == 1              # fewer than a group: still one
    assert list(pick_test_segments(1, seed=0)) == []


def test_split_goes_by_segment_never_interleaved():
    # 3 runs of 30 s at 100 Hz, 1 s segments: 90 segments, 2 full groups -> 2 test segments
    t = np.concatenate([np.arange(3000) * 0.01 + 100 * r for r in range(3)])
    run = np.repeat([0, 1, 2], 3000)
    train, test, seg = split_by_segment(t, run, 1.0, seed=3)
    assert not np.any(train & test) and np.all(train | test)
    test_segs = np.unique(seg[test])
    assert len(test_segs) == 2
    for s in test_segs:
        idx = np.flatnonzero(seg == s)
        assert test[idx].all()                              # a whole segment is test
        assert np.all(np.diff(idx) == 1)                    # contiguous samples
        inside = (t > t[idx[0]]) & (t < t[idx[-1]]) & (run == run[idx[0]])
        assert not np.any(train & inside)                   # no training sample in between
    assert train.sum() == 88 * 100 and test.sum() == 2 * 100   # 88:2 = 44:1 here, 38:1 per group
    assert split_by_segment(t, run, 1.0, seed=3)[1].tolist() == test.tolist()   # seeded
