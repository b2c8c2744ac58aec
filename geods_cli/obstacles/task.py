"""``geods obstacles``: the command-line task (the CLI's boundary to this package).

The CLI composes ``conf/obstacles.yaml``, validates it against :data:`SCHEMA` (the scenario's
settings, typed to the last key, and the command's own keys) and calls :func:`run_obstacles_task`,
which

1. takes the scenario's :class:`~geods_cli.obstacles.settings.ObstacleSettings` from it,
2. creates the run directory (``runs/obstacles/...``: config, provenance, log) with
   :func:`geods_cli.runs.start_run`,
3. runs one scenario (:func:`~geods_cli.obstacles.runner.run_obstacles`) — or, with
   ``suite=all`` (or a list of names), the whole suite (:func:`~geods_cli.obstacles.suite.run_all_scenarios`)
   with the scenario keys as the common base — and writes ``metrics.json``,
4. returns the run directory (the CLI prints it as its last line).

Command-level keys (not scenario settings): ``run_dir`` (explicit directory), ``suite``,
``arm2_run`` (trained run for the suite's learned-field rows), ``docs_dir`` (with ``suite``: the
folder whose ``obstacles.md`` results page is rewritten, :mod:`geods_cli.results_page`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Optional, Union

from geods_cli.config import typed
from geods_cli.errors import ConfigError
from geods_cli.obstacles.settings import COMMAND_KEYS, ObstacleSettings, settings_to_dict

__all__ = ["SCHEMA", "ObstaclesCommand", "run_obstacles_task", "COMMAND_KEYS"]


@dataclass(frozen=True)
class ObstaclesCommand(ObstacleSettings):
    """``conf/obstacles.yaml``: one scenario's settings (:class:`ObstacleSettings`, every key
    typed and checked at the command line) plus the command's own keys."""

    run_dir: Optional[str] = None
    suite: Optional[Union[str, list[str]]] = None   # all, a name or a list of names: the suite
    arm2_run: Optional[str] = None                  # trained run for the suite's learned-field rows
    docs_dir: Optional[str] = None                  # with suite: rewrite the results page <docs_dir>/obstacles.md


SCHEMA = ObstaclesCommand


def _command(cfg) -> ObstaclesCommand:
    """``cfg`` as an :class:`ObstaclesCommand`: as it is, or a mapping (a plain dict, a Hydra
    DictConfig) validated into one (ConfigError naming the first bad key)."""
    if isinstance(cfg, ObstaclesCommand):
        return cfg
    if not isinstance(cfg, dict):
        from omegaconf import OmegaConf

        cfg = OmegaConf.to_container(cfg, resolve=True)
    return typed(ObstaclesCommand, {k: v for k, v in cfg.items() if k not in ("defaults", "hydra")})


def run_obstacles_task(cfg) -> Path:
    """Run ``geods obstacles`` for a validated top-level config; returns the run directory."""
    from geods_cli import runs
    from geods_cli.obstacles.runner import run_obstacles
    from geods_cli.obstacles.suite import SUITE, run_all_scenarios

    cfg = _command(cfg)
    command = {k: getattr(cfg, k) for k in COMMAND_KEYS}
    settings = ObstacleSettings(**{f.name: getattr(cfg, f.name) for f in fields(ObstacleSettings)})
    scenario = settings_to_dict(settings)
    suite = command["suite"]
    if suite in (None, "", "none"):
        tag = settings.name
        run_dir = runs.start_run("obstacles", {**command, **settings_to_dict(settings)}, command["run_dir"], tag,
                                 settings.seed)
        metrics = run_obstacles(settings, run_dir)
    else:
        names = list(SUITE) if suite == "all" else ([suite] if isinstance(suite, str) else list(suite))
        unknown = [n for n in names if n not in SUITE]
        if unknown:
            raise ConfigError(f"unknown suite entry {unknown[0]!r}; choose from {', '.join(SUITE)} or suite=all")
        run_dir = runs.start_run("obstacles", {**command, **settings_to_dict(settings)}, command["run_dir"], "suite",
                                 settings.seed)
        # what the user changed on the command line applies over every entry's presets
        from geods_cli.obstacles.suite import changed, preset

        base = {k: v for k, v in changed(scenario, preset()).items() if k not in ("name", "motion", "obstacle", "field")}
        metrics = run_all_scenarios(run_dir, arm2_run=command["arm2_run"], names=names, base=base)
        if command["docs_dir"]:
            from geods_cli.results_page import command_line

            results_page(run_dir, Path(command["docs_dir"]), command_line("geods obstacles suite=all"))
    runs.write_metrics(run_dir, metrics)
    return run_dir


def results_page(run_dir: Path, docs_dir: Path, command: str) -> Path:
    """``<docs_dir>/obstacles.md`` from the suite's ``scenarios.md``, naming the ``command`` that
    wrote it (the figures stay in the run directory)."""
    from geods_cli.results_page import this_machine, write_results_page

    return write_results_page(docs_dir, "obstacles", "Obstacles", command, this_machine(),
                              [("Scenarios", (run_dir / "scenarios.md").read_text())], run_dir=run_dir)
