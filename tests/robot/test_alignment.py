"""DTW conventions and arc-length subsampling."""

from __future__ import annotations

import numpy as np
import pytest

from geods_cli.robot.alignment import arc_length_subsample, dtw


def _brute_dtw(a, b, cost):
    n, m = len(a), len(b)
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            c = cost(a[i - 1], b[j - 1])
            D[i, j] = c + min(D[i - 1, j - 1], D[i - 1, j], D[i, j - 1])
    return D[n, m]


def test_dtw_matches_reference_recursion(rng):
    a, b = rng.normal(size=(23, 3)), rng.normal(size=(17, 3))
    sq = _brute_dtw(a, b, lambda x, y: np.sum((x - y) ** 2))
    eu = _brute_dtw(a, b, lambda x, y: np.linalg.norm(x - y))
    d, _ = dtw(a, b, "sqeuclidean")
    e, length = dtw(a, b, "euclidean")
    assert d == pytest.approx(np.sqrt(sq), rel=1e-12)
    assert e == pytest.approx(eu, rel=1e-12)
    assert max(len(a), len(b)) <= length <= len(a) + len(b) - 1


def test_dtw_small_cases():
    x = np.array([[0.0, 0, 0], [1, 0, 0]])
    y = np.array([[0.0, 1, 0], [1, 2, 0]])
    assert dtw(x, y, "sqeuclidean")[0] == pytest.approx(np.sqrt(5.0))
    assert dtw(x, y, "euclidean") == (pytest.approx(3.0), 2)
    assert dtw(x, x)[0] == 0.0
    with pytest.raises(ValueError):
        dtw(x, y, "manhattan")


@pytest.mark.slow
def test_dtw_equals_tslearn(rng):
    """tslearn's dtw is the authors' convention (slow: tslearn compiles with numba)."""
    from tslearn.metrics import dtw as ts_dtw
    from tslearn.metrics import dtw_path_from_metric

    a, b = rng.normal(size=(300, 3)), rng.normal(size=(250, 3))
    assert dtw(a, b)[0] == pytest.approx(ts_dtw(a, b), rel=1e-10)
    path, total = dtw_path_from_metric(a, b, metric="euclidean")
    assert dtw(a, b, "euclidean")[0] == pytest.approx(total, rel=1e-10)


def test_arc_length_subsample_is_even():
    t = np.linspace(0, 1, 5001) ** 2  # uneven speed along a straight line
    x = np.stack([t, 2 * t, 0 * t], axis=1)
    idx = arc_length_subsample(x, 101)
    assert idx[0] == 0 and idx[-1] == len(x) - 1
    assert 100 <= len(idx) <= 102
    gaps = np.linalg.norm(np.diff(x[idx], axis=0), axis=1)
    assert gaps[:-1].std() / gaps[:-1].mean() < 0.05
