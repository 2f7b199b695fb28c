"""Train/test split by flight segment (paper Section 5: 38:1).

Each contiguous run of samples is cut into segments of `segment_s` seconds of vehicle time (the
last piece of a run, if shorter, is a segment too). Segments are numbered in log and time order;
in every group of `train + test` consecutive segments (38 + 1), `test` chosen by a seeded draw are
test, the rest train. A test segment is a whole stretch of flight, so no test sample sits between
training samples of the same stretch (the 1 ms neighbours of a training sample are never test).
Fewer segments than one group: still one test segment, unless there is only one segment.
"""
from __future__ import annotations

import numpy as np

TRAIN_PER_GROUP, TEST_PER_GROUP = 38, 1


def segment_ids(t: np.ndarray, run: np.ndarray, segment_s: float) -> np.ndarray:
    """(N,) segment number of each sample (samples in log/time order, run ids non-decreasing)."""
    if segment_s <= 0:
        raise ValueError(f"segment_s must be > 0, got {segment_s!r}")
    seg = np.empty(len(t), dtype=int)
    next_id = 0
    for r in np.unique(run):
        m = np.flatnonzero(run == r)
        local = np.floor((t[m] - t[m[0]]) / segment_s).astype(int)
        _, inv = np.unique(local, return_inverse=True)     # consecutive ids, no holes
        seg[m] = inv + next_id
        next_id += int(inv.max()) + 1
    return seg


def pick_test_segments(n_segments: int, seed: int, train: int = TRAIN_PER_GROUP,
                  test: int = TEST_PER_GROUP) -> np.ndarray:
    """Sorted segment numbers that are test: `test` drawn in each group of train + test."""
    rng = np.random.default_rng(seed)
    group = train + test
    out = []
    for g0 in range(0, n_segments, group):
        size = min(group, n_segments - g0)
        k = test if size == group else max(0, round(size * test / group))
        if size < group and g0 == 0 and n_segments > 1:
            k = max(k, 1)
        out.extend(g0 + rng.choice(size, size=k, replace=False))
    return np.array(sorted(out), dtype=int)


def split_by_segment(t: np.ndarray, run: np.ndarray, segment_s: float, seed: int = 0):
    """(train mask, test mask, segment ids) for samples with times t and run ids run."""
    seg = segment_ids(t, run, segment_s)
    n = int(seg.max()) + 1 if len(seg) else 0
    test = np.isin(seg, pick_test_segments(n, seed))
    return ~test, test, seg
