"""``geods reproduce``: the paper's tables (evaluation, training, ablation) and the LASA benchmark
(``tables=[lasa]``, the ``geods lasa`` command) under ``runs/tables/<stamp>[_<name>]/``.

1. compose every job of the experiments (``conf/protocol/*.yaml``) and generate the datasets;
2. run the unfinished jobs through the Hydra launcher (joblib by default; finished jobs under
   ``jobs_dir`` are reused, so an interrupted reproduction continues where it stopped);
3. time the methods side by side in this process (training table);
4. write Markdown, LaTeX and CSV per table, the figures, ``jobs.csv`` (every job's record) and
   ``metrics.json`` (counts and checks).

The output folder (``runs/tables/<stamp>[_<name>]``)::

    evaluation.{md,tex,csv}   training.{md,tex,csv}   ablation.{md,tex,csv}   lasa.{md,tex,csv}
    figures/evaluation_{dtwd,rmse}.{png,pdf}   figures/ablation.{png,pdf}
    figures/lasa/<Shape>.{png,pdf}   figures/lasa/overview_<method>.{png,pdf}
    jobs.csv   timing.json   machine.json   plan.json   config.yaml   provenance.json   log.txt
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path
from typing import Sequence

from geods_cli import runs
from geods_cli.config import to_dict
from geods_cli.errors import RunError
from geods_cli.tables import builders as B
from geods_cli.tables.experiment import compose_train, describe_repetitions, ensure_datasets, experiment_jobs
from geods_cli.tables.jobs import with_loss_regression
from geods_cli.tables.schema import ReproduceConfig, check_reproduce
from geods_cli.tables.sweep import launch

__all__ = ["run_reproduce", "write_jobs_csv", "collect_errors"]


def write_jobs_csv(records: Sequence[dict], path: Path) -> Path:
    keys: list[str] = []
    for r in records:
        keys += [k for k in r if k not in keys]
    with Path(path).open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in records:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
    return Path(path)


def collect_errors(records: Sequence[dict], out_dir: Path) -> list[dict]:
    errors = [r for r in records if r.get("status") == "error"]
    if errors:
        lines = ["# Jobs that did not finish", "", "Rerun the same command to retry them (finished jobs are reused).", ""]
        lines += [f"- {r['experiment']}/{r['row']}/{r['method']}/rep{r['rep']}: {r.get('error')} (`{r.get('dir')}`)" for r in errors]
        (Path(out_dir) / "errors.md").write_text("\n".join(lines) + "\n")
    return errors


def run_reproduce(cfg: ReproduceConfig) -> Path:
    check_reproduce(cfg)
    t0 = time.perf_counter()
    out = runs.start_run("tables", to_dict(cfg), cfg.out_dir, cfg.name, None)
    log = runs.log
    jobs_root = Path(cfg.jobs_dir)
    wanted = set(cfg.tables)
    jobs: list[tuple[dict, Path]] = []
    eval_jobs, abl_jobs = [], []
    if wanted & {"evaluation", "training"}:
        eval_jobs = experiment_jobs(cfg.evaluation, jobs_root, cfg.data_root)
        jobs += eval_jobs
    if "ablation" in wanted:
        abl_jobs = experiment_jobs(cfg.ablation, jobs_root, cfg.data_root)
        jobs += abl_jobs
    lasa_jobs, shapes = [], []
    if "lasa" in wanted:
        from geods_cli.tables.lasa import lasa_experiment

        lexp, shapes, info = lasa_experiment(cfg.lasa, cfg.data_root)
        lasa_jobs = experiment_jobs(lexp, jobs_root, cfg.data_root, row_info=info)
        jobs += lasa_jobs
    for folder in ensure_datasets(jobs):
        log.info("generated %s", folder)
    log.info("%d jobs (%d evaluation, %d ablation, %d lasa) under %s", len(jobs), len(eval_jobs), len(abl_jobs),
             len(lasa_jobs), jobs_root)
    print(f"[geods reproduce] {len(jobs)} jobs under {jobs_root}; outputs in {out}", file=sys.stderr, flush=True)
    records = launch(jobs, cfg.sweep, out / "plan.json", out / "hydra")
    n_e, n_a = len(eval_jobs), len(abl_jobs)
    eval_records, abl_records, lasa_records = records[:n_e], records[n_e:n_e + n_a], records[n_e + n_a:]
    runs.setup_logging(out)  # the jobs (inline/basic launcher) re-pointed the log

    machine = _machine(cfg)
    (out / "machine.json").write_text(json.dumps(machine, indent=2))
    summary: dict = {"profile": cfg.profile, "jobs": len(records), "jobs_failed": sum(r["status"] == "error" for r in records)}
    tables = []
    if "evaluation" in wanted:
        t = B.evaluation_table(eval_records, rows=_row_datasets(eval_jobs), methods=_methods(cfg.evaluation),
                               protocol=describe_repetitions(cfg.evaluation))
        tables.append(t)
        summary.update(_eval_checks(t.rows))
    if "training" in wanted:
        timing = {}
        if cfg.training.enabled:
            try:
                timing = _timing(cfg)
            except Exception as err:  # noqa: BLE001 - the measurement must not lose the tables
                log.warning("side-by-side timing failed: %s", err)
                print(f"[geods reproduce] side-by-side timing failed ({err}); the training table has no ratios",
                      file=sys.stderr)
            (out / "timing.json").write_text(json.dumps(timing, indent=2))
            from geods_cli.tables.timing import ratios

            for m, r in ratios(timing).items():
                summary[f"ef_time_ratio_{m}"] = r
        tables.append(B.training_table(eval_records, timing, machine, methods=_methods(cfg.evaluation)))
    if "ablation" in wanted:
        tables.append(B.ablation_table(abl_records, layers=cfg.ablation.grid.layers, widths=cfg.ablation.grid.widths))
    if "lasa" in wanted:
        from geods_cli.tables.lasa import to_mm

        from geods_cli.tables.lasa import stability_note

        workers = cfg.sweep.n_jobs  # the post-sweep measurements use as many processes as the sweep
        measure = bool(cfg.sweep.measure)  # sweep.measure=false: the post-sweep measurements from the cache only
        lasa_records = _followup(lasa_records + _deployed(lasa_records, cfg.lasa, workers, measure), cfg.lasa, workers,
                                 measure)
        from geods_cli.tables.posthoc import pending

        for what, left, of in pending():
            print(f"[geods reproduce] sweep.measure=false: {what}: {left} of {of} not measured yet, left out of the "
                  "table (rerun without sweep.measure=false to measure them)", file=sys.stderr)
        t = B.lasa_table([to_mm(with_loss_regression(r)) for r in lasa_records], shapes, methods=_methods(cfg.lasa),
                         stability_note=stability_note(cfg.lasa))
        tables.append(t)
        summary.update(_lasa_checks(t.rows, _methods(cfg.lasa)))
    numerics = B.numerics_counts(records)
    summary["job_numerics"] = json.dumps(numerics)
    note = B.numerics_note(numerics)
    for t in tables:
        if note:
            t.markdown = t.markdown.rstrip("\n") + "\n\n" + note + "\n"
        B.write_table(t, out)
    if cfg.figures:
        _figures(tables, out)
        if "lasa" in wanted:
            from geods_cli.tables import lasa as L

            try:
                L.figures(lasa_records, shapes, _methods(cfg.lasa), cfg.figure_rep, out / runs.FIGURES / "lasa")
            except Exception as err:  # noqa: BLE001 - a figure must not lose the tables
                log.warning("LASA figures failed: %s", err)
    write_jobs_csv(records, out / "jobs.csv")
    for r in records:
        if r.get("status") in ("done", "diverged") and r.get("diverged"):
            summary.setdefault("diverged_jobs", []).append(f"{r['experiment']}/{r['row']}/{r['method']}/rep{r['rep']}: {r['status']}")
        if r.get("status") == "done" and B.regressed(r):
            summary.setdefault("regressed_jobs", []).append(
                f"{r['experiment']}/{r['row']}/{r['method']}/rep{r['rep']}: loss {r['loss_regression']:.3g} x its lowest")
    summary["seconds"] = time.perf_counter() - t0
    runs.write_metrics(out, {k: (json.dumps(v) if isinstance(v, list) else v) for k, v in summary.items()})
    for t in tables:
        print(t.markdown)
    if summary.get("regressed_jobs"):
        print(f"[geods reproduce] {len(summary['regressed_jobs'])} trainings ended more than {B.REGRESSION_FACTOR:g} x above "
              "the lowest loss of their run and were not retried (↑ in the tables; recovery.regression_factor="
              f"{B.REGRESSION_FACTOR:g}, the default, retries them; train.keep_best=true keeps the lowest-loss iterate): "
              + "; ".join(summary["regressed_jobs"]), file=sys.stderr)
    if len(numerics) > 1:
        print(f"[geods reproduce] the tables' trainings ran under {len(numerics)} different numerics ("
              + "; ".join(f"{v}: {k}" for k, v in numerics.items()) + "): cached jobs from another machine or thread "
              "count give their own numbers, not this machine's (jobs_dir=<a new folder> retrains them here)",
              file=sys.stderr)
    errors = collect_errors(records, out)
    if errors and not cfg.sweep.run:
        print(f"[geods reproduce] sweep.run=false: {len(errors)} of {len(records)} jobs not finished yet, marked "
              f"missing in the tables in {out}", file=sys.stderr)
    elif errors:
        raise RunError(f"{len(errors)} of {len(records)} jobs did not finish (see {out / 'errors.md'}); the tables in {out} "
                       "mark them missing; rerun the same command to retry them, finished jobs are reused")
    return out


def _methods(exp) -> list[str]:
    """The table's method columns: the trained methods selected, then the deployed ones (if any)."""
    out = [m for m in exp.methods if not exp.only_methods or m in exp.only_methods]
    trained = list(out)
    sf, d = exp.speed_floor, exp.deploy
    if sf.enabled and sf.base in trained:
        out.append(sf.label)
    if d.enabled and d.base in trained and d.reference in trained:
        out.append(d.label)
    return out


def _deployed(records: list[dict], exp, n_jobs: int | None = None, compute: bool = True) -> list[dict]:
    """Records of the deployment columns (see :mod:`geods_cli.tables.deploy`); none when disabled.
    ``compute`` False: the cached measurements only."""
    from geods_cli.tables import deploy as DP

    out: list[dict] = []
    sf, d = exp.speed_floor, exp.deploy
    columns = []
    if sf.enabled:
        columns.append((sf.label, lambda: DP.floored_records(records, base=sf.base, label=sf.label, floor=sf.floor,
                                                             n_jobs=n_jobs, compute=compute)))
    if d.enabled:
        columns.append((d.label, lambda: DP.deployed_records(records, base=d.base, reference=d.reference, label=d.label,
                                                             directional=d.directional, in_metric=d.in_metric, norm=d.norm,
                                                             energy_cap=d.energy_cap, energy_floor=d.energy_floor,
                                                             descent_budget=d.descent_budget,
                                                             speed_scale=d.speed_scale,
                                                             gate_at_rest=d.gate_at_rest, gate_mode=d.gate_mode,
                                                             eval_substeps=d.eval_substeps,
                                                             n_jobs=n_jobs, compute=compute)))
    for label, measure in columns:
        try:
            out += measure()
        except Exception as err:  # noqa: BLE001 - a failed measurement must not lose the trained columns
            runs.log.warning("deployment column %s failed: %s", label, err)
            print(f"[geods reproduce] the {label} column failed ({err}); the table shows it missing", file=sys.stderr)
    return out


def _followup(records: list[dict], exp, n_jobs: int | None = None, compute: bool = True) -> list[dict]:
    """``records`` with the grid follow-ups' fields: the failed starts to a longer horizon
    (``followup``), with a finer step (``refine``) and through the model's exact flow (``exact``; see
    :mod:`geods_cli.tables.followup`); ``compute`` False: the cached re-runs only."""
    from geods_cli.tables.followup import followup_records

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


def _row_datasets(jobs) -> dict[str, str]:
    out: dict[str, str] = {}
    for spec, _ in jobs:
        out.setdefault(spec["row"], spec["train"]["dataset"])
    return out


def _eval_checks(rows: list[dict]) -> dict:
    """Done-means checks of issue 3: DTWD (paper_code) within published mean + 1 std."""
    out = {}
    for method in dict.fromkeys(r["method"] for r in rows):  # every method with a published column
        sel = [r for r in rows if r["method"] == method and r["metric"] == "dtwd" and r["convention"] == "paper_code"
               and r["within_published"] != ""]
        if sel:
            out[f"{method}_dtwd_rows_within_published"] = sum(bool(r["within_published"]) for r in sel)
            out[f"{method}_dtwd_rows_compared"] = len(sel)
    out["diverged_runs"] = sum(int(r["diverged"]) for r in rows if r["metric"] == "dtwd" and r["convention"] == "paper_code")
    out["excluded_runs"] = sum(int(r["excluded"]) for r in rows if r["metric"] == "dtwd" and r["convention"] == "paper_code")
    out["regressed_runs"] = sum(int(r.get("regressed") or 0) for r in rows
                                if r["metric"] == "dtwd" and r["convention"] == "paper_code")
    return out


def _lasa_checks(rows: list[dict], methods: list[str]) -> dict:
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


def _machine(cfg: ReproduceConfig) -> dict:
    from geods_cli.tables.timing import describe_machine

    threads = None
    for ov in cfg.evaluation.common:
        if ov.startswith("train.threads="):
            threads = ov.split("=", 1)[1]
    n_jobs = cfg.sweep.n_jobs if cfg.sweep.launcher == "joblib" else (1 if cfg.sweep.launcher in ("basic", "inline") else cfg.sweep.launcher)
    return describe_machine(n_jobs=n_jobs, threads_per_job=threads)


def _timing(cfg: ReproduceConfig) -> dict:
    from geods_cli.tables.timing import side_by_side

    tc = cfg.training
    methods = tc.methods or cfg.evaluation.methods
    configs = {m: compose_train([*tc.common, f"dataset={tc.dataset}", *ov, f"data.root={cfg.data_root}"], f"timing, {m}")
               for m, ov in methods.items()}
    return side_by_side(configs, steps=tc.steps, rounds=tc.rounds, warmup=tc.warmup, threads=tc.threads)


def _figures(tables, out: Path) -> None:
    from geods_cli.tables import figures as F

    for t in tables:
        try:
            if t.name == "evaluation":
                F.evaluation_bars(t.rows, out / runs.FIGURES, "dtwd")
                F.evaluation_bars(t.rows, out / runs.FIGURES, "rmse")
            elif t.name == "ablation":
                F.ablation_heatmaps(t.rows, out / runs.FIGURES,
                                    layers=tuple(sorted({r["layers"] for r in t.rows})),
                                    widths=tuple(sorted({r["width"] for r in t.rows})))
        except Exception as err:  # noqa: BLE001 - a figure must not lose the tables
            runs.log.warning("figure for %s failed: %s", t.name, err)
