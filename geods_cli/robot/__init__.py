"""Simulated Franka Panda: pinocchio model, pybullet world, DS-tracking torque controllers,
and the simulation protocol that scores a DS against demonstrations (paper §Robotics,
docs/design.md §6).

Names are resolved lazily: importing ``geods_cli.robot`` loads neither pinocchio, pybullet nor
osqp; each is imported by the first object that needs it.

Public API
----------
Model and world
    :class:`PandaModel`, :class:`JointLimits`, :class:`Kinematics`, :func:`panda_urdf_path`,
    :data:`EE_FRAME`, :data:`HOME_CONFIGURATION`; :class:`PandaWorld`, :class:`WorldSettings`
Orientation
    :class:`OrientationDS`, :class:`OrientationSettings`, :func:`so3_log`
Controllers (registry :data:`CONTROLLERS`, :func:`make_controller`)
    :class:`Controller`, :class:`OperationalSpaceController`, :class:`QPIKController`,
    :class:`QPIDController`, :class:`ControllerSettings`, :class:`OperationalSpaceSettings`,
    :class:`QPIKSettings`, :class:`QPIDSettings`, :class:`OSQPSettings`, :class:`RobotState`,
    :class:`TickTiming`
Simulation (``from geods_cli.robot.simulate import simulate``: the function is not re-exported
here, where the name would shadow the submodule ``geods_cli.robot.simulate``; its files:
``geods_cli.robot.report.write_simulation``)
    demonstrations (:mod:`~geods_cli.robot.demos`): :class:`Demo`, :func:`load_demos`,
    :func:`find_demo_folder`, :func:`straight_demo`, :data:`ATTRACTOR`; settings
    (:mod:`~geods_cli.robot.settings`): :class:`SimulateSettings`, :class:`PushSettings`,
    :class:`ObstacleSettings`, :data:`TASK_OFFSET`; one episode (:mod:`~geods_cli.robot.episode`):
    :func:`run_episode`, :class:`Episode`, :func:`linear_ds`; :func:`dtw`,
    :func:`arc_length_subsample`; :func:`bench_controllers`
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "model": ["PandaModel", "JointLimits", "Kinematics", "panda_urdf_path", "EE_FRAME",
              "HOME_CONFIGURATION"],
    "world": ["PandaWorld", "WorldSettings"],
    "orientation": ["OrientationDS", "OrientationSettings", "so3_log"],
    "controllers": ["CONTROLLERS", "Controller", "ControllerSettings", "OSQPSettings",
                    "OperationalSpaceController", "OperationalSpaceSettings", "QPIDController",
                    "QPIDSettings", "QPIKController", "QPIKSettings", "RobotState", "TickTiming",
                    "make_controller"],
    "demos": ["ATTRACTOR", "Demo", "find_demo_folder", "load_demos", "straight_demo"],
    "settings": ["ObstacleSettings", "PushSettings", "SimulateSettings", "TASK_OFFSET"],
    "episode": ["Episode", "linear_ds", "run_episode"],
    "alignment": ["dtw", "arc_length_subsample"],
    "bench": ["bench_controllers"],
}
_WHERE = {name: mod for mod, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    try:
        mod = _WHERE[name]
    except KeyError:
        raise AttributeError(f"module 'geods_cli.robot' has no attribute '{name}'") from None
    value = getattr(importlib.import_module(f"geods_cli.robot.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
