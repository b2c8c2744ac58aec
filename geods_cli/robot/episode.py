"""One episode of a task-space DS on the simulated Panda: approach, then the learned DS.

Frames
------
* **Robot frame**: the Panda base frame, where the recorded demonstrations live.
* **Simulation frame**: the robot frame with the task raised by ``task_offset`` (docs/design.md
  §3: the authors raise it 10 cm in simulation). A recorded position p maps to p + task_offset.
* **DS coordinates**: centred on the attractor. With ``attractor`` the mean end point of the
  recordings (0.3828, −0.6745, 0.1027), a flange position p_sim in the simulation frame is
  x = p_sim − (attractor + task_offset) = p_raw − attractor. The DS callables take and return
  arrays in these coordinates: ``ds_first(x (3,)) -> ẋ (3,)`` and
  ``ds_second(x (3,), v (3,)) -> ẍ (3,)`` (velocities are frame-independent).

Episode (one per test demonstration)
------------------------------------
0. *Plan* (:func:`plan_approaches`, before any episode runs): the demonstration's start p_s in
   the simulation frame, the initial configuration, and a goal configuration q_goal whose
   flange is at p_s with the tool pointing down (:func:`goal_configuration`: inverse kinematics
   from several seeds within the joint limits, the solution closest to the initial
   configuration). A start that no solution reaches within :data:`REACH_TOLERANCE` is refused
   with a :class:`~geods_cli.errors.ConfigError` naming the demonstration.
1. Start at :data:`~geods_cli.robot.model.HOME_CONFIGURATION` (``start="home"``, default), at
   the demonstration's first recorded joint configuration (``start="demo"``; without recorded
   joints at q_goal, so the approach is empty), or at the middle of the joint ranges
   (``start="middle"``).
2. *Approach* to p_s, by one of two ``approach`` methods:

   * ``"joint"`` (default): the minimum-jerk joint trajectory from the initial configuration to
     q_goal (:class:`ApproachPlan`, duration T from the largest joint displacement and
     ``approach_joint_speed``), tracked by a computed-torque joint PD
     τ = M(q)(q̈_ref + K_p(q_ref − q) + K_d(q̇_ref − q̇)) + h(q, q̇) with K_p = ω², K_d = 2ω
     (critically damped, ω = :data:`APPROACH_BANDWIDTH`), then held at q_goal. The task-space
     controller is not used; it is reset with the measured state at the hand-over, so a
     controller that integrates a reference (``qp_ik``) starts from where the arm is. The same
     approach serves first- and second-order controllers.
   * ``"linear"`` (the authors'): the task-space controller follows a linear DS to p_s:
     ṗ = −g (p − p_s) capped at ``approach_speed`` (first order), or
     p̈ = 4g (ṗ_approach(p) − ṗ) (second order: stiffness 4g², damping 4g, critically damped).

   It hands over when |p − p_s| < ``switch_distance`` and |ṗ| < ``switch_speed`` (the joint
   approach tests this from the end of its trajectory on). Without a hand-over within
   ``approach_timeout`` s (the joint approach: T + ``approach_timeout`` s) the episode ends with
   ``approach_failed``.
3. *Learned*: the DS under test drives the flange until it settles (|x| < ``tolerance`` and
   |ṗ| < ``settle_speed``) or ``timeout`` s pass.

With ``settings.push.enabled`` a constant world-frame force acts on the flange for ``duration`` s
starting ``start`` s after the hand-over (:attr:`Episode.push_window`). Every control tick is
recorded (:class:`Episode`); scoring is :mod:`geods_cli.robot.scoring`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from geods_cli.errors import ConfigError
from geods_cli.robot.controllers import AccelerationField, Controller, RobotState, VelocityField
from geods_cli.robot.demos import Demo
from geods_cli.robot.model import HOME_CONFIGURATION, Kinematics, PandaModel
from geods_cli.robot.settings import SimulateSettings
from geods_cli.robot.world import PandaWorld

__all__ = ["ApproachPlan", "Episode", "goal_configuration", "linear_ds", "plan_approach",
           "plan_approaches", "run_episode"]


def linear_ds(stiffness: float = 0.5) -> tuple[VelocityField, AccelerationField]:
    """Reference DS pair in DS coordinates: ẋ = −K x and ẍ = −K x − D v with D = 2√K
    (critically damped, unit mass)."""
    k = float(stiffness)
    d = 2.0 * np.sqrt(k)

    def first(x: np.ndarray) -> np.ndarray:
        return -k * x

    def second(x: np.ndarray, v: np.ndarray) -> np.ndarray:
        return -k * x - d * v

    return first, second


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


@dataclass
class Episode:
    """Everything recorded in one episode, at every control tick (1 kHz).

    Attributes
    ----------
    name : str
    t : (T,) time (s); p : (T, 3) flange position, simulation frame; v : (T, 3) its velocity
    q, dq, tau : (T, 7) joint positions, velocities, applied torques
    phase : (T,) 0 approach, 1 learned
    tick_s : (T, 3) controller time per tick split (dynamics, ds, solve), seconds
    qp_solved : (T,) bool — the tick's QP status was "solved" (always True without a QP)
    saturated : (T,) bool — the commanded torque exceeded the effort limit and was clipped
    controlled : (T,) bool — the torque came from the task-space controller (False during a
        joint approach, whose computed-torque law is timed in ``tick_s`` too)
    reference : (N, 3) the demonstration in the simulation frame
    origin : (3,) attractor in the simulation frame
    switch : int or None — first tick of the learned phase
    converged, approach_failed : bool
    qp_failures, qp_fallbacks : int — ticks not solved / with an unusable solution
    push_window : (start tick, end tick) or None
    plan : ApproachPlan or None — the approach the episode followed
    """

    name: str
    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    phase: np.ndarray
    tick_s: np.ndarray
    qp_solved: np.ndarray
    saturated: np.ndarray
    controlled: np.ndarray
    reference: np.ndarray
    origin: np.ndarray
    switch: int | None
    converged: bool
    approach_failed: bool
    qp_failures: int
    qp_fallbacks: int
    push_window: tuple[int, int] | None = None
    plan: ApproachPlan | None = None

    @property
    def learned(self) -> slice:
        return slice(self.switch if self.switch is not None else len(self.t), len(self.t))


def _ik_seeds(model: PandaModel, q_start: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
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
    orientation (tool pointing down), from every seed of :func:`_ik_seeds`, within the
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
    seeds = _ik_seeds(model, q_start, p)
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


def _check_approach_settings(settings: SimulateSettings, model: PandaModel) -> None:
    if settings.approach not in ("joint", "linear"):
        raise ConfigError(f"unknown approach '{settings.approach}'; use 'joint' or 'linear'")
    vmax = float(model.limits.velocity.min())
    if settings.approach == "joint" and not 0.0 < settings.approach_joint_speed < vmax:
        raise ConfigError(
            f"sim.approach_joint_speed = {settings.approach_joint_speed} rad/s must lie in "
            f"(0, {vmax}) rad/s, below every joint's velocity limit")


def _plan(model: PandaModel, demo: Demo,
          settings: SimulateSettings) -> tuple[ApproachPlan | None, str]:
    """The plan of :func:`plan_approach`, or None and the one-line reason its start is
    unreachable."""
    p_s = _reference_path(demo, settings)[0].copy()
    q_start = _start_configuration(demo, settings, model)
    q_goal, residual, oriented = goal_configuration(
        model, p_s, q_start if q_start is not None else HOME_CONFIGURATION)
    if q_goal is None:
        return None, (
            f"demonstration '{demo.name}' starts at {_at(p_s, settings)}, which the Panda cannot "
            "reach: the closest inverse-kinematics "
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
    _check_approach_settings(settings, model)
    plan, why = _plan(model, demo, settings)
    if plan is None:
        raise ConfigError(why)
    return plan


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
    """A configuration within the joint limits less :data:`JOINT_MARGIN` whose flange is at ``p``
    with the ``held`` orientation (:func:`_held_axis`), from the first seed that gives one; else
    None and the smallest position error of all seeds."""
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


def _xyz(p: np.ndarray) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m"


def _at(p_sim: np.ndarray, settings: SimulateSettings) -> str:
    """A simulation-frame point in words: in the robot frame, and with the task offset if any."""
    off = np.asarray(settings.task_offset, float)
    raw = f"{_xyz(p_sim - off)} in the robot frame"
    return raw if not off.any() else f"{raw}, {_xyz(p_sim)} with sim.task_offset"


def _below_floor(demo: Demo, settings: SimulateSettings) -> str:
    """The one-line reason ``demo`` leaves the simulated workspace through the floor, or ""."""
    ref = _reference_path(demo, settings)
    i = int(np.argmin(ref[:, 2]))
    if ref[i, 2] >= FLOOR_HEIGHT:
        return ""
    need = np.asarray(settings.task_offset, float) + [0.0, 0.0, FLOOR_HEIGHT - ref[i, 2] + 0.01]
    return (f"demonstration '{demo.name}' passes {_at(ref[i], settings)}, "
            f"{(FLOOR_HEIGHT - ref[i, 2]) * 100:.1f} cm below the floor plane z = {FLOOR_HEIGHT:g} m of "
            f"the simulated workspace; raise the task, e.g. sim.task_offset=[{need[0]:g},{need[1]:g},"
            f"{need[2]:.3f}], or drop that demonstration")


def _path_unreachable(model: PandaModel, demo: Demo, plan: ApproachPlan,
                      settings: SimulateSettings) -> str:
    """The one-line reason a point of ``demo`` after its start (:data:`PATH_CHECKS` of them, x*
    the last) cannot be reached, or "". On the way the tool may tilt (the orientation is a soft
    task of every controller), so a point needs only its position; x*, where the arm comes to
    rest with the orientation DS settled too, needs the orientation the controller holds."""
    ref = _reference_path(demo, settings)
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
            fallback = fallback if fallback is not None else _ik_seeds(model, plan.q_goal, ref[i])
            q, res2 = _reach(model, ref[i], fallback, held)
            res = min(res, res2)
        if q is None:
            where = ("the attractor x*" if i == n else
                     f"demonstration '{demo.name}', {100 * i / n:.0f} % of the way along it,")
            return (f"{where} lies at {_at(ref[i], settings)}, which the Panda cannot reach "
                    f"{how if i == n else ''}".rstrip() +
                    f": the closest inverse-kinematics solution misses it by {res * 1000:.1f} mm "
                    f"(tolerance {REACH_TOLERANCE * 1000:.0f} mm); move the task with "
                    "sim.task_offset" + ("" if i == n else " or drop that demonstration"))
        q_prev = q
    return ""


def plan_approaches(model: PandaModel, demos: Sequence[Demo],
                    settings: SimulateSettings) -> list[ApproachPlan]:
    """:func:`plan_approach` for every demonstration, before anything is simulated, and the
    checks that every demonstration lies in the simulated workspace: no point below the floor
    plane (:data:`FLOOR_HEIGHT`), and x* and :data:`PATH_CHECKS` points along it reachable, by
    inverse kinematics within the joint limits less :data:`JOINT_MARGIN`, with the orientation
    the controller will hold from the hand-over on (the goal configuration's tool axis in the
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
    _check_approach_settings(settings, model)
    for d in demos:
        why = _below_floor(d, settings)
        if why:
            raise ConfigError(why)
    plans: list[ApproachPlan] = []
    reasons: list[str] = []
    failed: list[str] = []
    for d in demos:
        plan, why = _plan(model, d, settings)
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


def _reference_path(demo: Demo, settings: SimulateSettings) -> np.ndarray:
    pos = np.asarray(demo.positions, float)
    att = np.asarray(settings.attractor, float)
    off = np.asarray(settings.task_offset, float)
    if settings.align_demo_end:
        pos = pos - pos[-1] + att
    return pos + off


def run_episode(world: PandaWorld, controller: Controller, ds_first: VelocityField | None,
                ds_second: AccelerationField | None, demo: Demo, settings: SimulateSettings,
                progress: Callable[[int], None] | None = None,
                frames_dir: Path | None = None, plan: ApproachPlan | None = None) -> Episode:
    """Simulate one demonstration's episode (approach, then the learned DS).

    Parameters
    ----------
    world : PandaWorld
    controller : Controller
        Its ``order`` decides which DS is used (1: ``ds_first``, 2: ``ds_second``).
    ds_first, ds_second : callables in DS coordinates (see the module docstring)
    demo : Demo
    settings : SimulateSettings
    progress : callable(ticks), optional
        Called every 250 ticks with the number of ticks done since the last call.
    frames_dir : Path, optional
        Where to write ``settings.frames`` rendered frames.
    plan : ApproachPlan, optional
        The episode's approach (:func:`plan_approach` of ``demo`` by default).

    Raises
    ------
    ConfigError
        If the controller's order has no DS, or the demonstration's start is out of reach.
    """
    model = controller.model
    order = controller.order
    learned_ds = ds_first if order == 1 else ds_second
    if learned_ds is None:
        raise ConfigError(
            f"controller '{controller.name}' needs a {'first' if order == 1 else 'second'}-order "
            "DS; pass ds_first (operational_space, qp_ik) or ds_second (qp_id)")
    if plan is None:
        plan = plan_approach(model, demo, settings)
    ref = _reference_path(demo, settings)
    origin = np.asarray(settings.attractor, float) + np.asarray(settings.task_offset, float)
    p_s = plan.p_start
    dt = world.settings.time_step
    g, vcap = settings.approach_gain, settings.approach_speed

    def approach_v(p: np.ndarray) -> np.ndarray:
        v = -g * (p - p_s)
        s = np.linalg.norm(v)
        return v * (vcap / s) if s > vcap else v

    def approach_a(p: np.ndarray, v: np.ndarray) -> np.ndarray:
        return 4.0 * g * (approach_v(p) - v)

    if order == 1:
        def learned(p: np.ndarray) -> np.ndarray:
            return ds_first(p - origin)
    else:
        def learned(p: np.ndarray, v: np.ndarray) -> np.ndarray:
            return ds_second(p - origin, v)
    approach = approach_v if order == 1 else approach_a
    joint = settings.approach == "joint"

    q0 = plan.q_start.copy()
    world.reset(q0)
    state = RobotState(q=q0.copy(), dq=np.zeros(7), t=0.0)
    controller.reset(state)

    n_plan = int(np.ceil(plan.duration / dt - 1e-9)) if joint else 0
    n_app = n_plan + int(round(settings.approach_timeout / dt))
    n_max = n_app + int(round(settings.timeout / dt))
    rec_p, rec_v = np.zeros((n_max, 3)), np.zeros((n_max, 3))
    rec_q, rec_dq, rec_tau = np.zeros((n_max, 7)), np.zeros((n_max, 7)), np.zeros((n_max, 7))
    rec_tick = np.zeros((n_max, 3))
    rec_phase = np.zeros(n_max, np.int8)
    rec_ok = np.ones(n_max, bool)
    rec_sat = np.zeros(n_max, bool)
    rec_ctl = np.ones(n_max, bool)
    effort = model.limits.effort
    push = settings.push
    push_force = np.asarray(push.force, float)
    push_ticks = (int(round(push.start / dt)), int(round((push.start + push.duration) / dt)))
    push_window = None
    frame_ticks: set[int] = set()
    phase, switch, converged, approach_failed = 0, None, False, False
    tol2, settle2 = settings.tolerance ** 2, settings.settle_speed ** 2
    sw2, sws2 = settings.switch_distance ** 2, settings.switch_speed ** 2
    timing = controller.timing
    kin = controller.kin
    kin_joint = Kinematics()
    kp, kd = APPROACH_BANDWIDTH ** 2, 2.0 * APPROACH_BANDWIDTH
    n = 0
    failures_before = 0
    for i in range(n_max):
        q, dq = world.read()
        state.q, state.dq, state.t = q, dq, i * dt
        if phase == 0 and joint:
            t0 = time.perf_counter()
            k = model.compute(q, dq, kin_joint)
            t1 = time.perf_counter()
            q_r, dq_r, ddq_r = plan.reference(i * dt)
            tau = k.M @ (ddq_r + kp * (q_r - q) + kd * (dq_r - dq)) + k.h
            rec_tick[i] = (t1 - t0, 0.0, time.perf_counter() - t1)
            rec_ctl[i] = False
            p, v = k.p, k.twist[:3]
        else:
            if phase == 1 and joint and i == switch:
                controller.reset(state)
                failures_before = 0
            tau = controller.command(state, approach if phase == 0 else learned)
            p, v = kin.p, kin.twist[:3]
            rec_tick[i] = (timing.dynamics, timing.ds, timing.solve)
            rec_ok[i] = controller.qp_failures == failures_before
            failures_before = controller.qp_failures
        rec_p[i], rec_v[i], rec_q[i], rec_dq[i] = p, v, q, dq
        rec_phase[i] = phase
        sat = np.abs(tau) > effort
        if sat.any():
            rec_sat[i] = True
            tau = np.clip(tau, -effort, effort)
        rec_tau[i] = tau
        if push.enabled and phase == 1:
            k_push = i - switch
            if k_push == push_ticks[0]:
                world.set_external_force(push_force)
                push_window = (i, i + push_ticks[1] - push_ticks[0])
            elif k_push == push_ticks[1]:
                world.set_external_force(None)
        if frames_dir is not None and i in frame_ticks:
            world.render(frames_dir / f"{demo.name}_{i:06d}.png", width=320, height=240)
        world.step(tau)
        n = i + 1
        if progress is not None and n % 250 == 0:
            progress(250)
        e = p - (p_s if phase == 0 else origin)
        d2, s2 = float(e @ e), float(v @ v)
        if phase == 0:
            if i >= n_plan and d2 < sw2 and s2 < sws2:
                phase, switch = 1, i + 1
                if frames_dir is not None and settings.frames > 0:
                    est = int(settings.timeout / dt)
                    frame_ticks = {switch + int(j * est / settings.frames)
                                   for j in range(settings.frames)}
            elif i + 1 >= n_app:
                approach_failed = True
                break
        elif d2 < tol2 and s2 < settle2:
            converged = True
            break
    if progress is not None:
        progress(n % 250)
    world.set_external_force(None)
    t = np.arange(n) * dt
    return Episode(
        name=demo.name, t=t, p=rec_p[:n].copy(), v=rec_v[:n].copy(), q=rec_q[:n].copy(),
        dq=rec_dq[:n].copy(), tau=rec_tau[:n].copy(), phase=rec_phase[:n].copy(),
        tick_s=rec_tick[:n].copy(), qp_solved=rec_ok[:n].copy(), saturated=rec_sat[:n].copy(),
        controlled=rec_ctl[:n].copy(), reference=ref, origin=origin, switch=switch,
        converged=converged, approach_failed=approach_failed,
        qp_failures=controller.qp_failures, qp_fallbacks=controller.qp_fallbacks,
        push_window=push_window, plan=plan)
