"""Torque controllers that make the Panda's flange follow a task-space DS (paper §Robotics).

Three controllers share the :class:`Controller` interface and are built by name through
:data:`CONTROLLERS` / :func:`make_controller`:

=====================  =====  ==============================================================
name                   order  torque
=====================  =====  ==============================================================
``operational_space``  1      τ = J_tᵀ(−D(J_t q̇ − f_t)) + N_tᵀ τ_posture + h + τ_shield
``qp_ik``              1      velocity QP → integrate q̇* into q_ref → joint PD + g(q)
``qp_id``              2      inverse-dynamics QP over [q̈, τ, ξ] → τ*
=====================  =====  ==============================================================

Defaults follow the authors' simulation (``src/sim_*.cpp`` of epfl-lasa/demo-learn-embedding)
except where it does not suit this model's placeholder inertias or the tracking the protocol scores,
each reason in the settings' docstrings: operational-space
damping 100 N s/m (authors 20), QP-IK slack weight
1000 (authors 10), a posture gain 0.5 (0), joint-7 PD gains 200/4 (50/1), velocity bound 0.8×, a q̇ rate limit;
QP-ID slack weight 1e4 (70) with the posture projected into the task null space; a joint-limit
shield for operational space. :meth:`ControllerSettings.paper` gives the authors' values.

*order* is the order of the DS the controller consumes: order 1 takes a velocity field
``ds(p) -> ṗ`` and order 2 an acceleration field ``ds(p, v) -> p̈``, both on flange positions
``p`` (3,) in the robot base frame (``geods_cli.robot.episode`` shifts the learned DS's
coordinates into that frame).

The task stacks the 3 position rows with the orientation rows of
:class:`~geods_cli.robot.orientation.OrientationDS` (3 for ``"full"``, 2 for ``"axis"``, 0 for
``"free"``): with B (r×3) the orientation DS's basis,

    J_t = [J_v; B J_ω]   (m×7, m = 3 + r),   f_t = [f(p); B ω_d],   a_t = [f(p, v); B ω̇_d].

QPs are OSQP problems built once with a fixed sparsity pattern (dense blocks for J, M, whose
explicit zeros stay in the pattern), then updated each tick with ``update(q=, l=, u=, Ax=)`` and
warm-started from the previous tick's solution. A tick whose status is not ``solved`` counts as a
failure (:attr:`Controller.qp_failures`); its solution is still used when it is finite and the
problem was not declared infeasible, otherwise a safe fallback is applied (hold q_ref / τ = h).

Timing: :attr:`Controller.timing` holds the last tick's wall-clock split (``time.perf_counter``)
into ``dynamics`` (pinocchio terms + orientation DS), ``ds`` (the task DS query) and ``solve``
(QP update + solve, or the closed-form torque), and ``total``.

Modules: :mod:`~geods_cli.robot.controllers.settings` (the settings dataclasses),
:mod:`~geods_cli.robot.controllers.base` (:class:`Controller`, :class:`RobotState`, the DS
types), one module per controller (:mod:`~geods_cli.robot.controllers.operational_space`,
:mod:`~geods_cli.robot.controllers.qp_ik`, :mod:`~geods_cli.robot.controllers.qp_id`) and
:mod:`~geods_cli.robot.controllers.qp` (the OSQP problem both QPs update); this package holds the
registry and re-exports their public names.
"""

from __future__ import annotations

from geods_cli.errors import ConfigError
from geods_cli.robot.controllers.base import (AccelerationField, Controller, RobotState, TickTiming,
                                              VelocityField)
from geods_cli.robot.controllers.operational_space import OperationalSpaceController
from geods_cli.robot.controllers.qp_id import QPIDController
from geods_cli.robot.controllers.qp_ik import QPIKController
from geods_cli.robot.controllers.settings import (ControllerSettings, OperationalSpaceSettings, OSQPSettings,
                                                  QPIDSettings, QPIKSettings)
from geods_cli.robot.model import PandaModel

__all__ = [
    "AccelerationField",
    "CONTROLLERS",
    "Controller",
    "ControllerSettings",
    "OSQPSettings",
    "OperationalSpaceController",
    "OperationalSpaceSettings",
    "QPIDController",
    "QPIDSettings",
    "QPIKController",
    "QPIKSettings",
    "RobotState",
    "TickTiming",
    "VelocityField",
    "make_controller",
]


CONTROLLERS: dict[str, type[Controller]] = {
    OperationalSpaceController.name: OperationalSpaceController,
    QPIKController.name: QPIKController,
    QPIDController.name: QPIDController,
}
"""Name → controller class."""


def make_controller(settings: ControllerSettings, model: PandaModel, dt: float) -> Controller:
    """Build the controller named ``settings.name``.

    Raises
    ------
    ConfigError
        For an unknown name (the message lists the known ones).
    """
    try:
        cls = CONTROLLERS[settings.name]
    except KeyError:
        raise ConfigError(
            f"unknown controller '{settings.name}'; use one of {', '.join(CONTROLLERS)}"
        ) from None
    return cls(model, settings, dt)
