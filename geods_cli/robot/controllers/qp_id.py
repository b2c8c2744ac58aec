"""Model-based inverse-dynamics QP: the ``qp_id`` controller."""

from __future__ import annotations

import numpy as np

from geods_cli.errors import ConfigError
from geods_cli.robot.controllers.base import Controller, RobotState
from geods_cli.robot.controllers.qp import FixedQP, box_bounds
from geods_cli.robot.controllers.settings import ControllerSettings
from geods_cli.robot.model import Kinematics, PandaModel

__all__ = ["QPIDController"]


class QPIDController(Controller):
    """Model-based inverse-dynamics QP (paper §Robotics, "Model-Based QP", eq. qp_second).

    Each tick, over z = [q̈ (7), τ (7), ξ (m)]:

        min ½(q̈ − q̈_p)ᵀQ(q̈ − q̈_p) + ½(τ − τ_r)ᵀR(τ − τ_r) + ½ξᵀSξ
        s.t. M q̈ − τ = −h                      (rigid-body dynamics)
             J_t q̈ − ξ = a_t − (J̇q̇)_t          (relaxed task acceleration)
             q̈⁻ ≤ q̈ ≤ q̈⁺, with q̈⁺ = min(s_a q̈_max, (s_v q̇⁺ − q̇)/dt,
                                          2(q⁺ − δ − q − T q̇)/T²)  (and symmetric q̈⁻)
             −s_τ τ⁺ ≤ τ ≤ s_τ τ⁺

    with q̈_p = N(−k(q − q_posture) − d q̇) (N the task's null-space projector, so the posture
    never competes with the task). The applied torque is τ*. Where the position/velocity bounds
    conflict with the acceleration limits, the acceleration limits win
    (:func:`~geods_cli.robot.controllers.qp.box_bounds`).
    """

    name = "qp_id"
    order = 2

    def __init__(self, model: PandaModel, settings: ControllerSettings, dt: float):
        super().__init__(model, settings, dt)
        s = settings.qp_id
        if s.torque_reference not in ("gravity", "nle", "zero"):
            raise ConfigError(
                f"unknown torque_reference '{s.torque_reference}'; use 'gravity', 'nle' or 'zero'")
        m = self.m
        n = 14 + m
        P = np.diag(np.r_[np.full(7, s.acceleration_weight), np.full(7, s.torque_weight),
                          np.full(m, s.slack_weight)])
        rows = 7 + m + 14
        mask = np.zeros((rows, n), bool)
        mask[:7, :7] = True                            # M
        mask[:7, 7:14] = np.eye(7, dtype=bool)         # −I
        mask[7:7 + m, :7] = True                       # J_t
        mask[7:7 + m, 14:] = np.eye(m, dtype=bool)     # −I
        mask[7 + m:, :14] = np.eye(14, dtype=bool)     # boxes
        self.qp = FixedQP(P, mask, settings.osqp)
        A = np.zeros((rows, n))
        A[:7, 7:14] = -np.eye(7)
        A[7:7 + m, 14:] = -np.eye(m)
        A[7 + m:, :14] = np.eye(14)
        self._A = A
        self._qlin = np.zeros(n)
        self._l = np.zeros(rows)
        self._u = np.zeros(rows)
        lim = self.limits
        self._lo = lim.lower + s.position_margin
        self._hi = lim.upper - s.position_margin
        self._vmax = s.velocity_scale * lim.velocity
        self._amax = s.acceleration_scale * lim.acceleration
        self._tmax = s.torque_scale * lim.effort
        self._kp = s.posture_stiffness
        self._kd = s.posture_damping if s.posture_damping > 0 else 2.0 * np.sqrt(self._kp)
        self._last_tau = np.zeros(7)

    def _reset(self, state: RobotState) -> None:
        self._last_tau = self.model.gravity(state.q)

    def _torque(self, k: Kinematics, target: np.ndarray) -> np.ndarray:
        s = self.settings.qp_id
        m, A, l, u = self.m, self._A, self._l, self._u
        A[:7, :7] = k.M
        A[7:7 + m, :7] = self._Jt
        l[:7] = u[:7] = -k.h
        l[7:10] = u[7:10] = target - self._Jdq_t[:3]
        l[10:7 + m] = u[10:7 + m] = self._ori_target - self._Jdq_t[3:]
        T, dt = s.limit_horizon, self.dt
        q, dq = k.q, k.dq
        lo, hi = box_bounds(
            [-self._amax, (-self._vmax - dq) / dt, 2.0 * (self._lo - q - T * dq) / T**2],
            [self._amax, (self._vmax - dq) / dt, 2.0 * (self._hi - q - T * dq) / T**2],
            -self._amax, self._amax)
        r = 7 + m
        l[r:r + 7], u[r:r + 7] = lo, hi
        l[r + 7:], u[r + 7:] = -self._tmax, self._tmax
        qdd_p = -self._kp * (q - self.q_posture) - self._kd * dq
        if s.project_posture:
            qdd_p = self._nullspace() @ qdd_p
        self._qlin[:7] = -s.acceleration_weight * qdd_p
        tau_r = k.g if s.torque_reference == "gravity" else (
            k.h if s.torque_reference == "nle" else 0.0)
        self._qlin[7:14] = -s.torque_weight * tau_r
        self.qp.update(A, self._qlin, l, u)
        x, self.qp_status, solved, usable = self.qp.solve()
        if not solved:
            self.qp_failures += 1
        if usable:
            tau = np.clip(x[7:14], -self._tmax, self._tmax)
        else:
            self.qp_fallbacks += 1
            tau = np.clip(k.h, -self._tmax, self._tmax)
        self._last_tau = tau
        return tau
