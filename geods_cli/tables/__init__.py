"""The paper's comparisons as tables: the evaluation protocol, ``geods reproduce``, LASA.

Modules (one concept each):

- :mod:`~geods_cli.tables.published` — the paper's numbers (evaluation, training, ablation, robot);
- :mod:`~geods_cli.tables.schema` — typed configs (``conf/reproduce.yaml``, ``conf/protocol/``);
- :mod:`~geods_cli.tables.experiment` — experiment → jobs (composed ``geods train`` configs);
- :mod:`~geods_cli.tables.jobs` — one job: train with divergence recovery, evaluate, reuse;
- :mod:`~geods_cli.tables.sweep` — jobs through a Hydra launcher (joblib, basic, SLURM) or inline;
- :mod:`~geods_cli.tables.builders` — records → Markdown / LaTeX / CSV tables;
- :mod:`~geods_cli.tables.figures` — DTWD bars, ablation heat maps, LASA streamlines;
- :mod:`~geods_cli.tables.stability` — CONDOR-style grid stability check;
- :mod:`~geods_cli.tables.timing` — seconds/epoch side by side, machine description;
- :mod:`~geods_cli.tables.lasa` — LASA rows in scaled units, figures;
- the robot table lives with the robot: :mod:`geods_cli.robot.table`;
- :mod:`~geods_cli.tables.reproduce` — the ``geods reproduce`` / ``geods lasa`` task.

``COMMANDS`` maps a command name to ``(schema dataclass, task(cfg) -> run_dir)`` for the CLI;
each composes ``conf/<name>.yaml``.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from geods_cli.tables.schema import ExperimentConfig, ReproduceConfig

# Public names, imported on first use (``geods --help`` must not pay for torch and matplotlib).
_LAZY = {
    "Table": "builders", "ablation_table": "builders", "evaluation_table": "builders", "lasa_table": "builders",
    "training_table": "builders", "write_table": "builders",
    "run_reproduce": "reproduce",
    "stability_check": "stability",
}

__all__ = ["COMMANDS", "HELP", "ExperimentConfig", "ReproduceConfig", *sorted(_LAZY)]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(f"geods_cli.tables.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'geods_cli.tables' has no attribute {name!r}")


def _reproduce_task(cfg: ReproduceConfig):
    """``geods reproduce`` / ``geods lasa``: see :func:`geods_cli.tables.reproduce.run_reproduce`."""
    from geods_cli.tables.reproduce import run_reproduce

    return run_reproduce(cfg)


COMMANDS = {
    # geods reproduce [profile=quick] [tables=[evaluation,training,ablation]] [sweep.n_jobs=2] ...
    "reproduce": (ReproduceConfig, _reproduce_task),
    # geods lasa [profile=quick]: conf/lasa.yaml = conf/reproduce.yaml with tables=[lasa]
    "lasa": (ReproduceConfig, _reproduce_task),
}

HELP = {
    "reproduce": "The paper's tables (evaluation, training, ablation) under runs/tables/<stamp>/: profile=full|quick "
                 "(see conf/reproduce.yaml); finished jobs are reused.",
    "lasa": "The LASA benchmark (30 shapes x EF/1st/2nd x 3 seeds, grid stability): profile=full|quick (see conf/lasa.yaml).",
}
