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
0. *Plan* (:func:`~geods_cli.robot.workspace.plan_approaches`, before any episode runs): the
   demonstration's start p_s in the simulation frame, the initial configuration, and a goal
   configuration q_goal whose flange is at p_s with the tool pointing down
   (:func:`~geods_cli.robot.approach.goal_configuration`: inverse kinematics from several seeds
   within the joint limits, the solution closest to the initial configuration). A start that no
   solution reaches within :data:`~geods_cli.robot.approach.REACH_TOLERANCE` is refused with a
   :class:`~geods_cli.errors.ConfigError` naming the demonstration.
1. Start at :data:`~geods_cli.robot.model.HOME_CONFIGURATION` (``start="home"``, default), at
   the demonstration's first recorded joint configuration (``start="demo"``; without recorded
   joints at q_goal, so the approach is empty), or at the middle of the joint ranges
   (``start="middle"``).
2. *Approach* to p_s, by one of two ``approach`` methods:

   * ``"joint"`` (default): the minimum-jerk joint trajectory from the initial configuration to
     q_goal (:class:`~geods_cli.robot.approach.ApproachPlan`, duration T from the largest joint
     displacement and ``approach_joint_speed``), tracked by a computed-torque joint PD
     τ = M(q)(q̈_ref + K_p(q_ref − q) + K_d(q̇_ref − q̇)) + h(q, q̇) with K_p = ω², K_d = 2ω
     (critically damped, ω = :data:`~geods_cli.robot.approach.APPROACH_BANDWIDTH`), then held at
     q_goal. The task-space controller is not used; it is reset with the measured state at the
     hand-over, so a controller that integrates a reference (``qp_ik``) starts from where the arm
     is. The same approach serves first- and second-order controllers.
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
from typing import Callable

import numpy as np

from geods_cli.errors import ConfigError
from geods_cli.robot.approach import APPROACH_BANDWIDTH, ApproachPlan, plan_approach, reference_path
from geods_cli.robot.controllers.base import AccelerationField, Controller, RobotState, VelocityField
from geods_cli.robot.demos import Demo
from geods_cli.robot.model import Kinematics
from geods_cli.robot.settings import SimulateSettings
from geods_cli.robot.world import PandaWorld

__all__ = ["Episode", "linear_ds", "run_episode"]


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
        The episode's approach (:func:`~geods_cli.robot.approach.plan_approach` of ``demo`` by default).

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
    ref = reference_path(demo, settings)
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
