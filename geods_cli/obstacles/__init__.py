"""Obstacle avoidance by space deformation: scenarios, runner, metrics, figures.

Entry points for the command line (``geods obstacles``) and for Python:

* :func:`settings_from_dict` — validate the composed config (plain dict) into
  :class:`ObstacleSettings`;
* :func:`run_obstacles` — one scenario into a run directory, returning flat metrics;
* :func:`run_all_scenarios` — the paper's obstacle claims as one table (Markdown/CSV/LaTeX).

The maths lives in :mod:`geods_cli.geometry.kernels` and :mod:`geods_cli.dynamics.modifiers`;
this package only assembles, rolls out, measures and draws. It never imports Hydra.
"""

from geods_cli.obstacles.runner import build_scenario, run_obstacles
from geods_cli.obstacles.settings import ObstacleSettings, settings_from_dict, settings_to_dict
from geods_cli.obstacles.suite import SUITE, run_all_scenarios, suite_settings

__all__ = [
    "SUITE",
    "ObstacleSettings",
    "build_scenario",
    "run_all_scenarios",
    "run_obstacles",
    "settings_from_dict",
    "settings_to_dict",
    "suite_settings",
]
