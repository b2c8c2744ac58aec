"""The paper's comparisons as tables: the evaluation protocol, ``geods reproduce``, LASA.

Modules (one concept each):

- :mod:`~geods_cli.tables.published` — the paper's numbers (evaluation, training, ablation, robot);
- :mod:`~geods_cli.tables.schema` — typed configs (``conf/reproduce.yaml``, ``conf/protocols/``);
- :mod:`~geods_cli.tables.experiment` — experiment → jobs (composed ``geods train`` configs);
- :mod:`~geods_cli.tables.jobs` — one job: train with divergence recovery, evaluate, reuse;
- :mod:`~geods_cli.tables.sweep` — jobs through a Hydra launcher (joblib, basic, SLURM) or inline;
- :mod:`~geods_cli.tables.builders` — records → Markdown / LaTeX / CSV tables;
- :mod:`~geods_cli.tables.figures` — DTWD bars, ablation heat maps;
- :mod:`~geods_cli.tables.timing` — seconds/epoch side by side, machine description;
- the LASA benchmark's rows, deployed columns, table and figures: :mod:`geods_cli.lasa`;
- :mod:`~geods_cli.tables.robot` — the robot table from ``geods simulate`` runs (and the train and
  simulate runs behind it, ``geods reproduce tables=[robot]``);
- the ``geods reproduce`` / ``geods lasa`` task, above this package and :mod:`geods_cli.lasa`:
  :mod:`geods_cli.reproduce`.

"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from geods_cli.tables.schema import ExperimentConfig, ReproduceConfig

# Public names, imported on first use (``geods --help`` must not pay for torch and matplotlib).
_LAZY = {
    "Table": "builders", "ablation_table": "builders", "evaluation_table": "builders",
    "training_table": "builders", "write_table": "builders",
}

__all__ = ["ExperimentConfig", "ReproduceConfig", "SWEEP_HINT", *sorted(_LAZY)]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(f"geods_cli.tables.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'geods_cli.tables' has no attribute {name!r}")


SWEEP_HINT = "; rerun the same command to continue (finished jobs are reused, an interrupted training resumes from its last checkpoint)"
"""What the message of an interrupted table command adds (``geods reproduce``, ``geods lasa``)."""
