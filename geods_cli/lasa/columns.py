"""The LASA table's columns beyond the trained methods, measured after the sweep from its records.

:func:`measured_records` adds the deployed columns' records (:mod:`geods_cli.lasa.deploy`) and the
grid follow-ups' fields (:mod:`geods_cli.lasa.followup`); :func:`summary_checks` turns the table's
summary rows into ``metrics.json`` keys. A measurement that fails is logged and reported in one
line, and the table shows its column missing: it never loses the trained columns.
"""

from __future__ import annotations

import sys

from geods_cli import runs
from geods_cli.lasa import deploy as DP
from geods_cli.lasa.followup import followup_records
from geods_cli.tables.records import JobRecord
from geods_cli.tables.schema import ExperimentConfig

__all__ = ["measured_records", "summary_checks"]


def _deployed(records: list[JobRecord], exp: ExperimentConfig, n_jobs: int | None, compute: bool) -> list[JobRecord]:
    """Records of the deployment columns; none when disabled. ``compute`` False: the cached measurements only."""
    out: list[JobRecord] = []
    sf, d = exp.speed_floor, exp.deploy
    columns = []
    if sf.enabled:
        columns.append((sf.label, lambda: DP.floored_records(records, base=sf.base, label=sf.label, floor=sf.rho,
                                                             n_jobs=n_jobs, compute=compute)))
    if d.enabled:
        columns.append((d.label, lambda: DP.deployed_records(records, base=d.base, reference=d.reference, label=d.label,
                                                             spec=d.directional, eval_substeps=d.eval_substeps,
                                                             n_jobs=n_jobs, compute=compute)))
    for label, measure in columns:
        try:
            out += measure()
        except Exception as err:  # noqa: BLE001 - a failed measurement must not lose the trained columns
            runs.log.warning("deployment column %s failed: %s", label, err)
            print(f"[geods reproduce] the {label} column failed ({err}); the table shows it missing", file=sys.stderr)
    return out


def _followup(records: list[JobRecord], exp: ExperimentConfig, n_jobs: int | None, compute: bool) -> list[JobRecord]:
    """``records`` with the grid follow-ups' fields: the failed starts to a longer horizon
    (``followup``), with a finer step (``refine``) and through the model's exact flow (``exact``);
    ``compute`` False: the cached re-runs only."""
    f, rf = exp.followup, exp.refine
    passes = []
    if f.horizon is not None:
        passes.append((f"to {f.horizon:g} s", dict(horizon=f.horizon, methods=f.methods)))
    if rf.dt is not None:
        passes.append((f"at dt {rf.dt:g} s", dict(dt=rf.dt, methods=rf.methods)))
    if exp.exact.methods:
        passes.append(("in the exact flow", dict(exact=True, methods=exp.exact.methods)))
    for what, kwargs in passes:
        try:
            records = followup_records(records, n_jobs=n_jobs, compute=compute, **kwargs)
        except Exception as err:  # noqa: BLE001 - a failed follow-up must not lose the table
            runs.log.warning("stability follow-up %s failed: %s", what, err)
            print(f"[geods reproduce] the stability follow-up {what} failed ({err}); the table omits it",
                  file=sys.stderr)
    return records


def measured_records(records: list[JobRecord], exp: ExperimentConfig, n_jobs: int | None = None,
                     compute: bool = True) -> list[JobRecord]:
    """The sweep's ``records`` plus the deployed columns' records, all with the follow-ups' fields."""
    return _followup(records + _deployed(records, exp, n_jobs, compute), exp, n_jobs, compute)


def summary_checks(rows: list[dict]) -> dict:
    """``metrics.json`` keys from the LASA table's summary rows: wins, mean ranks, failed grid starts."""
    out = {}
    for r in rows:
        if r["shape"] != "summary":
            continue
        if r["metric"] == "dtwd_wins":
            out[f"lasa_{r['method']}_dtwd_wins"] = r["mean"]
        elif r["metric"] == "dtwd_mean_rank":
            out[f"lasa_{r['method']}_dtwd_mean_rank"] = r["mean"]
        elif r["metric"] == "unstable_starts":
            out[f"lasa_{r['method']}_unstable_starts"] = r["stability_failed"]
            out[f"lasa_{r['method']}_grid_starts"] = r["stability_starts"]
            if r.get("stability_followup_failed") is not None:
                out[f"lasa_{r['method']}_unstable_starts_at_{r['stability_followup_horizon']:g}s"] = r["stability_followup_failed"]
            if r.get("stability_refined_failed") is not None:
                out[f"lasa_{r['method']}_unstable_starts_at_dt_{r['stability_refined_dt']:g}"] = r["stability_refined_failed"]
            if r.get("stability_exact_failed") is not None:
                out[f"lasa_{r['method']}_unstable_starts_in_exact_flow"] = r["stability_exact_failed"]
            if r.get("stability_stuck_at_rest") is not None:
                out[f"lasa_{r['method']}_starts_held_at_rest"] = r["stability_stuck_at_rest"]
    return out
