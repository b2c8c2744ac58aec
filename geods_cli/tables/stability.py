"""A CONDOR-style global stability check: numbers in, numbers out.

Roll the system out from a regular grid of starts covering the data's bounding box enlarged by
``margin`` (0.3: the box grows by 30 % of its side, 15 % on each side) and count the starts whose
final state lies farther than ``tol`` × the data's extent from the attractor (a spurious attractor,
a limit cycle, a divergence or plain non-convergence within the horizon). The extent is the
largest side of the data's bounding box. Second-order systems start at rest. A rollout that
produces NaN/inf counts as a failure.

Reference: the evaluation of CONDOR (Pérez-Dattari & Kober, "Stable Motion Primitives via
Imitation and Contrastive Learning", IEEE T-RO 2023), which reports the fraction of such
unsuccessful rollouts on LASA.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from geods_cli.dynamics.integrate import rollout

__all__ = ["StabilityResult", "grid_starts", "stability_check"]


@dataclass(frozen=True)
class StabilityResult:
    """Outcome of :func:`stability_check`.

    Attributes
    ----------
    n_starts, n_failed : int
        Grid starts, and those ending farther than the threshold (or non-finite).
    threshold : float
        ``tol × extent`` (data units).
    max_final_distance : float
        Largest final distance to the attractor (inf when a rollout blew up).
    starts : ndarray (S, d)
    final : ndarray (S, d)
        Final positions.
    failed : ndarray (S,) of bool
    paths : ndarray (T, S, d)
        Recorded positions (every ``record_every``-th step).
    """

    n_starts: int
    n_failed: int
    threshold: float
    max_final_distance: float
    starts: np.ndarray
    final: np.ndarray
    failed: np.ndarray
    paths: np.ndarray

    def as_metrics(self, prefix: str = "stability_") -> dict:
        return {
            f"{prefix}starts": int(self.n_starts),
            f"{prefix}failed": int(self.n_failed),
            f"{prefix}threshold": float(self.threshold),
            f"{prefix}max_final_distance": float(self.max_final_distance),
        }


def grid_starts(lo: np.ndarray, hi: np.ndarray, n: int, margin: float = 0.3) -> np.ndarray:
    """``n**d`` starts on a regular lattice over [lo, hi] enlarged by ``margin`` of each side.

    Parameters
    ----------
    lo, hi : ndarray (d,)
        Bounding box of the data.
    n : int
        Points per axis.
    margin : float
        Relative enlargement of every side (0.3: 15 % added at each end).

    Returns
    -------
    ndarray (n**d, d)
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    pad = 0.5 * margin * (hi - lo)
    axes = [np.linspace(a, b, n) for a, b in zip(lo - pad, hi + pad)]
    mesh = np.meshgrid(*axes, indexing="xy")
    return np.stack([m.ravel() for m in mesh], -1)


def stability_check(
    model,
    points: np.ndarray,
    attractor: np.ndarray | None = None,
    *,
    grid: int = 10,
    margin: float = 0.3,
    tol: float = 0.01,
    horizon: float = 60.0,
    dt: float = 0.01,
    record_every: int = 10,
) -> StabilityResult:
    """Count grid starts that do not reach the attractor.

    Parameters
    ----------
    model : DynamicalSystem or callable with ``order`` and ``attractor``
        f(x) → ẋ (order 1) or f(x, v) → ẍ (order 2) on (B, d) float64 tensors.
    points : ndarray (N, d)
        The data (e.g. all demonstration positions): its bounding box and extent.
    attractor : ndarray (d,), optional
        Defaults to ``model.attractor``.
    grid, margin, tol, horizon, dt
        See the module docstring; explicit Euler (order 1) / semi-implicit Euler (order 2).
    record_every : int
        Stride of the recorded paths (figures).

    Returns
    -------
    StabilityResult
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, np.asarray(points).shape[-1])
    lo, hi = pts.min(0), pts.max(0)
    extent = float((hi - lo).max())
    if attractor is None:
        attractor = np.asarray(torch.as_tensor(model.attractor, dtype=torch.float64))
    att = np.asarray(attractor, dtype=np.float64).reshape(-1)
    starts = grid_starts(lo, hi, grid, margin)
    method = "euler" if getattr(model, "order", 1) == 1 else "semi_implicit"
    if hasattr(model, "to"):
        model = model.to(torch.float64).eval()
    steps = int(round(horizon / dt))
    with np.errstate(all="ignore"):
        out = rollout(model, torch.as_tensor(starts), dt=dt, steps=steps, method=method, record_every=record_every)
    paths = out.x.numpy()
    final = paths[-1]
    dist = np.linalg.norm(final - att, axis=-1)
    dist = np.where(np.isfinite(dist), dist, np.inf)
    threshold = tol * extent
    failed = ~(dist <= threshold)
    return StabilityResult(
        n_starts=len(starts), n_failed=int(failed.sum()), threshold=threshold,
        max_final_distance=float(dist.max()), starts=starts, final=final, failed=failed, paths=paths,
    )
