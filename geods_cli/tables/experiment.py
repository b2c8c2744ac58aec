"""From an experiment config to its list of jobs (spec + deterministic directory).

Each cell's ``geods train`` config is composed from ``conf/train.yaml`` with the overrides
``common + row + method + [data.root=…]`` and then ``seed = split seed = seed_offset + rep``:
exactly what ``geods train <overrides> seed=<rep>`` would run. With ``splits: exhaustive`` the
split is instead the ``rep``-th of all train sets (``data.split_index=<rep>``; the seed still
seeds the model), so ``reps: 35`` trains a row on each of its 4/3 splits once.
"""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path

from geods_cli.compose import compose_typed
from geods_cli.config import TrainConfig
from geods_cli.errors import ConfigError, GeodsError
from geods_cli.tables.jobspec import GridSettings, JobSpec, Recovery, job_dir, make_spec
from geods_cli.tables.schema import ExperimentConfig

__all__ = ["expand_rows", "compose_train", "experiment_jobs", "ensure_datasets", "table_methods"]


def expand_rows(exp: ExperimentConfig) -> dict[str, list[str]]:
    """Row label -> overrides: ``exp.rows``, then the grid rows ``L<l>-W<w>`` (``model.psi.hidden``)."""
    rows = {k: list(v) for k, v in exp.rows.items()}
    for l in exp.grid.layers:
        for w in exp.grid.widths:
            rows[f"L{l}-W{w}"] = [f"model.psi.hidden=[{','.join([str(w)] * l)}]"]
    return rows


def compose_train(overrides: list[str], where: str = "") -> TrainConfig:
    """The typed ``geods train`` config of ``overrides`` (as the command line composes it)."""
    try:
        return compose_typed(TrainConfig, "train", list(overrides))
    except GeodsError as err:
        raise ConfigError(f"{where}: {err}" if where else str(err)) from None


def experiment_jobs(exp: ExperimentConfig, jobs_root: Path, data_root: str, *, info: dict | None = None,
                    row_info: dict[str, dict] | None = None, extra_common: list[str] | None = None) -> list[tuple[JobSpec, Path]]:
    """Every job of ``exp``, repetition-major (all rows and methods of rep 0 first, so an
    interrupted sweep already holds complete repetitions)."""
    rows = expand_rows(exp)
    if exp.only_rows:
        unknown = sorted(set(exp.only_rows) - set(rows))
        if unknown:
            raise ConfigError(f"experiment {exp.name}: only_rows names unknown rows {unknown}; choose from {list(rows)}")
        rows = {k: v for k, v in rows.items() if k in exp.only_rows}
    methods = {k: v for k, v in exp.methods.items() if not exp.only_methods or k in exp.only_methods}
    base: dict[tuple[str, str], TrainConfig] = {}
    for row, row_ov in rows.items():
        for method, m_ov in methods.items():
            ov = [*exp.common, *(extra_common or []), *row_ov, *m_ov, f"data.root={data_root}"]
            base[(row, method)] = compose_train(ov, f"experiment {exp.name}, row {row}, method {method}")
    jobs = []
    stability = GridSettings(**asdict(exp.stability))
    recovery = Recovery(**asdict(exp.recovery))
    for rep in range(exp.reps):
        for (row, method), cfg in base.items():
            seed = exp.seed_offset + rep
            tcfg = replace(cfg, seed=seed)
            if exp.splits == "exhaustive":
                tcfg = replace(tcfg, data=replace(tcfg.data, split_index=rep))
            spec = make_spec(
                exp.name, row, method, rep, tcfg, evaluate=exp.evaluate, eval_dt=exp.eval_dt,
                eval_horizon=exp.eval_horizon, test_mse=exp.test_mse, stability=stability, recovery=recovery,
                info={**(info or {}), **((row_info or {}).get(row, {}))},
            )
            jobs.append((spec, job_dir(jobs_root, spec)))
    return jobs


def ensure_datasets(jobs: list[tuple[JobSpec, Path]]) -> list[Path]:
    """Generate the registered datasets the jobs need (once, before the sweep: every job would
    otherwise simulate the arm again)."""
    from geods_cli.data import dataset_folder, generate_dataset
    from geods_cli.data.arm2 import ARM2_NAMES

    made = []
    seen = set()
    for spec, _ in jobs:
        name, root = spec.train["dataset"], spec.train["data"]["root"]
        if (name, root) in seen or name not in ARM2_NAMES or name == "arm2_random":
            continue
        seen.add((name, root))
        folder = dataset_folder(name, Path(root))
        if not (folder / "dataset.yaml").is_file():
            try:
                made.append(generate_dataset(name, Path(root)))
            except (GeodsError, OSError):
                if not (folder / "dataset.yaml").is_file():
                    raise
                # another sweep on the same data root generated it first (the same deterministic set)
    return made


def describe_repetitions(exp: ExperimentConfig) -> str:
    """One line saying what a table's mean ± std is over: random splits and their seeds, or every split."""
    first, last = exp.seed_offset, exp.seed_offset + exp.reps - 1
    seeds = f"seed {first}" if exp.reps == 1 else f"seeds {first}–{last}"
    if exp.splits == "exhaustive":
        return (f"mean ± std over {exp.reps} repetitions, repetition k trained on the k-th of all train/test splits "
                f"(data.split_index = k, k = 0–{exp.reps - 1}; model {seeds})")
    return f"mean ± std over {exp.reps} repetitions, each a random train/test split drawn from its seed ({seeds})"


def table_methods(exp: ExperimentConfig) -> list[str]:
    """The table's method columns: the trained methods selected, then the deployed ones (if any)."""
    out = [m for m in exp.methods if not exp.only_methods or m in exp.only_methods]
    trained = list(out)
    sf, d = exp.speed_floor, exp.deploy
    if sf.enabled and sf.base in trained:
        out.append(sf.label)
    if d.enabled and d.base in trained and d.reference in trained:
        out.append(d.label)
    return out
