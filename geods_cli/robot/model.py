"""Pinocchio model of the Franka Emika Panda arm (7 joints, fingers locked).

The model is pybullet_data's ``franka_panda/panda.urdf`` — the same file the pybullet world loads,
so the two simulators share every mass, inertia and joint axis (their mass matrices agree to
1e-15, see ``tests/robot/test_model.py``). Its link inertias are placeholders (0.1 kg m² on every
diagonal); the kinematics are the real Panda's.

Conventions (stated once for the whole ``robot`` package)
--------------------------------------------------------
* Joint vectors ``q, dq, ddq, tau`` have shape (7,), joints ``panda_joint1..7`` in order.
* The end-effector frame is ``panda_link8`` (the flange, 0.107 m beyond joint 7). The recorded
  Franka demonstrations' ``x, y, z`` are this frame's origin: FK of the recorded joint angles
  reproduces them to 5e-6 m, and their axis-angle column reproduces its rotation. (``panda_hand``
  has the same origin, rotated −45° about z; ``panda_grasptarget`` is 0.105 m further out.)
* Positions and rotations are in the robot base frame (``panda_link0`` = world).
* Jacobians are 6×7 in ``LOCAL_WORLD_ALIGNED``: rows 0–2 map q̇ to the flange origin's linear
  velocity in world axes, rows 3–5 to the angular velocity ω in world axes (pinocchio's
  [linear; angular] ordering). ``J̇q̇`` is the matching classical acceleration bias, so the
  flange's linear acceleration is ``J[:3] q̈ + (J̇q̇)[:3]`` and its angular acceleration
  ``J[3:] q̈ + (J̇q̇)[3:]``.
* Dynamics: ``M(q) q̈ + h(q, q̇) = τ`` with ``h = C(q, q̇) q̇ + g(q)`` (pinocchio ``rnea`` with
  q̈ = 0), ``g(q)`` the gravity torque. Gravity is −9.81 m/s² along world z.

Joint limits
------------
The URDF gives position, velocity and effort limits for all seven joints (none missing or zero):
velocity 2.175 rad/s (joints 1–4) and 2.61 rad/s (5–7), effort 87 N m (1–4) and 12 N m (5–7),
which are Franka's datasheet values. Its hard position limits (``<limit lower/upper>``, e.g.
±2.9671 rad) are wider than the datasheet's; the datasheet's are in the URDF's
``safety_controller`` soft limits (e.g. ±2.8973 rad, joint 4 [−3.0718, −0.0698]). The default
``limits="datasheet"`` enforces those soft limits; ``"urdf"`` uses the hard ones. The URDF has no
acceleration limits; the datasheet's (15, 7.5, 10, 12.5, 15, 20, 20) rad/s² are used.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "ARM_JOINTS",
    "EE_FRAME",
    "FINGER_JOINTS",
    "HOME_CONFIGURATION",
    "JointLimits",
    "PandaModel",
    "Kinematics",
    "panda_urdf_path",
]

ARM_JOINTS: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")
EE_FRAME = "panda_link8"
"""The flange; the frame of the recorded demonstrations (see the module docstring)."""
FINGER_POSITION = 0.02
"""Finger opening (m, each finger) at which the fingers are locked: mid-range, away from the
joint stops so that pybullet's position-held fingers do not chatter against a limit."""

ACCELERATION_LIMITS = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
"""Franka Panda datasheet joint acceleration limits (rad/s²); the URDF has none."""

HOME_CONFIGURATION = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785398163397])
"""A ready pose (flange ≈ (0.46, 0, 0.51) m, tool axis straight down), inside all datasheet
limits; used when a demonstration carries no joint angles."""


def panda_urdf_path() -> Path:
    """Path of pybullet_data's ``franka_panda/panda.urdf``."""
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


@dataclass(frozen=True)
class JointLimits:
    """Joint limits of the 7 arm joints, each an array of shape (7,).

    Attributes
    ----------
    lower, upper : position limits (rad)
    velocity : |q̇| limit (rad/s)
    effort : |τ| limit (N m)
    acceleration : |q̈| limit (rad/s²)
    source : str, where the position limits come from ("datasheet" or "urdf")
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    acceleration: np.ndarray
    source: str = "datasheet"

    @property
    def middle(self) -> np.ndarray:
        """Mid-range configuration (the authors' initial and posture configuration)."""
        return 0.5 * (self.lower + self.upper)

    def position_violated(self, q: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Boolean (..., 7): joint outside [lower − tol, upper + tol]."""
        return (q < self.lower - tol) | (q > self.upper + tol)

    def velocity_violated(self, dq: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Boolean (..., 7): |q̇| above the limit + tol."""
        return np.abs(dq) > self.velocity + tol


def _read_urdf_limits(urdf: Path) -> dict[str, dict[str, float]]:
    root = ET.parse(urdf).getroot()
    out: dict[str, dict[str, float]] = {}
    for joint in root.iter("joint"):
        name = joint.get("name")
        if name not in ARM_JOINTS:
            continue
        lim, soft = joint.find("limit"), joint.find("safety_controller")
        entry = {k: float(lim.get(k, "nan")) for k in ("lower", "upper", "velocity", "effort")}
        if soft is not None:
            entry["soft_lower"] = float(soft.get("soft_lower_limit", "nan"))
            entry["soft_upper"] = float(soft.get("soft_upper_limit", "nan"))
        out[name] = entry
    return out


# Franka Panda datasheet (used where the URDF lacks a value or has zero).
_DATASHEET_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
_DATASHEET_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
_DATASHEET_VELOCITY = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
_DATASHEET_EFFORT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])


def load_limits(urdf: Path | None = None, which: str = "datasheet") -> JointLimits:
    """Joint limits from the URDF (datasheet values fill anything missing or zero).

    Parameters
    ----------
    urdf : Path, optional
        Default :func:`panda_urdf_path`.
    which : {"datasheet", "urdf"}
        Position limits: the URDF's ``safety_controller`` soft limits (= datasheet) or its hard
        ``<limit>`` values.
    """
    if which not in ("datasheet", "urdf"):
        from geods_cli.errors import ConfigError

        raise ConfigError(f"unknown joint-limit source '{which}'; use 'datasheet' or 'urdf'")
    raw = _read_urdf_limits(Path(urdf) if urdf is not None else panda_urdf_path())

    def column(key: str, fallback: np.ndarray) -> np.ndarray:
        vals = np.array([raw.get(j, {}).get(key, np.nan) for j in ARM_JOINTS])
        bad = ~np.isfinite(vals) | (vals == 0.0) if key in ("velocity", "effort") else ~np.isfinite(vals)
        return np.where(bad, fallback, vals)

    if which == "datasheet":
        lower, upper = column("soft_lower", _DATASHEET_LOWER), column("soft_upper", _DATASHEET_UPPER)
    else:
        lower, upper = column("lower", _DATASHEET_LOWER), column("upper", _DATASHEET_UPPER)
    return JointLimits(
        lower=lower, upper=upper,
        velocity=column("velocity", _DATASHEET_VELOCITY),
        effort=column("effort", _DATASHEET_EFFORT),
        acceleration=ACCELERATION_LIMITS.copy(), source=which,
    )


class Kinematics:
    """Mutable record of one state's kinematic and dynamic terms, filled by
    :meth:`PandaModel.compute` (reused between ticks to avoid allocation).

    Attributes
    ----------
    q, dq : (7,)
    p : (3,) flange position; R : (3, 3) flange rotation (columns = flange axes in world)
    J : (6, 7) LOCAL_WORLD_ALIGNED Jacobian; twist : (6,) = J q̇ ([v; ω])
    Jdot_dq : (6,) classical acceleration bias J̇q̇
    M : (7, 7) symmetric mass matrix; h : (7,) nonlinear effects; g : (7,) gravity torque
    """

    __slots__ = ("q", "dq", "p", "R", "J", "twist", "Jdot_dq", "M", "h", "g")

    def __init__(self) -> None:
        z7 = np.zeros(7)
        self.q, self.dq = z7.copy(), z7.copy()
        self.p, self.R = np.zeros(3), np.eye(3)
        self.J, self.twist, self.Jdot_dq = np.zeros((6, 7)), np.zeros(6), np.zeros(6)
        self.M, self.h, self.g = np.eye(7), z7.copy(), z7.copy()


class PandaModel:
    """Kinematics and rigid-body dynamics of the Panda arm (pinocchio, fingers locked).

    Parameters
    ----------
    urdf : Path, optional
        Default :func:`panda_urdf_path` (pybullet_data's panda.urdf).
    ee_frame : str
        Controlled frame, default :data:`EE_FRAME` (``panda_link8``).
    finger_position : float
        Opening at which both finger joints are locked (m).
    limits : {"datasheet", "urdf"}
        Which position limits :attr:`limits` holds (see :func:`load_limits`).
    """

    nq = 7

    def __init__(self, urdf: Path | None = None, ee_frame: str = EE_FRAME,
                 finger_position: float = FINGER_POSITION, limits: str = "datasheet"):
        import pinocchio as pin

        self._pin = pin
        self.urdf = Path(urdf) if urdf is not None else panda_urdf_path()
        full = pin.buildModelFromUrdf(str(self.urdf))
        q_ref = pin.neutral(full)
        lock = []
        for name in FINGER_JOINTS:
            jid = full.getJointId(name)
            lock.append(jid)
            q_ref[full.joints[jid].idx_q] = finger_position
        self.model = pin.buildReducedModel(full, lock, q_ref)
        self.data = self.model.createData()
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        if tuple(names) != ARM_JOINTS:
            raise RuntimeError(f"unexpected joint order in {self.urdf}: {names}")
        if not self.model.existFrame(ee_frame):
            from geods_cli.errors import ConfigError

            raise ConfigError(f"frame '{ee_frame}' not in {self.urdf.name}; use e.g. '{EE_FRAME}'")
        self.ee_frame = ee_frame
        self.ee_id = self.model.getFrameId(ee_frame)
        self.finger_position = finger_position
        self.limits = load_limits(self.urdf, limits)
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self._zero = np.zeros(7)
        self._il = np.tril_indices(7, -1)

    # ------------------------------------------------------------------ single quantities
    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flange pose: position (3,) and rotation (3, 3) in the base frame."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        T = self.data.oMf[self.ee_id]
        return T.translation.copy(), T.rotation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Flange Jacobian (6, 7), LOCAL_WORLD_ALIGNED, rows [v; ω]."""
        return self._pin.computeFrameJacobian(self.model, self.data, np.asarray(q, float),
                                              self.ee_id, self._lwa).copy()

    def jdot_qdot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Classical acceleration bias J̇q̇ (6,) of the flange (LOCAL_WORLD_ALIGNED)."""
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, np.asarray(q, float), np.asarray(dq, float),
                              self._zero)
        return pin.getFrameClassicalAcceleration(self.model, self.data, self.ee_id,
                                                 self._lwa).vector.copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space mass matrix M(q) (7, 7), symmetric."""
        Mu = self._pin.crba(self.model, self.data, np.asarray(q, float))
        return np.triu(Mu) + np.triu(Mu, 1).T

    def nonlinear_effects(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """h(q, q̇) = C(q, q̇)q̇ + g(q) (7,)."""
        return self._pin.nonLinearEffects(self.model, self.data, np.asarray(q, float),
                                          np.asarray(dq, float)).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque g(q) (7,)."""
        return self._pin.computeGeneralizedGravity(self.model, self.data,
                                                   np.asarray(q, float)).copy()

    # ------------------------------------------------------------------ all at once
    def compute(self, q: np.ndarray, dq: np.ndarray, out: Kinematics | None = None,
                dynamics: bool = True) -> Kinematics:
        """Every term a controller needs at (q, q̇), in one pass.

        Parameters
        ----------
        q, dq : (7,)
        out : Kinematics, optional
            Record to fill (a new one by default).
        dynamics : bool
            Also compute M, h and g (skip for kinematic-only use).
        """
        pin, model, data = self._pin, self.model, self.data
        k = out if out is not None else Kinematics()
        k.q[:] = q
        k.dq[:] = dq
        pin.forwardKinematics(model, data, k.q, k.dq, self._zero)
        T = pin.updateFramePlacement(model, data, self.ee_id)
        k.p[:] = T.translation
        k.R[:] = T.rotation
        k.Jdot_dq[:] = pin.getFrameClassicalAcceleration(model, data, self.ee_id, self._lwa).vector
        pin.computeJointJacobians(model, data, k.q)
        k.J[:] = pin.getFrameJacobian(model, data, self.ee_id, self._lwa)
        np.dot(k.J, k.dq, out=k.twist)
        if dynamics:
            k.M[:] = pin.crba(model, data, k.q)
            k.M[self._il] = k.M.T[self._il]  # crba fills the upper triangle
            k.h[:] = pin.nonLinearEffects(model, data, k.q, k.dq)
            k.g[:] = pin.computeGeneralizedGravity(model, data, k.q)
        return k

    def inverse_kinematics(self, p: np.ndarray, q0: np.ndarray, R: np.ndarray | None = None,
                           iters: int = 200, tol: float = 1e-6, margin: float = 0.0,
                           max_step: float = 0.5, axis: np.ndarray | None = None) -> np.ndarray:
        """Damped least-squares IK for the flange position (and rotation if given).

        Starts at ``q0`` and iterates q ← q + Jᵀ(JJᵀ + 10⁻⁴ I)⁻¹ e with e the position error
        (and the rotation error log(R R_cᵀ)), its largest joint step capped at ``max_step`` rad,
        until |e| < ``tol`` or ``iters`` iterations. Every iterate stays within the position
        limits tightened by ``margin`` rad: a joint on its bound whose step points outward is
        held there and dropped from that step's Jacobian, so the other joints carry the motion.

        Parameters
        ----------
        p : (3,) flange position (m); R : (3, 3) flange rotation, optional
        axis : (3,) unit vector, optional
            Instead of ``R``: only the tool axis (the flange z axis) is brought onto ``axis``,
            the rotation about it left free (the controller's ``"axis"`` orientation mode).
        q0 : (7,) initial guess
        iters, tol : iteration cap and stopping tolerance on |e|
        margin : float
            Distance (rad) kept from every position limit.
        max_step : float
            Cap (rad) on the largest joint change of one iteration.

        Returns
        -------
        (7,) configuration; it reaches ``p`` only if the iteration converged, so callers check
        the residual with :meth:`fk`.
        """
        pin = self._pin
        lim = self.limits
        lo, hi = lim.lower + margin, lim.upper - margin
        p = np.asarray(p, float)
        q = np.clip(np.array(q0, float), lo, hi)
        rows = 6 if R is not None else (5 if axis is not None else 3)
        damping = 1e-4 * np.eye(rows)
        for _ in range(iters):
            pc, Rc = self.fk(q)
            err = p - pc
            J = self.jacobian(q)
            if R is not None:
                err = np.concatenate([err, -pin.log3(Rc @ np.asarray(R).T)])
            elif axis is not None:
                # the rotation carrying the tool axis a onto the target, in the plane ⊥ a
                a = Rc[:, 2]
                B = np.linalg.svd(a[None, :])[2][1:]  # orthonormal basis of the plane ⊥ a
                turn = np.cross(a, axis)
                s_, c_ = np.linalg.norm(turn), float(a @ axis)
                rot = turn * (np.arctan2(s_, c_) / s_) if s_ > 1e-12 else np.zeros(3)
                err = np.concatenate([err, B @ rot])
                J = np.vstack([J[:3], B @ J[3:]])
            else:
                J = J[:3]
            if np.linalg.norm(err) < tol:
                break
            free = np.ones(7, bool)
            for _ in range(7):
                Jf = J * free
                dq = Jf.T @ np.linalg.solve(Jf @ Jf.T + damping, err)
                blocked = free & (((q <= lo) & (dq < 0)) | ((q >= hi) & (dq > 0)))
                if not blocked.any():
                    break
                free &= ~blocked
            big = np.abs(dq).max()
            if big > max_step:
                dq *= max_step / big
            q = np.clip(q + dq, lo, hi)
        return q
