"""Passive operational-space (damping) control: the ``operational_space`` controller."""

from __future__ import annotations

import numpy as np

from geods_cli.errors import ConfigError
from geods_cli.robot.controllers.base import Controller
from geods_cli.robot.controllers.settings import ControllerSettings
from geods_cli.robot.model import Kinematics, PandaModel

__all__ = ["OperationalSpaceController"]


class OperationalSpaceController(Controller):
    """Passive DS control in operational space (Kronander & Billard 2016; paper §Robotics).

    τ = J_tᵀ F + N_tᵀ τ_posture + h(q, q̇) + τ_shield,   F = −D_t (J_t q̇ − f_t),
    N_tᵀ = I − J_tᵀ J̄_tᵀ,   J̄_t = M⁻¹J_tᵀ(J_t M⁻¹ J_tᵀ)⁻¹,   τ_posture = −k(q − q_p) − d q̇,

    D_t = blockdiag(D_v, B D_ω Bᵀ). F is a damper around the DS velocity: the DS f is the only
    energy source, and with f ≡ 0 the arm only loses kinetic energy (tested). τ_shield is the
    joint-limit shield of :class:`OperationalSpaceSettings` (not in the paper). The posture term is needed because the arm has 7 joints and the
    task only 6 (or 5 with a free yaw): J_t has a null space of dimension ≥ 1 (the elbow's
    self-motion) in which F exerts no force, so nothing would hold the elbow: it drifts under the
    Coriolis coupling and the integration error until a joint reaches its limit. The joint PD,
    filtered through the dynamically consistent projector N_tᵀ, stiffens that self-motion toward
    q_posture without producing any task-space acceleration.
    """

    name = "operational_space"
    order = 1

    def __init__(self, model: PandaModel, settings: ControllerSettings, dt: float):
        super().__init__(model, settings, dt)
        s = settings.operational_space
        if len(s.damping) != 6:
            raise ConfigError(f"operational_space.damping needs 6 values, got {len(s.damping)}")
        if s.compensation not in ("nle", "gravity"):
            raise ConfigError(f"unknown compensation '{s.compensation}'; use 'nle' or 'gravity'")
        self._d_lin = np.asarray(s.damping[:3], float)
        self._d_ang = np.diag(np.asarray(s.damping[3:], float))
        lim = self.limits
        self._zone = float(s.limit_zone)
        if self._zone > 0:
            self._k_lim = s.limit_torque * lim.effort / self._zone
        self._v_zone = s.velocity_zone * lim.velocity

    def _torque(self, k: Kinematics, target: np.ndarray) -> np.ndarray:
        s = self.settings.operational_space
        Jt, m = self._Jt, self.m
        f_t = np.empty(m)
        f_t[:3] = target
        f_t[3:] = self._ori_target
        D = np.zeros((m, m))
        D[[0, 1, 2], [0, 1, 2]] = self._d_lin
        if m > 3:
            B = self._B
            D[3:, 3:] = B @ self._d_ang @ B.T
        F = -D @ (Jt @ k.dq - f_t)
        Minv = np.linalg.inv(k.M)
        MinvJt = Minv @ Jt.T
        Lam = np.linalg.inv(Jt @ MinvJt + 1e-8 * np.eye(m))
        Jbar = MinvJt @ Lam
        tau0 = -s.nullspace_stiffness * (k.q - self.q_posture) - s.nullspace_damping * k.dq
        tau0 -= Jt.T @ (Jbar.T @ tau0)
        comp = k.h if s.compensation == "nle" else k.g
        return Jt.T @ F + tau0 + comp + self._shield(k)

    def _shield(self, k: Kinematics) -> np.ndarray:
        """Joint-limit shield torque (7,) (see :class:`OperationalSpaceSettings`)."""
        if self._zone <= 0:
            return np.zeros(7)
        lim, z = self.limits, self._zone
        q, dq = k.q, k.dq
        m_ii = np.diagonal(k.M)
        pen_hi = np.maximum(0.0, q - (lim.upper - z))
        pen_lo = np.maximum(0.0, (lim.lower + z) - q)
        tau = self._k_lim * (pen_lo - pen_hi)
        d = 2.0 * np.sqrt(self._k_lim * m_ii)
        toward = ((pen_hi > 0) & (dq > 0)) | ((pen_lo > 0) & (dq < 0))
        tau -= np.where(toward, d * dq, 0.0)
        over = np.abs(dq) - self._v_zone
        tau -= np.where(over > 0, np.sign(dq) * over * m_ii / 0.02, 0.0)
        return tau
