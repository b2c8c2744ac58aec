"""``geods simulate``: a trained Franka run drives the simulated Panda.

``geods simulate run=<train run on franka_demos> controller=operational_space|qp_ik|qp_id
[scenario=nominal|push|obstacle] [protocol=geods|paper] [sim.<SimulateSettings field>=…]``

The ``sim`` keys (:data:`SimOverrides`) are those of :class:`~geods_cli.robot.settings.SimulateSettings`,
typed and checked when the command is composed; the keys left null take the protocol's values
(:func:`simulate_settings`).

The DS is queried in the control loop through :class:`geods_cli.dynamics.fast.NumpyDS` (the
closed forms in numpy, proven equal to the torch model in ``tests/dynamics/test_fast.py``).
Operational space and QP inverse kinematics track a first-order run, QP inverse dynamics a
second-order run (as in the paper). The test demonstrations of the run (its 4/3 split) are
replayed; the obstacle scenario deforms the learned manifold with a Gaussian kernel at the
obstacle (the paper's direct method, ψ̂ = ψ + η k), with no retraining.

The system runs in its deployed form, built by :func:`geods_cli.deployment.deploy` in numpy under
the ``deploy`` group, by default ``conf/deploy/robot.yaml`` (the authors' robot values, in metres
and seconds; recorded in ``metrics.json``):

* operational_space, qp_ik: the first-order flow never slower than ρ|K(x − x*)| (the speed floor:
  the same paths), plus f(x) − w e^{−τ|x−x*|²}(x − x*) near the attractor (the pull), which keeps
  global stability and removes the slow directions a steep ψ leaves near x*;
* qp_id: the second-order DS steered toward the first-order field of ``deploy.reference``, else of
  the run's ``init_from``, else of its warm start's first-order fit, −λ(ẋ/max(|ẋ|, ε) − f₁/|f₁|),
  λ = 15 — what the authors' QP-ID runs did (docs/design.md §2.6).

``deploy=none`` gives the plain learned systems.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal, Optional

import numpy as np

from geods_cli import runs
from geods_cli.config import (MISSING, AttractorPull, DeploySpec, DirectionalSpec, NonNegative, OpenUnit, overlay,
                              set_leaves, to_dict, typed)
from geods_cli.errors import ConfigError
from geods_cli.robot.settings import SimulateSettings

CONTROLLER_ORDER = {"operational_space": 1, "qp_ik": 1, "qp_id": 2}

#: ``conf/deploy/robot.yaml``: the authors' robot values in metres and seconds (a test keeps them equal).
ROBOT_DEPLOY = DeploySpec(
    pull=AttractorPull(weight=1.0, tau=50.0),
    directional=DirectionalSpec(strength=15.0, energy_cap=None, descent_budget=None, speed_scale=None,
                                gate_at_rest=None, clamp=0.05, reference_clamp=1e-12))


@dataclass
class ObstacleDeformation:
    """The Gaussian deformation placed at the obstacle (scenario=obstacle)."""

    weight: NonNegative = 0.3      # η: height of the bump in ψ̂ = ψ + η k (larger: more clearance, more torque)
    epsilon: OpenUnit = 0.5        # kernel value at the influence radius
    margin: NonNegative = 0.05     # influence radius = obstacle radius + margin (m)


SimOverrides = overlay(SimulateSettings)
"""The ``sim`` keys of simulate: every :class:`~geods_cli.robot.settings.SimulateSettings` key,
typed and checked as it declares, each optional (null: the protocol's value)."""


@dataclass
class SimulateConfig:
    run: str = MISSING
    controller: Literal["operational_space", "qp_ik", "qp_id"] = "operational_space"
    scenario: Literal["nominal", "push", "obstacle"] = "nominal"
    protocol: Literal["geods", "paper"] = "geods"  # geods (tuned for this simulated arm) | paper (the authors' settings)
    demos: Literal["test", "all"] = "test"         # test: the run's test split | all: all seven demonstrations
    deploy: DeploySpec = field(default_factory=lambda: ROBOT_DEPLOY)  # the deployed form (conf/deploy/robot.yaml)
    deformation: ObstacleDeformation = field(default_factory=ObstacleDeformation)
    sim: SimOverrides = field(default_factory=SimOverrides)  # SimulateSettings keys over the protocol's settings
    run_dir: Optional[str] = None
    name: str = ""


SCHEMA = SimulateConfig


def simulate_settings(cfg: SimulateConfig) -> SimulateSettings:
    """The simulation settings: the protocol's (``geods``: tuned for this arm, the
    :class:`SimulateSettings` defaults; ``paper``: the authors', :meth:`SimulateSettings.paper`),
    the set ``sim.*`` keys on top, validated with the rules between fields (keys named
    ``sim.<field>``), and the scenario switched on."""
    from geods_cli.robot.controllers.settings import ControllerSettings

    if cfg.protocol == "paper":
        base = SimulateSettings.paper(cfg.controller)
    else:
        base = SimulateSettings(controller=ControllerSettings(name=cfg.controller))
    settings = typed(SimulateSettings, set_leaves(asdict(base), cfg.sim), prefix="sim")
    if cfg.scenario == "push":
        settings = replace(settings, push=replace(settings.push, enabled=True))
    if cfg.scenario == "obstacle":
        settings = replace(settings, obstacle=replace(settings.obstacle, enabled=True))
    return settings


def _demos(loaded, which: str):
    """The run's own demonstrations in the robot frame and the attractor they end on: its test split
    (``which="test"``) or every demonstration (``"all"``), as it saved them (preprocessed, so
    retimed where training retimed them). Each is centred on its own end point in DS coordinates,
    so in the robot frame it ends on the dataset's attractor."""
    from geods_cli.robot.demos import Demo

    if loaded.model.dim != 3:
        raise ConfigError(f"simulate needs a 3-D end-effector model, run {loaded.path} has dimension {loaded.model.dim}; "
                          "train one with dataset=franka_demos")
    if which not in ("test", "all"):
        raise ConfigError(f"demos must be 'test' or 'all', got {which!r}")
    attractor = np.asarray(loaded.test.meta.get("preprocess", {}).get("original_attractor", loaded.attractor), float)
    trajs = list(loaded.test.trajectories)
    if which == "all":  # in the dataset's order (the split's indices)
        split = loaded.test.meta["split"]
        by_index = dict(zip([*split["train"], *split["test"]], [*loaded.train.trajectories, *trajs]))
        trajs = [by_index[i] for i in sorted(by_index)]
    demos = [Demo(positions=np.asarray(tr.x, float) + attractor, joints=None, name=tr.name) for tr in trajs]
    return demos, tuple(float(c) for c in attractor)


def task_offset(loaded, cfg: SimulateConfig) -> tuple[float, float, float]:
    """Where the task lies in simulation: ``sim.task_offset`` when given, else the shift the run's
    dataset declares (``meta.sim_task_offset`` in its dataset.yaml, saved with the run's data: the
    shipped franka_demos, the authors' 10 cm up), else none (a user's recordings are simulated where
    they were recorded)."""
    from geods_cli.robot.settings import TASK_OFFSET

    if cfg.sim.task_offset is not None:
        return tuple(float(c) for c in cfg.sim.task_offset)
    declared = loaded.test.meta.get("sim_task_offset")
    if declared is None:
        return TASK_OFFSET
    try:
        offset = tuple(float(c) for c in declared)
    except (TypeError, ValueError):
        offset = ()
    if len(offset) != 3:
        raise ConfigError(f"run {loaded.path}: its dataset's meta.sim_task_offset must be 3 numbers (m), got "
                          f"{declared!r}; fix the dataset.yaml and retrain, or pass sim.task_offset=[x,y,z]")
    return offset


def _obstacle_on_path(loaded, settings, d: ObstacleDeformation):
    """Place the sphere on the middle of the first test demonstration (DS coordinates) unless set."""
    from geods_cli.geometry.kernels import sigma_from_radius

    from geods_cli.robot.settings import ObstacleSettings

    if tuple(settings.obstacle.center) != ObstacleSettings.center:  # set: kept; the default: on the path
        centre = np.asarray(settings.obstacle.center, float)
    else:
        path = loaded.test.trajectories[0].x
        centre = path[len(path) // 2]
    sigma = float(sigma_from_radius(settings.obstacle.radius + d.margin, d.epsilon))
    settings = replace(settings, obstacle=replace(settings.obstacle, center=tuple(float(c) for c in centre)))
    return settings, [(centre, sigma, d.weight)]


def run_simulate_task(cfg: SimulateConfig) -> Path:
    from geods_cli.deployment import deploy
    from geods_cli.robot.workspace import plan_approaches
    from geods_cli.robot.model import PandaModel
    from geods_cli.robot.report import write_simulation
    from geods_cli.robot.simulate import simulate

    settings = simulate_settings(cfg)
    loaded = runs.load_run(cfg.run)
    need = CONTROLLER_ORDER[cfg.controller]
    if loaded.model.order != need:
        kind = "first" if need == 1 else "second"
        raise ConfigError(
            f"controller {cfg.controller} tracks a {kind}-order DS but run {cfg.run} is order {loaded.model.order}; "
            f"pass run=<a {kind}-order franka_demos train run>"
        )
    kernels = []
    if cfg.scenario == "obstacle":
        settings, kernels = _obstacle_on_path(loaded, settings, cfg.deformation)
    try:
        deployed = deploy(loaded, cfg.deploy, backend="numpy", kernels=kernels)
    except ConfigError as err:
        raise ConfigError(f"run {cfg.run} cannot drive the robot: {err}") from None
    ds = deployed.system
    runs.log.info("simulate: the DS runs as %s", deployed.form)
    demos, attractor = _demos(loaded, cfg.demos)
    settings = replace(settings, attractor=attractor, task_offset=task_offset(loaded, cfg))
    tag = f"{cfg.controller}_{cfg.scenario}" + (f"_{cfg.name}" if cfg.name else "")
    # planned before the run directory exists, so an unreachable start leaves nothing behind
    plans = plan_approaches(PandaModel(finger_position=settings.world.finger_position), demos, settings)
    run_dir = runs.start_run("simulate", to_dict(cfg), cfg.run_dir, tag, loaded.config.seed)
    sim = simulate(ds if need == 1 else None, ds if need == 2 else None, demos, settings, frames_dir=run_dir / "frames",
                   plans=plans)
    write_simulation(run_dir, sim)
    metrics = sim.metrics
    metrics.update({"controller": cfg.controller, "scenario": cfg.scenario, "protocol": cfg.protocol,
                    "train_run": str(loaded.path), "n_demos": len(demos)})
    on = deployed.deployed
    metrics["deploy"] = cfg.deploy.form
    metrics["deployed"] = deployed.form
    if need == 1:
        metrics["pull_weight"] = float(cfg.deploy.pull.weight) if on else 0.0
        metrics["speed_floor"] = float(cfg.deploy.speed_floor) if on else 0.0
    if need == 2:
        metrics["directional_weight"] = float(cfg.deploy.directional.strength) if on else 0.0
        metrics["directional_run"] = deployed.reference.source if deployed.reference is not None else ""
    if kernels:
        metrics["obstacle_center"] = [float(c) for c in kernels[0][0]]
        metrics["obstacle_sigma"] = kernels[0][1]
    runs.write_metrics(run_dir, metrics)
    settled = sum(e["stop_cause"] == "converged" for e in metrics["episodes"])
    runs.log.info("simulate %s/%s: dtwd %.3f, converged %.2f, median tick %.0f us", cfg.controller, cfg.scenario,
                  metrics.get("dtwd", float("nan")), metrics.get("converged", float("nan")), metrics.get("tick_median_us", float("nan")))
    if settled == len(metrics["episodes"]):
        runs.log.info("simulate: all %d episodes settled within %.1f mm of x* below %.1f mm/s", settled,
                      settings.tolerance * 1000, settings.settle_speed * 1000)
    else:
        runs.log.warning("simulate: %d of %d episodes did not settle within %.1f mm of x*: %s",
                         len(metrics["episodes"]) - settled, len(metrics["episodes"]), settings.tolerance * 1000,
                         metrics["stop_cause"])
    return run_dir
