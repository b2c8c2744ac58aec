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
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable, ClassVar, Literal

import numpy as np

from geods_cli.config import NonNegative, NonNegativeInt, Positive, PositiveInt
from geods_cli.errors import ConfigError
from geods_cli.robot.model import Kinematics, PandaModel
from geods_cli.robot.orientation import OrientationDS, OrientationSettings

__all__ = [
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
    "make_controller",
]

VelocityField = Callable[[np.ndarray], np.ndarray]
AccelerationField = Callable[[np.ndarray, np.ndarray], np.ndarray]


# ---------------------------------------------------------------------------- settings
@dataclass
class OperationalSpaceSettings:
    """Passive operational-space (damping) control.

    Attributes
    ----------
    damping : 6 floats
        D = diag(d_x, d_y, d_z, d_ωx, d_ωy, d_ωz) (N s/m, N m s/rad); authors' simulation
        (20, 20, 20, 1, 1, 1), default here (100, 100, 100, 1, 1, 1). F = −D(ẋ − f) tracks the
        DS velocity with a lag of about Λ/D (Λ the task-space inertia, a few kg for this arm),
        and a lagging path cuts the demonstrations' corners: 100 N s/m makes the lag five times
        shorter than the authors' 20.
    nullspace_stiffness, nullspace_damping : float
        Joint posture PD τ_posture = −k(q − q_posture) − d q̇ (N m/rad, N m s/rad), projected
        into the task's dynamically consistent null space.
    compensation : {"nle", "gravity"}
        Feed-forward h(q, q̇) (gravity + Coriolis/centrifugal) or g(q) only (paper text).
    limit_zone, limit_torque, velocity_zone : float
        Joint-limit shield (not in the paper, which relies on the robot's own safety stop):
        inside ``limit_zone`` rad of a position limit a spring pushes back, reaching
        ``limit_torque`` × effort limit at the limit, with critical damping toward the limit;
        above ``velocity_zone`` × velocity limit a damper brakes the joint. ``limit_zone = 0``
        disables it.
    """

    damping: tuple[NonNegative, ...] = (100.0, 100.0, 100.0, 1.0, 1.0, 1.0)
    nullspace_stiffness: NonNegative = 10.0
    nullspace_damping: NonNegative = 2.0
    compensation: Literal["nle", "gravity"] = "nle"
    limit_zone: NonNegative = 0.25
    limit_torque: NonNegative = 0.5
    velocity_zone: Positive = 0.8


@dataclass
class QPIKSettings:
    """Model-free velocity QP (inverse kinematics) + joint PD.

    Attributes
    ----------
    joint_weight : float
        Q = q·I on q̇ (authors 1).
    slack_weight : float
        S = s·I on the task slack ξ. The authors used 10; the default here is 1000. The cost
        ½q̇ᵀQq̇ + ½ξᵀSξ makes the QP damped least squares q̇* = J_tᵀ(J_tJ_tᵀ + Q/S)⁻¹f_t away
        from limits, so with S = 10 only J_tJ_tᵀ(J_tJ_tᵀ + 0.1 I)⁻¹ of the DS velocity is
        executed — a fraction that falls far below 1 where J_tJ_tᵀ is small, as near the
        attractor configuration, so the motion stalls short of x*. S = 1000 makes the
        regularisation Q/S a hundred times smaller. (The authors' ``"lookahead"`` servo
        multiplies the velocity by K_pT_la/K_d ≈ 2.1, which offsets the loss.)
    kp, kd : 7 floats
        Joint PD gains. The authors' are Kp = (700×4, 500, 500, 50), Kd = (10×6, 1); joint 7
        here defaults to 200 / 4: panda.urdf's placeholder inertias (0.1 kg m² per link) give
        the wrist ≈0.4 kg m², against which K_p = 50 holds only 2.5 N m at the 0.05 rad
        tracking clamp, too little against the base's coupling torques to keep joint 7 within
        its limit.
    posture_gain : float
        k (1/s) of a velocity reference q̇_posture = −k(q − q_posture) in the cost
        ½(q̇ − q̇_posture)ᵀQ(q̇ − q̇_posture); 0 (authors) disables it. The default 0.5 keeps the
        redundant joints near the hand-over posture: without it the elbow can drift onto its
        limit while the task is still under way, and a path bent around an obstacle then stops
        short of x*.
    limit_horizon : float
        T (s) of the position-limit look-ahead q⁻ ≤ q_ref + T q̇ ≤ q⁺ (paper: T = dt, which
        lets a joint arrive at full speed; a longer T makes the approach exponential).
    position_margin : float
        Limits are tightened by this much (rad) so that the PD tracking error stays inside.
    velocity_scale : float
        |q̇*| ≤ scale × velocity limit. The PD does not cancel the coupling torques of the
        (heavy, placeholder-inertia) arm, so in whole-arm motions a joint can run faster than its
        reference: 0.8 leaves that margin below the limit.
    acceleration_scale : float
        Rate limit |q̇ − q̇*_prev| ≤ scale × q̈_max × dt (datasheet q̈_max; not in the paper):
        a first-order DS can step its velocity (e.g. at the hand-over), which the joint PD would
        overshoot past the velocity limit. 0 disables it.
    max_tracking_error : float
        |q_ref − q| is clamped to this (rad) so the reference cannot wind up during a push.
    reference : {"integrate", "lookahead"}
        ``"integrate"``: q_ref ← q_ref + dt q̇*, with the DS and J evaluated at q_ref (a
        kinematic integrator tracked by the PD). ``"lookahead"`` (the authors' code):
        q_ref = q + T_la q̇* with zero reference velocity, DS and J at the measured state;
        the PD then acts as a velocity servo τ = K_p T_la q̇* − K_d q̇ + g.
    lookahead_time : float
        T_la (s) of ``"lookahead"`` (authors 0.03).
    """

    joint_weight: Positive = 1.0
    slack_weight: Positive = 1000.0
    kp: tuple[NonNegative, ...] = (700.0, 700.0, 700.0, 700.0, 500.0, 500.0, 200.0)
    kd: tuple[NonNegative, ...] = (10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 4.0)
    posture_gain: NonNegative = 0.5
    limit_horizon: Positive = 0.1
    position_margin: NonNegative = 0.05
    velocity_scale: Positive = 0.8
    acceleration_scale: NonNegative = 1.0
    max_tracking_error: Positive = 0.05
    reference: Literal["integrate", "lookahead"] = "integrate"
    lookahead_time: Positive = 0.03


@dataclass
class QPIDSettings:
    """Model-based inverse-dynamics QP.

    Attributes
    ----------
    acceleration_weight, torque_weight, slack_weight : float
        Q, R, S of ½(q̈ − q̈_p)ᵀQ(q̈ − q̈_p) + ½(τ − τ_r)ᵀR(τ − τ_r) + ½ξᵀSξ. The authors
        used 1, 0.1, 70; the default S here is 1e4. With a small S the task acceleration is
        traded against Q and R, and the executed path leaves the DS's (a straight-line linear DS
        bows off its line); a large S makes the task constraint nearly hard.
    posture_stiffness, posture_damping : float
        Posture acceleration reference q̈_p = N(−k(q − q_posture) − d q̇), N the task's null-space
        projector (authors k = 1, d = 2√k, unprojected; damping ≤ 0 means 2√k). Unprojected,
        the posture pull competes with the task through the slack and leaves a steady-state
        error.
    project_posture : bool
        Apply N (default); False is the authors' unprojected form.
    torque_reference : {"gravity", "nle", "zero"}
        τ_r: g(q) (authors), h(q, q̇), or 0.
    limit_horizon : float
        T (s) of the position look-ahead q⁻ ≤ q + T q̇ + ½T² q̈ ≤ q⁺ (paper: T = dt).
        The velocity look-ahead is one tick: q̇⁻ ≤ q̇ + dt q̈ ≤ q̇⁺ (paper).
    position_margin : float
        Position limits tightened by this (rad).
    velocity_scale, acceleration_scale, torque_scale : float
        Fractions of the velocity, acceleration (datasheet) and effort limits enforced.
    """

    acceleration_weight: NonNegative = 1.0
    torque_weight: NonNegative = 0.1
    slack_weight: Positive = 1e4
    posture_stiffness: NonNegative = 1.0
    posture_damping: float = 0.0
    project_posture: bool = True
    torque_reference: Literal["gravity", "nle", "zero"] = "gravity"
    limit_horizon: Positive = 0.15
    position_margin: NonNegative = 0.02
    velocity_scale: Positive = 0.9
    acceleration_scale: Positive = 1.0
    torque_scale: Positive = 1.0


@dataclass
class OSQPSettings:
    """OSQP solver settings shared by the QP controllers (see the OSQP documentation)."""

    eps_abs: NonNegative = 1e-5
    eps_rel: NonNegative = 1e-5
    max_iter: PositiveInt = 4000
    polishing: bool = False
    adaptive_rho: bool = True
    check_termination: NonNegativeInt = 5  # every k iterations (0: never, run max_iter)


@dataclass
class ControllerSettings:
    """Which controller, and the settings of each (only the chosen one's are used).

    Attributes
    ----------
    name : {"operational_space", "qp_ik", "qp_id"}
    orientation : OrientationSettings
        Orientation DS (first order for operational_space / qp_ik, second order for qp_id).
    posture : {"initial", "middle"}
        q_posture for the null-space / posture terms: the configuration at reset, or the middle
        of the joint ranges (authors' QP-ID).
    """

    name: Literal["operational_space", "qp_ik", "qp_id"] = "operational_space"
    orientation: OrientationSettings = field(default_factory=OrientationSettings)
    posture: Literal["initial", "middle"] = "initial"
    operational_space: OperationalSpaceSettings = field(default_factory=OperationalSpaceSettings)
    qp_ik: QPIKSettings = field(default_factory=QPIKSettings)
    qp_id: QPIDSettings = field(default_factory=QPIDSettings)
    osqp: OSQPSettings = field(default_factory=OSQPSettings)

    @classmethod
    def paper(cls, name: str = "operational_space") -> "ControllerSettings":
        """The authors' simulation settings (epfl-lasa/demo-learn-embedding ``src/sim_*.cpp``):
        orientation DS output zero (``mode="full"``, stiffness 0: ω_d = 0, ω̇_d = 0), no
        null-space posture or limit shield in operational space, QP-IK S = 10 with the
        ``"lookahead"`` servo, QP-ID S = 70 with an unprojected posture pull toward the middle
        of the joint ranges (k = 1), paper look-ahead T = dt on the limits."""
        return cls(
            name=name,
            orientation=OrientationSettings(mode="full", stiffness=0.0),
            posture="middle" if name == "qp_id" else "initial",
            operational_space=OperationalSpaceSettings(damping=(20.0, 20.0, 20.0, 1.0, 1.0, 1.0),
                                                       nullspace_stiffness=0.0,
                                                       nullspace_damping=0.0, limit_zone=0.0),
            qp_ik=QPIKSettings(slack_weight=10.0, reference="lookahead", acceleration_scale=0.0,
                               kp=(700.0, 700.0, 700.0, 700.0, 500.0, 500.0, 50.0),
                               kd=(10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 1.0),
                               limit_horizon=1e-3, position_margin=0.0, velocity_scale=1.0, posture_gain=0.0),
            qp_id=QPIDSettings(slack_weight=70.0, project_posture=False, limit_horizon=1e-3,
                               position_margin=0.0, velocity_scale=1.0),
        )


# ---------------------------------------------------------------------------- state, timing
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


# ---------------------------------------------------------------------------- operational space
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


# ---------------------------------------------------------------------------- OSQP helper
class _FixedQP:
    """An OSQP problem with a fixed sparsity pattern and dense-matrix updates.

    Parameters
    ----------
    P : (n, n) ndarray
        Cost Hessian (only its upper triangle's pattern and values are used; fixed).
    A_mask : (rows, n) bool ndarray
        Structural non-zeros of A (entries that may ever be non-zero, explicit zeros kept).
    settings : OSQPSettings
    """

    def __init__(self, P: np.ndarray, A_mask: np.ndarray, settings: OSQPSettings):
        import osqp
        import scipy.sparse as sp

        n = P.shape[0]
        rows = A_mask.shape[0]
        A_t = sp.csc_matrix(A_mask.astype(float))
        A_t.sort_indices()
        self._ai = A_t.indices.copy()
        self._aj = np.repeat(np.arange(n), np.diff(A_t.indptr))
        P_csc = sp.csc_matrix(np.triu(P))
        self._new_api = hasattr(osqp, "SolverStatus")  # osqp ≥ 1.0 renamed settings
        kw = dict(verbose=False, eps_abs=settings.eps_abs, eps_rel=settings.eps_rel,
                  max_iter=settings.max_iter, adaptive_rho=settings.adaptive_rho,
                  check_termination=settings.check_termination)
        if self._new_api:
            kw.update(warm_starting=True, polishing=settings.polishing)
        else:  # pragma: no cover - osqp 0.6
            kw.update(warm_start=True, polish=settings.polishing)
        self.solver = osqp.OSQP()
        self.solver.setup(P_csc, np.zeros(n), A_t, -np.ones(rows), np.ones(rows), **kw)
        self.n, self.rows = n, rows
        self.iterations = 0
        self.run_time = 0.0
        """OSQP's own wall time of the last solve (s; setup excluded, update + solve)."""

    def update(self, A: np.ndarray, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        """New dense A (values read on the fixed pattern), linear cost and bounds."""
        self.solver.update(q=q, l=l, u=u, Ax=A[self._ai, self._aj])

    def solve(self) -> tuple[np.ndarray, str, bool, bool]:
        """Returns (x, status, solved, usable)."""
        res = self.solver.solve(raise_error=False) if self._new_api else self.solver.solve()
        info = res.info
        self.iterations = int(info.iter)
        self.run_time = float(info.run_time)
        status = str(info.status)
        solved = status == "solved"
        x = res.x
        usable = (x is not None and "infeasible" not in status and "convex" not in status
                  and bool(np.all(np.isfinite(x))))
        return x, status, solved, usable


def _box(lo_list, hi_list, hard_lo, hard_hi):
    """Intersection of lower/upper bounds; where it is empty, both become the midpoint clipped to
    the hard box (so the QP stays feasible and the hard limit wins)."""
    lo = np.maximum.reduce(lo_list)
    hi = np.minimum.reduce(hi_list)
    bad = lo > hi
    if np.any(bad):
        mid = np.clip(0.5 * (lo + hi), hard_lo, hard_hi)
        lo = np.where(bad, mid, lo)
        hi = np.where(bad, mid, hi)
    return lo, hi


# ---------------------------------------------------------------------------- QP IK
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
        self.qp = _FixedQP(P, mask, settings.osqp)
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
        lo, hi = _box(lo_list, hi_list, -self._vmax, self._vmax)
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


# ---------------------------------------------------------------------------- QP ID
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
    conflict with the acceleration limits, the acceleration limits win (see ``_box``).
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
        self.qp = _FixedQP(P, mask, settings.osqp)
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
        lo, hi = _box(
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


# ---------------------------------------------------------------------------- registry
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
