"""Dynamic time warping between two paths (numpy; no JIT compile at import).

Two conventions (docs/design.md §4):

* ``"sqeuclidean"`` — local cost |a_i − b_j|², result = sqrt(min Σ cost). This is what the
  authors' evaluation computed (dtaidistance ``dtw_ndim.distance``; tslearn's ``dtw`` gives the same
  value) and what ``dtwd`` reports (metres, un-normalised, grows with the number of points).
* ``"euclidean"`` — local cost |a_i − b_j|, result = min Σ cost: the textbook DTW distance
  (Sakoe & Chiba), the reading of the paper's text; divided by the optimal alignment's length it
  is the mean distance between aligned points (metres), independent of the sampling density.

Both use the standard step pattern (i−1, j−1), (i−1, j), (i, j−1), no window.
"""

from __future__ import annotations

import numpy as np

__all__ = ["dtw", "arc_length_subsample"]


def dtw(a: np.ndarray, b: np.ndarray, local: str = "sqeuclidean") -> tuple[float, int]:
    """DTW between paths a (n, d) and b (m, d).

    Returns
    -------
    (distance, path_length)
        ``distance`` per the convention above; ``path_length`` the number of aligned pairs on the
        optimal warping path.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if local not in ("sqeuclidean", "euclidean"):
        raise ValueError(f"unknown local cost '{local}'")
    n, m = len(a), len(b)
    C = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    if local == "euclidean":
        C = np.sqrt(C)
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for k in range(2, n + m + 1):
        i = np.arange(max(1, k - m), min(n, k - 1) + 1)
        j = k - i
        best = np.minimum(np.minimum(D[i - 1, j - 1], D[i - 1, j]), D[i, j - 1])
        D[i, j] = C[i - 1, j - 1] + best
    # backtrack for the alignment length
    i, j, length = n, m, 1
    while i > 1 or j > 1:
        if i == 1:
            j -= 1
        elif j == 1:
            i -= 1
        else:
            c = (D[i - 1, j - 1], D[i - 1, j], D[i, j - 1])
            s = int(np.argmin(c))
            if s == 0:
                i, j = i - 1, j - 1
            elif s == 1:
                i -= 1
            else:
                j -= 1
        length += 1
    total = float(D[n, m])
    return (float(np.sqrt(total)) if local == "sqeuclidean" else total), length


def arc_length_subsample(x: np.ndarray, num: int) -> np.ndarray:
    """Indices that subsample path x (T, d) to about ``num`` points evenly spaced by arc length
    (keep a point once its distance to the last kept one reaches total length / (num − 1);
    always keep the last) — the authors' rule."""
    x = np.asarray(x, float)
    if len(x) <= 1:
        return np.arange(len(x))
    total = float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    if total == 0.0:
        return np.array([0, len(x) - 1])
    step = total / (num - 1)
    idx = [0]
    last = x[0]
    for k in range(1, len(x)):
        if np.linalg.norm(x[k] - last) >= step:
            idx.append(k)
            last = x[k]
    if idx[-1] != len(x) - 1:
        idx.append(len(x) - 1)
    return np.asarray(idx)
