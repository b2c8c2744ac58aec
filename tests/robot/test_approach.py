"""The approach to a demonstration's start: goal configurations by inverse kinematics, the
minimum-jerk joint trajectory tracked from the home pose, the hand-over, the refusal of
unreachable starts before anything is simulated, and the paper protocol's linear approach."""

from __future__ import annotations

import re

import numpy as np
import pytest

REACHABLE = ((0.3, -0.45, 0.35), (0.55, 0.35, 0.25), (0.35, 0.1, 0.65), (0.6, -0.2, 0.15))
"""Synthetic starts (robot frame, m) around the workspace, all reachable with the tool down."""


def _rotation_error(R, R_ref) -> float:
    import pinocchio as pin

    return float(np.linalg.norm(pin.log3(R @ R_ref.T)))


def _check_goal(model, plan, p):
    """The plan's goal configuration puts the flange at p with the tool pointing down, inside
    the joint limits less the margin."""
    from geods_cli.robot.approach import JOINT_MARGIN, ORIENTATION_TOLERANCE, REACH_TOLERANCE
    from geods_cli.robot.model import HOME_CONFIGURATION

    pc, Rc = model.fk(plan.q_goal)
    assert np.linalg.norm(pc - p) < REACH_TOLERANCE
    assert plan.residual == pytest.approx(np.linalg.norm(pc - p), abs=1e-12)
    assert plan.oriented
    assert _rotation_error(Rc, model.fk(HOME_CONFIGURATION)[1]) < ORIENTATION_TOLERANCE
    lim = model.limits
    assert np.all(plan.q_goal >= lim.lower + JOINT_MARGIN - 1e-12)
    assert np.all(plan.q_goal <= lim.upper - JOINT_MARGIN + 1e-12)


def test_goal_configurations_reach_every_shipped_start(model, franka_demos):
    """From home, every shipped demonstration's raised start gets an oriented goal configuration;
    the planned duration follows the joint speed cap."""
    from geods_cli.robot.workspace import plan_approaches
    from geods_cli.robot.model import HOME_CONFIGURATION
    from geods_cli.robot.settings import SimulateSettings

    settings = SimulateSettings(progress=False)
    assert settings.start == "home" and settings.approach == "joint"
    plans = plan_approaches(model, franka_demos, settings)
    assert [p.name for p in plans] == [d.name for d in franka_demos]
    att, off = np.asarray(settings.attractor), np.asarray(settings.task_offset)
    for demo, plan in zip(franka_demos, plans):
        p_s = demo.positions[0] - demo.positions[-1] + att + off
        np.testing.assert_allclose(plan.p_start, p_s, atol=1e-12)
        np.testing.assert_array_equal(plan.q_start, HOME_CONFIGURATION)
        _check_goal(model, plan, p_s)
        big = np.abs(plan.q_goal - plan.q_start).max()
        assert plan.duration == pytest.approx(max(1.0, 1.875 * big / settings.approach_joint_speed))


@pytest.mark.parametrize("point", REACHABLE)
def test_goal_configurations_reach_synthetic_starts(point, model, short_settings):
    from geods_cli.robot.demos import straight_demo
    from geods_cli.robot.approach import plan_approach

    settings = short_settings("qp_ik")
    demo = straight_demo(start=point, end=settings.attractor, n=50, name="point")
    plan = plan_approach(model, demo, settings)
    _check_goal(model, plan, np.asarray(point))
    assert plan.duration >= 1.0


def test_goal_falls_back_to_position_only_where_the_tool_cannot_point_down(model):
    """Straight above the base the flange cannot point down: the goal is a position-only IK
    solution, still within the reach tolerance."""
    from geods_cli.robot.approach import REACH_TOLERANCE, goal_configuration
    from geods_cli.robot.model import HOME_CONFIGURATION

    p = np.array([0.1, 0.0, 0.95])
    q, residual, oriented = goal_configuration(model, p, HOME_CONFIGURATION)
    assert q is not None and not oriented
    assert np.linalg.norm(model.fk(q)[0] - p) == pytest.approx(residual)
    assert residual < REACH_TOLERANCE


def test_minimum_jerk_reference(model):
    """q_ref runs from q_start to q_goal at rest at both ends, its velocity is the derivative of
    its position and peaks at the joint speed cap."""
    from geods_cli.robot.approach import ApproachPlan
    from geods_cli.robot.model import HOME_CONFIGURATION

    q0 = HOME_CONFIGURATION.copy()
    q1 = q0 + np.array([0.8, -0.3, 0.2, 0.4, -0.1, 0.3, -0.6])
    cap = 0.5
    T = 1.875 * 0.8 / cap
    plan = ApproachPlan("x", np.zeros(3), q0, q1, 0.0, True, T)
    q, dq, ddq = plan.reference(0.0)
    np.testing.assert_allclose(q, q0)
    assert np.abs(dq).max() == 0.0 and np.abs(ddq).max() == 0.0
    for t in (T, T + 1.0):
        q, dq, ddq = plan.reference(t)
        np.testing.assert_allclose(q, q1)
        assert np.abs(dq).max() == 0.0 and np.abs(ddq).max() == 0.0
    ts = np.linspace(0.0, T, 2001)
    ref = [plan.reference(t) for t in ts]
    qs, dqs, ddqs = (np.array([r[i] for r in ref]) for i in range(3))
    h = ts[1] - ts[0]
    np.testing.assert_allclose(np.gradient(qs, h, axis=0)[1:-1], dqs[1:-1], atol=1e-5)
    np.testing.assert_allclose(np.gradient(dqs, h, axis=0)[1:-1], ddqs[1:-1], atol=1e-4)
    assert np.abs(dqs).max() == pytest.approx(cap, rel=1e-6)


def test_start_demo_without_joints_starts_at_the_goal(model, short_demo, short_settings):
    from dataclasses import replace

    from geods_cli.robot.approach import plan_approach

    plan = plan_approach(model, short_demo, short_settings("qp_ik", start="demo"))
    np.testing.assert_array_equal(plan.q_start, plan.q_goal)
    assert plan.duration == 0.0
    q_rec = plan.q_goal + 0.2
    with_joints = replace(short_demo, joints=np.tile(q_rec, (len(short_demo.positions), 1)))
    plan = plan_approach(model, with_joints, short_settings("qp_ik", start="demo"))
    np.testing.assert_allclose(plan.q_start, q_rec)
    assert plan.duration >= 1.0 and np.abs(plan.q_goal - q_rec).max() > 0.05


@pytest.mark.parametrize("name,point", [("qp_ik", REACHABLE[0]), ("qp_id", REACHABLE[1]),
                                        ("operational_space", None), ("qp_id", None)])
def test_joint_approach_from_home_hands_over(name, point, model, world, franka_demos,
                                            short_settings):
    """From home the joint approach reaches the start (a synthetic one, or a shipped
    demonstration's) when its trajectory ends and hands over; joint speeds stay at the cap,
    joints inside their limits, torques inside the effort limits; the task-space controller
    starts from the arm's state (for qp_ik, whose reference would otherwise be the home pose,
    the first learned torque is close to gravity)."""
    from geods_cli.robot.controllers import make_controller
    from geods_cli.robot.demos import straight_demo
    from geods_cli.robot.episode import linear_ds, run_episode
    from geods_cli.robot.model import HOME_CONFIGURATION
    from geods_cli.robot.settings import ATTRACTOR, TASK_OFFSET

    first, second = linear_ds(1.0)
    if point is None:
        demo = franka_demos[4]
        settings = short_settings(name, attractor=ATTRACTOR, task_offset=TASK_OFFSET,
                                  timeout=0.3)
    else:
        settings = short_settings(name, timeout=0.3)
        demo = straight_demo(start=point, end=settings.attractor, n=200, name="point")
    ctrl = make_controller(settings.controller, model, world.settings.time_step)
    ep = run_episode(world, ctrl, first, second, demo, settings)
    plan, dt = ep.plan, world.settings.time_step
    np.testing.assert_allclose(ep.q[0], HOME_CONFIGURATION, atol=1e-9)
    assert not ep.approach_failed and ep.switch is not None
    sw = ep.switch
    assert plan.duration <= sw * dt <= plan.duration + 0.01
    assert np.linalg.norm(ep.p[sw - 1] - plan.p_start) < 1e-3
    assert np.linalg.norm(ep.v[sw - 1]) < settings.switch_speed
    assert not ep.controlled[:sw].any() and ep.controlled[sw:].all()
    lim = model.limits
    assert not lim.position_violated(ep.q).any() and not lim.velocity_violated(ep.dq).any()
    assert np.abs(ep.dq[:sw]).max() <= 1.02 * settings.approach_joint_speed
    assert np.abs(ep.dq[:sw]).max() > 0.9 * settings.approach_joint_speed
    assert not ep.saturated.any()
    assert np.abs(ep.tau[:sw] / lim.effort).max() < 0.8
    if name == "qp_ik":
        assert np.abs(ep.tau[sw] - model.gravity(ep.q[sw])).max() < 2.0
    assert ep.qp_failures == 0


def test_unreachable_start_is_refused_before_any_episode(short_demo, short_settings,
                                                         monkeypatch):
    """A start 2 m from the base is refused with one line naming the demonstration, its start
    in the robot frame, the residual and the fix; no episode runs, not even the reachable one
    listed before it."""
    import geods_cli.robot.simulate as simulate_module
    from geods_cli.errors import ConfigError
    from geods_cli.robot.demos import straight_demo
    from geods_cli.robot.episode import linear_ds

    ran = []
    monkeypatch.setattr(simulate_module, "run_episode", lambda *a, **k: ran.append(a))
    first, second = linear_ds(1.0)
    settings = short_settings("qp_id", task_offset=(0.0, 0.0, 0.1))
    far = straight_demo(start=(2.0, 0.0, 0.4), end=settings.attractor, n=50, name="far_away")
    with pytest.raises(ConfigError) as err:
        simulate_module.simulate(first, second, [short_demo, far], settings)
    msg = str(err.value)
    assert "\n" not in msg
    assert "'far_away'" in msg and "'short'" not in msg
    assert "(2.000, 0.000, 0.400) m in the robot frame" in msg
    assert "sim.task_offset" in msg and "drop that demonstration" in msg
    residual_mm = float(re.search(r"misses it by ([0-9.]+) mm", msg).group(1))
    assert residual_mm > 900.0
    assert ran == []
    # a second unreachable start is named on the same line
    other = straight_demo(start=(0.0, -2.0, 0.4), end=settings.attractor, n=50, name="behind")
    with pytest.raises(ConfigError) as err:
        simulate_module.simulate(first, second, [far, short_demo, other], settings)
    msg = str(err.value)
    assert "\n" not in msg and "'far_away'" in msg and "behind" in msg
    assert ran == []


def test_paper_protocol_keeps_its_linear_approach(model, world, short_demo, short_settings):
    """protocol=paper: start at the middle of the joint ranges and approach with the authors'
    linear DS through the task-space controller (every tick is the controller's), handing over
    within 5 cm at speed."""
    from geods_cli.robot.controllers import make_controller
    from geods_cli.robot.episode import linear_ds, run_episode
    from geods_cli.robot.settings import SimulateSettings

    for name in ("operational_space", "qp_ik", "qp_id"):
        s = SimulateSettings.paper(name)
        assert s.approach == "linear" and s.start == "middle"
    settings = SimulateSettings.paper("operational_space",
                                      attractor=short_settings("qp_ik").attractor,
                                      task_offset=(0.0, 0.0, 0.0), timeout=0.3,
                                      progress=False, figures=False)
    first, second = linear_ds(1.0)
    ctrl = make_controller(settings.controller, model, world.settings.time_step)
    ep = run_episode(world, ctrl, first, second, short_demo, settings)
    np.testing.assert_allclose(ep.q[0], model.limits.middle, atol=1e-9)
    assert ep.controlled.all()
    assert not ep.approach_failed and ep.switch is not None
    sw = ep.switch
    assert np.linalg.norm(ep.p[sw - 1] - ep.plan.p_start) < 0.05
    assert np.linalg.norm(ep.v[sw - 1]) > 0.05
    # the flange heads for the start: its velocity points along p_s − p
    app = slice(0, sw)
    v, d = ep.v[app], ep.plan.p_start - ep.p[app]
    moving = np.linalg.norm(v, axis=1) > 0.02
    v, d = v[moving], d[moving]
    cos = np.sum(v * d, 1) / (np.linalg.norm(v, axis=1) * np.linalg.norm(d, axis=1))
    assert np.median(cos) > 0.95
