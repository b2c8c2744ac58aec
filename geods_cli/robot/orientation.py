"""Linear dynamical systems on SO(3) that hold the end-effector orientation.

Conventions
-----------
* ``R`` (3, 3) is the flange rotation (columns = flange axes in world coordinates); ``R_d`` the
  target. ω (3,) is the angular velocity in world axes (the angular rows of the
  LOCAL_WORLD_ALIGNED Jacobian), so Ṙ = [ω]× R.
* The orientation error is the *left* (world-frame) error E = R R_dᵀ, and
  e = log(E)^∨ ∈ R³ (axis-angle, |e| ≤ π) is the rotation that carries R_d to R, in world axes.
  Because Ė = [ω]× E and E's axis is an eigenvector of E, choosing ω parallel to e changes only
  the angle: the geodesic from R to R_d is followed.
* First order: ω = −k e, so the angle decays as θ(t) = θ₀ e^{−kt}.
* Second order: ω̇ = −k_p e − k_d ω (critically damped for k_d = 2√k_p; exact along the geodesic,
  i.e. when ω ∥ e).

Modes (which orientation components are controlled)
---------------------------------------------------
* ``"full"`` — all three: the flange keeps R_d.
* ``"axis"`` — only the tool axis a = R e_z is brought to the target axis a_d = R_d e_z; the
  rotation about the tool axis (yaw) is free. The error is then the minimal rotation carrying a_d
  to a, e = θ n with n = (a_d × a)/|a_d × a|, θ = ∠(a_d, a), and the controlled subspace is the
  plane ⊥ a (:meth:`OrientationDS.basis` returns an orthonormal 2×3 basis of it). This is the
  default: the recorded demonstrations keep the tool pointing down while the flange yaws with the
  base joint by ≈2 rad along the motion; holding the yaw too would drive joint 7 past its limit.
* ``"free"`` — orientation uncontrolled (no rows; the authors' simulation set the orientation DS
  output to zero, which with their damping-only controller amounts to damping ω only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from geods_cli.config import NonNegative

__all__ = ["OrientationSettings", "OrientationDS", "so3_log", "ORIENTATION_MODES"]

ORIENTATION_MODES = ("full", "axis", "free")


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector log(R)^∨ (3,), angle in [0, π] (robust near 0 and π)."""
    import pinocchio as pin

    return pin.log3(np.asarray(R, float))


@dataclass
class OrientationSettings:
    """Orientation DS settings.

    Attributes
    ----------
    mode : {"full", "axis", "free"}
        Controlled components (see the module docstring). Default "axis".
    stiffness : float
        k (1/s) of the first-order DS, k_p (1/s²) of the second-order one.
    damping : float
        k_d (1/s) of the second-order DS; ≤ 0 means critically damped 2√k_p.
    target : {"initial", "down"}
        R_d: the orientation at controller reset, or the tool axis straight down (world −z;
        for "full" mode the yaw of the reset orientation is kept).
    """

    mode: Literal["full", "axis", "free"] = "axis"
    stiffness: NonNegative = 2.0
    damping: float = 0.0
    target: Literal["initial", "down"] = "initial"


class OrientationDS:
    """Linear DS on SO(3) (first or second order) toward a target orientation.

    Parameters
    ----------
    settings : OrientationSettings
    """

    def __init__(self, settings: OrientationSettings | None = None):
        from geods_cli.errors import ConfigError

        self.settings = s = settings if settings is not None else OrientationSettings()
        if s.mode not in ORIENTATION_MODES:
            raise ConfigError(f"unknown orientation mode '{s.mode}'; use one of {ORIENTATION_MODES}")
        if s.target not in ("initial", "down"):
            raise ConfigError(f"unknown orientation target '{s.target}'; use 'initial' or 'down'")
        if s.stiffness < 0:
            raise ConfigError(f"orientation stiffness must be ≥ 0, got {s.stiffness}")
        self.mode = s.mode
        self.k = float(s.stiffness)
        self.kd = float(s.damping) if s.damping > 0 else 2.0 * np.sqrt(self.k)
        self.R_d = np.eye(3)
        self.rows = {"full": 3, "axis": 2, "free": 0}[self.mode]
        """Number of controlled angular components."""

    def set_target(self, R: np.ndarray) -> None:
        """Set R_d from the orientation at reset, following ``settings.target``."""
        R = np.asarray(R, float)
        if self.settings.target == "initial":
            self.R_d = R.copy()
            return
        # "down": rotate R minimally so that its tool axis points to world −z.
        a, a_d = R[:, 2], np.array([0.0, 0.0, -1.0])
        self.R_d = _min_rotation(a, a_d) @ R

    def error(self, R: np.ndarray) -> np.ndarray:
        """Orientation error e (3,) in world axes (see the module docstring)."""
        if self.mode == "full":
            return so3_log(R @ self.R_d.T)
        if self.mode == "axis":
            return _rotvec_between(self.R_d[:, 2], R[:, 2])
        return np.zeros(3)

    def basis(self, R: np.ndarray) -> np.ndarray:
        """Orthonormal basis (rows, 3) of the controlled angular subspace at R."""
        if self.mode == "full":
            return np.eye(3)
        if self.mode == "free":
            return np.zeros((0, 3))
        a = R[:, 2]
        u = _cross(a, (1.0, 0.0, 0.0) if abs(a[0]) < 0.9 else (0.0, 1.0, 0.0))
        u /= np.sqrt(u @ u)
        return np.array([u, _cross(a, u)])

    def velocity(self, R: np.ndarray) -> np.ndarray:
        """First order: desired ω = −k e (3,)."""
        return -self.k * self.error(R)

    def acceleration(self, R: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Second order: desired ω̇ = −k_p e − k_d ω (3,)."""
        return -self.k * self.error(R) - self.kd * np.asarray(omega, float)


def _cross(a: np.ndarray, b) -> np.ndarray:
    """3-vector cross product (np.cross's per-call dispatch outweighs the arithmetic on one 3-vector)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _rotvec_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation vector of the minimal rotation carrying unit vector a to unit vector b."""
    c = _cross(a, b)
    s = float(np.sqrt(c @ c))
    cos = float(a @ b)
    if s < 1e-12:
        if cos > 0:
            return np.zeros(3)
        # antiparallel: any axis ⊥ a
        u = _cross(a, (1.0, 0.0, 0.0) if abs(a[0]) < 0.9 else (0.0, 1.0, 0.0))
        return np.pi * u / np.linalg.norm(u)
    return np.arctan2(s, cos) * c / s


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return pin.exp3(_rotvec_between(np.asarray(a, float), np.asarray(b, float)))
