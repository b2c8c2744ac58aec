"""``geods obstacles``: the command-line task (the CLI's boundary to this package).

The CLI composes ``conf/obstacles.yaml``, validates the top level against :data:`SCHEMA` (every
top-level key is declared; the nested values stay plain data here) and calls
:func:`run_obstacles_task`, which

1. validates the scenario keys with :func:`~geods_cli.obstacles.settings.settings_from_dict`,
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
from typing import Any, Optional

from geods_cli.errors import ConfigError
from geods_cli.obstacles.settings import COMMAND_KEYS, settings_from_dict, settings_to_dict

__all__ = ["SCHEMA", "ObstaclesCommand", "run_obstacles_task", "COMMAND_KEYS"]


@dataclass
class ObstaclesCommand:
    """Top-level keys of ``conf/obstacles.yaml`` (nested values are validated by settings_from_dict)."""

    run_dir: Optional[str] = None
    suite: Any = None
    arm2_run: Optional[str] = None
    docs_dir: Optional[str] = None  # with suite: rewrite the results page <docs_dir>/obstacles.md
    name: str = "scenario"
    seed: int = 0
    field: str = "flat"
    motion: str = "first"
    method: str = "direct"
    deploy: Any = None
    flat: Any = None
    obstacle: Any = None
    kernel: Any = None
    gate: Any = None
    hybrid: Any = None
    dissipation: Any = None
    bump: Any = None
    starts: Any = None
    rollout: Any = None
    metrics: Any = None
    plots: Any = None


SCHEMA = ObstaclesCommand


def _plain(cfg) -> dict:
    if isinstance(cfg, dict):
        return dict(cfg)
    if isinstance(cfg, ObstaclesCommand):
        return {f.name: getattr(cfg, f.name) for f in fields(cfg)}
    from omegaconf import OmegaConf  # a DictConfig handed over directly

    return OmegaConf.to_container(cfg, resolve=True)


def _to_builtin(v):
    """OmegaConf containers that survived ``to_object`` inside ``Any`` fields → dict/list."""
    if isinstance(v, dict):
        return {k: _to_builtin(u) for k, u in v.items()}
    if isinstance(v, (list, tuple)):
        return [_to_builtin(u) for u in v]
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf
    except ImportError:  # pragma: no cover
        return v
    if isinstance(v, (DictConfig, ListConfig)):
        return OmegaConf.to_container(v, resolve=True)
    return v


def run_obstacles_task(cfg) -> Path:
    """Run ``geods obstacles`` for a validated top-level config; returns the run directory."""
    from geods_cli import runs
    from geods_cli.obstacles.runner import run_obstacles
    from geods_cli.obstacles.suite import SUITE, run_all_scenarios

    d = _to_builtin(_plain(cfg))
    command = {k: d.pop(k, None) for k in COMMAND_KEYS}
    scenario = {k: v for k, v in d.items() if v is not None}
    settings = settings_from_dict(scenario)  # validates the scenario keys (also the suite's base)
    suite = command["suite"]
    if suite in (None, False, "", "none"):
        tag = settings.name
        run_dir = runs.start_run("obstacles", {**command, **settings_to_dict(settings)}, command["run_dir"], tag,
                                 settings.seed)
        metrics = run_obstacles(settings, run_dir)
    else:
        names = list(SUITE) if suite in ("all", True) else ([suite] if isinstance(suite, str) else list(suite))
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
