"""``geods reproduce``: the paper's tables (evaluation, training, ablation) and the LASA benchmark
(``tables=[lasa]``, the ``geods lasa`` command) under ``runs/tables/<stamp>[_<name>]/``.

This task sits above both :mod:`geods_cli.tables` (jobs, sweeps, the arm tables) and
:mod:`geods_cli.lasa` (the LASA rows, deployed columns, table and figures).

1. compose every job of the experiments (``conf/protocols/*.yaml``) and generate the datasets;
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
from geods_cli.lasa.columns import measured_records, summary_checks
from geods_cli.lasa.experiment import lasa_experiment, to_mm
from geods_cli.lasa.figures import write_figures
from geods_cli.lasa.posthoc import pending
from geods_cli.lasa.table import lasa_table, stability_note
from geods_cli.tables import builders as B
from geods_cli.tables.experiment import (compose_train, describe_repetitions, ensure_datasets, experiment_jobs,
                                         table_methods)
from geods_cli.tables.jobs import with_loss_regression
from geods_cli.tables.jobspec import JobSpec
from geods_cli.tables.records import JobRecord
from geods_cli.tables.schema import ReproduceConfig, check_reproduce
from geods_cli.tables.sweep import launch

__all__ = ["run_reproduce", "write_jobs_csv", "collect_errors"]


def write_jobs_csv(records: Sequence[JobRecord], path: Path) -> Path:
    """Every record's ``metrics.json`` fields, a row each (columns: each record's fields in name order, the
    first record's first)."""
    rows = [dict(sorted(r.to_json().items())) for r in records]
    keys = list(dict.fromkeys(k for row in rows for k in row))
    with Path(path).open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else row[k]) for k in keys})
    return Path(path)


def collect_errors(records: Sequence[JobRecord], out_dir: Path) -> list[JobRecord]:
    errors = [r for r in records if r.status == "error"]
    if errors:
        lines = ["# Jobs that did not finish", "", "Rerun the same command to retry them (finished jobs are reused).", ""]
        lines += [f"- {r.experiment}/{r.row}/{r.method}/rep{r.rep}: {r.error} (`{r.dir}`)" for r in errors]
        (Path(out_dir) / "errors.md").write_text("\n".join(lines) + "\n")
    return errors


def run_reproduce(cfg: ReproduceConfig) -> Path:
    check_reproduce(cfg)
    t0 = time.perf_counter()
    out = runs.start_run("tables", to_dict(cfg), cfg.out_dir, cfg.name, None)
    log = runs.log
    jobs_root = Path(cfg.jobs_dir)
    wanted = set(cfg.tables)
    jobs: list[tuple[JobSpec, Path]] = []
    eval_jobs, abl_jobs = [], []
    if wanted & {"evaluation", "training"}:
        eval_jobs = experiment_jobs(cfg.evaluation, jobs_root, cfg.data_root)
        jobs += eval_jobs
    if "ablation" in wanted:
        abl_jobs = experiment_jobs(cfg.ablation, jobs_root, cfg.data_root)
        jobs += abl_jobs
    lasa_jobs, shapes = [], []
    if "lasa" in wanted:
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
    summary: dict = {"profile": cfg.profile, "jobs": len(records), "jobs_failed": sum(r.status == "error" for r in records)}
    tables = []
    if "evaluation" in wanted:
        t = B.evaluation_table(eval_records, rows=_row_datasets(eval_jobs), methods=table_methods(cfg.evaluation),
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
        tables.append(B.training_table(eval_records, timing, machine, methods=table_methods(cfg.evaluation)))
    if "ablation" in wanted:
        tables.append(B.ablation_table(abl_records, layers=cfg.ablation.grid.layers, widths=cfg.ablation.grid.widths))
    if "lasa" in wanted:
        workers = cfg.sweep.n_jobs  # the post-sweep measurements use as many processes as the sweep
        measure = bool(cfg.sweep.measure)  # sweep.measure=false: the post-sweep measurements from the cache only
        lasa_records = measured_records(lasa_records, cfg.lasa, workers, measure)
        for what, left, of in pending():
            print(f"[geods reproduce] sweep.measure=false: {what}: {left} of {of} not measured yet, left out of the "
                  "table (rerun without sweep.measure=false to measure them)", file=sys.stderr)
        t = lasa_table([to_mm(with_loss_regression(r)) for r in lasa_records], shapes, methods=table_methods(cfg.lasa),
                       stability_note=stability_note(cfg.lasa))
        tables.append(t)
        summary.update(summary_checks(t.rows))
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
            try:
                write_figures(lasa_records, shapes, table_methods(cfg.lasa), cfg.figure_rep, out / runs.FIGURES / "lasa")
            except Exception as err:  # noqa: BLE001 - a figure must not lose the tables
                log.warning("LASA figures failed: %s", err)
    write_jobs_csv(records, out / "jobs.csv")
    summary.update(_sweep_time(records, out))
    if cfg.docs_dir:
        _results_pages(tables, cfg, machine, out)
    if "obstacles" in wanted:
        summary["obstacles_run"] = str(_obstacles_table(cfg, out))
    if "lasa_defaults" in wanted:
        summary.update(_lasa_defaults_table(cfg, out, machine))
    if "robot" in wanted:
        summary.update(_robot_table(cfg, out, machine))
    if "grid_check" in wanted:
        summary.update(_grid_check_table(cfg, out, machine))
    for r in records:
        if r.finished and r.diverged:
            summary.setdefault("diverged_jobs", []).append(f"{r.experiment}/{r.row}/{r.method}/rep{r.rep}: {r.status}")
        if r.status == "done" and B.regressed(r):
            summary.setdefault("regressed_jobs", []).append(
                f"{r.experiment}/{r.row}/{r.method}/rep{r.rep}: loss {r.loss_regression:.3g} x its lowest")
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


def _sweep_time(records: Sequence[JobRecord], out: Path) -> dict:
    """``sweep_time.md``: the sweep's job seconds, its longest job and what N workers would take
    (:mod:`geods_cli.tables.critical_path`), from the records that carry their job's seconds."""
    from geods_cli.tables.critical_path import estimates, markdown

    timed = {f"{r.experiment}/{r.row}/{r.method}/rep{r.rep}": r.job_seconds for r in records
             if r.finished and r.job_seconds is not None}
    est = estimates(timed)
    note = (f"From the {est['jobs']} of {len(records)} jobs that recorded their seconds (the jobs of this sweep; "
            "a cached job keeps the seconds of the run that finished it, on its machine). Post-sweep measurements "
            "(the LASA table's deployed columns) and the tables outside the sweep come on top.\n")
    (out / "sweep_time.md").write_text(markdown(est) + "\n" + note)
    return {"sweep_job_seconds": est["total"], "sweep_longest_job_seconds": est["longest"],
            "sweep_longest_job": est["longest_job"]}


def _row_datasets(jobs: Sequence[tuple[JobSpec, Path]]) -> dict[str, str]:
    out: dict[str, str] = {}
    for spec, _ in jobs:
        out.setdefault(spec.row, spec.train["dataset"])
    return out


def _eval_checks(rows: list[dict]) -> dict:
    """The evaluation table's checks: rows whose DTWD (paper_code) is within the published mean + 1 std."""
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


PAGE_TITLES = {"evaluation": "Evaluation", "training": "Training", "ablation": "Ablation", "lasa": "LASA"}


def _obstacles_table(cfg: ReproduceConfig, out: Path) -> Path:
    """The obstacle suite (``geods obstacles suite=all``) over a learned arm2_demo1 first order
    (``obstacles.arm2_run``, or one trained now), its scenario table copied into ``out``; with
    ``docs_dir`` its results page. Returns the obstacles run directory."""
    from geods_cli.compose import compose, compose_typed
    from geods_cli.config import TrainConfig
    from geods_cli.obstacles.task import results_page, run_obstacles_task
    from geods_cli.results_page import command_line
    from geods_cli.tasks import run_train

    o = cfg.obstacles
    arm2 = o.arm2_run or str(run_train(compose_typed(
        TrainConfig, "train", ["dataset=arm2_demo1", "model=first_order", "name=obstacles", *o.train])))
    run_dir = run_obstacles_task(compose("obstacles", [*o.overrides, "suite=all", f"arm2_run={arm2}"]))
    for name in ("scenarios.md", "scenarios.csv", "scenarios.tex"):
        if (run_dir / name).is_file():
            (out / f"obstacles_{name}").write_text((run_dir / name).read_text())
    if cfg.docs_dir:
        runs.log.info("wrote %s", results_page(run_dir, Path(cfg.docs_dir), command_line("geods reproduce (from Python)")))
    return run_dir


def _lasa_defaults_table(cfg: ReproduceConfig, out: Path, machine: dict) -> dict:
    """Every LASA shape trained and evaluated with the default options
    (:func:`geods_cli.lasa.defaults.run_defaults`), the table in ``out/lasa_defaults/``; with
    ``docs_dir`` its results page. Returns the summary's counts."""
    from geods_cli.lasa.defaults import run_defaults
    from geods_cli.results_page import command_line, machine_line, write_results_page

    folder, rows = run_defaults(cfg.lasa_defaults, out / "lasa_defaults")
    if cfg.docs_dir:
        page = write_results_page(Path(cfg.docs_dir), "lasa_defaults", "LASA with default options",
                                  command_line("geods reproduce (from Python)"), machine_line(machine),
                                  [(f"First order, seed {cfg.lasa_defaults.seed}, default options",
                                    (folder / "lasa_defaults.md").read_text(encoding="utf-8"))], run_dir=folder)
        runs.log.info("wrote %s", page)
    return {"lasa_defaults_shapes": len(rows),
            "lasa_defaults_all_reached_deployed": sum(r["check_reached_deployed"] == 1.0 for r in rows)}


def _robot_table(cfg: ReproduceConfig, out: Path, machine: dict) -> dict:
    """The robot table (:mod:`geods_cli.tables.robot`): ``geods simulate`` of the controllers and
    scenarios of ``cfg.robot`` on the franka_demos train runs (given or trained now), or the
    simulate runs given; ``robot.{md,tex,csv}`` (and ``robot_scenarios.csv``, ``figures/robot.*``)
    in ``out``; with ``docs_dir`` its results page. Returns the summary's entries."""
    from geods_cli.results_page import command_line, machine_line
    from geods_cli.tables.robot import results_page, robot_table, simulate_runs

    sims = simulate_runs(cfg.robot)
    runs.setup_logging(out)  # each train / simulate run re-pointed the log to its own folder
    robot_table(sims, out, figures=cfg.figures)
    if cfg.docs_dir:
        page = results_page(out, Path(cfg.docs_dir), command_line("geods reproduce (from Python)"), machine_line(machine))
        runs.log.info("wrote %s", page)
    return {"robot_simulate_runs": [str(s) for s in sims]}


def _grid_check_table(cfg: ReproduceConfig, out: Path, machine: dict) -> dict:
    """The grid check against its reference on every LASA shape
    (:func:`geods_cli.lasa.grid_agreement.run_grid_check`; trainings and checks cached under
    ``jobs_dir/grid_check/``), the table in ``out/grid_check/``; with ``docs_dir`` its results page.
    Returns the summary's counts."""
    from geods_cli.lasa.grid_agreement import reference_note, run_grid_check, shape_row, summary_rows
    from geods_cli.results_page import command_line, machine_line, write_results_page

    g = cfg.grid_check
    folder, results, settings = run_grid_check(g, cfg.lasa.stability, Path(cfg.jobs_dir), out / "grid_check")
    runs.setup_logging(out)
    if cfg.docs_dir and results:
        page = write_results_page(Path(cfg.docs_dir), "grid_check", "Grid check against a reference",
                                  command_line("geods reproduce (from Python)"), machine_line(machine),
                                  [("The reference", reference_note(g)),
                                   (f"LASA, seed {g.seed}, train=fast: new and fixed-step check against the reference",
                                    (folder / "grid_check.md").read_text(encoding="utf-8"))], run_dir=folder)
        runs.log.info("wrote %s", page)
    summary = summary_rows([shape_row(c) for c in results])
    return {"grid_check_shapes": len({c.shape for c in results}),
            "grid_check_new_vs_reference": sum(s["new_vs_reference"] for s in summary),
            "grid_check_fixed_vs_reference": sum(s["fixed_vs_reference"] for s in summary)}


def _results_pages(tables, cfg: ReproduceConfig, machine: dict, out: Path) -> None:
    """Rewrite ``<docs_dir>/<table>.md`` for each table built (:mod:`geods_cli.results_page`)."""
    from geods_cli.results_page import command_line, machine_line, write_results_page

    command = command_line("geods reproduce (from Python)")
    for t in tables:
        sections = [(t.title, t.markdown)] + ([("Notes", "\n".join(f"- {n}" for n in t.notes))] if t.notes else [])
        figures = sorted((out / runs.FIGURES).glob(f"{t.name}*.png"))
        if t.name == "lasa":
            figures = sorted((out / runs.FIGURES / "lasa").glob("overview_*.png"))
        page = write_results_page(Path(cfg.docs_dir), t.name, PAGE_TITLES.get(t.name, t.name), command,
                                  machine_line(machine), sections, figures, run_dir=out)
        runs.log.info("wrote %s", page)

