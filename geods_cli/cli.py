"""The ``geods`` command line: arguments → config → task, nothing else.

``geods <command> [key=value ...]`` composes ``conf/<command>.yaml`` with Hydra overrides,
validates it into a typed config (:mod:`geods_cli.config`) and calls the task. Every problem
with the input is reported as one line on stderr with a non-zero exit (2: bad input, 1: training
diverged, 130: interrupted); the last line on stdout is the run directory. ``-m/--multirun``
sweeps comma-separated overrides through Hydra's launcher (``hydra/launcher=joblib`` for the
cores of one machine).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Callable, Optional

import typer

from geods_cli.errors import ConfigError, GeodsError, Interrupted, TrainingDiverged

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
CONTEXT = {"allow_extra_args": True, "ignore_unknown_options": True, "help_option_names": ["-h", "--help"]}

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Learn stable motion policies as dynamical systems on a learned manifold (Fichera & Billard 2024).",
)


def _one_line(err: Exception) -> str:
    lines = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
    return "; ".join(lines[:2]) if lines else type(err).__name__


def compose(command: str, overrides: list[str]):
    """The resolved config of ``command`` with ``overrides`` (a DictConfig)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=command):
            return hydra_compose(config_name=command, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as err:
        msg = _one_line(err)
        if "not in struct" in msg or "Could not override" in msg:
            key = msg.split("'")[1] if "'" in msg else msg
            raise ConfigError(
                f"unknown config key '{key}' for geods {command}; see conf/{command}.yaml "
                "(add keys with +key=value only if you know why)"
            ) from None
        raise ConfigError(f"bad arguments for geods {command}: {msg}") from None


def _tasks() -> dict[str, tuple[type, Callable]]:
    from geods_cli import config as C
    from geods_cli import tasks as T

    table = {
        "generate": (C.GenerateConfig, T.run_generate),
        "train": (C.TrainConfig, T.run_train),
        "evaluate": (C.EvaluateConfig, T.run_evaluate),
    }
    table.update(_optional_tasks())
    return table


OPTIONAL_HELP = {
    "obstacles": "Obstacle-avoidance scenarios by manifold deformation (see conf/obstacles.yaml).",
    "simulate": "Simulated Franka Panda tracking a learned DS: run=<train run dir> controller=… (see conf/simulate.yaml).",
}


def _optional_tasks() -> dict:
    """Commands whose task modules live in other packages (obstacles, simulate, tables)."""
    out = {}
    try:
        from geods_cli.obstacles.task import SCHEMA as OS, run_obstacles_task

        out["obstacles"] = (OS, run_obstacles_task)
    except ImportError:
        pass
    try:
        from geods_cli.robot.task import SCHEMA as RS, run_simulate_task

        out["simulate"] = (RS, run_simulate_task)
    except ImportError:
        pass
    try:  # `geods reproduce` and `geods lasa` run their own Hydra multirun inside (no -m)
        from geods_cli.tables import COMMANDS as TABLE_COMMANDS, HELP as TABLE_HELP

        out.update(TABLE_COMMANDS)
        OPTIONAL_HELP.update(TABLE_HELP)
    except ImportError:
        pass
    return out


def run_command(command: str, overrides: list[str]) -> Path:
    """Compose, validate and run one command (no multirun); returns the run directory."""
    from geods_cli.config import typed

    schema, task = _tasks()[command]
    cfg = typed(schema, compose(command, overrides))
    return task(cfg)


def _multirun(command: str, overrides: list[str]) -> None:
    import hydra
    from omegaconf import OmegaConf

    from geods_cli.config import typed

    schema, task = _tasks()[command]

    @hydra.main(config_path=str(CONF_DIR), config_name=command, version_base="1.3")
    def job(cfg) -> str:
        plain = OmegaConf.to_container(cfg, resolve=True)
        try:
            run_dir = task(typed(schema, plain))
        except GeodsError as err:
            print(f"geods {command}: error: {err}", file=sys.stderr)
            return ""
        print(run_dir)
        return str(run_dir)

    sys.argv = [f"geods-{command}", "--multirun", *overrides]
    job()


def _main(command: str, ctx: typer.Context, multirun: bool) -> None:
    os.environ.setdefault("MPLBACKEND", "Agg")
    overrides = list(ctx.args)
    try:
        if multirun:
            _multirun(command, overrides)
            return
        run_dir = run_command(command, overrides)
    except GeodsError as err:
        prefix = f"geods {command}: " if isinstance(err, Interrupted) else f"geods {command}: error: "
        print(prefix + str(err), file=sys.stderr)
        if err.run_dir is not None:  # the run directory stays the last line on stdout
            print(err.run_dir)
        raise typer.Exit(130 if isinstance(err, Interrupted) else 1 if isinstance(err, TrainingDiverged) else 2)
    except KeyboardInterrupt:
        print(f"geods {command}: interrupted{SWEEP_HINT if command in SWEEP_COMMANDS else ''}", file=sys.stderr)
        raise typer.Exit(130)
    print(run_dir)


SWEEP_HINT = "; rerun the same command to continue (finished jobs are reused, an interrupted training resumes from its last checkpoint)"
SWEEP_COMMANDS = ("reproduce", "lasa")
"""The commands whose Ctrl-C message adds :data:`SWEEP_HINT` (``geods train`` says ``resume=<run>``
itself, through :class:`~geods_cli.errors.Interrupted`)."""

MULTI = typer.Option(False, "--multirun", "-m", help="Sweep comma-separated overrides with Hydra's launcher.")


@app.command(context_settings=CONTEXT)
def generate(ctx: typer.Context, multirun: bool = MULTI) -> None:
    """Generate a dataset folder: dataset=arm2_reference|arm2_demo1..6|arm2_random seed=N|franka_demos|lasa/<Shape>."""
    _main("generate", ctx, multirun)


@app.command(context_settings=CONTEXT)
def train(ctx: typer.Context, multirun: bool = MULTI) -> None:
    """Train a model: dataset=… model=first_order|second_order|euclideanizing_flow seed=…, optionally init_from=… or resume=…."""
    _main("train", ctx, multirun)


@app.command(context_settings=CONTEXT)
def evaluate(ctx: typer.Context, multirun: bool = MULTI) -> None:
    """Evaluate a train run: run=<train run dir> eval.convention=paper_code|paper_text."""
    _main("evaluate", ctx, multirun)


@app.command(name="datasets")
def list_datasets() -> None:
    """List the registered dataset names."""
    from geods_cli.data import dataset_names

    for name in dataset_names():
        print(name)


@app.command(name="config", context_settings=CONTEXT)
def show_config(ctx: typer.Context, command: str = typer.Argument(..., help="generate|train|evaluate|...")) -> None:
    """Print the resolved configuration of a command with the given overrides."""
    from omegaconf import OmegaConf

    try:
        print(OmegaConf.to_yaml(compose(command, list(ctx.args))), end="")
    except GeodsError as err:
        print(f"geods config: error: {err}", file=sys.stderr)
        raise typer.Exit(2)


def _register_optional() -> None:
    for name in _optional_tasks():
        def cmd(ctx: typer.Context, multirun: bool = MULTI, _name: str = name) -> None:
            _main(_name, ctx, multirun)

        cmd.__doc__ = OPTIONAL_HELP.get(name, name)
        app.command(name=name, context_settings=CONTEXT)(cmd)


_register_optional()


def main(argv: Optional[list[str]] = None) -> None:
    app(args=argv, prog_name="geods")


if __name__ == "__main__":
    main()
