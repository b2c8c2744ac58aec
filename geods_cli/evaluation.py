"""Evaluate a trained system on test demonstrations (docs/design.md §4): numbers, no files."""

from __future__ import annotations

import numpy as np
import torch

from geods_cli import metrics as M
from geods_cli.dynamics.integrate import rollout


def predicted_velocities(model, traj) -> tuple[np.ndarray, np.ndarray]:
    """(ẋ_ref, ẋ_DS) on one test trajectory.

    First order: ẋ_DS,i = f(x_ref,i). Second order: ẋ_DS,i+1 = ẋ_ref,i + Δt_i f(x_ref,i, ẋ_ref,i),
    compared with ẋ_ref,i+1.
    """
    x = torch.as_tensor(traj.x, dtype=torch.float64)
    v = torch.as_tensor(traj.v, dtype=torch.float64)
    with torch.no_grad():
        if model.order == 1:
            return traj.v, model(x).numpy()
        acc = model(x[:-1], v[:-1]).numpy()
    dt = np.diff(traj.t)[:, None]
    return traj.v[1:], traj.v[:-1] + dt * acc


def check_substeps(substeps) -> int:
    """``substeps`` as a positive int, or a ValueError that names the fix."""
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"eval substeps must be a whole number >= 1 (1: one step per sample), got {substeps!r}")
    return int(substeps)


def streamlines(model, starts: np.ndarray, dt: float, horizon: float, substeps: int = 1) -> np.ndarray:
    """Rollouts from the test starts at rest: (S, B, d) positions (authors' integrators).

    The path is sampled every ``dt``; with ``substeps`` k the integrator takes k steps of dt/k
    between samples (the same number of samples, so DTWD stays comparable; a finer step where a
    steep ψ makes the authors' step blow up)."""
    substeps = check_substeps(substeps)
    method = "euler" if model.order == 1 else "semi_implicit"
    x0 = torch.as_tensor(np.asarray(starts), dtype=torch.float64)
    out = rollout(model, x0, dt=dt / substeps, steps=int(round(horizon / dt)) * substeps, method=method,
                  record_every=substeps)
    return out.x.numpy()


def evaluate(model, test, dt: float = 0.01, horizon: float = 20.0, conventions=M.CONVENTIONS,
             substeps: int = 1) -> dict:
    """Metrics of ``model`` on the ``test`` dataset, for each convention (DTWD from rollouts sampled
    every ``dt``, integrated in ``substeps`` steps per sample: :func:`streamlines`).

    Returns a dict with, per convention c, ``rmse``, ``cs``, ``dtwd`` means over the test
    trajectories (keys ``<metric>_<c>``, plus ``_std``), the per-trajectory values under
    ``per_trajectory`` and the rollouts under ``rollouts`` ((S, B, d) array).
    """
    model = model.to(torch.float64).eval()
    starts = np.stack([t.x[0] for t in test.trajectories])
    paths = streamlines(model, starts, dt, horizon, substeps)
    rows = []
    for i, traj in enumerate(test.trajectories):
        v_ref, v_ds = predicted_velocities(model, traj)
        row = {"trajectory": traj.name or str(i)}
        for c in conventions:
            row[f"rmse_{c}"] = M.rmse(v_ref, v_ds, c)
            row[f"cs_{c}"] = M.cosine_dissimilarity(v_ref, v_ds)
            row[f"dtwd_{c}"] = M.dtw_distance(paths[:, i], traj.x, c)
        rows.append(row)
    summary = M.summarise([{k: v for k, v in r.items() if k != "trajectory"} for r in rows])
    summary["final_distance"] = float(np.linalg.norm(paths[-1] - model.attractor.numpy(), axis=-1).mean())
    return {"summary": summary, "per_trajectory": rows, "rollouts": paths}
