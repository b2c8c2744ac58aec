"""The paper's two-link planar arm benchmark (joint-space demonstrations).

The arm (links 1 m, 0.2 kg, centre of mass at 0.5 m, izz 0.0168; URDF shipped in
``resources/2_joints_arm.urdf``, MIT licence, © Bernardo Fichera, from nash169/learn-embedding)
moves in the horizontal plane, so gravity exerts no torque. A demonstration is produced by the
task-space PD law

    τ = −Jᵀ (k_p (x − x_t) + k_d ẋ),   k_p = 0.1, k_d = 0.5,

with ``x`` the planar (x, y) position of the end-effector frame ``ee`` (the fixed tip link, 1 m
beyond joint 2), ``J`` its 2×2 translational Jacobian in the LOCAL_WORLD_ALIGNED frame and
``ẋ = J q̇``. Forward dynamics come from pinocchio's ABA (the URDF's joint damping and friction are
not used by ABA, as in the authors' generator); integration is semi-implicit Euler

    q̈_i = ABA(q_i, q̇_i, τ_i),  q̇_{i+1} = q̇_i + Δt q̈_i,  q_{i+1} = q_i + Δt q̇_{i+1},

with Δt = 1 ms for 20 s (20001 rows, q̇_0 = 0). Row ``i`` stores the acceleration computed at
state ``i``, except the last row, whose acceleration is stored as zero: this is what the authors'
files hold (their last row has q̈ = 0), and it makes the generated sets reproduce the authors'
trajectories to ~1e-15.

Shapes: ``T`` = number of samples (20001 by default); joint vectors are (2,).

References
----------
B. Fichera and A. Billard, "Learning Dynamical Systems Encoding Non-Linearity within Space
Curvature", 2024.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from importlib import resources

import numpy as np

from geods_cli.data.dataset import MIN_SAMPLES, Dataset, Trajectory
from geods_cli.errors import DataError

__all__ = [
    "ARM2_SETS",
    "ARM2_NAMES",
    "Arm2Set",
    "arm2_dataset",
    "arm2_random_set",
    "simulate_arm2",
    "arm2_forward_kinematics",
    "arm2_inverse_kinematics",
    "arm2_urdf_path",
]

KP = 0.1
"""Task-space stiffness of the demonstrating PD controller."""
KD = 0.5
"""Task-space damping of the demonstrating PD controller."""
DT = 1e-3
"""Integration and sampling period in seconds."""
DURATION = 20.0
"""Length of every demonstration in seconds (20001 rows at :data:`DT`)."""
EE_FRAME = "ee"
"""Name of the end-effector frame in the URDF (the tip link, fixed 1 m beyond joint 2)."""
N_RANDOM_DEMOS = 7
"""Demonstrations per random set (as in the authors' sets)."""

_SOURCE = (
    "two-link planar arm simulated with pinocchio (task-space PD, semi-implicit Euler, dt 1 ms), "
    "after Fichera & Billard 2024; URDF from nash169/learn-embedding (MIT licence, "
    "(c) Bernardo Fichera)"
)


@dataclass(frozen=True)
class Arm2Set:
    """Targets and starting configurations of one set of demonstrations.

    Parameters
    ----------
    target : tuple of float
        End-effector target ``x_t`` in the plane, metres.
    q0 : tuple of (float, float)
        Starting joint configurations, radians, one per demonstration.
    """

    target: tuple[float, float]
    q0: tuple[tuple[float, float], ...]


ARM2_SETS: dict[str, Arm2Set] = {
    "reference": Arm2Set(
        (1.7, 0.7),
        ((0, 0), (0.05, 0), (0.01, -0.01), (0.03, 0), (-0.02, 0.01), (0.07, 0.01), (0.09, -0.01)),
    ),
    "demo1": Arm2Set(
        (-0.448735988033889, -0.578416229766498),
        ((-2.13, -3.09), (-2.01, -3.1), (-2.16, -3.07), (-2.03, -3.14), (-2.17, -3.09),
         (-2.09, -3.07), (-2.21, -3.13)),
    ),
    "demo2": Arm2Set(
        (0.850679707980747, 0.085720942150073),
        ((-0.72, 3.06), (-0.8, 3.08), (-0.72, 3.14), (-0.89, 3.1), (-0.89, 3.08), (-0.75, 3.1),
         (-0.88, 3.11)),
    ),
    "demo3": Arm2Set(
        (-0.994089387546248, -0.213162351321231),
        ((-1.79, -0.62), (-1.8, -0.56), (-1.7, -0.58), (-1.7, -0.64), (-1.85, -0.59),
         (-1.83, -0.58), (-1.72, -0.64)),
    ),
    "demo4": Arm2Set(
        (0.714950204186959, 0.332621240839085),
        ((-2.94, -1.63), (-3.05, -1.65), (-3.11, -1.64), (-2.98, -1.64), (-2.99, -1.62),
         (-3.11, -1.68), (-2.98, -1.63)),
    ),
    "demo5": Arm2Set(
        (-0.771811270572250, 0.564859665437538),
        ((2.35, -0.37), (2.53, -0.37), (2.53, -0.38), (2.43, -0.43), (2.49, -0.4),
         (2.41, -0.43), (2.37, -0.36)),
    ),
    "demo6": Arm2Set(
        (-0.255815014253739, 0.546560064251775),
        ((-2.63, 1.36), (-2.56, 1.28), (-2.73, 1.31), (-2.6, 1.32), (-2.62, 1.32), (-2.7, 1.35),
         (-2.59, 1.35)),
    ),
}
"""The authors' seven sets (docs/design.md §3); ``demo1``..``demo6`` are rows a–f of the paper's
evaluation table."""

ARM2_NAMES: tuple[str, ...] = tuple(f"arm2_{k}" for k in ARM2_SETS) + ("arm2_random",)
"""Registry names handled by :func:`arm2_dataset`."""


def arm2_urdf_path():
    """Context manager yielding the filesystem path of the shipped URDF."""
    return resources.as_file(resources.files("geods_cli.data") / "resources" / "2_joints_arm.urdf")


@functools.lru_cache(maxsize=1)
def _model():
    import pinocchio as pin

    with arm2_urdf_path() as path:
        model = pin.buildModelFromUrdf(str(path))
    if not model.existFrame(EE_FRAME):  # pragma: no cover - shipped file
        raise RuntimeError(f"URDF has no frame '{EE_FRAME}'")
    return model, model.getFrameId(EE_FRAME)


def simulate_arm2(
    q0, target, *, duration: float = DURATION, dt: float = DT, kp: float = KP, kd: float = KD
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Simulate one demonstration of the PD-controlled arm.

    Parameters
    ----------
    q0 : array_like, shape (2,)
        Starting joint configuration (radians); the arm starts at rest.
    target : array_like, shape (2,)
        End-effector target ``x_t`` (metres).
    duration, dt : float
        Length and step of the simulation (seconds); ``round(duration/dt) + 1`` rows.
    kp, kd : float
        Task-space stiffness and damping of the PD law.

    Returns
    -------
    t : ndarray, shape (T,)
    q, qd, qdd : ndarray, shape (T, 2)
        Joint positions, velocities and accelerations (last acceleration row zero).
    """
    import pinocchio as pin

    if not (math.isfinite(dt) and dt > 0 and math.isfinite(duration) and duration > 0):
        raise DataError(
            f"arm2 simulation needs positive duration and dt, got {duration} and {dt}; "
            "use e.g. duration=20, dt=0.001"
        )
    n = int(round(duration / dt)) + 1
    if n < MIN_SAMPLES:
        raise DataError(
            f"arm2 duration {duration} s gives {n} samples, fewer than {MIN_SAMPLES}; "
            f"use duration >= {(MIN_SAMPLES - 1) * dt}"
        )
    model, fid = _model()
    data = model.createData()
    q = np.array(q0, dtype=np.float64).reshape(2)
    qd = np.zeros(2)
    xt = np.array(target, dtype=np.float64).reshape(2)
    out = np.empty((n, 6))
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    compute_jacobian, aba, oMf = pin.computeFrameJacobian, pin.aba, data.oMf
    for i in range(n - 1):
        jac = compute_jacobian(model, data, q, fid, lwa)[:2]
        x = oMf[fid].translation[:2]
        tau = -jac.T @ (kp * (x - xt) + kd * (jac @ qd))
        qdd = aba(model, data, q, qd, tau)
        out[i, 0:2] = q
        out[i, 2:4] = qd
        out[i, 4:6] = qdd
        qd = qd + dt * qdd
        q = q + dt * qd
    out[n - 1, 0:2] = q
    out[n - 1, 2:4] = qd
    out[n - 1, 4:6] = 0.0
    t = np.arange(n, dtype=np.float64) * dt
    return t, out[:, 0:2], out[:, 2:4], out[:, 4:6]


def arm2_forward_kinematics(q) -> np.ndarray:
    """End-effector position in the plane.

    Parameters
    ----------
    q : array_like, shape (2,)

    Returns
    -------
    ndarray, shape (2,)
        ``(x, y) = (−sin q1 − sin(q1+q2), cos q1 + cos(q1+q2))`` (links along +y at q = 0),
        computed by pinocchio.
    """
    import pinocchio as pin

    model, fid = _model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=np.float64).reshape(2))
    return data.oMf[fid].translation[:2].copy()


def arm2_inverse_kinematics(target, q_near) -> np.ndarray:
    """Joint configuration placing the end effector at ``target``, nearest to ``q_near``.

    The closed-form solutions of the two elbow branches are shifted by multiples of 2π to the
    copy nearest ``q_near`` and the nearest one is refined by Newton steps on pinocchio's
    kinematics.

    Parameters
    ----------
    target : array_like, shape (2,)
        End-effector position, within reach (distance ≤ 2 m from the base).
    q_near : array_like, shape (2,)
        Configuration to stay close to (e.g. the end of a demonstration).

    Returns
    -------
    ndarray, shape (2,)
    """
    import pinocchio as pin

    x, y = (float(v) for v in np.asarray(target, dtype=np.float64).reshape(2))
    q_near = np.asarray(q_near, dtype=np.float64).reshape(2)
    c2 = (x * x + y * y - 2.0) / 2.0
    if abs(c2) > 1.0 + 1e-12:
        raise DataError(f"arm2 target ({x}, {y}) is out of reach (> 2 m); choose a closer target")
    c2 = min(1.0, max(-1.0, c2))
    best, best_dist = None, math.inf
    for q2 in (math.acos(c2), -math.acos(c2)):
        phi = math.atan2(y, x) - math.atan2(math.sin(q2), 1.0 + math.cos(q2))
        q = np.array([phi - math.pi / 2.0, q2])
        q = q + 2.0 * math.pi * np.round((q_near - q) / (2.0 * math.pi))
        dist = float(np.linalg.norm(q - q_near))
        if dist < best_dist:
            best, best_dist = q, dist
    model, fid = _model()
    data = model.createData()
    q = best
    for _ in range(5):
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        err = data.oMf[fid].translation[:2] - np.array([x, y])
        if np.max(np.abs(err)) < 1e-15:
            break
        q = q - np.linalg.lstsq(jac[:2], err, rcond=None)[0]
    return q


def arm2_random_set(seed: int) -> tuple[Arm2Set, np.ndarray]:
    """Draw a new set like the authors': one seeded generator, three draws in this order.

    ``centre ~ U([−π, π]²)``, ``x_t ~ U([−1, 1]²)``, then 7 offsets ``~ U([−0.1, 0.1] ×
    [−0.05, 0.05])``; starts = centre + offset, rounded to 2 decimals like the authors' q0.

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    Arm2Set
    centre : ndarray, shape (2,)
    """
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-math.pi, math.pi, size=2)
    target = rng.uniform(-1.0, 1.0, size=2)
    offsets = rng.uniform(-1.0, 1.0, size=(N_RANDOM_DEMOS, 2)) * np.array([0.1, 0.05])
    starts = np.round(centre + offsets, 2)
    return (
        Arm2Set(tuple(float(v) for v in target), tuple((float(a), float(b)) for a, b in starts)),
        centre,
    )


def arm2_dataset(name: str, seed: int | None = None, *, duration: float = DURATION) -> Dataset:
    """Generate one set of arm demonstrations (joint space, radians).

    Parameters
    ----------
    name : str
        ``"arm2_reference"``, ``"arm2_demo1"`` .. ``"arm2_demo6"`` or ``"arm2_random"``.
    seed : int, optional
        Seed of ``arm2_random`` (None means 0); must be None for the authors' sets.
    duration : float
        Seconds per demonstration (20 s in the paper; shorter only for quick tests).

    Returns
    -------
    Dataset
        7 trajectories of shape (T, 2) with t, q (``x``), q̇ (``v``) and q̈ (``a``). The
        attractor is the joint configuration that puts the end effector at ``x_t``, on the IK
        branch (and 2π copy) nearest the end of the first demonstration; the demonstrations have
        not fully converged after 20 s, so their end points differ from it by 0.03–0.15 rad
        (preprocessing re-centres each demonstration on its own end point anyway).

    Raises
    ------
    DataError
        On an unknown name or a seed given for a fixed set.
    """
    key = name[len("arm2_"):] if name.startswith("arm2_") else name
    meta: dict = {"generator": "geods_cli.data.arm2", "kp": KP, "kd": KD, "dt": DT,
                  "duration": float(duration), "end_effector_frame": EE_FRAME,
                  "last_acceleration": "zero, as in the authors' files"}
    if key == "random":
        seed = 0 if seed is None else int(seed)
        spec, centre = arm2_random_set(seed)
        meta.update(seed=seed, centre=centre.tolist())
        prefix = f"random{seed}"
    elif key in ARM2_SETS:
        if seed is not None:
            raise DataError(
                f"arm2 set '{name}' is fixed and takes no seed; drop the seed or use arm2_random"
            )
        spec, prefix = ARM2_SETS[key], key
    else:
        raise DataError(f"unknown arm2 set '{name}'; choose one of {', '.join(ARM2_NAMES)}")
    trajs = []
    for k, q0 in enumerate(spec.q0, start=1):
        t, q, qd, qdd = simulate_arm2(q0, spec.target, duration=duration)
        trajs.append(Trajectory(t=t, x=q, v=qd, a=qdd, name=f"{prefix}_{k}"))
    attractor = arm2_inverse_kinematics(spec.target, trajs[0].x[-1])
    meta.update(target=list(spec.target), q0=[list(q) for q in spec.q0],
                attractor_rule="IK of target nearest the end of the first demonstration")
    return Dataset(
        name="arm2_random" if key == "random" else f"arm2_{key}", dim=2, trajectories=trajs,
        attractor=attractor, units="rad", source=_SOURCE, meta=meta,
    )
