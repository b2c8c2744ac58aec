"""Model-free velocity QP (inverse kinematics) + joint PD: the ``qp_ik`` controller."""

from __future__ import annotations

import numpy as np

from geods_cli.errors import ConfigError
from geods_cli.robot.controllers.base import Controller, RobotState
from geods_cli.robot.controllers.qp import FixedQP, box_bounds
from geods_cli.robot.controllers.settings import ControllerSettings
from geods_cli.robot.model import Kinematics, PandaModel

__all__ = ["QPIKController"]


class QPIKController(Controller):
    """Model-free QP inverse kinematics + joint PD (paper §Robotics, "Model-Free QP").

    Each tick, over z = [q̇ (7), ξ (m)]:

        min ½(q̇ − q̇_p)ᵀQ(q̇ − q̇_p) + ½ξᵀSξ
        s.t. J_t q̇ − ξ = f_t,
             max(−s_v q̇⁺, (q⁻ + δ − q_ref)/T, q̇*_prev − s_a q̈⁺dt) ≤ q̇
                 ≤ min(s_v q̇⁺, (q⁺ − δ − q_ref)/T, q̇*_prev + s_a q̈⁺dt),

    with q̇_p = N(−k(q_ref − q_posture)) (off by default) and J_t, f_t evaluated at q_ref
    (``reference="integrate"``). Then q_ref ← q_ref + dt q̇* (clamped to |q_ref − q| ≤ e_max and
    to the limits) and τ = K_p(q_ref − q) + K_d(q̇* − q̇) + g(q). The model enters only through
    the kinematics and g.
    """

    name = "qp_ik"
    order = 1

    def __init__(self, model: PandaModel, settings: ControllerSettings, dt: float):
        super().__init__(model, settings, dt)
        s = settings.qp_ik
        if len(s.kp) != 7 or len(s.kd) != 7:
            raise ConfigError("qp_ik.kp and qp_ik.kd need 7 values each")
        if s.reference not in ("integrate", "lookahead"):
            raise ConfigError(
                f"unknown qp_ik.reference '{s.reference}'; use 'integrate' or 'lookahead'")
        m = self.m
        n = 7 + m
        P = np.diag(np.r_[np.full(7, s.joint_weight), np.full(m, s.slack_weight)])
        mask = np.zeros((m + 7, n), bool)
        mask[:m, :7] = True
        mask[:m, 7:] = np.eye(m, dtype=bool)
        mask[m:, :7] = np.eye(7, dtype=bool)
        self.qp = FixedQP(P, mask, settings.osqp)
        self._A = np.zeros((m + 7, n))
        self._A[:m, 7:] = -np.eye(m)
        self._A[m:, :7] = np.eye(7)
        self._qlin = np.zeros(n)
        self._l = np.zeros(m + 7)
        self._u = np.zeros(m + 7)
        self.kp = np.asarray(s.kp, float)
        self.kd = np.asarray(s.kd, float)
        self.q_ref = np.zeros(7)
        self.dq_ref = np.zeros(7)
        self._kref = Kinematics()
        lim = self.limits
        self._lo = lim.lower + s.position_margin
        self._hi = lim.upper - s.position_margin
        self._vmax = s.velocity_scale * lim.velocity

    def _reset(self, state: RobotState) -> None:
        self.q_ref = np.array(state.q, float)
        self.dq_ref = np.zeros(7)
        self._kref = Kinematics()

    def _task_kinematics(self, k: Kinematics) -> Kinematics:
        if self.settings.qp_ik.reference == "lookahead":
            return k
        # The velocity QP is a kinematic integrator: evaluating the DS and J at the measured
        # state would close the DS loop around the lightly damped joint PD (the placeholder
        # inertias of panda.urdf give the authors' gains ζ ≈ 0.1) and sustain an oscillation.
        # At q_ref the loop is exact; the PD tracks the integrated reference.
        return self.model.compute(self.q_ref, self.dq_ref, self._kref, dynamics=False)

    def _torque(self, k: Kinematics, target: np.ndarray) -> np.ndarray:
        s = self.settings.qp_ik
        m, A = self.m, self._A
        A[:m, :7] = self._Jt
        self._l[:3] = self._u[:3] = target
        self._l[3:m] = self._u[3:m] = self._ori_target
        T = s.limit_horizon
        lo_list = [-self._vmax, (self._lo - self.q_ref) / T]
        hi_list = [self._vmax, (self._hi - self.q_ref) / T]
        if s.acceleration_scale > 0:
            step = s.acceleration_scale * self.limits.acceleration * self.dt
            lo_list.append(self.dq_ref - step)
            hi_list.append(self.dq_ref + step)
        lo, hi = box_bounds(lo_list, hi_list, -self._vmax, self._vmax)
        self._l[m:], self._u[m:] = lo, hi
        if s.posture_gain > 0:
            dq_p = self._nullspace() @ (-s.posture_gain * (self.q_ref - self.q_posture))
            self._qlin[:7] = -s.joint_weight * dq_p
        self.qp.update(A, self._qlin, self._l, self._u)
        x, self.qp_status, solved, usable = self.qp.solve()
        if not solved:
            self.qp_failures += 1
        if usable:
            dq_star = np.clip(x[:7], lo, hi)
        else:
            self.qp_fallbacks += 1
            dq_star = np.zeros(7)
        if s.reference == "lookahead":
            q_ref = np.clip(k.q + s.lookahead_time * dq_star, self.limits.lower, self.limits.upper)
            self.q_ref, self.dq_ref = k.q.copy(), dq_star
            return self.kp * (q_ref - k.q) - self.kd * k.dq + k.g
        q_ref = self.q_ref + self.dt * dq_star
        e = s.max_tracking_error
        np.clip(q_ref, k.q - e, k.q + e, out=q_ref)
        np.clip(q_ref, self.limits.lower, self.limits.upper, out=q_ref)
        self.q_ref, self.dq_ref = q_ref, dq_star
        return self.kp * (q_ref - k.q) + self.kd * (dq_star - k.dq) + k.g
