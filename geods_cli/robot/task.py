"""``geods simulate``: a trained Franka run drives the simulated Panda (issue: simulated tracking).

``geods simulate run=<train run on franka_demos> controller=operational_space|qp_ik|qp_id
[scenario=nominal|push|obstacle] [protocol=geods|paper] [sim.<SimulateSettings field>=…]``

The DS is queried in the control loop through :class:`geods_cli.dynamics.fast.NumpyDS` (the
closed forms in numpy, proven equal to the torch model in ``tests/dynamics/test_fast.py``).
Operational space and QP inverse kinematics track a first-order run, QP inverse dynamics a
second-order run (as in the paper). The test demonstrations of the run (its 4/3 split) are
replayed; the obstacle scenario deforms the learned manifold with a Gaussian kernel at the
obstacle (the paper's direct method, ψ̂ = ψ + η k), with no retraining.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np

from geods_cli import runs
from geods_cli.config import to_dict
from geods_cli.errors import ConfigError, RunError

CONTROLLER_ORDER = {"operational_space": 1, "qp_ik": 1, "qp_id": 2}
SCENARIOS = ("nominal", "push", "obstacle")


@dataclass
class ObstacleDeformation:
    """The Gaussian deformation placed at the obstacle (scenario=obstacle)."""

    weight: float = 1.0            # η: height of the bump in ψ̂ = ψ + η k
    epsilon: float = 0.5           # kernel value at the influence radius
    margin: float = 0.05           # influence radius = obstacle radius + margin (m)


@dataclass
class SimulateConfig:
    run: str = "???"
    controller: str = "operational_space"
    scenario: str = "nominal"
    protocol: str = "geods"        # geods (tuned for this simulated arm) | paper (the authors' settings)
    demos: str = "test"            # test: the run's test split | all: all seven demonstrations
    deformation: ObstacleDeformation = field(default_factory=ObstacleDeformation)
    sim: Dict[str, Any] = field(default_factory=dict)  # overrides of SimulateSettings fields
    run_dir: Optional[str] = None
    name: str = ""


SCHEMA = SimulateConfig


def _settings(cfg: SimulateConfig):
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from geods_cli.robot.simulate import SimulateSettings

    if cfg.controller not in CONTROLLER_ORDER:
        raise ConfigError(f"unknown controller {cfg.controller!r}; choose one of {sorted(CONTROLLER_ORDER)}")
    if cfg.scenario not in SCENARIOS:
        raise ConfigError(f"unknown scenario {cfg.scenario!r}; choose one of {SCENARIOS}")
    if cfg.protocol not in ("geods", "paper"):
        raise ConfigError(f"unknown protocol {cfg.protocol!r}; choose geods or paper")
    if cfg.protocol == "paper":
        base = SimulateSettings.paper(cfg.controller)
    else:
        from geods_cli.robot.controllers import ControllerSettings

        base = SimulateSettings(controller=ControllerSettings(name=cfg.controller))
    try:
        merged = OmegaConf.merge(OmegaConf.structured(base), cfg.sim)
        settings = OmegaConf.to_object(merged)
    except OmegaConfBaseException as err:
        raise ConfigError(f"invalid sim.* override: {str(err).splitlines()[0]}; see SimulateSettings in geods_cli/robot/simulate.py") from None
    if cfg.scenario == "push":
        settings = replace(settings, push=replace(settings.push, enabled=True))
    if cfg.scenario == "obstacle":
        settings = replace(settings, obstacle=replace(settings.obstacle, enabled=True))
    return settings


def _demos(loaded, which: str):
    from geods_cli.robot.simulate import find_demo_folder, load_demos

    if loaded.model.dim != 3:
        raise ConfigError(f"simulate needs a 3-D end-effector model, run {loaded.path} has dimension {loaded.model.dim}; "
                          "train one with dataset=franka_demos")
    split = loaded.test.meta.get("split", {})
    if which == "all":
        indices = None
    elif which == "test" and "test" in split:
        indices = [int(i) + 1 for i in split["test"]]  # demo_k.csv is 1-based
    else:
        raise ConfigError(f"demos must be 'test' or 'all', got {which!r}")
    return load_demos(find_demo_folder(), indices)


def _obstacle_on_path(loaded, settings, d: ObstacleDeformation):
    """Place the sphere on the middle of the first test demonstration (DS coordinates) unless set."""
    from geods_cli.geometry.kernels import sigma_from_radius

    if "center" in getattr(settings.obstacle, "__dataclass_fields__", {}) and tuple(settings.obstacle.center) != (0.2, 0.65, 0.0):
        centre = np.asarray(settings.obstacle.center, float)
    else:
        path = loaded.test.trajectories[0].x
        centre = path[len(path) // 2]
    sigma = float(sigma_from_radius(settings.obstacle.radius + d.margin, d.epsilon))
    settings = replace(settings, obstacle=replace(settings.obstacle, center=tuple(float(c) for c in centre)))
    return settings, [(centre, sigma, d.weight)]


def run_simulate_task(cfg: SimulateConfig) -> Path:
    from geods_cli.dynamics.fast import NumpyDS
    from geods_cli.robot.simulate import simulate

    settings = _settings(cfg)
    loaded = runs.load_run(cfg.run)
    need = CONTROLLER_ORDER[cfg.controller]
    if loaded.model.order != need:
        kind = "first" if need == 1 else "second"
        raise ConfigError(
            f"controller {cfg.controller} tracks a {kind}-order DS but run {cfg.run} is order {loaded.model.order}; "
            f"pass run=<a {kind}-order franka_demos train run>"
        )
    try:
        ds = NumpyDS.from_model(loaded.model)
    except TypeError as err:
        raise RunError(f"run {cfg.run} cannot drive the robot: {err}") from None
    kernels = []
    if cfg.scenario == "obstacle":
        settings, kernels = _obstacle_on_path(loaded, settings, cfg.deformation)
        ds = ds.with_kernels(kernels)
    demos = _demos(loaded, cfg.demos)
    tag = f"{cfg.controller}_{cfg.scenario}" + (f"_{cfg.name}" if cfg.name else "")
    run_dir = runs.start_run("simulate", to_dict(cfg), cfg.run_dir, tag, loaded.config.seed)
    metrics = simulate(ds if need == 1 else None, ds if need == 2 else None, demos, settings, out_dir=run_dir)
    metrics.update({"controller": cfg.controller, "scenario": cfg.scenario, "protocol": cfg.protocol,
                    "train_run": str(loaded.path), "n_demos": len(demos)})
    if kernels:
        metrics["obstacle_center"] = [float(c) for c in kernels[0][0]]
        metrics["obstacle_sigma"] = kernels[0][1]
    runs.write_metrics(run_dir, metrics)
    runs.log.info("simulate %s/%s: dtwd %.3f, converged %.2f, median tick %.0f us", cfg.controller, cfg.scenario,
                  metrics.get("dtwd", float("nan")), metrics.get("converged", float("nan")), metrics.get("tick_median_us", float("nan")))
    return run_dir
