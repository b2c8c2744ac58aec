"""Per-start and per-scenario numbers of an obstacle rollout: trajectories in, numbers out.

Per start b (rollout x (S, B, d), v (S, B, d), step Δt between records, attractor x*):

* ``reached``        |x_S − x*| < tol (at the end of the horizon);
* ``t_reach``        the time after which |x − x*| < tol for good (inf if never);
* ``min_clearance``  min_t min_i (|x_t − x̄_i| − r_i), signed (< 0: inside);
* ``penetrated``     min_clearance < 0;
* ``stagnation_time`` total time with |ẋ| < v_stag while |x − x*| > d_stag;
* ``stagnated``      stagnation_time ≥ t_stag;
* ``path_length``    Σ_t |x_{t+1} − x_t|; ``path_ratio`` = path_length / the same start's path
  length without the obstacle (both over the whole horizon).

Scenario keys (flat, the names scripts rely on): ``reached`` and ``penetrated`` (fractions in
[0, 1]), ``min_clearance`` (min over starts), ``stagnated`` (count), ``path_ratio`` (mean over
starts), ``n_starts``; plus ``t_reach_median`` and ``t_reach_max`` (None when no start reached), ``path_ratio_max``, ``stagnated_fraction``,
``mean_clearance`` and the ``axis_*`` numbers of first-order starts excluded near the
obstacle–attractor axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from geods_cli.obstacles.scenarios import Obstacle
from geods_cli.obstacles.settings import MetricSettings

__all__ = ["PerStart", "per_start_metrics", "summarise"]


@dataclass(frozen=True)
class PerStart:
    """Arrays of shape (B,) (numpy), one entry per start."""

    reached: np.ndarray
    t_reach: np.ndarray
    min_clearance: np.ndarray
    penetrated: np.ndarray
    stagnation_time: np.ndarray
    stagnated: np.ndarray
    path_length: np.ndarray
    final_distance: np.ndarray


def per_start_metrics(x: Tensor, v: Tensor, dt: float, attractor: Tensor, obstacle: Obstacle,
                      settings: MetricSettings) -> PerStart:
    """Metrics of every start from recorded states x, v (S, B, d) spaced ``dt`` seconds apart."""
    dist = (x - attractor.to(x.dtype)).norm(dim=-1)  # (S, B)
    speed = v.norm(dim=-1)
    inside_tol = dist < settings.tolerance
    s = x.shape[0]
    # last index that is outside the tolerance; t_reach = the next record's time
    outside = ~inside_tol
    idx = torch.arange(s).unsqueeze(1).expand_as(outside)
    last_out = torch.where(outside, idx, torch.full_like(idx, -1)).max(0).values
    t_reach = torch.where(last_out < s - 1, (last_out + 1).to(x.dtype) * dt, torch.full_like(dist[0], math.inf))
    clearance = obstacle.clearance(x)  # (S, B)
    min_clear = clearance.min(0).values
    slow = (speed < settings.stagnation_speed) & (dist > settings.stagnation_distance)
    stag_time = slow.to(x.dtype).sum(0) * dt
    length = (x[1:] - x[:-1]).norm(dim=-1).sum(0)
    return PerStart(
        reached=inside_tol[-1].numpy(),
        t_reach=t_reach.numpy(),
        min_clearance=min_clear.numpy(),
        penetrated=(min_clear < 0).numpy(),
        stagnation_time=stag_time.numpy(),
        stagnated=(stag_time >= settings.stagnation_time).numpy(),
        path_length=length.numpy(),
        final_distance=dist[-1].numpy(),
    )


def summarise(m: PerStart, free_length: np.ndarray, included: np.ndarray) -> dict:
    """Flat scenario metrics over the ``included`` starts (bool mask); excluded starts → ``axis_*``."""
    ratio = m.path_length / np.maximum(free_length, 1e-300)

    def block(mask: np.ndarray, prefix: str) -> dict:
        n = int(mask.sum())
        if n == 0:
            return {f"{prefix}n_starts": 0}
        t = m.t_reach[mask]
        finite = t[np.isfinite(t)]
        return {
            f"{prefix}n_starts": n,
            f"{prefix}reached": float(m.reached[mask].mean()),
            f"{prefix}penetrated": float(m.penetrated[mask].mean()),
            f"{prefix}min_clearance": float(m.min_clearance[mask].min()),
            f"{prefix}mean_clearance": float(m.min_clearance[mask].mean()),
            f"{prefix}stagnated": int(m.stagnated[mask].sum()),
            f"{prefix}stagnated_fraction": float(m.stagnated[mask].mean()),
            f"{prefix}path_ratio": float(ratio[mask].mean()),
            f"{prefix}path_ratio_max": float(ratio[mask].max()),
            f"{prefix}t_reach_median": float(np.median(finite)) if finite.size else None,
            f"{prefix}t_reach_max": float(finite.max()) if finite.size else None,
            f"{prefix}final_distance_max": float(m.final_distance[mask].max()),
        }

    out = block(included, "")
    if out["n_starts"] == 0:
        raise ValueError("every start was excluded; lower starts.exclude_angle")
    axis = block(~included, "axis_")
    out.update(axis)
    return out
