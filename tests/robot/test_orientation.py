"""Linear DS on SO(3): geodesic exponential decay, free yaw in axis mode, second order."""

from __future__ import annotations

import numpy as np
import pytest


def _random_rotation(rng, angle=None):
    import pinocchio as pin

    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    theta = rng.uniform(0.3, 2.8) if angle is None else angle
    return pin.exp3(theta * axis)


def _integrate_first(ds, R, T, dt=1e-3):
    import pinocchio as pin

    angles = []
    for _ in range(int(T / dt)):
        w = ds.velocity(R)
        R = pin.exp3(w * dt) @ R  # Ṙ = [ω]× R, ω in world axes
        angles.append(np.linalg.norm(ds.error(R)))
    return R, np.array(angles)


def test_first_order_full_decays_exponentially(rng):
    from geods_cli.robot.orientation import OrientationDS, OrientationSettings

    k = 2.0
    ds = OrientationDS(OrientationSettings(mode="full", stiffness=k))
    ds.set_target(_random_rotation(rng))
    R0 = _random_rotation(rng, angle=None) @ ds.R_d
    theta0 = np.linalg.norm(ds.error(R0))
    R, angles = _integrate_first(ds, R0, T=2.0)
    t = np.arange(1, len(angles) + 1) * 1e-3
    np.testing.assert_allclose(angles, theta0 * np.exp(-k * t), rtol=5e-3, atol=1e-9)
    np.testing.assert_allclose(R, ds.R_d, atol=0.05)


def test_axis_mode_aligns_tool_axis_and_leaves_yaw(rng):
    import pinocchio as pin

    from geods_cli.robot.orientation import OrientationDS, OrientationSettings

    ds = OrientationDS(OrientationSettings(mode="axis", stiffness=3.0, target="down"))
    R0 = _random_rotation(rng)
    ds.set_target(R0)
    np.testing.assert_allclose(ds.R_d[:, 2], [0, 0, -1], atol=1e-12)
    # a pure yaw about the target axis is not an error
    yawed = pin.exp3(0.7 * ds.R_d[:, 2]) @ ds.R_d
    np.testing.assert_allclose(ds.error(yawed), 0.0, atol=1e-12)
    R, _ = _integrate_first(ds, R0, T=3.0)
    assert np.dot(R[:, 2], [0, 0, -1]) > 1 - 1e-6
    # the commanded ω never has a component along the tool axis
    w = ds.velocity(R0)
    assert abs(np.dot(w, R0[:, 2])) < 1e-12
    B = ds.basis(R0)
    np.testing.assert_allclose(B @ B.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(B @ R0[:, 2], 0.0, atol=1e-12)


def test_second_order_converges_without_overshoot(rng):
    import pinocchio as pin

    from geods_cli.robot.orientation import OrientationDS, OrientationSettings

    ds = OrientationDS(OrientationSettings(mode="full", stiffness=4.0))  # k_d = 2√k_p
    ds.set_target(np.eye(3))
    axis = np.array([0.0, 0.6, 0.8])
    R, w, dt = pin.exp3(1.5 * axis), np.zeros(3), 1e-3
    angles = []
    for _ in range(5000):
        w = w + dt * ds.acceleration(R, w)
        R = pin.exp3(w * dt) @ R
        e = ds.error(R)
        angles.append(np.dot(e, axis))  # signed angle along the (fixed) geodesic
    angles = np.array(angles)
    assert angles[-1] < 1e-3
    assert angles.min() > -1e-6  # critically damped: no overshoot


def test_bad_settings_are_rejected():
    from geods_cli.errors import ConfigError
    from geods_cli.robot.orientation import OrientationDS, OrientationSettings

    with pytest.raises(ConfigError, match="mode"):
        OrientationDS(OrientationSettings(mode="yaw"))
    with pytest.raises(ConfigError, match="target"):
        OrientationDS(OrientationSettings(target="up"))
