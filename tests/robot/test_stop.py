"""Why an episode ends short of x* (geods_cli.robot.scoring.stop_cause), and the refusal, before
anything runs, of demonstrations outside the simulated workspace: below the floor, a point along
the way or x* out of reach."""

from __future__ import annotations

import numpy as np
import pytest

HOME = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785398163397)


def _episode(model, q, v=(0.0, 0.0, 0.0), saturated=False, converged=False, offset=0.01):
    """A two-tick episode ending at configuration q with flange velocity v, x* ``offset`` m away."""
    from geods_cli.robot.episode import Episode

    q = np.asarray(q, float)
    p = model.fk(q)[0]
    two = lambda a: np.repeat(np.asarray(a, float)[None], 2, axis=0)  # noqa: E731
    return Episode(name="d", t=np.array([0.0, 1e-3]), p=two(p), v=two(v), q=two(q), dq=np.zeros((2, 7)),
                   tau=np.zeros((2, 7)), phase=np.ones(2, np.int8), tick_s=np.zeros((2, 3)),
                   qp_solved=np.ones(2, bool), saturated=np.array([False, saturated]),
                   controlled=np.ones(2, bool), reference=two(p), origin=p + [offset, 0.0, 0.0], switch=0,
                   converged=converged, approach_failed=False, qp_failures=0, qp_fallbacks=0)


@pytest.mark.parametrize("case,expected", [
    (dict(converged=True), "converged"),
    (dict(q=(0.0, -0.3, 0.0, -3.05, 0.0, 1.9, 0.785)), "joint_limit"),       # joint 4 at its lower limit
    (dict(q=(0.0, 0.0, 0.0, -0.15, 0.0, 0.15, 0.785)), "singularity"),       # stretched out upright
    (dict(saturated=True), "torque_saturation"),
    (dict(v=(0.0, 0.02, 0.0)), "time_limit"),
    (dict(), "stalled"),
])
def test_the_stop_cause_is_named(case, expected, model, short_settings):
    from geods_cli.robot.scoring import stop_cause

    case = dict(case)
    q = case.pop("q", HOME)
    settings = short_settings("operational_space" if expected != "singularity" else "qp_ik")
    cause, detail = stop_cause(_episode(model, q, **case), model, settings)
    assert cause == expected, detail
    if expected == "converged":
        assert detail == ""
    else:
        assert detail.startswith("stopped 10.0 mm from x*"), detail
    if expected == "joint_limit":
        assert "joint 4" in detail and "lower limit" in detail


def test_metrics_record_the_stop_cause_per_episode_and_in_summary(model, short_settings):
    from geods_cli.robot.scoring import aggregate_metrics, episode_metrics

    s = short_settings("operational_space")
    per = [episode_metrics(_episode(model, HOME, converged=True, offset=0.001), model, s),
           episode_metrics(_episode(model, HOME, v=(0.0, 0.02, 0.0)), model, s)]
    m = aggregate_metrics(per, np.ones(4), np.ones((4, 3)), "operational_space", ["demo_5", "demo_6"])
    assert m["stop_causes"] == {"converged": 1, "time_limit": 1}
    assert m["stop_cause"].startswith("demo_6: stopped 10.0 mm from x*: the 6 s time limit, still moving at 20.0")
    assert [e["stop_cause"] for e in m["episodes"]] == ["converged", "time_limit"]
    assert m["episodes"][1]["final_error"] == pytest.approx(0.01)


def _plan(model, path, settings):
    from geods_cli.robot.demos import Demo
    from geods_cli.robot.workspace import plan_approaches

    path = np.asarray(path, float)
    return plan_approaches(model, [Demo(path, None, "mine")], settings)


def _line(*corners, n=60):
    corners = [np.asarray(c, float) for c in corners]
    return np.vstack([a + (b - a) * t for a, b in zip(corners, corners[1:]) for t in np.linspace(0, 1, n)[:, None]])


def test_a_path_below_the_floor_is_refused_in_one_line(model, short_settings):
    from geods_cli.errors import ConfigError

    path = _line((0.45, -0.15, 0.42), (0.5, 0.0, -0.03), (0.5, 0.15, 0.3))
    with pytest.raises(ConfigError) as err:
        _plan(model, path, short_settings("qp_ik", attractor=(0.5, 0.15, 0.3)))
    msg = str(err.value)
    assert "\n" not in msg and "demonstration 'mine' passes (0.500, 0.000, -0.030) m" in msg
    assert "3.0 cm below the floor plane" in msg and "sim.task_offset=[0,0,0.040]" in msg


def test_an_unreachable_point_along_the_way_is_refused(model, short_settings):
    from geods_cli.errors import ConfigError

    path = _line((0.45, -0.15, 0.42), (1.2, 0.0, 0.4), (0.5, 0.15, 0.3))
    with pytest.raises(ConfigError) as err:
        _plan(model, path, short_settings("qp_ik", attractor=(0.5, 0.15, 0.3)))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("demonstration 'mine', ") and "of the way along it" in msg
    assert "which the Panda cannot reach: the closest inverse-kinematics solution misses it by" in msg


def test_an_attractor_reachable_only_with_a_tilted_tool_is_refused(model, short_settings):
    """x* 0.81 m out, low: the flange gets there only with the tool tilted, but the controller
    holds the tool axis it had at the hand-over (down) and would stop short of x*."""
    from geods_cli.errors import ConfigError
    from geods_cli.robot.approach import REACH_TOLERANCE, goal_configuration
    from geods_cli.robot.model import HOME_CONFIGURATION

    x_star = np.array([0.403, -0.695, 0.103])
    q, res, oriented = goal_configuration(model, x_star, HOME_CONFIGURATION)
    assert q is not None and res < REACH_TOLERANCE and not oriented  # reachable, not with the tool down
    path = _line((0.45, -0.4, 0.4), x_star)
    with pytest.raises(ConfigError) as err:
        _plan(model, path, short_settings("qp_ik", attractor=tuple(x_star)))
    msg = str(err.value)
    assert msg.startswith("the attractor x* lies at (0.403, -0.695, 0.103) m in the robot frame, which the Panda "
                          "cannot reach with the tool axis it holds: the closest inverse-kinematics solution misses "
                          "it by ") and "move the task with sim.task_offset" in msg
    free = short_settings("qp_ik", attractor=tuple(x_star))
    free.controller.orientation.mode = "free"  # no orientation held: reachable
    assert len(_plan(model, path, free)) == 1
