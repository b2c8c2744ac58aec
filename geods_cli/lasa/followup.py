"""Failed grid starts, run again to a longer horizon (slow, or stuck?), with a finer step (the
system's failure, or the integrator's?) or through the model's exact flow.

The grid check (:mod:`geods_cli.stability`) counts the starts still farther than 1 % of
the data's extent from x* after its horizon. For the first-order model that count cannot mean a
spurious attractor: ẋ = −G⁻¹K(x − x*) vanishes only at x* (G⁻¹ is positive definite), and
φ = ½(x − x*)ᵀK(x − x*) decreases along every path. It means *slow*: where ∇ψ is steep and
K(x − x*) nearly parallel to it, the speed is |K(x − x*)| / (1 + |∇ψ|²). For the deployed second
order (directional dissipation) a stall can also be a limit cycle or a point where the directional
term balances the pull, so the same question is worth asking.

This module re-runs, after the sweep, each listed method's failed starts (the ``starts`` and
``failed`` saved in the job's ``stability.npz``) from the same initial states with the same step,
integrator and threshold, to ``followup.horizon``, and adds to the job's record:

- ``stability_followup_horizon``: the longer horizon (s);
- ``stability_followup_failed``: starts still failing there (of the whole grid);
- ``stability_followup_diverged``: of which blew up or ended farther than one extent;
- ``stability_followup_max_settle_time``: the whole grid's slowest settling time at the longer
  horizon (inf if any start still fails; the re-run starts are the slowest, having failed before).

The measurement is cached in ``<folder of stability.npz>/followup-<key>/metrics.json`` (``key``:
the job, or the deployment, and the follow-up settings), so a rerun of the tables reads it back.
A record without failures gets the fields at once (0 failing). The headline count stays the one at
the protocol's horizon; the follow-up says what that count is made of.

**Refined step.** ``followup_records(..., dt=...)`` re-runs the failed starts to the grid's own
horizon (or ``horizon``) with a finer step instead, and adds ``stability_refined_failed``,
``stability_refined_diverged``, ``stability_refined_dt`` and ``stability_refined_max_settle_time``
(cached in ``refined-<key>/``). Semi-implicit Euler is not stable where ψ is steep and the motion
fast, so a coarse step's "divergences" can be the integrator's. Only the failed starts are re-run:
a start that converged at the coarse step is taken as converged — optimistic for the directional
term with ẋ/|ẋ| as printed, whose friction holds a start at rest wherever the second order's pull
opposes f₁ (explicit steps creep out of that set at a speed ∝ dt, so a finer step can fail more of
them); see ``speed_scale`` in :class:`~geods_cli.dynamics.deployed.DirectionalParams`.

**Exact flow.** ``followup_records(..., exact=True)`` re-runs the failed starts of a model with a
closed-form solution (the Euclideanizing Flow: :meth:`~geods_cli.dynamics.flows.EuclideanizingFlow.flow`)
through that solution instead of a time-stepped rollout, to the grid's horizon, and adds
``stability_exact_failed``, ``stability_exact_diverged``, ``stability_exact_horizon`` and
``stability_exact_max_settle_time`` (cached in ``exact-<key>/``): a start that fails there is the
model's failure (too slow for the horizon: the flow cannot stall or cycle), one that does not is the
step's.

Caveat for the deployed system: its rollouts are rounding-sensitive
(:func:`~geods_cli.stability.stability_check`), and a start re-run in a smaller batch need
not repeat its first path, so its follow-up counts are robust as counts, not start by start.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path
from typing import Sequence

import numpy as np

from geods_cli import runs
from geods_cli.lasa.posthoc import measure_all
from geods_cli.tables.jobspec import GridSettings
from geods_cli.tables.records import JobRecord, record_spec, stability_file

__all__ = ["followup_records", "followup_key", "FIELDS", "REFINED_FIELDS", "EXACT_FIELDS"]

FIELDS = ("stability_followup_horizon", "stability_followup_failed", "stability_followup_diverged",
          "stability_followup_max_settle_time")
REFINED_FIELDS = ("stability_refined_dt", "stability_refined_horizon", "stability_refined_failed",
                  "stability_refined_diverged", "stability_refined_max_settle_time")
EXACT_FIELDS = ("stability_exact_horizon", "stability_exact_failed", "stability_exact_diverged",
                "stability_exact_max_settle_time")


def _settings(record: JobRecord) -> GridSettings:
    spec = record_spec(record)
    if not spec.stability:
        raise ValueError(f"{record.row}/{record.method}/rep{record.rep}: its job ran no stability check")
    return spec.stability


def followup_key(record: JobRecord, horizon: float, dt: float | None = None, exact: bool = False) -> str:
    """8 hex digits naming the follow-up of one record's grid check to ``horizon`` (with step ``dt``,
    or through the model's exact flow)."""
    what = {"key": record.key, "npz": stability_file(record).parent.name, "horizon": float(horizon)}
    if dt is not None:  # (absent for the longer horizon at the grid's step: its keys stay valid)
        what["dt"] = float(dt)
    if exact:
        what["exact"] = True
    return hashlib.sha1(json.dumps(what, sort_keys=True).encode()).hexdigest()[:8]


def _measure(record: JobRecord, horizon: float, dt: float | None, exact: bool, folder: Path) -> dict:
    import torch

    from geods_cli.lasa.deploy import deployed_model
    from geods_cli.stability import stability_check

    st = _settings(record)
    grid = np.load(stability_file(record))
    starts = np.asarray(grid["starts"], dtype=np.float64)[np.asarray(grid["failed"], dtype=bool)]
    loaded = runs.load_run(record.train_run)
    model = deployed_model(record) if record.deployed_from else loaded.model.to(torch.float64)
    pts = np.concatenate([tr.x for tr in loaded.train.trajectories + loaded.test.trajectories])
    step = st.dt if dt is None else float(dt)
    res = stability_check(model, pts, loaded.attractor, tol=st.tol, horizon=horizon, dt=step,
                          record_every=max(1, int(round(1.0 / step))),
                          method="exact" if exact else st.method, starts=starts)
    p = f"stability_{_kind(dt, exact)}_"
    out = {f"{p}horizon": float(horizon), f"{p}failed": res.n_failed, f"{p}diverged": res.n_diverged,
           f"{p}max_settle_time": float(np.max(res.settle_time)), f"{p}starts": len(starts)}
    if dt is not None:
        out[f"{p}dt"] = step
    folder.mkdir(parents=True, exist_ok=True)
    runs.write_metrics(folder, out)
    return out


def _kind(dt: float | None, exact: bool = False) -> str:
    """``followup`` (longer horizon, the grid's step), ``refined`` (finer step) or ``exact`` (the
    model's closed-form flow): the name of the record fields (``stability_<kind>_*``) and of the
    cache folder (``<kind>-<key>``)."""
    if exact:
        return "exact"
    return "followup" if dt is None else "refined"


def followup_records(records: Sequence[JobRecord], *, horizon: float | None = None, dt: float | None = None,
                     exact: bool = False, methods: Sequence[str] = (), n_jobs: int | None = None,
                     compute: bool = True) -> list[JobRecord]:
    """``records`` with the follow-up fields added to every finished record of ``methods``
    (empty: all) that ran a grid check; the others are returned unchanged.

    ``dt`` None: the failed starts to the longer ``horizon`` at the grid's step (:data:`FIELDS`).
    ``dt`` given: the failed starts with that step, to ``horizon`` or (None) the grid's own horizon
    (:data:`REFINED_FIELDS`).
    ``exact``: the failed starts through the model's exact flow, to ``horizon`` or the grid's own
    (:data:`EXACT_FIELDS`; models without one make the follow-up raise).
    ``compute`` False: only the cached re-runs; a record whose re-run is not cached keeps its grid
    count without the follow-up's fields.
    """
    if exact and dt is not None:
        raise ValueError("an exact-flow follow-up takes no step dt")
    if horizon is None and dt is None and not exact:
        raise ValueError("a follow-up needs a longer horizon, a finer step dt, or both")
    kind = _kind(dt, exact)
    p = f"stability_{kind}_"
    keep = EXACT_FIELDS if exact else REFINED_FIELDS if dt is not None else FIELDS
    out = list(records)
    tasks: list[tuple[Path, tuple]] = []
    where: list[int] = []
    for i, r in enumerate(out):
        if r.status != "done" or r.value("stability_starts") is None or (methods and r.method not in methods):
            continue
        until = float(horizon) if horizon is not None else float(_settings(r).horizon)
        if int(r.value("stability_failed") or 0) == 0:
            none = {f"{p}horizon": until, f"{p}failed": 0, f"{p}diverged": 0,
                    f"{p}max_settle_time": r.value("stability_max_settle_time")}
            if dt is not None:
                none[f"{p}dt"] = float(dt)
            out[i] = replace(r, stability={**r.stability, **none})
            continue
        tasks.append((stability_file(r).parent / f"{kind}-{followup_key(r, until, dt, exact)}", (r, until, dt, exact)))
        where.append(i)
    what = ("stability re-run in the exact flow" if exact else f"stability follow-up to {horizon:g} s" if dt is None
            else f"stability re-run at dt {dt:g} s")
    for i, extra in zip(where, measure_all(tasks, _measure, n_jobs, what=what, compute=compute)):
        if extra is not None:
            out[i] = replace(out[i], stability={**out[i].stability, **{k: v for k, v in extra.items() if k in keep}})
    return out
