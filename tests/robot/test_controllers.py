"""The three controllers: tracking converges, limits hold, QPs solve the problem they state."""

from __future__ import annotations

import numpy as np
import pytest

CONTROLLER_NAMES = ("operational_space", "qp_ik", "qp_id")


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_short_tracking_run_converges(name, short_demo, short_settings):
    from geods_cli.robot.episode import linear_ds
    from geods_cli.robot.simulate import simulate

    first, second = linear_ds(2.0)
    m = simulate(first, second, [short_demo], short_settings(name)).metrics
    assert m["converged"] == 1.0
    assert m["approach_failed"] == 0
    assert m["final_error"] <= 0.01 + 1e-9
    assert m["limit_violations"] == 0
    assert m["qp_failures"] == 0
    assert m["torque_saturation_ticks"] == 0
    # the linear DS moves along the demonstrated straight line
    assert m["dtwd_per_point"] < 0.03
    assert m["tick_median_us"] > 0 and m["rate_hz"] > 0


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_velocity_limits_hold_for_a_fast_ds(name, model, world, short_settings):
    """Attractor 1.1 m out (beyond reach) with a stiff DS (3 m/s asked at the start): joint
    speeds reach the velocity bounds but never pass the limits; torques stay inside the effort
    limits; no QP fails."""
    from geods_cli.robot.controllers import make_controller
    from geods_cli.robot.demos import straight_demo
    from geods_cli.robot.episode import linear_ds, run_episode

    first, second = linear_ds(3.0)
    settings = short_settings(name, attractor=(1.1, 0.0, 0.35), timeout=2.0,
                              tolerance=1e-4, settle_speed=1e-4)
    demo = straight_demo(start=(0.45, -0.15, 0.42), end=(1.1, 0.0, 0.35), n=50)
    ctrl = make_controller(settings.controller, model, world.settings.time_step)
    ep = run_episode(world, ctrl, first, second, demo, settings)
    lim = model.limits
    assert ep.switch is not None and len(ep.t) - ep.switch > 1500
    assert not lim.position_violated(ep.q).any()
    assert not lim.velocity_violated(ep.dq).any()
    assert (np.abs(ep.dq) / lim.velocity).max() > 0.75  # the bound was reached (can fail)
    assert np.all(np.abs(ep.tau) <= lim.effort + 1e-9)
    assert ep.qp_failures == 0
    if name == "qp_id":
        assert not ep.saturated.any()  # torque limits are QP constraints


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_position_limit_holds_when_the_task_needs_more(name, model, world):
    """Hold the flange's position and demand a +1 rad yaw about the tool axis while joint 7 is
    0.3 rad below its upper limit: only joint 7 can yaw the flange at a fixed pose, so the task
    drives it into the limit, which must hold."""
    import pinocchio as pin

    from geods_cli.robot.controllers import ControllerSettings, RobotState, make_controller
    from geods_cli.robot.orientation import OrientationSettings

    lim = model.limits
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, lim.upper[6] - 0.3])
    settings = ControllerSettings(name=name,
                                  orientation=OrientationSettings(mode="full", stiffness=1.0))
    ctrl = make_controller(settings, model, world.settings.time_step)
    world.reset(q0)
    ctrl.reset(RobotState(q0.copy(), np.zeros(7)))
    p0, R0 = model.fk(q0)
    # joint 7's axis is the tool axis; a positive q7 turns the flange positively about it
    ctrl.orientation.R_d = pin.exp3(1.0 * R0[:, 2]) @ R0
    if ctrl.order == 1:
        def ds(p):
            return -3.0 * (p - p0)
    else:
        def ds(p, v):
            return -9.0 * (p - p0) - 6.0 * v
    qs, dqs, taus = [], [], []
    for _ in range(2500):
        q, dq = world.read()
        tau = np.clip(ctrl.command(RobotState(q, dq), ds), -lim.effort, lim.effort)
        qs.append(q)
        dqs.append(dq)
        taus.append(tau)
        world.step(tau)
    qs, dqs = np.array(qs), np.array(dqs)
    assert not lim.position_violated(qs).any()
    assert not lim.velocity_violated(dqs).any()
    # the task pushed joint 7 toward its limit (into the shield zone for operational_space,
    # whose 1 N m s/rad angular damping makes a weak orientation torque)
    reach = settings.operational_space.limit_zone if name == "operational_space" else 0.2
    assert qs[:, 6].max() > lim.upper[6] - reach
    assert ctrl.qp_failures == 0


def test_qp_ik_solves_damped_least_squares(model):
    """Away from the bounds the velocity QP equals its closed form Jᵀ(JJᵀ + Q/S)⁻¹f, also at a
    configuration where J has exact zeros (the fixed sparsity pattern keeps them)."""
    from geods_cli.robot.controllers import (
        ControllerSettings,
        OSQPSettings,
        QPIKSettings,
        RobotState,
        make_controller,
    )
    from geods_cli.robot.orientation import OrientationSettings

    settings = ControllerSettings(
        name="qp_ik", orientation=OrientationSettings(mode="free"),
        qp_ik=QPIKSettings(slack_weight=10.0, acceleration_scale=0.0),
        osqp=OSQPSettings(eps_abs=1e-9, eps_rel=1e-9, max_iter=20000))
    ctrl = make_controller(settings, model, 1e-3)
    for q in (np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0]),
              np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.5])):
        state = RobotState(q, np.zeros(7))
        ctrl.reset(state)
        f = np.array([0.02, -0.03, 0.01])
        ctrl.command(state, lambda p: f)
        J = model.jacobian(q)[:3]
        expected = J.T @ np.linalg.solve(J @ J.T + 0.1 * np.eye(3), f)
        assert ctrl.qp_status == "solved"
        np.testing.assert_allclose(ctrl.dq_ref, expected, atol=1e-6)


def test_qp_id_torques_satisfy_the_dynamics(model, rng):
    from geods_cli.robot.controllers import (
        ControllerSettings,
        OSQPSettings,
        RobotState,
        make_controller,
    )

    settings = ControllerSettings(name="qp_id", osqp=OSQPSettings(eps_abs=1e-8, eps_rel=1e-8,
                                                                   max_iter=20000))
    ctrl = make_controller(settings, model, 1e-3)
    q = np.array([0.2, -0.3, 0.1, -2.0, 0.1, 1.9, 0.6])
    dq = 0.2 * rng.normal(size=7)
    state = RobotState(q, dq)
    ctrl.reset(state)
    a = np.array([0.3, -0.2, 0.1])
    tau = ctrl.command(state, lambda p, v: a)
    assert ctrl.qp_status == "solved"
    k = model.compute(q, dq)
    qdd = np.linalg.solve(k.M, tau - k.h)
    # the task acceleration is reached (slack weight 1e4 ≫ the other weights)
    np.testing.assert_allclose(k.J[:3] @ qdd + k.Jdot_dq[:3], a, atol=0.02)


def test_operational_space_is_a_damper_for_a_zero_field(model, world):
    """With f ≡ 0 and no posture spring, τ = −JᵀDJq̇ + h: kinetic energy only decreases."""
    from geods_cli.robot.controllers import (
        ControllerSettings,
        OperationalSpaceSettings,
        RobotState,
        make_controller,
    )
    from geods_cli.robot.model import HOME_CONFIGURATION
    from geods_cli.robot.orientation import OrientationSettings

    settings = ControllerSettings(
        name="operational_space", orientation=OrientationSettings(stiffness=0.0),
        operational_space=OperationalSpaceSettings(nullspace_stiffness=0.0, limit_zone=0.0))
    ctrl = make_controller(settings, model, 1e-3)
    dq0 = np.array([0.3, -0.2, 0.2, 0.3, -0.3, 0.2, 0.4])
    world.reset(HOME_CONFIGURATION, dq0)
    ctrl.reset(RobotState(HOME_CONFIGURATION.copy(), dq0))
    energy = []
    for _ in range(400):
        q, dq = world.read()
        tau = ctrl.command(RobotState(q, dq), lambda p: np.zeros(3))
        energy.append(0.5 * dq @ model.mass_matrix(q) @ dq)
        world.step(tau)
    energy = np.array(energy)
    assert np.all(np.diff(energy) <= 1e-9 * energy[0] + 1e-12)
    assert energy[-1] < 0.5 * energy[0]


def test_unknown_controller_is_rejected(model):
    from geods_cli.errors import ConfigError
    from geods_cli.robot.controllers import ControllerSettings, make_controller

    with pytest.raises(ConfigError, match="operational_space, qp_ik, qp_id"):
        make_controller(ControllerSettings(name="mpc"), model, 1e-3)


def test_missing_ds_order_is_rejected(short_demo, short_settings):
    from geods_cli.errors import ConfigError
    from geods_cli.robot.episode import linear_ds
    from geods_cli.robot.simulate import simulate

    first, _ = linear_ds(1.0)
    with pytest.raises(ConfigError, match="second-order"):
        simulate(first, None, [short_demo], short_settings("qp_id"))


def test_paper_settings_build_every_controller(model):
    from geods_cli.robot.controllers import CONTROLLERS, ControllerSettings, make_controller

    for name in CONTROLLERS:
        ctrl = make_controller(ControllerSettings.paper(name), model, 1e-3)
        assert ctrl.name == name
