"""The checks that a set of demonstrations lies in the simulated workspace, before any episode
runs (:func:`plan_approaches`): no point below the floor plane, every start reachable
(:func:`~geods_cli.robot.approach.plan_approach`), and points along each path and x* reachable with
the orientation the controller will hold. Each refusal is one line naming the point, the miss
and the fix."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from geods_cli.errors import ConfigError
from geods_cli.robot.approach import (JOINT_MARGIN, ORIENTATION_TOLERANCE, REACH_TOLERANCE, ApproachPlan,
                                      check_approach_settings, describe_point, ik_seeds, plan_or_reason,
                                      reference_path)
from geods_cli.robot.demos import Demo
from geods_cli.robot.model import HOME_CONFIGURATION, PandaModel
from geods_cli.robot.settings import SimulateSettings

__all__ = ["FLOOR_HEIGHT", "PATH_CHECKS", "plan_approaches"]


PATH_CHECKS = 6
"""Points checked for reachability along each demonstration after its start: at 1/6 … 5/6 of
its samples and its end, x*."""
FLOOR_HEIGHT = 0.0
"""Height (m) of the floor plane of the simulated workspace (the robot's base stands on it)."""


def _held_axis(model: PandaModel, plan: ApproachPlan, settings: SimulateSettings):
    """The orientation the task-space controller will hold after the hand-over at ``plan``'s
    goal: ``("axis", tool axis)`` (the default ``"axis"`` mode: the tool axis of the goal
    configuration, or straight down for ``target="down"``), ``("full", R)`` for ``"full"`` mode
    with a non-zero stiffness, or ``("free", None)``."""
    ori = settings.controller.orientation
    R = model.fk(plan.q_goal)[1]
    if ori.mode == "free" or (ori.mode == "full" and ori.stiffness == 0):
        return "free", None
    if ori.target == "down":
        R = model.fk(HOME_CONFIGURATION)[1] if ori.mode == "full" else R
        return (ori.mode, R) if ori.mode == "full" else ("axis", np.array([0.0, 0.0, -1.0]))
    return (ori.mode, R) if ori.mode == "full" else ("axis", R[:, 2].copy())


def _reach(model: PandaModel, p: np.ndarray, seeds, held) -> tuple[np.ndarray | None, float]:
    """A configuration within the joint limits less
    :data:`~geods_cli.robot.approach.JOINT_MARGIN` whose flange is at ``p`` with the ``held``
    orientation (:func:`_held_axis`), from the first seed that gives one; else None and the
    smallest position error of all seeds."""
    import pinocchio as pin

    mode, target = held
    best = np.inf
    for seed in seeds:
        q = model.inverse_kinematics(p, seed, R=target if mode == "full" else None,
                                     axis=target if mode == "axis" else None, margin=JOINT_MARGIN)
        pc, Rc = model.fk(q)
        res = float(np.linalg.norm(pc - p))
        best = min(best, res)
        if mode == "full":
            ori_err = float(np.linalg.norm(pin.log3(Rc @ target.T)))
        elif mode == "axis":
            ori_err = float(np.arccos(np.clip(Rc[:, 2] @ target, -1.0, 1.0)))
        else:
            ori_err = 0.0
        if res <= REACH_TOLERANCE and ori_err <= ORIENTATION_TOLERANCE:
            return q, res
    return None, best


def _below_floor(demo: Demo, settings: SimulateSettings) -> str:
    """The one-line reason ``demo`` leaves the simulated workspace through the floor, or ""."""
    ref = reference_path(demo, settings)
    i = int(np.argmin(ref[:, 2]))
    if ref[i, 2] >= FLOOR_HEIGHT:
        return ""
    need = np.asarray(settings.task_offset, float) + [0.0, 0.0, FLOOR_HEIGHT - ref[i, 2] + 0.01]
    return (f"demonstration '{demo.name}' passes {describe_point(ref[i], settings)}, "
            f"{(FLOOR_HEIGHT - ref[i, 2]) * 100:.1f} cm below the floor plane z = {FLOOR_HEIGHT:g} m of "
            f"the simulated workspace; raise the task, e.g. sim.task_offset=[{need[0]:g},{need[1]:g},"
            f"{need[2]:.3f}], or drop that demonstration")


def _path_unreachable(model: PandaModel, demo: Demo, plan: ApproachPlan,
                      settings: SimulateSettings) -> str:
    """The one-line reason a point of ``demo`` after its start (:data:`PATH_CHECKS` of them, x*
    the last) cannot be reached, or "". On the way the tool may tilt (the orientation is a soft
    task of every controller), so a point needs only its position; x*, where the arm comes to
    rest with the orientation DS settled too, needs the orientation the controller holds."""
    ref = reference_path(demo, settings)
    at_rest = _held_axis(model, plan, settings)
    how = {"axis": "with the tool axis it holds", "full": "with the tool orientation it holds",
           "free": ""}[at_rest[0]]
    q_prev = plan.q_goal
    fallback = None
    n = len(ref) - 1
    for k in range(1, PATH_CHECKS + 1):
        i = n if k == PATH_CHECKS else int(round(k * n / PATH_CHECKS))
        held = at_rest if i == n else ("free", None)
        q, res = _reach(model, ref[i], [q_prev, plan.q_goal], held)
        if q is None:  # not along the path from the last point: any configuration of the point
            fallback = fallback if fallback is not None else ik_seeds(model, plan.q_goal, ref[i])
            q, res2 = _reach(model, ref[i], fallback, held)
            res = min(res, res2)
        if q is None:
            where = ("the attractor x*" if i == n else
                     f"demonstration '{demo.name}', {100 * i / n:.0f} % of the way along it,")
            return (f"{where} lies at {describe_point(ref[i], settings)}, which the Panda cannot reach "
                    f"{how if i == n else ''}".rstrip() +
                    f": the closest inverse-kinematics solution misses it by {res * 1000:.1f} mm "
                    f"(tolerance {REACH_TOLERANCE * 1000:.0f} mm); move the task with "
                    "sim.task_offset" + ("" if i == n else " or drop that demonstration"))
        q_prev = q
    return ""


def plan_approaches(model: PandaModel, demos: Sequence[Demo],
                    settings: SimulateSettings) -> list[ApproachPlan]:
    """:func:`~geods_cli.robot.approach.plan_approach` for every demonstration, before anything
    is simulated, and the checks that every demonstration lies in the simulated workspace: no
    point below the floor plane (:data:`FLOOR_HEIGHT`), and x* and :data:`PATH_CHECKS` points
    along it reachable, by inverse kinematics within the joint limits less
    :data:`~geods_cli.robot.approach.JOINT_MARGIN`, with the orientation the controller will
    hold from the hand-over on (the goal configuration's tool axis in the
    default ``"axis"`` mode).

    Raises
    ------
    ConfigError
        One line: the first demonstration below the floor (the point, how far, the fix); or
        whose start cannot be reached (its start, the residual and the fix), followed by the
        names of any others that cannot; or the first point along a demonstration (x* included)
        that cannot be reached (the point, the residual and the fix); or a bad ``approach`` or
        ``approach_joint_speed``.
    """
    check_approach_settings(settings, model)
    for d in demos:
        why = _below_floor(d, settings)
        if why:
            raise ConfigError(why)
    plans: list[ApproachPlan] = []
    reasons: list[str] = []
    failed: list[str] = []
    for d in demos:
        plan, why = plan_or_reason(model, d, settings)
        if plan is None:
            reasons.append(why)
            failed.append(d.name)
        else:
            plans.append(plan)
    if reasons:
        more = (f"; the starts of {', '.join(failed[1:])} are out of reach too"
                if len(failed) > 1 else "")
        raise ConfigError(reasons[0] + more)
    for d, plan in zip(demos, plans):
        why = _path_unreachable(model, d, plan, settings)
        if why:
            raise ConfigError(why)
    return plans
