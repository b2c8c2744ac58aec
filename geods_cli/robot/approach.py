"""How an episode reaches its demonstration's start: the goal configuration found by inverse
kinematics (:func:`goal_configuration`), the minimum-jerk joint trajectory to it
(:class:`ApproachPlan`) and the plan of one demonstration (:func:`plan_approach`), refused in one
line where the start is out of reach. Frames: :mod:`geods_cli.robot.episode`; the checks of a
whole demonstration set against the workspace: :mod:`geods_cli.robot.workspace`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geods_cli.errors import ConfigError
from geods_cli.robot.demos import Demo
from geods_cli.robot.model import HOME_CONFIGURATION, PandaModel
from geods_cli.robot.settings import SimulateSettings

__all__ = ["APPROACH_BANDWIDTH", "ApproachPlan", "JOINT_MARGIN", "ORIENTATION_TOLERANCE", "REACH_TOLERANCE",
           "goal_configuration", "plan_approach", "reference_path"]


JOINT_MARGIN = 0.1
"""Distance (rad) the approach's goal configuration keeps from every position limit."""
REACH_TOLERANCE = 1e-3
"""Largest flange position error (m) of a goal configuration that reaches a start."""
ORIENTATION_TOLERANCE = 1e-3
"""Largest rotation error (rad) from the home orientation of an oriented goal configuration."""
APPROACH_BANDWIDTH = 20.0
"""Natural frequency ω (rad/s) of the joint approach's computed-torque PD: Kp = ω², Kd = 2ω."""
MIN_APPROACH_DURATION = 1.0
"""Shortest joint approach (s)."""
_MINJERK_PEAK_SPEED = 1.875
"""Peak of ds/dτ for the quintic s(τ) = 10τ³ − 15τ⁴ + 6τ⁵."""


@dataclass(frozen=True)
class ApproachPlan:
    """How an episode reaches its demonstration's start: initial and goal configurations and the
    joint trajectory between them (:func:`plan_approach`).

    The trajectory is the minimum-jerk (quintic) interpolation
    q_ref(t) = q_start + (q_goal − q_start) s(t / T), s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, held at q_goal
    for t ≥ T. Its duration is T = max(1 s, 1.875 max|Δq| / q̇_max) (0 when Δq = 0), so the
    reference speed of every joint stays below q̇_max (``settings.approach_joint_speed``) and
    its acceleration below 5.774 max|Δq| / T² ≤ 3.08 s⁻¹ × q̇_max.

    Attributes
    ----------
    name : str
        The demonstration's name.
    p_start : (3,) the demonstration's start, simulation frame (m)
    q_start : (7,) the episode's initial configuration
    q_goal : (7,) configuration whose flange is at ``p_start``
    residual : float
        |FK(q_goal) − p_start| (m), at most :data:`REACH_TOLERANCE`.
    oriented : bool
        ``q_goal`` points the tool down with the home orientation; False where that IK failed
        and a position-only IK solution is used.
    duration : float
        T (s) of the joint trajectory (used by ``approach="joint"``).
    """

    name: str
    p_start: np.ndarray
    q_start: np.ndarray
    q_goal: np.ndarray
    residual: float
    oriented: bool
    duration: float

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint reference (q, q̇, q̈), each (7,), at time t (s) after the episode's start."""
        dq = self.q_goal - self.q_start
        T = self.duration
        if T <= 0.0 or t >= T:
            return self.q_goal.copy(), np.zeros(7), np.zeros(7)
        tau = max(t, 0.0) / T
        s = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)
        ds = 30.0 * tau ** 2 * (1.0 - tau) ** 2 / T
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T ** 2
        return self.q_start + s * dq, ds * dq, dds * dq


def ik_seeds(model: PandaModel, q_start: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
    """Initial guesses for the goal IK, in order: the start configuration, home, the middle of
    the joint ranges, start and home turned about the base axis toward ``p`` (joint 7 turned
    back by the same angle, which keeps a downward tool's orientation), and four fixed
    perturbations of the start configuration (uniform in ±0.5 rad, generator seed 0)."""
    seeds = [q_start, HOME_CONFIGURATION, model.limits.middle]
    for q in (q_start, HOME_CONFIGURATION):
        pq, _ = model.fk(q)
        phi = np.arctan2(p[1], p[0]) - np.arctan2(pq[1], pq[0])
        phi = (phi + np.pi) % (2.0 * np.pi) - np.pi
        turned = np.array(q, float)
        turned[0] += phi
        turned[6] += phi
        seeds.append(turned)
    rng = np.random.default_rng(0)
    seeds += [q_start + rng.uniform(-0.5, 0.5, 7) for _ in range(4)]
    lo, hi = model.limits.lower + JOINT_MARGIN, model.limits.upper - JOINT_MARGIN
    return [np.clip(np.asarray(q, float), lo, hi) for q in seeds]


def goal_configuration(model: PandaModel, p: np.ndarray,
                       q_start: np.ndarray) -> tuple[np.ndarray | None, float, bool]:
    """A joint configuration whose flange is at ``p``, close to ``q_start``.

    Inverse kinematics (:meth:`PandaModel.inverse_kinematics`) for ``p`` with the home
    orientation (tool pointing down), from every seed of :func:`ik_seeds`, within the
    position limits tightened by :data:`JOINT_MARGIN`; of the solutions within
    :data:`REACH_TOLERANCE` (and :data:`ORIENTATION_TOLERANCE`) the one with the smallest
    largest joint displacement max|q − q_start| is kept. Where no seed gives an oriented
    solution, the same is done with a position-only IK (any tool orientation).

    Parameters
    ----------
    model : PandaModel
    p : (3,) flange position (m), base frame
    q_start : (7,) configuration the approach starts from

    Returns
    -------
    q : (7,) or None
        The configuration, None if ``p`` cannot be reached.
    residual : float
        Its position error (m); without a solution, the smallest error of all attempts.
    oriented : bool
        Whether ``q`` has the home orientation.
    """
    import pinocchio as pin

    p = np.asarray(p, float)
    q_start = np.asarray(q_start, float)
    _, R_home = model.fk(HOME_CONFIGURATION)
    seeds = ik_seeds(model, q_start, p)
    best = np.inf
    for oriented in (True, False):
        found: list[tuple[float, float, np.ndarray, float]] = []
        for seed in seeds:
            q = model.inverse_kinematics(p, seed, R=R_home if oriented else None,
                                         margin=JOINT_MARGIN)
            pc, Rc = model.fk(q)
            res = float(np.linalg.norm(pc - p))
            best = min(best, res)
            if res > REACH_TOLERANCE:
                continue
            if oriented and np.linalg.norm(pin.log3(Rc @ R_home.T)) > ORIENTATION_TOLERANCE:
                continue
            d = q - q_start
            found.append((float(np.abs(d).max()), float(d @ d), q, res))
        if found:
            _, _, q, res = min(found, key=lambda f: (f[0], f[1]))
            return q, res, oriented
    return None, best, False


def _start_configuration(demo: Demo, settings: SimulateSettings,
                         model: PandaModel) -> np.ndarray | None:
    """The episode's initial configuration, or None for "demo" without recorded joints (the
    goal configuration is used)."""
    if settings.start == "home":
        return HOME_CONFIGURATION.copy()
    if settings.start == "middle":
        return model.limits.middle.copy()
    if settings.start != "demo":
        raise ConfigError(f"unknown start '{settings.start}'; use 'home', 'demo' or 'middle'")
    if demo.joints is not None:
        return np.clip(demo.joints[0], model.limits.lower + 0.03, model.limits.upper - 0.03)
    return None


def check_approach_settings(settings: SimulateSettings, model: PandaModel) -> None:
    if settings.approach not in ("joint", "linear"):
        raise ConfigError(f"unknown approach '{settings.approach}'; use 'joint' or 'linear'")
    vmax = float(model.limits.velocity.min())
    if settings.approach == "joint" and not 0.0 < settings.approach_joint_speed < vmax:
        raise ConfigError(
            f"sim.approach_joint_speed = {settings.approach_joint_speed} rad/s must lie in "
            f"(0, {vmax}) rad/s, below every joint's velocity limit")


def plan_or_reason(model: PandaModel, demo: Demo,
                   settings: SimulateSettings) -> tuple[ApproachPlan | None, str]:
    """The plan of :func:`plan_approach`, or None and the one-line reason its start is
    unreachable."""
    p_s = reference_path(demo, settings)[0].copy()
    q_start = _start_configuration(demo, settings, model)
    q_goal, residual, oriented = goal_configuration(
        model, p_s, q_start if q_start is not None else HOME_CONFIGURATION)
    if q_goal is None:
        return None, (
            f"demonstration '{demo.name}' starts at {describe_point(p_s, settings)}, which the Panda "
            "cannot reach: the closest inverse-kinematics "
            f"solution misses it by {residual * 1000:.1f} mm (tolerance "
            f"{REACH_TOLERANCE * 1000:.0f} mm); move the task with sim.task_offset or drop that "
            "demonstration")
    if q_start is None:
        q_start = q_goal.copy()
    big = float(np.abs(q_goal - q_start).max())
    duration = (max(MIN_APPROACH_DURATION,
                    _MINJERK_PEAK_SPEED * big / settings.approach_joint_speed)
                if big > 1e-9 else 0.0)
    return ApproachPlan(name=demo.name, p_start=p_s, q_start=np.asarray(q_start, float),
                        q_goal=q_goal, residual=residual, oriented=oriented,
                        duration=duration), ""


def plan_approach(model: PandaModel, demo: Demo, settings: SimulateSettings) -> ApproachPlan:
    """The approach of ``demo``'s episode: its start in the simulation frame, the initial
    configuration (``settings.start``), the goal configuration (:func:`goal_configuration`
    from the initial one, or from home for ``start="demo"`` without recorded joints, where the
    episode then starts at the goal) and the joint trajectory's duration.

    Raises
    ------
    ConfigError
        If the start cannot be reached within :data:`REACH_TOLERANCE` (one line naming the
        demonstration, its start in the robot frame, the residual and the fix), or for a bad
        ``approach`` or ``approach_joint_speed``.
    """
    check_approach_settings(settings, model)
    plan, why = plan_or_reason(model, demo, settings)
    if plan is None:
        raise ConfigError(why)
    return plan


def reference_path(demo: Demo, settings: SimulateSettings) -> np.ndarray:
    """``demo``'s positions in the simulation frame (ended at the attractor with
    ``settings.align_demo_end``), (T, 3)."""
    pos = np.asarray(demo.positions, float)
    att = np.asarray(settings.attractor, float)
    off = np.asarray(settings.task_offset, float)
    if settings.align_demo_end:
        pos = pos - pos[-1] + att
    return pos + off


def _xyz(p: np.ndarray) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m"


def describe_point(p_sim: np.ndarray, settings: SimulateSettings) -> str:
    """A simulation-frame point in words: in the robot frame, and with the task offset if any."""
    off = np.asarray(settings.task_offset, float)
    raw = f"{_xyz(p_sim - off)} in the robot frame"
    return raw if not off.any() else f"{raw}, {_xyz(p_sim)} with sim.task_offset"
