"""The registry of ``geods`` commands: name → (config schema, task), and running one.

A task takes the typed config of its command (``conf/<command>.yaml`` validated into the schema)
and returns the run directory. :func:`run_command` is the command line without the command line:
compose, validate, run (no multirun). The command line (:mod:`geods_cli.cli`) adds argument
parsing and error reporting; code that runs a command programmatically (``make run``, tests)
calls :func:`run_command`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from geods_cli import config as C
from geods_cli import tasks as T
from geods_cli.compose import compose_typed
from geods_cli.export import ExportConfig, run_export
from geods_cli.obstacles.task import SCHEMA as OBSTACLES_SCHEMA
from geods_cli.obstacles.task import run_obstacles_task
from geods_cli.robot.task import SCHEMA as SIMULATE_SCHEMA
from geods_cli.robot.task import run_simulate_task
from geods_cli.tables.schema import ReproduceConfig

__all__ = ["COMMANDS", "HELP", "run_command"]


def _reproduce(cfg: ReproduceConfig) -> Path:
    """``geods reproduce`` / ``geods lasa`` (imported on first use: ``geods --help`` stays light)."""
    from geods_cli.reproduce import run_reproduce

    return run_reproduce(cfg)

COMMANDS: dict[str, tuple[type, Callable]] = {
    "generate": (C.GenerateConfig, T.run_generate),
    "train": (C.TrainConfig, T.run_train),
    "evaluate": (C.EvaluateConfig, T.run_evaluate),
    "obstacles": (OBSTACLES_SCHEMA, run_obstacles_task),
    "simulate": (SIMULATE_SCHEMA, run_simulate_task),
    "export": (ExportConfig, run_export),
    # `geods reproduce` and `geods lasa` (conf/lasa.yaml: reproduce with tables=[lasa]) run their own
    # Hydra multirun inside (no -m)
    "reproduce": (ReproduceConfig, _reproduce),
    "lasa": (ReproduceConfig, _reproduce),
}
"""Command name → (schema dataclass, task(cfg) -> run directory)."""

HELP: dict[str, str] = {
    "obstacles": "Obstacle-avoidance scenarios by manifold deformation (see conf/obstacles.yaml).",
    "simulate": "Simulated Franka Panda tracking a learned DS: run=<train run dir> controller=… (see conf/simulate.yaml).",
    "export": "A train run as one checked policy file: run=<train run dir> format=onnx|torchscript (see conf/export.yaml).",
    "reproduce": "The paper's tables (evaluation, training, ablation) under runs/tables/<stamp>/: profile=full|quick "
                 "(see conf/reproduce.yaml); finished jobs are reused.",
    "lasa": "The LASA benchmark (30 shapes x EF/1st/2nd/latent 1st x 3 seeds, grid stability): profile=full|quick (see conf/lasa.yaml).",
}
"""The one-line help of the commands whose task lives outside :mod:`geods_cli.tasks` (the command
line documents generate, train and evaluate itself)."""


def run_command(command: str, overrides: list[str]) -> Path:
    """Compose, validate and run one command (no multirun); returns the run directory."""
    schema, task = COMMANDS[command]
    return task(compose_typed(schema, command, overrides))
