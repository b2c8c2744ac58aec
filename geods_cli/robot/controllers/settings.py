"""Settings of the task-space controllers (:mod:`geods_cli.robot.controllers`): one dataclass per
controller, the OSQP solver's, and :class:`ControllerSettings`, which picks the controller by name
and holds them all (:meth:`ControllerSettings.paper`: the authors' values)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from geods_cli.config import NonNegative, NonNegativeInt, Positive, PositiveInt
from geods_cli.robot.orientation import OrientationSettings

__all__ = ["ControllerSettings", "OSQPSettings", "OperationalSpaceSettings", "QPIDSettings", "QPIKSettings"]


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
