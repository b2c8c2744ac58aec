"""The interface every task-space controller implements (:class:`Controller`), the measured state
it reads (:class:`RobotState`), the timing of one tick (:class:`TickTiming`) and the DS callables
it consumes (:data:`VelocityField`, order 1; :data:`AccelerationField`, order 2)."""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

from geods_cli.errors import ConfigError
from geods_cli.robot.controllers.settings import ControllerSettings
from geods_cli.robot.model import Kinematics, PandaModel
from geods_cli.robot.orientation import OrientationDS

__all__ = ["AccelerationField", "Controller", "RobotState", "TickTiming", "VelocityField"]

VelocityField = Callable[[np.ndarray], np.ndarray]
AccelerationField = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass
class RobotState:
    """Measured joint state: q, dq (7,), time t (s)."""

    q: np.ndarray
    dq: np.ndarray
    t: float = 0.0


@dataclass
class TickTiming:
    """Wall-clock seconds of one control tick, split by stage."""

    dynamics: float = 0.0
    ds: float = 0.0
    solve: float = 0.0

    @property
    def total(self) -> float:
        return self.dynamics + self.ds + self.solve


# ---------------------------------------------------------------------------- base class
class Controller(ABC):
    """A torque controller tracking a task-space DS.

    Parameters
    ----------
    model : PandaModel
    settings : ControllerSettings
    dt : float
        Control period (s).

    Hooks
    -----
    :meth:`_reset` (controller-specific state) and :meth:`_torque` (the law). :meth:`command`
    computes the shared terms, queries the DS and times the stages.
    """

    name: ClassVar[str]
    order: ClassVar[int]

    def __init__(self, model: PandaModel, settings: ControllerSettings, dt: float):
        if settings.posture not in ("initial", "middle"):
            raise ConfigError(f"unknown posture '{settings.posture}'; use 'initial' or 'middle'")
        self.model = model
        self.settings = settings
        self.dt = float(dt)
        self.limits = model.limits
        self.orientation = OrientationDS(settings.orientation)
        self.m = 3 + self.orientation.rows
        self.kin = Kinematics()
        self.timing = TickTiming()
        self.qp_failures = 0
        self.qp_fallbacks = 0
        self.qp_status = "n/a"
        self.q_posture = self.limits.middle.copy()
        self._Jt = np.zeros((self.m, 7))
        self._Jdq_t = np.zeros(self.m)
        self._B = np.zeros((self.orientation.rows, 3))

    def reset(self, state: RobotState) -> None:
        """Start a new episode at ``state``: posture and orientation targets, counters, solver
        warm start."""
        k = self.model.compute(state.q, state.dq, self.kin)
        self.orientation.set_target(k.R)
        if self.settings.posture == "initial":
            self.q_posture = np.array(state.q, float)
        self.qp_failures = 0
        self.qp_fallbacks = 0
        self.qp_status = "n/a"
        self._reset(state)

    def command(self, state: RobotState, ds: VelocityField | AccelerationField) -> np.ndarray:
        """Joint torques (7,) for the measured ``state`` and the task DS ``ds``
        (order 1: ``ds(p)``; order 2: ``ds(p, v)``; p, v flange position/velocity (3,))."""
        t0 = time.perf_counter()
        k = self.model.compute(state.q, state.dq, self.kin, dynamics=True)
        kt = self._task_kinematics(k)
        self._task_terms(kt)
        t1 = time.perf_counter()
        if self.order == 1:
            target = np.asarray(ds(kt.p), float)
        else:
            target = np.asarray(ds(kt.p, kt.twist[:3]), float)
        t2 = time.perf_counter()
        tau = self._torque(k, target)
        t3 = time.perf_counter()
        self.timing.dynamics, self.timing.ds, self.timing.solve = t1 - t0, t2 - t1, t3 - t2
        return tau

    # shared task terms: J_t, (J̇q̇)_t and the orientation targets
    def _task_terms(self, k: Kinematics) -> None:
        ori = self.orientation
        self._Jt[:3] = k.J[:3]
        self._Jdq_t[:3] = k.Jdot_dq[:3]
        if ori.rows:
            B = ori.basis(k.R)
            self._B = B
            self._Jt[3:] = B @ k.J[3:]
            self._Jdq_t[3:] = B @ k.Jdot_dq[3:]
            if self.order == 1:
                self._ori_target = B @ ori.velocity(k.R)
            else:
                self._ori_target = B @ ori.acceleration(k.R, k.twist[3:])
        else:
            self._ori_target = np.zeros(0)

    def _reset(self, state: RobotState) -> None:
        """Controller-specific reset (default: nothing)."""

    def _task_kinematics(self, k: Kinematics) -> Kinematics:
        """The state at which the task terms and the DS are evaluated (default: measured)."""
        return k

    def _nullspace(self) -> np.ndarray:
        """Kinematic null-space projector N = I − J_t⁺J_t (7, 7) of the current task Jacobian
        (damped pseudo-inverse, λ = 1e-6)."""
        Jt = self._Jt
        X = np.linalg.solve(Jt @ Jt.T + 1e-6 * np.eye(self.m), Jt)
        return np.eye(7) - Jt.T @ X

    @abstractmethod
    def _torque(self, k: Kinematics, target: np.ndarray) -> np.ndarray:
        """The control law: torques (7,) from the model terms ``k`` and the DS output (3,)."""
