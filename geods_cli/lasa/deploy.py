"""Table columns measured without training: a trained model deployed in one of the forms of
:mod:`geods_cli.dynamics.deployed`.

Two deployments (both optional, configured per experiment):

* **second order + directional dissipation** (``deploy``). The paper (§ "Directional & Exponential
  Dissipation") adds −λ_dir(ẋ/|ẋ| − f₁(x)/|f₁(x)|) to a learned second-order DS, f₁ a first-order
  model of the same task, so that the motion keeps to the demonstrated directions whatever the
  current velocity (authors: λ_dir = 20 in simulation, 15 on the robot); ``in_metric`` puts the
  term inside G⁻¹ like the authors' code, ``norm: metric`` measures the unit vectors in G: both
  are dissipative (V̇ ≤ 0 kept). The settings are a :class:`~geods_cli.config.DirectionalSpec`,
  resolved on the training data by :func:`geods_cli.deployment.directional_params` like every
  other deployed form.
* **first order + speed floor** (``speed_floor``): the trained gradient flow reparametrised in time,
  ẋ = s(x) f(x) with s = max(1, ρ|K(x − x*)|/|f(x)|)
  (:class:`~geods_cli.dynamics.deployed.SpeedFloor`): the same paths and Lyapunov function, the
  trained speeds wherever the flow is at least ρ × as fast as flat space, and no crawl where
  K(x − x*) is parallel to a steep ∇ψ.

For every (row, rep) whose base job (and, for the directional term, reference job) is finished,
this module measures the deployed system with the base job's evaluation and stability settings and
returns a job-like record under the deployment's label. The measurements are cached next to the
base job::

    <base job>/deployed-<key>/metrics.json   the record (present = finished)
    <base job>/deployed-<key>/stability.npz  the grid rollouts (figures)

``key`` hashes the job keys and the deployment settings, so a retrained model or another
λ_dir or ρ never reuses a stale measurement. It runs after the sweep, one process per job
(:mod:`geods_cli.lasa.posthoc`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, replace
from pathlib import Path
from typing import Sequence

from geods_cli import runs
from geods_cli.config import DirectionalSpec
from geods_cli.lasa.posthoc import measure_all
from geods_cli.tables.records import JobRecord, read_record, record_spec

__all__ = ["deployed_records", "floored_records", "deployed_model", "deploy_key", "floor_key"]

def deploy_key(base: JobRecord, reference: JobRecord, spec: DirectionalSpec, eval_substeps: int = 1) -> str:
    """8 hex digits naming one deployment ``spec`` of ``base`` steered by ``reference`` and its
    evaluation in ``eval_substeps`` integrator steps per sample: every option of the spec, the
    term's constant :data:`~geods_cli.dynamics.directional.PULL_ALLOWANCE` and the two jobs' keys
    (versioned: :mod:`geods_cli.tables.jobspec`)."""
    from geods_cli.dynamics.directional import PULL_ALLOWANCE

    settings = {"base": base.key, "reference": reference.key, "spec": asdict(spec),
                "pull_allowance": PULL_ALLOWANCE, "eval_substeps": int(eval_substeps)}
    blob = json.dumps(settings, sort_keys=True, default=str).encode()
    return hashlib.sha1(blob).hexdigest()[:8]


def floor_key(base: JobRecord, floor: float) -> str:
    """8 hex digits naming the speed-floor deployment ρ = ``floor`` of the first-order job ``base``."""
    blob = json.dumps({"base": base.key, "speed_floor": float(floor)}, sort_keys=True).encode()
    return hashlib.sha1(blob).hexdigest()[:8]


def deployed_model(record: JobRecord):
    """The system a deployed record measured, rebuilt from its runs and the absolute parameters it
    recorded: the base first-order model with its speed floor, or the base second-order model plus
    directional dissipation toward its reference first-order model (its ``directional`` settings)."""
    import torch

    from geods_cli.dynamics.deployed import DirectionalDissipation, DirectionalParams, SpeedFloor

    base = runs.load_run(record.train_run)
    if record.speed_floor is not None:
        return SpeedFloor(base.model.to(torch.float64), float(record.speed_floor))
    first = runs.load_run(record.reference_run)
    d = record.directional
    params = DirectionalParams(
        float(d["directional"]), in_metric=bool(d.get("directional_in_metric")),
        norm=d.get("directional_norm", "euclidean"), energy_cap=d.get("directional_energy_cap_value"),
        speed_scale=d.get("directional_speed_scale_value"), gate_at_rest=d.get("directional_gate_at_rest"),
        gate_mode=d.get("directional_gate_mode", "push"), energy_floor=d.get("directional_energy_floor_value"),
        descent_budget=d.get("directional_descent_budget_value"), eps=d.get("directional_clamp", 1e-9),
        reference_eps=d.get("directional_reference_clamp"))
    return DirectionalDissipation(base.model.to(torch.float64), first.model.to(torch.float64), params)


def _grid_of(folder: Path | None) -> dict | None:
    """The grid-check fields of a finished deployment record in ``folder`` (with its rollouts
    still there), else None."""
    if folder is None:
        return None
    done = read_record(folder)
    if done is None or done.value("stability_starts") is None or not Path(done.value("stability_npz") or "").is_file():
        return None
    return dict(done.stability)


def _measured(base: JobRecord, loaded, model, label: str, folder: Path, fields: dict, eval_substeps: int = 1,
              grid_from: Path | None = None) -> JobRecord:
    """Evaluate and grid-check ``model`` (deployed from the job ``base``, whose run is ``loaded``)
    with the base job's settings (the evaluation in ``eval_substeps`` integrator steps per sample);
    the record (``base``'s, its measurements replaced, under ``label``, with the deployment's
    ``fields``) goes to ``folder/metrics.json``. ``grid_from``: a finished measurement of the same
    system whose grid check (which the evaluation's sub-steps do not change) is reused."""
    from geods_cli.dynamics.deployed import DirectionalDissipation
    from geods_cli.evaluation import evaluate
    from geods_cli.tables.jobs import _stability
    from geods_cli.tables.jobspec import STABILITY

    spec = record_spec(base)
    folder.mkdir(parents=True, exist_ok=True)
    metrics, stability = {}, {}
    if spec.evaluate:
        summary = evaluate(model, loaded.test, dt=spec.eval.dt, horizon=spec.eval.horizon,
                           substeps=eval_substeps)["summary"]
        metrics = {k: v for k, v in summary.items() if k.startswith(("rmse_", "cs_", "dtwd_")) or k == "final_distance"}
    if spec.stability:
        grid = _grid_of(grid_from)
        if grid is None:
            deployed = runs.LoadedRun(loaded.path, loaded.config, model, loaded.train, loaded.test, loaded.metrics)
            grid = {**_stability(deployed, spec.stability, folder), "stability_npz": str(folder / STABILITY)}
        stability = dict(grid)
        if isinstance(model, DirectionalDissipation):
            stability["stability_stuck_at_rest"] = _held(model, stability["stability_npz"])
    record = replace(base, method=label, deployed_from=base.method, test_mse=None, metrics=metrics, stability=stability,
                     eval_substeps=int(eval_substeps) if int(eval_substeps) != 1 else None, **fields)
    runs.write_metrics(folder, record.to_json())
    return record


def _held(model, npz: str) -> int:
    """How many of the grid starts saved in ``npz`` the directional term of ``model`` holds at rest."""
    import numpy as np
    import torch

    return int(model.stuck_at_rest(torch.as_tensor(np.load(npz)["starts"], dtype=torch.float64)).sum())


def _measure(base: JobRecord, reference: JobRecord, spec: DirectionalSpec, label: str, eval_substeps: int,
             grid_from: Path | None, folder: Path) -> JobRecord:
    import torch

    from geods_cli.deployment import directional_params
    from geods_cli.dynamics.deployed import DirectionalDissipation

    second, first = runs.load_run(base.train_run), runs.load_run(reference.train_run)
    if second.model.order != 2 or first.model.order != 1:
        raise ValueError(f"deployment needs a second-order base and a first-order reference; got orders "
                         f"{second.model.order} ({base.method}) and {first.model.order} ({reference.method})")
    p = directional_params(spec, second.model, first.model, second.train)
    settings = {"directional": float(spec.strength), "directional_in_metric": bool(spec.in_metric),
                "directional_norm": spec.norm}
    shares = asdict(spec)
    for name, value in (("energy_cap", p.energy_cap), ("energy_floor", p.energy_floor),
                        ("descent_budget", p.descent_budget), ("speed_scale", p.speed_scale)):
        if value is not None:   # the spec's share of the data's scale, and the absolute value it gave
            settings.update({f"directional_{name}": float(shares[name]), f"directional_{name}_value": value})
    if spec.gate_at_rest is not None:
        settings.update(directional_gate_at_rest=float(spec.gate_at_rest), directional_gate_mode=spec.gate_mode)
    if spec.clamp != DirectionalSpec.clamp or spec.reference_clamp is not None:
        settings.update(directional_clamp=p.eps, directional_reference_clamp=p.reference_eps)
    model = DirectionalDissipation(second.model.to(torch.float64), first.model.to(torch.float64), p)
    fields = {"reference_method": reference.method, "reference_run": reference.train_run, "directional": settings}
    return _measured(base, second, model, label, folder, fields, eval_substeps, grid_from)


def _measure_floor(base: JobRecord, floor: float, label: str, folder: Path) -> JobRecord:
    first = runs.load_run(base.train_run)
    if first.model.order != 1:
        raise ValueError(f"a speed floor needs a first-order base; {base.method} has order {first.model.order}")
    import torch

    from geods_cli.dynamics.deployed import SpeedFloor

    return _measured(base, first, SpeedFloor(first.model.to(torch.float64), floor), label, folder,
                     {"speed_floor": float(floor)})


def deployed_records(records: Sequence[JobRecord], *, base: str, reference: str, label: str, spec: DirectionalSpec,
                     eval_substeps: int = 1, n_jobs: int | None = None, compute: bool = True) -> list[JobRecord]:
    """Records of ``base`` + directional dissipation ``spec`` toward ``reference``, one per (row, rep)
    where both jobs finished (measured once, then read from the cache).

    ``spec``'s relative settings are resolved on each base job's training data
    (:func:`geods_cli.deployment.directional_params`; the record keeps the shares and the absolute
    values); ``eval_substeps``: the evaluation's integrator steps per rollout sample
    (:func:`geods_cli.evaluation.streamlines`; the grid check of the same deployment measured with
    another count is reused). ``n_jobs`` measurements run at once (joblib processes; None: one per
    core, 1: in this process). ``compute`` False: only the cached measurements (the others are left
    out; :func:`geods_cli.lasa.posthoc.measure_all`).
    """
    done = {(r.row, r.rep, r.method): r for r in records if r.status == "done"}
    tasks: list[tuple[Path, tuple]] = []
    for (row, rep, method), b in done.items():
        if method != base or (row, rep, reference) not in done:
            continue
        ref = done[(row, rep, reference)]
        here = Path(b.train_run).parent
        folder = here / f"deployed-{deploy_key(b, ref, spec, eval_substeps)}"
        grid_from = here / f"deployed-{deploy_key(b, ref, spec)}"  # the same system
        tasks.append((folder, (b, ref, spec, label, int(eval_substeps), grid_from if grid_from != folder else None)))
    out = measure_all(tasks, _measure, n_jobs, what=f"deploy ({base} + directional dissipation {_described(spec)}"
                                                   f"{_substeps(eval_substeps)}, toward {reference})", compute=compute,
                      read=read_record)
    return [_with_stiction(r) for r in out if r is not None]


def _substeps(eval_substeps: int) -> str:
    return f", evaluated in {int(eval_substeps)} steps per sample" if int(eval_substeps) != 1 else ""


def _described(spec: DirectionalSpec) -> str:
    """The directional settings in words (progress lines)."""
    where = "inside G^-1" if spec.in_metric else "with metric unit vectors" if spec.norm == "metric" else "as printed"
    if spec.speed_scale is not None:
        where += f", speed scale {spec.speed_scale:g}x the data's median speed"
    if spec.gate_at_rest is not None:
        what = "no uphill push" if spec.gate_mode == "push" else "the pull against f1 capped"
        where += f", {what} at rest (gate {spec.gate_at_rest:g}x the speed scale)"
    if spec.energy_cap is not None:
        where += f", energy cap {spec.energy_cap:g}x the data's"
    if spec.energy_floor is not None:
        where += f", energy floor {spec.energy_floor:g}x the data's"
    if spec.descent_budget is not None:
        where += f", descent budget {spec.descent_budget:g}"
    return f"{where}, lambda {spec.strength:g}"


def _with_stiction(record: JobRecord) -> JobRecord:
    """``record`` with ``stability_stuck_at_rest``: how many of its grid starts the directional term's
    friction holds at rest in the exact flow (:meth:`DirectionalDissipation.stuck_at_rest`; failures
    a time-stepping check may miss, since explicit steps creep out of that set at a speed ∝ dt).
    A record written with the count keeps it; one cached without it gets it computed here."""
    if record.value("stability_starts") is None or "stability_stuck_at_rest" in record.stability:
        return record
    held = _held(deployed_model(record), record.stability["stability_npz"])
    return replace(record, stability={**record.stability, "stability_stuck_at_rest": held})


def floored_records(records: Sequence[JobRecord], *, base: str, label: str, floor: float,
                    n_jobs: int | None = None, compute: bool = True) -> list[JobRecord]:
    """Records of the first-order ``base`` jobs with a speed floor ρ = ``floor``, one per finished
    (row, rep) (measured once, then read from the cache); ``n_jobs`` and ``compute`` as in
    :func:`deployed_records`."""
    tasks: list[tuple[Path, tuple]] = []
    for b in records:
        if b.status == "done" and b.method == base:
            folder = Path(b.train_run).parent / f"deployed-{floor_key(b, floor)}"
            tasks.append((folder, (b, floor, label)))
    out = measure_all(tasks, _measure_floor, n_jobs, what=f"deploy ({base} with speed floor {floor:g})",
                      compute=compute, read=read_record)
    return [r for r in out if r is not None]
