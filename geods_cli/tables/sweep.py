"""Run a list of table jobs through a Hydra launcher (multirun) or inline.

The jobs are written to a plan file (``plan.json``: spec and directory of each job) and swept as
``geods-tables-job --multirun plan=<plan> index=<i,j,...> hydra/launcher=<launcher>``, so the
launcher plugin decides where they run: ``joblib`` (the cores of this machine, default),
``basic`` (one after the other in this process) or ``slurm`` (``conf/hydra/launcher/slurm.yaml``,
needs ``pip install hydra-submitit-launcher``). Each job is :func:`~geods_cli.tables.jobs.run_job_safe`:
a finished job is reused, a failed one is recorded and retried next time.

A single job can be run by hand (e.g. to debug one cell)::

    python -m geods_cli.tables.sweep plan=runs/tables/<stamp>/plan.json index=3
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Sequence

from geods_cli.errors import ConfigError
from geods_cli.tables.jobs import is_complete, read_record, regression_factor, run_job_safe, with_loss_regression
from geods_cli.tables.schema import SweepConfig

__all__ = ["write_plan", "launch", "pending"]

JOB_CONFIG = "tables_job"


def write_plan(path: Path, jobs: Sequence[tuple[dict, Path]]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plan = {"jobs": [{"spec": s, "dir": str(d)} for s, d in jobs]}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(plan, indent=1, sort_keys=True))
    os.replace(tmp, path)
    return path


def pending(jobs: Sequence[tuple[dict, Path]]) -> list[int]:
    """Indices of the jobs without a finished record."""
    return [i for i, (spec, folder) in enumerate(jobs) if not is_complete(folder, spec["key"], regression_factor(spec))]


def _job_from_plan(plan: str, index: int) -> dict:
    data = json.loads(Path(plan).read_text())
    item = data["jobs"][int(index)]
    return run_job_safe(item["spec"], Path(item["dir"]))


def _hydra_task(cfg) -> dict:
    """The Hydra multirun task: one job of the plan (runs in the launcher's worker)."""
    import torch

    torch.set_num_threads(int(cfg.get("threads", 1)))
    rec = _job_from_plan(str(cfg.plan), int(cfg.index))
    status = rec.get("status")
    line = f"[geods tables] job {cfg.index}: {rec.get('experiment')}/{rec.get('row')}/{rec.get('method')}/rep{rec.get('rep')}: {status}"
    if status == "error":
        line += f" ({rec.get('error')})"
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


def launch(jobs: Sequence[tuple[dict, Path]], sweep: SweepConfig, plan_path: Path, sweep_dir: Path) -> list[dict]:
    """Run every unfinished job (none with ``sweep.run=false``); returns the record (or error) of
    every job, in order."""
    write_plan(plan_path, jobs)
    todo = pending(jobs) if sweep.run else []
    if todo:
        if sweep.launcher == "inline":
            for i in todo:
                _job_from_plan(str(plan_path), i)
        else:
            _hydra_multirun(_overrides(sweep, plan_path, todo, sweep_dir))
    results = []
    for spec, folder in jobs:
        rec = read_record(folder)
        if rec is not None and rec.get("key") == spec["key"] and rec.get("status") in ("done", "diverged"):
            results.append(with_loss_regression(rec))
        else:
            err = Path(folder) / "error.txt"
            msg = err.read_text().splitlines()[0] if err.is_file() else ("did not finish" if sweep.run else "not run")
            results.append({"status": "error", "key": spec["key"], "experiment": spec["experiment"], "row": spec["row"],
                            "method": spec["method"], "rep": spec["rep"], "error": msg, "dir": str(folder)})
    return results


def _hydra_multirun(overrides: list[str]) -> None:
    import hydra
    from hydra.core.global_hydra import GlobalHydra

    from geods_cli.cli import CONF_DIR

    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    main = hydra.main(config_path=str(CONF_DIR), config_name=JOB_CONFIG, version_base="1.3")(_hydra_task)
    argv = sys.argv
    sys.argv = ["geods-tables-job", "--multirun", *overrides]
    try:
        main()
    except SystemExit as err:  # Hydra reports a bad sweep (e.g. a launcher plugin not installed) and exits
        if err.code not in (0, None):
            hint = " (the slurm launcher needs `pip install hydra-submitit-launcher`)" if "launcher=slurm" in " ".join(overrides) else ""
            raise ConfigError(f"the Hydra sweep failed, see the message above{hint}; "
                              "sweep.launcher=inline runs the jobs without Hydra") from None
    finally:
        sys.argv = argv
        if GlobalHydra.instance().is_initialized():
            GlobalHydra.instance().clear()


def _main() -> None:
    """``python -m geods_cli.tables.sweep plan=<plan.json> index=<i> [-m ...]``."""
    import hydra

    from geods_cli.cli import CONF_DIR

    hydra.main(config_path=str(CONF_DIR), config_name=JOB_CONFIG, version_base="1.3")(_hydra_task)()


if __name__ == "__main__":
    _main()
