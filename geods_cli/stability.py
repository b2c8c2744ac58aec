"""A CONDOR-style global stability check: numbers in, numbers out.

Roll the system out from a regular grid of starts covering the data's bounding box enlarged by
``margin`` (0.3: the box grows by 30 % of its side, 15 % on each side) and count the starts whose
final state lies farther than ``tol`` × the data's extent from the attractor (a spurious attractor,
a limit cycle, a divergence or plain non-convergence within the horizon). The extent is the
largest side of the data's bounding box. Second-order systems start at rest. A rollout that
produces NaN/inf counts as a failure. Failures are split into *diverged* (non-finite, or ending
farther than one extent from the attractor: an integration blow-up or a true divergence) and the
rest (*stalled*: still on their way, or caught by a spurious attractor), so a table can tell slow
convergence from instability.

Integrator. ``method=None`` keeps the evaluation's integrators (explicit Euler for order 1,
semi-implicit Euler for order 2); ``"rk4"`` integrates with classical Runge–Kutta; ``"exact"`` takes the
states from the model's exact solution (``model.flow(x0, times)``, the Euclideanizing Flow's:
its latent flow in closed form mapped back through Φ⁻¹), so what fails there is the system's own
failure, not a step's. The continuous-time systems
are globally asymptotically stable (V̇ = −ẋᵀDẋ for the second order), so a start whose Lyapunov
function grows is an integration artefact (semi-implicit Euler is not stable where ψ is steep and
K large for the step).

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
    n_diverged : int
        Failed starts that are non-finite or end farther than one extent from the attractor.
    settle_time : ndarray (S,)
        Time after which the recorded path stays within the threshold (inf for failed starts;
        resolution ``record_every × dt``).
    failed : ndarray (S,) of bool
    paths : ndarray (T, S, d)
        Recorded positions (every ``record_every``-th step).
    """

    n_starts: int
    n_failed: int
    n_diverged: int
    threshold: float
    max_final_distance: float
    settle_time: np.ndarray
    starts: np.ndarray
    final: np.ndarray
    failed: np.ndarray
    paths: np.ndarray

    def as_metrics(self, prefix: str = "stability_") -> dict:
        return {
            f"{prefix}starts": int(self.n_starts),
            f"{prefix}failed": int(self.n_failed),
            f"{prefix}diverged": int(self.n_diverged),
            f"{prefix}threshold": float(self.threshold),
            f"{prefix}max_final_distance": float(self.max_final_distance),
            f"{prefix}median_settle_time": float(np.median(self.settle_time)),
            f"{prefix}max_settle_time": float(np.max(self.settle_time)),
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
    method: str | None = None,
    fast: bool = True,
    starts: np.ndarray | None = None,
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
    method : {None, "euler", "semi_implicit", "rk4", "exact"}
        Integrator; None: explicit Euler (order 1) / semi-implicit Euler (order 2); ``"exact"``:
        the model's closed-form solution at the same record times (a model with ``flow``).
    fast : bool
        Evaluate the field with the batched numpy closed forms
        (:func:`geods_cli.dynamics.deployed.numpy_twin`) when the model has them (plain manifold
        systems, their deployed forms, the Euclideanizing Flow); other models use torch. The field
        values agree with torch to 1e-11. Under directional dissipation the rollouts are
        sensitive to rounding (the unit vectors switch direction near x* and along f₁'s ridges),
        so final states can differ between the two paths.
    starts : ndarray (S, d), optional
        Roll out from these starts instead of the grid (e.g. a grid's failed starts again, to a
        longer horizon: :mod:`geods_cli.lasa.followup`); the threshold still comes from
        ``points``.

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
    if starts is None:
        starts = grid_starts(lo, hi, grid, margin)
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, pts.shape[-1])
    if method is None:
        method = "euler" if model.order == 1 else "semi_implicit"
    if isinstance(model, torch.nn.Module):
        model = model.to(torch.float64).eval()
    system = model
    if fast and method != "exact":  # (the exact flow steps nothing)
        from geods_cli.dynamics.deployed import numpy_twin

        system = numpy_twin(model) or model
    steps = int(round(horizon / dt))
    if method == "exact":
        from geods_cli.dynamics.flows import EuclideanizingFlow

        if not isinstance(model, EuclideanizingFlow):
            raise ValueError(f"stability_check: method='exact' needs a model with a closed-form flow "
                             f"(the Euclideanizing Flow), not {type(model).__name__}")
        times = [i * dt for i in range(steps + 1) if i % record_every == 0 or i == steps]
        with np.errstate(all="ignore"):
            paths = model.flow(torch.as_tensor(starts), times).numpy()
    else:
        with np.errstate(all="ignore"):
            out = rollout(system, torch.as_tensor(starts), dt=dt, steps=steps, method=method, record_every=record_every)
        paths = out.x.numpy()
    final = paths[-1]
    dist = np.linalg.norm(final - att, axis=-1)
    dist = np.where(np.isfinite(dist), dist, np.inf)
    threshold = tol * extent
    failed = ~(dist <= threshold)
    diverged = ~(dist <= extent)
    d_path = np.linalg.norm(paths - att, axis=-1)
    outside = ~(d_path <= threshold)  # (T, S), NaN counts as outside
    last_out = np.where(outside.any(0), len(paths) - 1 - np.argmax(outside[::-1], axis=0), -1)
    settle = (last_out + 1) * record_every * dt
    settle = np.where(failed, np.inf, settle)
    return StabilityResult(
        n_starts=len(starts), n_failed=int(failed.sum()), n_diverged=int(diverged.sum()), threshold=threshold,
        max_final_distance=float(dist.max()), settle_time=settle, starts=starts, final=final, failed=failed, paths=paths,
    )
