"""Run a task-space DS on the simulated Panda over demonstrations and score it.

:func:`simulate` plays one episode per demonstration (:func:`~geods_cli.robot.episode.run_episode`;
with a push, an unpushed one first as the reference), scores each
(:func:`~geods_cli.robot.scoring.episode_metrics`) and returns everything as a
:class:`Simulation`; :func:`geods_cli.robot.report.write_simulation` writes it into a folder.
Before the first episode every approach is planned
(:func:`~geods_cli.robot.workspace.plan_approaches`), so a demonstration whose start the arm cannot
reach is refused with one line and nothing is simulated.

Reactivity scenarios
--------------------
* **Push** (``settings.push.enabled``): each demonstration runs twice, unpushed and with a
  constant world-frame force on the flange for ``duration`` s starting ``start`` s after the
  hand-over; the pushed path is compared with the unpushed one (peak deviation, recovery time)
  and must still converge.
* **Obstacle** (``settings.obstacle.enabled``): a visual-only sphere is placed at ``center``
  (DS coordinates); the DS callables passed in are expected to avoid it (e.g. a DS built with
  the direct manifold deformation); the minimum clearance of the flange origin is reported.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from geods_cli.errors import DataError
from geods_cli.robot.approach import ApproachPlan
from geods_cli.robot.controllers import AccelerationField, VelocityField, make_controller
from geods_cli.robot.demos import Demo
from geods_cli.robot.episode import Episode, run_episode
from geods_cli.robot.model import PandaModel
from geods_cli.robot.scoring import aggregate_metrics, episode_metrics
from geods_cli.robot.settings import SimulateSettings
from geods_cli.robot.workspace import plan_approaches
from geods_cli.robot.world import PandaWorld

__all__ = ["Simulation", "simulate"]


@dataclass
class Simulation:
    """Everything :func:`simulate` produced.

    Attributes
    ----------
    episodes : list of Episode
        One per demonstration, in order (with a push: the pushed episode).
    nominals : list of Episode or None
        Per demonstration, the unpushed reference episode with a push, else None.
    per_episode : list of dict
        Per demonstration, :func:`~geods_cli.robot.scoring.episode_metrics`.
    metrics : dict
        The flat aggregate, :func:`~geods_cli.robot.scoring.aggregate_metrics`.
    settings : SimulateSettings
    model : PandaModel
        The kinematic/dynamic model the controller used (joint limits of the figures).
    """

    episodes: list[Episode]
    nominals: list[Episode | None]
    per_episode: list[dict[str, float]]
    metrics: dict[str, float]
    settings: SimulateSettings
    model: PandaModel


def simulate(ds_first: VelocityField | None, ds_second: AccelerationField | None,
             demos: Sequence[Demo | np.ndarray], settings: SimulateSettings | None = None,
             frames_dir: Path | None = None, plans: Sequence[ApproachPlan] | None = None) -> Simulation:
    """Run the chosen controller with the DS on every demonstration and score it.

    Parameters
    ----------
    ds_first : callable x (3,) -> ẋ (3,), or None
        First-order DS in DS coordinates (needed by ``operational_space`` and ``qp_ik``).
    ds_second : callable (x (3,), v (3,)) -> ẍ (3,), or None
        Second-order DS in DS coordinates (needed by ``qp_id``).
    demos : sequence of Demo or (N, 3) arrays
        Test demonstrations, robot frame (arrays are wrapped as joint-less demos).
    settings : SimulateSettings, optional
    frames_dir : Path, optional
        Where the ``settings.frames`` rendered frames of each episode go
        (``<demo name>_<tick>.png``); without it no frame is rendered.
    plans : sequence of ApproachPlan, optional
        The demonstrations' approaches when already planned (:func:`plan_approaches` with these
        ``demos`` and ``settings``); planned here otherwise.

    Returns
    -------
    Simulation
        Its ``metrics`` are the flat numbers of
        :func:`~geods_cli.robot.scoring.aggregate_metrics` (``dtwd``, ``converged``,
        ``limit_violations``, ``tick_median_us``, ...); the tick times are the task-space
        controller's (the ticks of a joint approach are left out).

    Raises
    ------
    DataError
        Without demonstrations, or one that is not an (N ≥ 2, 3) position array.
    ConfigError
        If the controller's order has no DS (e.g. ``qp_id`` without ``ds_second``), or if the
        start of any demonstration is out of the arm's reach
        (:func:`~geods_cli.robot.workspace.plan_approaches`, one line naming it): every
        approach is planned before the first episode, so nothing is simulated then.
    """
    settings = settings if settings is not None else SimulateSettings()
    demos = [d if isinstance(d, Demo) else Demo(np.asarray(d, float), None, f"demo_{i + 1}")
             for i, d in enumerate(demos)]
    if not demos:
        raise DataError("simulate needs at least one test demonstration")
    for d in demos:
        if d.positions.ndim != 2 or d.positions.shape[1] != 3 or len(d.positions) < 2:
            raise DataError(f"demonstration '{d.name}' must be an (N ≥ 2, 3) position array, "
                            f"got shape {d.positions.shape}")
    model = PandaModel(finger_position=settings.world.finger_position)
    if plans is None:
        plans = plan_approaches(model, demos, settings)
    elif len(plans) != len(demos):
        raise ValueError(f"{len(plans)} approach plans for {len(demos)} demonstrations")
    frames_dir = Path(frames_dir) if frames_dir is not None else None
    episodes: list[Episode] = []
    nominals: list[Episode | None] = []
    per: list[dict[str, float]] = []
    with PandaWorld(settings.world) as world:
        if settings.obstacle.enabled:
            origin = np.asarray(settings.attractor) + np.asarray(settings.task_offset)
            world.add_sphere(origin + np.asarray(settings.obstacle.center), settings.obstacle.radius)
        controller = make_controller(settings.controller, model, settings.world.time_step)
        runs = 2 if settings.push.enabled else 1
        with _progress(settings.progress, runs, settings, plans) as advance:
            for d, plan in zip(demos, plans):
                nominal = None
                if settings.push.enabled:
                    quiet = _replace_push(settings, enabled=False)
                    nominal = run_episode(world, controller, ds_first, ds_second, d, quiet,
                                          advance, plan=plan)
                ep = run_episode(world, controller, ds_first, ds_second, d, settings, advance,
                                 frames_dir, plan=plan)
                episodes.append(ep)
                nominals.append(nominal)
                per.append(episode_metrics(ep, model, settings, nominal))
    ticks = np.concatenate([ep.tick_s[ep.controlled] for ep in episodes]) * 1e6
    if not len(ticks):  # every episode ended in its joint approach: no controller tick
        ticks = np.full((1, 3), np.nan)
    metrics = aggregate_metrics(per, ticks.sum(1), ticks, controller.name, [d.name for d in demos])
    return Simulation(episodes, nominals, per, metrics, settings, model)


def _replace_push(settings: SimulateSettings, **kw) -> SimulateSettings:
    return replace(settings, push=replace(settings.push, **kw))


class _progress:
    """rich progress over simulated time (stderr, transient), or a no-op."""

    def __init__(self, enabled: bool, runs: int, settings: SimulateSettings, plans):
        self.enabled = enabled
        joint = settings.approach == "joint"
        seconds = sum((plan.duration if joint else 0.0) + settings.approach_timeout
                      + settings.timeout for plan in plans)
        self.total = runs * int(seconds / settings.world.time_step)

    def __enter__(self):
        if not self.enabled:
            return None
        from rich.console import Console
        from rich.progress import Progress

        self._p = Progress(console=Console(stderr=True), transient=True)
        self._p.__enter__()
        task = self._p.add_task("simulating (upper bound: timeouts)", total=self.total)
        return lambda k: self._p.advance(task, k)

    def __exit__(self, *exc):
        if self.enabled:
            self._p.__exit__(*exc)
