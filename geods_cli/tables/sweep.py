"""Run a list of table jobs through a Hydra launcher (multirun) or inline.

The jobs are written to a plan file (``plan.json``: spec and directory of each job) and swept as
``geods-tables-job --multirun plan=<plan> index=<i,j,...> hydra/launcher=<launcher>``, so the
launcher plugin decides where they run: ``joblib`` (the cores of this machine, default),
``basic`` (one after the other in this process), ``slurm`` (``conf/hydra/launcher/slurm.yaml``,
needs ``pip install hydra-submitit-launcher``) or ``submitit_local`` (the same plugin's local
executor: every job a process of its own, ``sweep.n_jobs`` at a time; the cluster path run on this
machine). Each job is :func:`~geods_cli.tables.jobs.run_job_safe`: a finished job is reused, a
failed one is recorded and retried next time.

Several sweeps may share a jobs folder (two ``geods reproduce`` at once, or a rerun while a
cluster array still runs): a job another process is running is skipped, waited for once this
sweep's other jobs are done, and run here only when that process left it unfinished.

A single job can be run by hand (e.g. to debug one cell)::

    python -m geods_cli.tables.sweep plan=runs/tables/<stamp>/plan.json index=3
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Sequence

from geods_cli.compose import CONF_DIR
from geods_cli.errors import ConfigError
from geods_cli.tables.jobs import ERROR, is_complete, read_record, run_job_safe, wait_until_free, with_loss_regression
from geods_cli.tables.jobspec import JobSpec
from geods_cli.tables.records import JobRecord
from geods_cli.tables.schema import SweepConfig

__all__ = ["write_plan", "launch", "pending"]

JOB_CONFIG = "tables_job"


def write_plan(path: Path, jobs: Sequence[tuple[JobSpec, Path]]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plan = {"jobs": [{"spec": s.to_json(), "dir": str(d)} for s, d in jobs]}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(plan, indent=1, sort_keys=True))
    os.replace(tmp, path)
    return path


def pending(jobs: Sequence[tuple[JobSpec, Path]]) -> list[int]:
    """Indices of the jobs without a finished record."""
    return [i for i, (spec, folder) in enumerate(jobs) if not is_complete(folder, spec.key, spec.recovery.regression_factor)]


def _job_from_plan(plan: str, index: int) -> JobRecord:
    data = json.loads(Path(plan).read_text())
    item = data["jobs"][int(index)]
    return run_job_safe(JobSpec.from_json(item["spec"], f"{plan}, job {index}"), Path(item["dir"]))


def _hydra_task(cfg) -> dict:
    """The Hydra multirun task: one job of the plan (runs in the launcher's worker)."""
    import torch

    torch.set_num_threads(int(cfg.get("threads", 1)))
    rec = _job_from_plan(str(cfg.plan), int(cfg.index))
    status = rec.status
    line = f"[geods tables] job {cfg.index}: {rec.experiment}/{rec.row}/{rec.method}/rep{rec.rep}: {status}"
    if status == "error":
        line += f" ({rec.error})"
    elif status == "locked":
        line += " (another process is running it: waited for after the other jobs)"
    print(line, file=sys.stderr, flush=True)
    return {"status": status}


def _overrides(sweep: SweepConfig, plan: Path, indices: Sequence[int], sweep_dir: Path) -> list[str]:
    out = [
        f"plan={plan}", "index=" + ",".join(str(i) for i in indices), f"hydra/launcher={sweep.launcher}",
        f"hydra.sweep.dir={sweep_dir}", "hydra.sweep.subdir=${hydra.job.num}",
    ]
    if sweep.launcher == "joblib":
        out.append(f"hydra.launcher.n_jobs={sweep.n_jobs}")
    return out + list(sweep.extra)


def launch(jobs: Sequence[tuple[JobSpec, Path]], sweep: SweepConfig, plan_path: Path, sweep_dir: Path) -> list[JobRecord]:
    """Run every unfinished job (none with ``sweep.run=false``); returns the record (or error) of
    every job, in order.

    The jobs another process held (their workers skipped them) are waited for after the rest; those
    it left unfinished without an error (it was killed or interrupted) are run again, until none is
    left (each round only the jobs another process held in the one before)."""
    write_plan(plan_path, jobs)
    todo = pending(jobs) if sweep.run else []
    while todo:
        if sweep.launcher == "inline":
            for i in todo:
                _job_from_plan(str(plan_path), i)
        else:
            size = sweep.n_jobs if sweep.launcher == "submitit_local" and sweep.n_jobs > 0 else len(todo)
            for k in range(0, len(todo), size):  # the local executor starts every job it is given at once
                _hydra_multirun(_overrides(sweep, plan_path, todo[k:k + size], sweep_dir))
        todo = _left_by_others(jobs, todo)
    results = []
    for spec, folder in jobs:
        rec = read_record(folder)
        if rec is not None and rec.key == spec.key and rec.finished:
            results.append(with_loss_regression(rec))
        else:
            err = Path(folder) / ERROR
            msg = err.read_text().splitlines()[0] if err.is_file() else ("did not finish" if sweep.run else "not run")
            results.append(JobRecord.unfinished(spec, "error", folder, msg))
    return results


def _left_by_others(jobs: Sequence[tuple[JobSpec, Path]], ran: Sequence[int]) -> list[int]:
    """Of the jobs ``ran`` just went through, those another process held (this sweep skipped them)
    and left unfinished: each waited for until that process lets go of it. A job this sweep ran
    itself ends finished or with an ``error.txt`` (or the sweep raises), so it is never among them;
    one the other process failed has its ``error.txt`` too."""

    def unfinished(i: int) -> bool:
        spec, folder = jobs[i]
        return not is_complete(folder, spec.key, spec.recovery.regression_factor) and not (Path(folder) / ERROR).is_file()

    waiting = [i for i in ran if unfinished(i)]
    if waiting:
        print(f"[geods tables] waiting for {len(waiting)} jobs another process is running", file=sys.stderr, flush=True)
    for i in waiting:
        wait_until_free(jobs[i][1])
    return [i for i in waiting if unfinished(i)]


def _hydra_multirun(overrides: list[str]) -> None:
    import hydra
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    main = hydra.main(config_path=str(CONF_DIR), config_name=JOB_CONFIG, version_base="1.3")(_hydra_task)
    argv = sys.argv
    sys.argv = ["geods-tables-job", "--multirun", *overrides]
    try:
        main()
    except SystemExit as err:  # Hydra reports a bad sweep (e.g. a launcher plugin not installed) and exits
        if err.code not in (0, None):
            submitit = any(o in ("hydra/launcher=slurm", "hydra/launcher=submitit_local") for o in overrides)
            hint = " (slurm and submitit_local need `pip install hydra-submitit-launcher`)" if submitit else ""
            raise ConfigError(f"the Hydra sweep failed, see the message above{hint}; "
                              "sweep.launcher=inline runs the jobs without Hydra") from None
    finally:
        sys.argv = argv
        if GlobalHydra.instance().is_initialized():
            GlobalHydra.instance().clear()


def _main() -> None:
    """``python -m geods_cli.tables.sweep plan=<plan.json> index=<i> [-m ...]``."""
    import hydra

    hydra.main(config_path=str(CONF_DIR), config_name=JOB_CONFIG, version_base="1.3")(_hydra_task)()


if __name__ == "__main__":
    _main()
