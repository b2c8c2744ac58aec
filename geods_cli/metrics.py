"""Evaluation metrics: trajectories in, numbers out (docs/design.md §4).

Two conventions:

``paper_text`` — the formulas printed in the paper, per test trajectory:
    RMSE = sqrt(mean_i |ẋ_ref,i − ẋ_DS,i|²)
    CS   = mean_i |1 − cos(ẋ_ref,i, ẋ_DS,i)|            (points where either speed is 0 are skipped)
    DTWD = DTW between the test positions and the streamline from the test start, with the
           Euclidean point distance, normalised by the length of the optimal warping path
           (the mean distance between aligned points, in the data's units).
``paper_code`` — what the authors' code computed (needed to compare with their tables):
    RMSE = sqrt(Σ_i |ẋ_ref,i − ẋ_DS,i|²)             (a norm: ≈ sqrt(M) × the RMS)
    CS   = as above
    DTWD = sqrt of the minimal summed squared distance (tslearn.metrics.dtw).

For second-order systems ẋ_DS,i+1 = ẋ_ref,i + Δt_i f(x_ref,i, ẋ_ref,i) with the per-step
Δt_i = t_{i+1} − t_i of the (subsampled) test trajectory, compared with ẋ_ref,i+1. The
streamline for DTWD is a rollout of ``horizon`` seconds at step ``dt`` (explicit Euler for first
order, semi-implicit Euler for second order, zero initial velocity), as in the authors' code.
All metrics are averaged over the test trajectories.
"""

from __future__ import annotations

import numpy as np

CONVENTIONS = ("paper_code", "paper_text")


def velocity_errors(v_ref: np.ndarray, v_ds: np.ndarray) -> np.ndarray:
    """|ẋ_ref,i − ẋ_DS,i|², shape (M,)."""
    return ((np.asarray(v_ref) - np.asarray(v_ds)) ** 2).sum(-1)


def rmse(v_ref: np.ndarray, v_ds: np.ndarray, convention: str = "paper_text") -> float:
    """RMSE (paper_text) or the root of the summed squared error (paper_code)."""
    err = velocity_errors(v_ref, v_ds)
    return float(np.sqrt(err.sum() if convention == "paper_code" else err.mean()))


def cosine_dissimilarity(v_ref: np.ndarray, v_ds: np.ndarray, eps: float = 1e-12) -> float:
    """mean_i |1 − cos(ẋ_ref,i, ẋ_DS,i)| over the points where both speeds are non-zero."""
    v_ref, v_ds = np.asarray(v_ref), np.asarray(v_ds)
    n1, n2 = np.linalg.norm(v_ref, axis=-1), np.linalg.norm(v_ds, axis=-1)
    keep = (n1 > eps) & (n2 > eps)
    if not keep.any():
        return float("nan")
    cos = (v_ref[keep] * v_ds[keep]).sum(-1) / (n1[keep] * n2[keep])
    return float(np.abs(1.0 - cos).mean())


def _dtw_path(a: np.ndarray, b: np.ndarray):
    from tslearn.metrics import dtw_path

    return dtw_path(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))


def dtw_distance(a: np.ndarray, b: np.ndarray, convention: str = "paper_code") -> float:
    """DTW between two position sequences (T_a, d) and (T_b, d).

    paper_code: sqrt(min Σ |a_i − b_j|²) (tslearn's ``dtw``); paper_text: the mean Euclidean
    distance along that optimal alignment.
    """
    path, cost = _dtw_path(a, b)
    if convention == "paper_code":
        return float(cost)
    idx = np.asarray(path)
    return float(np.linalg.norm(np.asarray(a)[idx[:, 0]] - np.asarray(b)[idx[:, 1]], axis=-1).mean())


def summarise(per_traj: list[dict]) -> dict:
    """Means (and standard deviations) over the test trajectories of each metric."""
    out: dict = {}
    for key in per_traj[0]:
        vals = np.array([p[key] for p in per_traj], dtype=float)
        out[key] = float(np.nanmean(vals))
        out[f"{key}_std"] = float(np.nanstd(vals))
    return out
