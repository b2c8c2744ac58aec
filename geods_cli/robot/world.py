"""pybullet world of the torque-controlled Panda (DIRECT mode; GUI optional).

The physics follows docs/design.md §6:

* the URDF is loaded with ``URDF_USE_INERTIA_FROM_FILE`` (without it pybullet recomputes link
  inertias from the collision meshes and the mass matrix differs from pinocchio's),
  on a fixed base, self-collision off;
* the default velocity motors of the arm joints are disabled (``VELOCITY_CONTROL`` with force 0)
  so that ``TORQUE_CONTROL`` commands are the only actuation;
* link damping (pybullet's default linear/angular damping 0.04) and joint damping are zeroed, so
  the simulated arm obeys M q̈ + h = τ (+ τ_ext) like the pinocchio model;
* 1 kHz time step, gravity −9.81 m/s² along z;
* the two fingers are held at the locked opening of :class:`~geods_cli.robot.model.PandaModel`
  by stiff position motors.

An external force on the flange (a push) is applied with ``applyExternalForce`` in world
coordinates at the flange origin; pybullet clears external forces after every step, so
:meth:`PandaWorld.step` re-applies the force set by :meth:`PandaWorld.set_external_force` until
it is cleared.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geods_cli.config import NonNegative, Positive
from geods_cli.robot.model import FINGER_POSITION, panda_urdf_path

__all__ = ["WorldSettings", "PandaWorld"]


@dataclass
class WorldSettings:
    """Physics settings of :class:`PandaWorld`.

    Attributes
    ----------
    time_step : float
        Physics and control period (s); 1e-3 = 1 kHz torque control.
    gravity : float
        Gravity along world z (m/s²).
    gui : bool
        Open the pybullet GUI instead of DIRECT (needs a display; never in tests).
    finger_position : float
        Finger opening held by the finger position motors (m); must equal the model's.
    finger_force : float
        Maximum force of the finger motors (N).
    ground : bool
        Load ``plane.urdf`` (visual context for rendering; the arm never reaches it).
    """

    time_step: Positive = 1e-3
    gravity: float = -9.81
    gui: bool = False
    finger_position: NonNegative = FINGER_POSITION
    finger_force: NonNegative = 200.0
    ground: bool = False


ARM_INDICES = list(range(7))
"""pybullet joint indices of panda_joint1..7."""
FINGER_INDICES = [9, 10]
EE_LINK = 7
"""pybullet link index of panda_link8 (the flange)."""


class PandaWorld:
    """A pybullet simulation holding one torque-controlled Panda.

    Parameters
    ----------
    settings : WorldSettings, optional

    Notes
    -----
    Use as a context manager or call :meth:`close`; every instance owns its own physics client,
    so several worlds can coexist in one process.
    """

    def __init__(self, settings: WorldSettings | None = None):
        import pybullet as p
        import pybullet_data

        self._p = p
        self.settings = s = settings if settings is not None else WorldSettings()
        self.client = p.connect(p.GUI if s.gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError("pybullet could not connect (GUI needs a display; use gui=False)")
        cid = self.client
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        p.setGravity(0.0, 0.0, s.gravity, physicsClientId=cid)
        p.setTimeStep(s.time_step, physicsClientId=cid)
        if s.ground:
            p.loadURDF("plane.urdf", physicsClientId=cid)
        self.robot = p.loadURDF(str(panda_urdf_path()), useFixedBase=True,
                                flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        rid = self.robot
        for j in range(-1, p.getNumJoints(rid, physicsClientId=cid)):
            p.changeDynamics(rid, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             physicsClientId=cid)
        p.setJointMotorControlArray(rid, ARM_INDICES, p.VELOCITY_CONTROL,
                                    forces=[0.0] * 7, physicsClientId=cid)
        self._hold_fingers()
        self._force: np.ndarray | None = None
        self._zero7 = [0.0] * 7
        self.obstacles: list[int] = []
        self.t = 0.0

    # ------------------------------------------------------------------ state
    def _hold_fingers(self) -> None:
        p, s = self._p, self.settings
        for j in FINGER_INDICES:
            p.resetJointState(self.robot, j, s.finger_position, 0.0, physicsClientId=self.client)
        p.setJointMotorControlArray(self.robot, FINGER_INDICES, p.POSITION_CONTROL,
                                    targetPositions=[s.finger_position] * 2,
                                    forces=[s.finger_force] * 2, physicsClientId=self.client)

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """Teleport the arm to (q, q̇) (shape (7,)), clear external forces, time := 0."""
        p = self._p
        dq = np.zeros(7) if dq is None else np.asarray(dq, float)
        for j in ARM_INDICES:
            p.resetJointState(self.robot, j, float(q[j]), float(dq[j]), physicsClientId=self.client)
        self._hold_fingers()
        self._force = None
        self.t = 0.0

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities, each (7,)."""
        states = self._p.getJointStates(self.robot, ARM_INDICES, physicsClientId=self.client)
        q = np.fromiter((st[0] for st in states), float, 7)
        dq = np.fromiter((st[1] for st in states), float, 7)
        return q, dq

    def ee_position(self) -> np.ndarray:
        """Flange position (3,) according to pybullet (a cross-check of the pinocchio FK)."""
        st = self._p.getLinkState(self.robot, EE_LINK, computeForwardKinematics=True,
                                  physicsClientId=self.client)
        return np.array(st[4])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """pybullet's mass matrix at the arm configuration q (fingers at the held opening),
        restricted to the 7 arm joints, shape (7, 7)."""
        full = list(map(float, q)) + [self.settings.finger_position] * 2
        M = np.array(self._p.calculateMassMatrix(self.robot, full, physicsClientId=self.client))
        return M[:7, :7]

    # ------------------------------------------------------------------ actuation
    def set_external_force(self, force: np.ndarray | None) -> None:
        """Force (3,) in world coordinates (N) applied at the flange origin on every following
        step until called again with ``None``."""
        self._force = None if force is None else np.asarray(force, float).copy()

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques (7,) for one time step and advance the physics."""
        p, cid = self._p, self.client
        p.setJointMotorControlArray(self.robot, ARM_INDICES, p.TORQUE_CONTROL,
                                    forces=[float(x) for x in tau], physicsClientId=cid)
        if self._force is not None:
            pos = self.ee_position()
            p.applyExternalForce(self.robot, EE_LINK, self._force.tolist(), pos.tolist(),
                                 p.WORLD_FRAME, physicsClientId=cid)
        p.stepSimulation(physicsClientId=cid)
        self.t += self.settings.time_step

    # ------------------------------------------------------------------ scene
    def add_sphere(self, center: np.ndarray, radius: float,
                   rgba: tuple[float, float, float, float] = (0.85, 0.2, 0.2, 0.6)) -> int:
        """A visual-only sphere (no collision: the DS, not contact, must avoid it)."""
        p = self._p
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=float(radius), rgbaColor=list(rgba),
                                  physicsClientId=self.client)
        body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=-1,
                                 baseVisualShapeIndex=vis,
                                 basePosition=[float(c) for c in center],
                                 physicsClientId=self.client)
        self.obstacles.append(body)
        return body

    def render(self, path: Path | None = None, width: int = 640, height: int = 480,
               target: tuple[float, float, float] = (0.3, 0.0, 0.3), distance: float = 1.8,
               yaw: float = 60.0, pitch: float = -30.0) -> np.ndarray:
        """Headless frame with ``ER_TINY_RENDERER``; returns RGB (height, width, 3) uint8 and
        writes a PNG when ``path`` is given."""
        p = self._p
        view = p.computeViewMatrixFromYawPitchRoll(list(target), distance, yaw, pitch, 0.0, 2,
                                                   physicsClientId=self.client)
        proj = p.computeProjectionMatrixFOV(50.0, width / height, 0.05, 10.0,
                                            physicsClientId=self.client)
        _, _, rgba, _, _ = p.getCameraImage(width, height, view, proj,
                                            renderer=p.ER_TINY_RENDERER,
                                            physicsClientId=self.client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3]
        if path is not None:
            from PIL import Image

            Path(path).parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(rgb).save(path)
        return rgb

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self.client is not None and self.client >= 0:
            try:
                self._p.disconnect(physicsClientId=self.client)
            except Exception:  # already disconnected
                pass
            self.client = -1

    def __enter__(self) -> "PandaWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # best effort
        try:
            self.close()
        except Exception:
            pass
