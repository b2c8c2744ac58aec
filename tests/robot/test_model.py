"""Pinocchio model vs pybullet world: same dynamics, derivatives vs central differences."""

from __future__ import annotations

import numpy as np
import pytest


def _random_q(model, rng, n):
    lim = model.limits
    return lim.lower + (lim.upper - lim.lower) * rng.uniform(0.05, 0.95, size=(n, 7))


def test_limits_come_from_urdf(model):
    lim = model.limits
    np.testing.assert_allclose(lim.velocity, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(lim.effort, [87.0] * 4 + [12.0] * 3)
    np.testing.assert_allclose(lim.lower[[0, 3, 5]], [-2.8973, -3.0718, -0.0175])
    np.testing.assert_allclose(lim.upper[[0, 3, 5]], [2.8973, -0.0698, 3.7525])
    assert np.all(lim.lower < lim.upper)


def test_unknown_limit_source_is_rejected():
    from geods_cli.errors import ConfigError
    from geods_cli.robot.model import load_limits

    with pytest.raises(ConfigError, match="datasheet"):
        load_limits(which="soft")


def test_mass_matrix_matches_pybullet(model, world, rng):
    """Loaded with URDF_USE_INERTIA_FROM_FILE, both simulators hold the same inertias."""
    for q in _random_q(model, rng, 5):
        Mp = model.mass_matrix(q)
        Mb = world.mass_matrix(q)
        assert np.linalg.norm(Mb - Mp) / np.linalg.norm(Mp) < 1e-6
        assert np.allclose(Mp, Mp.T)
        assert np.all(np.linalg.eigvalsh(Mp) > 0)


def test_fk_matches_pybullet(model, world, rng):
    for q in _random_q(model, rng, 5):
        world.reset(q)
        p, R = model.fk(q)
        np.testing.assert_allclose(world.ee_position(), p, atol=1e-6)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_jacobian_and_bias_vs_central_differences(model, rng):
    import pinocchio as pin

    h = 1e-6
    for q in _random_q(model, rng, 3):
        J = model.jacobian(q)
        p0, R0 = model.fk(q)
        for i in range(7):
            e = np.zeros(7)
            e[i] = h
            pp, Rp = model.fk(q + e)
            pm, Rm = model.fk(q - e)
            np.testing.assert_allclose(J[:3, i], (pp - pm) / (2 * h), atol=1e-7)
            # ω column: world-frame rotation increment R(q+h) R(q−h)ᵀ ≈ exp(2h [ω]×)
            np.testing.assert_allclose(J[3:, i], pin.log3(Rp @ Rm.T) / (2 * h), atol=1e-7)
        # J̇q̇ = d/dt (J(q(t))) q̇ along q(t) = q + t q̇
        dq = rng.normal(size=7)
        Jd = (model.jacobian(q + h * dq) - model.jacobian(q - h * dq)) / (2 * h)
        np.testing.assert_allclose(model.jdot_qdot(q, dq), Jd @ dq, atol=1e-6)


def test_compute_agrees_with_single_calls(model, rng):
    q = _random_q(model, rng, 1)[0]
    dq = rng.normal(size=7)
    k = model.compute(q, dq)
    p, R = model.fk(q)
    np.testing.assert_allclose(k.p, p)
    np.testing.assert_allclose(k.R, R)
    np.testing.assert_allclose(k.J, model.jacobian(q), atol=1e-12)
    np.testing.assert_allclose(k.Jdot_dq, model.jdot_qdot(q, dq), atol=1e-12)
    np.testing.assert_allclose(k.M, model.mass_matrix(q), atol=1e-12)
    np.testing.assert_allclose(k.h, model.nonlinear_effects(q, dq), atol=1e-12)
    np.testing.assert_allclose(k.g, model.gravity(q), atol=1e-12)
    np.testing.assert_allclose(k.twist, k.J @ dq, atol=1e-12)


def test_dynamics_match_pybullet_forward_step(model, world, rng):
    """One 1 ms step under random torques: pybullet's q̈ equals M⁻¹(τ − h) from pinocchio."""
    for q in _random_q(model, rng, 3):
        dq = 0.3 * rng.normal(size=7)
        tau = model.nonlinear_effects(q, dq) + rng.normal(size=7) * 2.0
        world.reset(q, dq)
        world.step(tau)
        _, dq1 = world.read()
        qdd_bullet = (dq1 - dq) / world.settings.time_step
        qdd_model = np.linalg.solve(model.mass_matrix(q), tau - model.nonlinear_effects(q, dq))
        np.testing.assert_allclose(qdd_bullet, qdd_model, rtol=2e-2, atol=2e-2)


def test_gravity_compensation_holds_still(model, world):
    from geods_cli.robot.model import HOME_CONFIGURATION

    q0 = HOME_CONFIGURATION.copy()
    world.reset(q0)
    for _ in range(1000):
        q, dq = world.read()
        world.step(model.gravity(q))
    q, dq = world.read()
    assert np.abs(q - q0).max() < 1e-3
    # and without compensation it falls (the test can fail)
    world.reset(q0)
    for _ in range(200):
        world.step(np.zeros(7))
    assert np.abs(world.read()[0] - q0).max() > 1e-2


def test_inverse_kinematics_reaches_lateral_targets_inside_the_limits(model):
    """From home, with the home orientation, to starts 0.63 m to the side (demonstrations 1, 5
    and 7, raised 10 cm, where damped least squares with uncapped steps and plain clipping ends
    0.25–0.8 m away): the capped, limit-aware steps reach them without leaving the limits less
    the margin, also from a guess outside the limits."""
    import pinocchio as pin

    from geods_cli.robot.model import HOME_CONFIGURATION

    _, R = model.fk(HOME_CONFIGURATION)
    lim, margin = model.limits, 0.1
    outside = HOME_CONFIGURATION.copy()
    outside[[0, 6]] = lim.upper[[0, 6]] + 0.1
    for p in ([0.3758, 0.6311, 0.1914], [0.3812, 0.6421, 0.1944], [0.3812, 0.6262, 0.1961]):
        for q0 in (HOME_CONFIGURATION, outside):
            q = model.inverse_kinematics(np.array(p), q0, R=R, margin=margin)
            pc, Rc = model.fk(q)
            assert np.linalg.norm(pc - p) < 1e-5
            assert np.linalg.norm(pin.log3(Rc @ R.T)) < 1e-5
            assert np.all(q >= lim.lower + margin - 1e-12)
            assert np.all(q <= lim.upper - margin + 1e-12)


def test_recorded_flange_positions_are_panda_link8(model, franka_demos):
    """The recordings' x, y, z are the FK of their joint angles at panda_link8."""
    for demo in franka_demos:
        if demo.joints is None:
            pytest.skip("demonstrations without joint angles")
        for i in (0, len(demo.positions) // 2, -1):
            p, _ = model.fk(demo.joints[i])
            assert np.linalg.norm(p - demo.positions[i]) < 1e-4


def test_external_force_moves_the_flange(model, world):
    from geods_cli.robot.model import HOME_CONFIGURATION

    world.reset(HOME_CONFIGURATION)
    p0 = world.ee_position()
    world.set_external_force([0.0, 0.0, 50.0])
    for _ in range(100):
        q, dq = world.read()
        world.step(model.gravity(q))
    assert world.ee_position()[2] - p0[2] > 5e-3
    world.set_external_force(None)


def test_render_and_sphere(world, tmp_path):
    world.add_sphere([0.5, 0.0, 0.3], 0.05)
    img = world.render(tmp_path / "f.png", width=64, height=48)
    assert img.shape == (48, 64, 3)
    assert (tmp_path / "f.png").stat().st_size > 0
