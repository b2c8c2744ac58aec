"""Table columns measured without training: a trained model deployed in one of the forms of
:mod:`geods_cli.dynamics.deployed`.

Two deployments (both optional, configured per experiment):

* **second order + directional dissipation** (``deploy``). The paper (§ "Directional & Exponential
  Dissipation") adds −λ_dir(ẋ/|ẋ| − f₁(x)/|f₁(x)|) to a learned second-order DS, f₁ a first-order
  model of the same task, so that the motion keeps to the demonstrated directions whatever the
  current velocity (authors: λ_dir = 20 in simulation, 15 on the robot); ``in_metric`` puts the
  term inside G⁻¹ like the authors' code, ``norm: metric`` measures the unit vectors in G: both
  are dissipative (V̇ ≤ 0 kept). The other options (smoothed unit vector, gate at rest, energy
  cap and floor, descent budget) are given relative to the training data (:func:`data_energy`,
  :func:`data_potential`, :func:`data_speed`).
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
from pathlib import Path
from typing import Sequence

from geods_cli import runs
from geods_cli.deployment import data_energy, data_potential, data_speed
from geods_cli.lasa.posthoc import measure_all

__all__ = ["deployed_records", "floored_records", "deployed_model", "deploy_key", "floor_key"]

_METRIC_PREFIXES = ("rmse_", "cs_", "dtwd_", "stability_", "final_distance", "test_mse")


def deploy_key(base: dict, reference: dict, directional: float, in_metric: bool = False,
               norm: str = "euclidean", energy_cap: float | None = None, eval_substeps: int = 1,
               speed_scale: float | None = None, gate_at_rest: float | None = None, gate_mode: str = "push",
               energy_floor: float | None = None, descent_budget: float | None = None) -> str:
    """8 hex digits naming one deployment of ``base`` steered by ``reference`` (and, with
    ``eval_substeps`` > 1, its evaluation in that many integrator steps per sample)."""
    settings = {"base": base.get("key"), "reference": reference.get("key"), "directional": float(directional)}
    if in_metric:  # (absent for the printed form: the keys measured before the options existed stay valid)
        settings["in_metric"] = True
    if norm != "euclidean":
        settings["norm"] = norm
    if energy_cap is not None:
        settings["energy_cap"] = float(energy_cap)
    if energy_floor is not None:
        settings["energy_floor"] = float(energy_floor)
    if descent_budget is not None:
        settings["descent_budget"] = float(descent_budget)
    if int(eval_substeps) != 1:
        settings["eval_substeps"] = int(eval_substeps)
    if speed_scale is not None:
        settings["speed_scale"] = float(speed_scale)
    if gate_at_rest is not None:
        settings["gate_at_rest"] = float(gate_at_rest)
        if gate_mode != "push":
            from geods_cli.dynamics.deployed import PULL_ALLOWANCE

            # the allowance is a constant of the term: keyed, so a deployment measured with another is not reused
            settings.update(gate_mode=gate_mode, pull_allowance=PULL_ALLOWANCE)
    blob = json.dumps(settings, sort_keys=True).encode()
    return hashlib.sha1(blob).hexdigest()[:8]


def floor_key(base: dict, floor: float) -> str:
    """8 hex digits naming the speed-floor deployment ρ = ``floor`` of the first-order job ``base``."""
    blob = json.dumps({"base": base.get("key"), "speed_floor": float(floor)}, sort_keys=True).encode()
    return hashlib.sha1(blob).hexdigest()[:8]


def _floored(first, floor: float):
    import torch

    from geods_cli.dynamics.deployed import SpeedFloor

    return SpeedFloor(first.to(torch.float64), floor)


def _directional(second, first, directional: float, in_metric: bool = False, norm: str = "euclidean",
                 energy_cap: float | None = None, speed_scale: float | None = None,
                 gate_at_rest: float | None = None, gate_mode: str = "push", energy_floor: float | None = None,
                 descent_budget: float | None = None):
    import torch

    from geods_cli.dynamics.deployed import DirectionalDissipation, DirectionalParams

    params = DirectionalParams(strength=directional, in_metric=in_metric, norm=norm, energy_cap=energy_cap,
                               speed_scale=speed_scale, gate_at_rest=gate_at_rest, gate_mode=gate_mode,
                               energy_floor=energy_floor, descent_budget=descent_budget)
    return DirectionalDissipation(second.to(torch.float64), first.to(torch.float64), params)


def deployed_model(record: dict):
    """The system a deployed record measured, rebuilt from its runs: the base first-order model
    with its speed floor, or the base second-order model plus directional dissipation toward its
    reference first-order model."""
    base = runs.load_run(record["train_run"])
    if record.get("speed_floor") is not None:
        return _floored(base.model, float(record["speed_floor"]))
    first = runs.load_run(record["reference_run"])
    return _directional(base.model, first.model, float(record["directional"]), bool(record.get("directional_in_metric")),
                        record.get("directional_norm", "euclidean"), record.get("directional_energy_cap_value"),
                        record.get("directional_speed_scale_value"), record.get("directional_gate_at_rest"),
                        record.get("directional_gate_mode", "push"), record.get("directional_energy_floor_value"),
                        record.get("directional_descent_budget_value"))


def _grid_of(folder: Path | None) -> dict | None:
    """The grid-check fields of a finished deployment record in ``folder`` (with its rollouts
    still there), else None."""
    if folder is None:
        return None
    done = runs.read_metrics(folder) if (folder / runs.METRICS).is_file() else None
    if not done or done.get("stability_starts") is None or not Path(done.get("stability_npz", "")).is_file():
        return None
    return {k: v for k, v in done.items() if k.startswith("stability_")}


def _measured(base: dict, loaded, model, label: str, folder: Path, fields: dict, eval_substeps: int = 1,
              grid_from: Path | None = None) -> dict:
    """Evaluate and grid-check ``model`` (deployed from the job ``base``, whose run is ``loaded``)
    with the base job's settings (the evaluation in ``eval_substeps`` integrator steps per sample);
    the record goes to ``folder/metrics.json``. ``grid_from``: a finished measurement of the same
    system whose grid check (which the evaluation's sub-steps do not change) is reused."""
    from geods_cli.dynamics.deployed import DirectionalDissipation
    from geods_cli.evaluation import evaluate
    from geods_cli.tables.jobs import STABILITY, _stability, record_spec

    spec = record_spec(base)
    folder.mkdir(parents=True, exist_ok=True)
    record = {k: v for k, v in base.items() if not k.startswith(_METRIC_PREFIXES)}
    record.update({"method": label, "deployed_from": base["method"], **fields})
    if int(eval_substeps) != 1:
        record["eval_substeps"] = int(eval_substeps)
    if spec.get("evaluate", True):
        summary = evaluate(model, loaded.test, dt=spec["eval"]["dt"], horizon=spec["eval"]["horizon"],
                           substeps=eval_substeps)["summary"]
        record.update({k: v for k, v in summary.items() if k.startswith(("rmse_", "cs_", "dtwd_")) or k == "final_distance"})
    if spec.get("stability"):
        grid = _grid_of(grid_from)
        if grid is None:
            deployed = runs.LoadedRun(loaded.path, loaded.config, model, loaded.train, loaded.test, loaded.metrics)
            grid = {**_stability(deployed, spec["stability"], folder), "stability_npz": str(folder / STABILITY)}
        record.update(grid)
        if isinstance(model, DirectionalDissipation):
            record["stability_stuck_at_rest"] = _held(model, record["stability_npz"])
    runs.write_metrics(folder, record)
    return record


def _held(model, npz: str) -> int:
    """How many of the grid starts saved in ``npz`` the directional term of ``model`` holds at rest."""
    import numpy as np
    import torch

    return int(model.stuck_at_rest(torch.as_tensor(np.load(npz)["starts"], dtype=torch.float64)).sum())


def _measure(base: dict, reference: dict, directional: float, in_metric: bool, norm: str, label: str,
             energy_cap: float | None, speed_scale: float | None, gate_at_rest: float | None, gate_mode: str,
             eval_substeps: int, grid_from: Path | None, energy_floor: float | None, descent_budget: float | None,
             folder: Path) -> dict:
    second, first = runs.load_run(base["train_run"]), runs.load_run(reference["train_run"])
    if second.model.order != 2 or first.model.order != 1:
        raise ValueError(f"deployment needs a second-order base and a first-order reference; got orders "
                         f"{second.model.order} ({base['method']}) and {first.model.order} ({reference['method']})")
    fields = {"reference_method": reference["method"], "reference_run": reference["train_run"],
              "directional": float(directional), "directional_in_metric": bool(in_metric), "directional_norm": norm}
    cap = low = kappa = None
    if energy_cap is not None or energy_floor is not None or descent_budget is not None:
        scale = data_energy(second.model, second.train)
    if energy_cap is not None:
        cap = float(energy_cap) * scale
        fields.update(directional_energy_cap=float(energy_cap), directional_energy_cap_value=cap)
    if energy_floor is not None:
        low = float(energy_floor) * scale
        fields.update(directional_energy_floor=float(energy_floor), directional_energy_floor_value=low)
    if descent_budget is not None:   # κ in units of the data's largest V per the reference's largest potential
        kappa = float(descent_budget) * scale / data_potential(first.model, second.train)
        fields.update(directional_descent_budget=float(descent_budget), directional_descent_budget_value=kappa)
    eps = None
    if speed_scale is not None:
        eps = float(speed_scale) * data_speed(second.train)
        fields.update(directional_speed_scale=float(speed_scale), directional_speed_scale_value=eps)
    if gate_at_rest is not None:
        fields.update(directional_gate_at_rest=float(gate_at_rest), directional_gate_mode=gate_mode)
    model = _directional(second.model, first.model, directional, in_metric, norm, cap, eps, gate_at_rest, gate_mode, low,
                         kappa)
    return _measured(base, second, model, label, folder, fields, eval_substeps, grid_from)


def _measure_floor(base: dict, floor: float, label: str, folder: Path) -> dict:
    first = runs.load_run(base["train_run"])
    if first.model.order != 1:
        raise ValueError(f"a speed floor needs a first-order base; {base['method']} has order {first.model.order}")
    return _measured(base, first, _floored(first.model, floor), label, folder, {"speed_floor": float(floor)})


def deployed_records(records: Sequence[dict], *, base: str, reference: str, label: str, directional: float,
                     in_metric: bool = False, norm: str = "euclidean", energy_cap: float | None = None,
                     speed_scale: float | None = None, gate_at_rest: float | None = None, gate_mode: str = "push",
                     eval_substeps: int = 1, n_jobs: int | None = None,
                     energy_floor: float | None = None, descent_budget: float | None = None,
                     compute: bool = True) -> list[dict]:
    """Records of ``base`` + directional dissipation toward ``reference``, one per (row, rep) where
    both jobs finished (measured once, then read from the cache).

    ``in_metric``: the term inside G⁻¹ (the authors' code; dissipative) or as printed; ``norm``:
    Euclidean (printed) or metric unit vectors (dissipative; see
    :class:`~geods_cli.dynamics.deployed.DirectionalDissipation`); ``energy_cap``: None, or a
    multiple of the training data's largest energy (:func:`data_energy`) above which the term may not
    raise the energy (no blow-up); ``energy_floor``: None, or a multiple of the same below which it may
    not either (a region of attraction of x*: no cycle through it); ``descent_budget``: None, or κ
    in units of the training data's largest energy per the reference's largest potential
    (:func:`data_potential`): the term's power may not exceed κ × the rate at which the reference's
    potential φ₁ falls, so V + κφ₁ is a Lyapunov function of the deployed system; ``speed_scale``:
    None, or a multiple of the training data's median speed (:func:`data_speed`), the ε of the
    smoothed unit vector ẋ/sqrt(|ẋ|² + ε²) (no stiction at rest); ``gate_at_rest``: None, or the
    gate's speed as a multiple of ε: the push along f₁ less its uphill part where a state at rest could
    balance it (``gate_mode="push"``), or the base's
    pull at rest against f₁ capped at half the push (``"pull"``): no equilibrium but x*, needs
    ``speed_scale``; ``eval_substeps``: the evaluation's integrator steps per rollout
    sample (:func:`geods_cli.evaluation.streamlines`; the grid check of the same deployment measured
    with another count is reused). ``n_jobs`` measurements run at
    once (joblib processes; None: one per core, 1: in this process). ``compute`` False: only the
    cached measurements (the others are left out; :func:`geods_cli.lasa.posthoc.measure_all`).
    """
    done = {(r["row"], r["rep"], r["method"]): r for r in records if r.get("status") == "done"}
    tasks: list[tuple[Path, tuple]] = []
    for (row, rep, method), b in done.items():
        if method != base or (row, rep, reference) not in done:
            continue
        ref = done[(row, rep, reference)]
        here = Path(b["train_run"]).parent
        system = (b, ref, directional, in_metric, norm, energy_cap)
        same = {"speed_scale": speed_scale, "gate_at_rest": gate_at_rest, "gate_mode": gate_mode,
                "energy_floor": energy_floor, "descent_budget": descent_budget}
        folder = here / f"deployed-{deploy_key(*system, eval_substeps=eval_substeps, **same)}"
        grid_from = here / f"deployed-{deploy_key(*system, **same)}"  # the same system
        tasks.append((folder, (b, ref, directional, bool(in_metric), norm, label, energy_cap, speed_scale,
                               gate_at_rest, gate_mode, int(eval_substeps), grid_from if grid_from != folder else None,
                               energy_floor, descent_budget)))
    where = "inside G^-1" if in_metric else "with metric unit vectors" if norm == "metric" else "as printed"
    if speed_scale is not None:
        where += f", speed scale {speed_scale:g}x the data's median speed"
    if gate_at_rest is not None:
        what = "no uphill push" if gate_mode == "push" else "the pull against f1 capped"
        where += f", {what} at rest (gate {gate_at_rest:g}x the speed scale)"
    if int(eval_substeps) != 1:
        where += f", evaluated in {int(eval_substeps)} steps per sample"
    if energy_cap is not None:
        where += f", energy cap {energy_cap:g}x the data's"
    if energy_floor is not None:
        where += f", energy floor {energy_floor:g}x the data's"
    if descent_budget is not None:
        where += f", descent budget {descent_budget:g}"
    out = measure_all(tasks, _measure, n_jobs, what=f"deploy ({base} + directional dissipation {where}, lambda "
                                                   f"{directional:g}, toward {reference})", compute=compute)
    return [_with_stiction(r) for r in out if r is not None]


def _with_stiction(record: dict) -> dict:
    """``record`` with ``stability_stuck_at_rest``: how many of its grid starts the directional term's
    friction holds at rest in the exact flow (:meth:`DirectionalDissipation.stuck_at_rest`; failures
    a time-stepping check may miss, since explicit steps creep out of that set at a speed ∝ dt).
    A record written with the count keeps it; one cached without it gets it computed here."""
    if record.get("stability_starts") is None or "stability_stuck_at_rest" in record:
        return record
    return {**record, "stability_stuck_at_rest": _held(deployed_model(record), record["stability_npz"])}


def floored_records(records: Sequence[dict], *, base: str, label: str, floor: float,
                    n_jobs: int | None = None, compute: bool = True) -> list[dict]:
    """Records of the first-order ``base`` jobs with a speed floor ρ = ``floor``, one per finished
    (row, rep) (measured once, then read from the cache); ``n_jobs`` and ``compute`` as in
    :func:`deployed_records`."""
    tasks: list[tuple[Path, tuple]] = []
    for b in records:
        if b.get("status") == "done" and b["method"] == base:
            folder = Path(b["train_run"]).parent / f"deployed-{floor_key(b, floor)}"
            tasks.append((folder, (b, floor, label)))
    out = measure_all(tasks, _measure_floor, n_jobs, what=f"deploy ({base} with speed floor {floor:g})",
                      compute=compute)
    return [r for r in out if r is not None]
