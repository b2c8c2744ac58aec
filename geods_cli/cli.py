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
from typing import Optional

import typer

from geods_cli.commands import COMMANDS, HELP, run_command
from geods_cli.compose import CONF_DIR, compose
from geods_cli.errors import GeodsError, Interrupted, TrainingDiverged
from geods_cli.tables import SWEEP_HINT

CONTEXT = {"allow_extra_args": True, "ignore_unknown_options": True, "help_option_names": ["-h", "--help"]}

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Learn stable motion policies as dynamical systems on a learned manifold (Fichera & Billard 2024).",
)

OWN_COMMANDS = ("generate", "train", "evaluate")
"""The registry's commands documented here (the others get their help from :data:`geods_cli.commands.HELP`)."""


def _multirun(command: str, overrides: list[str]) -> None:
    import hydra
    from omegaconf import OmegaConf

    from geods_cli.config import typed

    schema, task = COMMANDS[command]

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


def _register_others() -> None:
    for name in COMMANDS:
        if name in OWN_COMMANDS:
            continue

        def cmd(ctx: typer.Context, multirun: bool = MULTI, _name: str = name) -> None:
            _main(_name, ctx, multirun)

        cmd.__doc__ = HELP.get(name, name)
        app.command(name=name, context_settings=CONTEXT)(cmd)


_register_others()


def main(argv: Optional[list[str]] = None) -> None:
    app(args=argv, prog_name="geods")


if __name__ == "__main__":
    main()
