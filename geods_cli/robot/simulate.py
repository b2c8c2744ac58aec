"""Run a task-space DS on the simulated Panda and score it against demonstrations.

Frames
------
* **Robot frame**: the Panda base frame, where the recorded demonstrations live.
* **Simulation frame**: the robot frame with the task raised by ``task_offset`` (DESIGN §3: the
  authors raise it 10 cm in simulation). A recorded position p maps to p + task_offset.
* **DS coordinates**: centred on the attractor. With ``attractor`` the mean end point of the
  recordings (0.3828, −0.6745, 0.1027), a flange position p_sim in the simulation frame is
  x = p_sim − (attractor + task_offset) = p_raw − attractor. The DS callables take and return
  arrays in these coordinates: ``ds_first(x (3,)) -> ẋ (3,)`` and
  ``ds_second(x (3,), v (3,)) -> ẍ (3,)`` (velocities are frame-independent).

Episode (one per test demonstration)
------------------------------------
1. Start at the demonstration's first recorded joint configuration (``start="demo"``; without
   recorded joints an IK solution for its start with the tool pointing down), or at
   :data:`~geods_cli.robot.model.HOME_CONFIGURATION` (``start="home"``).
2. *Approach*: a linear DS brings the flange to the demonstration's start in the simulation
   frame: ṗ = −g (p − p_s) capped at ``approach_speed`` (first order), or
   p̈ = 4g (ṗ_approach(p) − ṗ) (second order: stiffness 4g², damping 4g, critically damped).
   It hands over when |p − p_s| < ``switch_distance`` and |ṗ| < ``switch_speed``.
3. *Learned*: the DS under test drives the flange until it settles (|x| < ``tolerance`` and
   |ṗ| < ``settle_speed``) or ``timeout`` s pass.

Only the learned phase is compared with the demonstration: both paths are subsampled by arc
length to ``dtw_points`` points and compared by DTW (:mod:`geods_cli.robot.alignment`).

Reactivity scenarios
--------------------
* **Push** (``settings.push.enabled``): each demonstration runs twice, unpushed and with a
  constant world-frame force on the flange for ``duration`` s starting ``start`` s after the
  hand-over; the pushed path is compared with the unpushed one (peak deviation, recovery time)
  and must still converge.
* **Obstacle** (``settings.obstacle.enabled``): a visual-only sphere is placed at ``center``
  (DS coordinates); the DS callables passed in are expected to avoid it (e.g. a DS built with
  the direct manifold deformation); the minimum clearance of the flange origin is reported.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from geods_cli.errors import ConfigError, DataError
from geods_cli.robot.alignment import arc_length_subsample, dtw
from geods_cli.robot.controllers import (
    AccelerationField,
    Controller,
    ControllerSettings,
    RobotState,
    VelocityField,
    make_controller,
)
from geods_cli.robot.model import HOME_CONFIGURATION, PandaModel
from geods_cli.robot.world import PandaWorld, WorldSettings

__all__ = [
    "ATTRACTOR",
    "Demo",
    "Episode",
    "ObstacleSettings",
    "PushSettings",
    "SimulateSettings",
    "TASK_OFFSET",
    "find_demo_folder",
    "linear_ds",
    "load_demos",
    "episode_metrics",
    "run_episode",
    "simulate",
    "straight_demo",
]

ATTRACTOR = (0.3828, -0.6745, 0.1027)
"""Mean end point of the seven Franka recordings (robot frame, m)."""
TASK_OFFSET = (0.0, 0.0, 0.1)
"""The authors raise the task 10 cm in simulation."""



# ---------------------------------------------------------------------------- demonstrations
@dataclass
class Demo:
    """One demonstration in the robot frame.

    Attributes
    ----------
    positions : (N, 3) flange positions (m), robot frame, as recorded (not raised)
    joints : (N, 7) recorded joint angles, or None
    name : str
    """

    positions: np.ndarray
    joints: np.ndarray | None = None
    name: str = ""


def find_demo_folder() -> Path | None:
    """The raw Franka recordings (``<shared>/data/franka-demos``, with joint angles), else the
    shipped positions-only dataset ``datasets/franka_demos``; None if neither exists."""
    here = Path(__file__).resolve()
    candidates = []
    env = os.environ.get("GEODS_SHARED")
    if env:
        candidates.append(Path(env) / "data" / "franka-demos")
    candidates += [here.parents[3] / "shared" / "data" / "franka-demos",
                   here.parents[2] / "datasets" / "franka_demos"]
    for c in candidates:
        if c.is_dir() and any(c.glob("demo_*.csv")):
            return c
    return None


def load_demos(folder: Path | None = None, indices: Sequence[int] | None = None) -> list[Demo]:
    """Load Franka demonstrations ``demo_k.csv`` from a folder.

    Reads either the raw recordings (header with ``q1..q7`` and ``x, y, z``) or a geods dataset
    folder (header ``t, x1, x2, x3, ...``; positions only).

    Parameters
    ----------
    folder : Path, optional
        Default :func:`find_demo_folder`.
    indices : sequence of int, optional
        Which demos (1-based k of ``demo_k.csv``); all by default.

    Raises
    ------
    DataError
        If no folder or file is found or a file lacks the position columns.
    """
    folder = Path(folder) if folder is not None else find_demo_folder()
    if folder is None or not folder.is_dir():
        raise DataError("no Franka demonstrations found; pass the folder holding demo_k.csv")
    files = sorted(folder.glob("demo_*.csv"), key=lambda p: int(p.stem.split("_")[-1]))
    if indices is not None:
        want = {int(i) for i in indices}
        files = [f for f in files if int(f.stem.split("_")[-1]) in want]
    if not files:
        raise DataError(f"no demo_k.csv files in {folder}")
    demos = []
    for f in files:
        with open(f, encoding="utf-8") as fh:
            header = [h.strip() for h in fh.readline().split(",")]
        data = np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2)
        if all(c in header for c in ("x", "y", "z")):
            pos = data[:, [header.index(c) for c in ("x", "y", "z")]]
        elif all(c in header for c in ("x1", "x2", "x3")):
            pos = data[:, [header.index(c) for c in ("x1", "x2", "x3")]]
        else:
            raise DataError(f"{f}: no x,y,z or x1,x2,x3 columns; expected a Franka demonstration")
        joints = None
        if all(f"q{i}" in header for i in range(1, 8)):
            joints = data[:, [header.index(f"q{i}") for i in range(1, 8)]]
        demos.append(Demo(positions=pos, joints=joints, name=f.stem))
    return demos


def straight_demo(start=(0.45, 0.25, 0.15), end=ATTRACTOR, n: int = 400, name="straight") -> Demo:
    """A synthetic straight-line demonstration (robot frame, no joints) for tests."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    pos = (1 - s) * np.asarray(start, float) + s * np.asarray(end, float)
    return Demo(positions=pos, joints=None, name=name)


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


# ---------------------------------------------------------------------------- settings
@dataclass
class PushSettings:
    """A push: constant external force on the flange for a short time during the learned phase.

    Attributes
    ----------
    enabled : bool
    force : 3 floats
        World-frame force (N) at the flange origin.
    start : float
        Seconds after the hand-over to the learned DS.
    duration : float
        Seconds the force acts (impulse = force × duration).
    recovery_distance : float
        The robot has recovered once its path is back within this distance (m) of the unpushed
        path and stays there.
    """

    enabled: bool = False
    force: tuple[float, float, float] = (0.0, 0.0, 30.0)
    start: float = 1.5
    duration: float = 0.1
    recovery_distance: float = 0.01


@dataclass
class ObstacleSettings:
    """A spherical obstacle (visual only; the DS callables must avoid it).

    Attributes
    ----------
    enabled : bool
    center : 3 floats
        Centre in DS coordinates (the frame of the DS callables).
    radius : float
        Radius (m); clearance = distance of the flange origin to the centre − radius.
    """

    enabled: bool = False
    center: tuple[float, float, float] = (0.2, 0.65, 0.0)
    radius: float = 0.05


@dataclass
class SimulateSettings:
    """Settings of :func:`simulate`.

    Attributes
    ----------
    controller : ControllerSettings
        ``controller.name`` picks the controller; its order picks ``ds_first`` or ``ds_second``.
    world : WorldSettings
    attractor : 3 floats
        Attractor in the robot frame before the offset (mean end point of the recordings).
    task_offset : 3 floats
        Shift of the task in simulation (m).
    align_demo_end : bool
        Shift each demonstration so its own last point is the attractor (the training
        preprocessing, DESIGN §4); False keeps the recorded positions (+ offset).
    start : {"demo", "home", "middle"}
        Initial configuration (see the module docstring; "middle" = middle of the joint ranges,
        the authors' choice).
    approach_gain, approach_speed : float
        Gain g (1/s) and speed cap (m/s) of the approach DS.
    switch_distance, switch_speed : float
        Hand-over thresholds (m, m/s).
    approach_timeout : float
        Seconds allowed for the approach.
    timeout : float
        Seconds allowed for the learned phase.
    tolerance, settle_speed : float
        Convergence: distance to the attractor (m) and speed (m/s).
    dtw_points : int
        Arc-length subsampling of both paths before DTW (authors 1000).
    record_hz : float
        Rate of the saved time series (metrics use every tick).
    push : PushSettings
    obstacle : ObstacleSettings
    figures : bool
        Write figures (PNG + PDF) when ``out_dir`` is given.
    frames : int
        Rendered PNG frames per episode (0 = none; ER_TINY_RENDERER, slow).
    progress : bool
        Show a rich progress bar on stderr.
    """

    controller: ControllerSettings = field(default_factory=ControllerSettings)
    world: WorldSettings = field(default_factory=WorldSettings)
    attractor: tuple[float, float, float] = ATTRACTOR
    task_offset: tuple[float, float, float] = TASK_OFFSET
    align_demo_end: bool = True
    start: str = "demo"
    approach_gain: float = 2.0
    approach_speed: float = 0.25
    switch_distance: float = 0.005
    switch_speed: float = 0.01
    approach_timeout: float = 10.0
    timeout: float = 30.0
    tolerance: float = 0.01
    settle_speed: float = 0.01
    dtw_points: int = 1000
    record_hz: float = 100.0
    push: PushSettings = field(default_factory=PushSettings)
    obstacle: ObstacleSettings = field(default_factory=ObstacleSettings)
    figures: bool = True
    frames: int = 0
    progress: bool = True

    @classmethod
    def paper(cls, controller: str = "operational_space", **kw) -> "SimulateSettings":
        """The authors' simulation protocol (``src/sim_*.cpp``): start at the middle of the
        joint ranges, approach gain 5 (operational space), 1 (QP-IK), √3 (QP-ID), hand over
        within 5 cm (1 cm for QP-IK) at any speed, stop within 5 cm of the attractor, and the
        controller settings of :meth:`ControllerSettings.paper`. Keyword arguments override."""
        gain = {"operational_space": 5.0, "qp_ik": 1.0, "qp_id": float(np.sqrt(3.0))}
        base = dict(
            controller=ControllerSettings.paper(controller), start="middle",
            approach_gain=gain.get(controller, 2.0), approach_speed=1e9,
            switch_distance=0.01 if controller == "qp_ik" else 0.05, switch_speed=1e9,
            tolerance=0.05, settle_speed=1e9, timeout=40.0)
        base.update(kw)
        return cls(**base)


# ---------------------------------------------------------------------------- episode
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
    reference : (N, 3) the demonstration in the simulation frame
    origin : (3,) attractor in the simulation frame
    switch : int or None — first tick of the learned phase
    converged, approach_failed : bool
    qp_failures, qp_fallbacks : int — ticks not solved / with an unusable solution
    push_window : (start tick, end tick) or None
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
    reference: np.ndarray
    origin: np.ndarray
    switch: int | None
    converged: bool
    approach_failed: bool
    qp_failures: int
    qp_fallbacks: int
    push_window: tuple[int, int] | None = None

    @property
    def learned(self) -> slice:
        return slice(self.switch if self.switch is not None else len(self.t), len(self.t))


def _start_configuration(demo: Demo, settings: SimulateSettings, model: PandaModel,
                         p_start: np.ndarray) -> np.ndarray:
    if settings.start == "home":
        return HOME_CONFIGURATION.copy()
    if settings.start == "middle":
        return model.limits.middle.copy()
    if settings.start != "demo":
        raise ConfigError(f"unknown start '{settings.start}'; use 'demo', 'home' or 'middle'")
    if demo.joints is not None:
        q = np.clip(demo.joints[0], model.limits.lower + 0.03, model.limits.upper - 0.03)
        return q
    _, R_home = model.fk(HOME_CONFIGURATION)
    return model.inverse_kinematics(p_start, HOME_CONFIGURATION, R=R_home)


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
                frames_dir: Path | None = None) -> Episode:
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
    """
    model = controller.model
    order = controller.order
    learned_ds = ds_first if order == 1 else ds_second
    if learned_ds is None:
        raise ConfigError(
            f"controller '{controller.name}' needs a {'first' if order == 1 else 'second'}-order "
            "DS; pass ds_first (operational_space, qp_ik) or ds_second (qp_id)")
    ref = _reference_path(demo, settings)
    origin = np.asarray(settings.attractor, float) + np.asarray(settings.task_offset, float)
    p_s = ref[0].copy()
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

    q0 = _start_configuration(demo, settings, model, p_s)
    world.reset(q0)
    state = RobotState(q=q0.copy(), dq=np.zeros(7), t=0.0)
    controller.reset(state)

    n_app = int(round(settings.approach_timeout / dt))
    n_max = n_app + int(round(settings.timeout / dt))
    rec_p, rec_v = np.zeros((n_max, 3)), np.zeros((n_max, 3))
    rec_q, rec_dq, rec_tau = np.zeros((n_max, 7)), np.zeros((n_max, 7)), np.zeros((n_max, 7))
    rec_tick = np.zeros((n_max, 3))
    rec_phase = np.zeros(n_max, np.int8)
    rec_ok = np.ones(n_max, bool)
    rec_sat = np.zeros(n_max, bool)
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
    n = 0
    failures_before = 0
    for i in range(n_max):
        q, dq = world.read()
        state.q, state.dq, state.t = q, dq, i * dt
        tau = controller.command(state, approach if phase == 0 else learned)
        p, v = kin.p, kin.twist[:3]
        rec_p[i], rec_v[i], rec_q[i], rec_dq[i] = p, v, q, dq
        rec_tick[i] = (timing.dynamics, timing.ds, timing.solve)
        rec_phase[i] = phase
        rec_ok[i] = controller.qp_failures == failures_before
        failures_before = controller.qp_failures
        sat = np.abs(tau) > effort
        if sat.any():
            rec_sat[i] = True
            tau = np.clip(tau, -effort, effort)
        rec_tau[i] = tau
        if push.enabled and phase == 1:
            k = i - switch
            if k == push_ticks[0]:
                world.set_external_force(push_force)
                push_window = (i, i + push_ticks[1] - push_ticks[0])
            elif k == push_ticks[1]:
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
            if d2 < sw2 and s2 < sws2:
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
        reference=ref, origin=origin, switch=switch, converged=converged,
        approach_failed=approach_failed, qp_failures=controller.qp_failures,
        qp_fallbacks=controller.qp_fallbacks, push_window=push_window)


# ---------------------------------------------------------------------------- metrics
def episode_metrics(ep: Episode, model: PandaModel, settings: SimulateSettings,
                    nominal: Episode | None = None) -> dict[str, float]:
    """Per-episode numbers (see :func:`simulate` for the keys)."""
    lim = model.limits
    pos_viol = lim.position_violated(ep.q).any(axis=1)
    vel_viol = lim.velocity_violated(ep.dq).any(axis=1)
    out: dict[str, float] = {
        "converged": float(ep.converged),
        "approach_failed": float(ep.approach_failed),
        "final_error": float(np.linalg.norm(ep.p[-1] - ep.origin)),
        "position_violation_ticks": int(pos_viol.sum()),
        "velocity_violation_ticks": int(vel_viol.sum()),
        "limit_violations": int((pos_viol | vel_viol).sum()),
        "torque_saturation_ticks": int(ep.saturated.sum()),
        "qp_failures": int(ep.qp_failures),
        "qp_fallbacks": int(ep.qp_fallbacks),
        "ticks": int(len(ep.t)),
    }
    sl = ep.learned
    path = ep.p[sl]
    out["duration_s"] = float(len(path) * settings.world.time_step)
    if len(path) >= 2:
        stride = max(1, int(round(1.0 / (settings.record_hz * settings.world.time_step))))
        path_rec = np.vstack([path[::stride], path[-1:]])
        a = path_rec[arc_length_subsample(path_rec, settings.dtw_points)]
        b = ep.reference[arc_length_subsample(ep.reference, settings.dtw_points)]
        out["dtwd"], _ = dtw(a, b, "sqeuclidean")
        out["dtwd_paper_text"], length = dtw(a, b, "euclidean")
        out["dtwd_per_point"] = out["dtwd_paper_text"] / length
    else:
        out["dtwd"] = out["dtwd_paper_text"] = out["dtwd_per_point"] = float("nan")
    if settings.obstacle.enabled and len(path):
        c = ep.origin + np.asarray(settings.obstacle.center, float)
        clearance = np.linalg.norm(path - c, axis=1) - settings.obstacle.radius
        out["obstacle_min_clearance"] = float(clearance.min())
    if ep.push_window is not None:
        i0, i1 = ep.push_window
        ref = nominal.p[nominal.learned] if nominal is not None else None
        if ref is not None and len(ref):
            after = ep.p[i0:]
            dev = _set_distance(after, ref[:: max(1, len(ref) // 2000)])
            out["push_peak_deviation"] = float(dev.max())
            out["push_displacement_at_release"] = float(dev[min(i1 - i0, len(dev) - 1)])
            far = np.nonzero(dev > settings.push.recovery_distance)[0]
            rec = (far[-1] + 1) if len(far) else 0
            # seconds after the force ends (0 if it never left the band after release)
            out["push_recovery_time"] = (
                float(max(0, rec - (i1 - i0)) * settings.world.time_step)
                if rec < len(dev) else float("nan"))
        out["push_recovered"] = float(ep.converged)
    return out


def _set_distance(a: np.ndarray, b: np.ndarray, chunk: int = 2000) -> np.ndarray:
    """For each row of a, the distance to the nearest row of b."""
    out = np.empty(len(a))
    for s in range(0, len(a), chunk):
        d = a[s:s + chunk, None, :] - b[None, :, :]
        out[s:s + chunk] = np.sqrt((d ** 2).sum(-1).min(1))
    return out


def _aggregate(per: list[dict[str, float]], ticks_us: np.ndarray,
               breakdown_us: np.ndarray, controller: str) -> dict[str, float]:
    keys_mean = ["dtwd", "dtwd_paper_text", "dtwd_per_point", "final_error", "converged",
                 "duration_s"]
    keys_sum = ["limit_violations", "position_violation_ticks", "velocity_violation_ticks",
                "torque_saturation_ticks", "qp_failures", "qp_fallbacks", "approach_failed"]
    out: dict[str, float] = {"controller": controller, "n_demos": len(per)}
    for k in keys_mean:
        vals = np.array([d[k] for d in per], float)
        out[k] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    finite = [d["dtwd"] for d in per if np.isfinite(d["dtwd"])]
    out["dtwd_std"] = float(np.std(finite)) if finite else float("nan")
    for k in keys_sum:
        out[k] = int(sum(d[k] for d in per))
    for k in ("obstacle_min_clearance",):
        if all(k in d for d in per):
            out[k] = float(min(d[k] for d in per))
            out["obstacle_collisions"] = int(sum(d[k] < 0 for d in per))
    for k in ("push_peak_deviation", "push_displacement_at_release", "push_recovery_time",
              "push_recovered"):
        if all(k in d for d in per):
            vals = np.array([d[k] for d in per], float)
            out[k] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    out["tick_median_us"] = float(np.median(ticks_us))
    out["tick_p99_us"] = float(np.percentile(ticks_us, 99))
    out["rate_hz"] = 1e6 / out["tick_median_us"]
    for j, name in enumerate(("dynamics", "ds", "solve")):
        out[f"tick_{name}_median_us"] = float(np.median(breakdown_us[:, j]))
    return out


# ---------------------------------------------------------------------------- entry point
def simulate(ds_first: VelocityField | None, ds_second: AccelerationField | None,
             demos: Sequence[Demo | np.ndarray], settings: SimulateSettings | None = None,
             out_dir: Path | None = None) -> dict[str, float]:
    """Run the chosen controller with the DS on every demonstration and score it.

    Parameters
    ----------
    ds_first : callable x (3,) -> ẋ (3,), or None
        First-order DS in DS coordinates (needed by ``operational_space`` and ``qp_ik``).
    ds_second : callable (x (3,), v (3,)) -> ẍ (3,), or None
        Second-order DS in DS coordinates (needed by ``qp_id``).
    demos : sequence of Demo or (N, 3) arrays
        Test demonstrations, robot frame (arrays are wrapped as joint-less demos).
    settings : SimulateSettings, optional
    out_dir : Path, optional
        Writes ``metrics.json`` (the returned dict), ``episodes.csv`` (one row per demo),
        ``paths.npz`` (per demo, at ``record_hz``: ``<name>/t, p, q, dq, tau, phase,
        reference``) and, with ``settings.figures``, ``figures/paths3d``, ``figures/joints``,
        ``figures/tick_hist`` (.png and .pdf).

    Returns
    -------
    dict
        Flat metrics: ``dtwd`` (mean over demos; sqrt of the minimal summed squared distance,
        m, un-normalised — the authors' code), ``dtwd_std``, ``dtwd_paper_text`` (textbook DTW:
        minimal sum of Euclidean distances, m), ``dtwd_per_point`` (that divided by the
        alignment length: mean distance between aligned points, m), ``final_error`` (mean
        distance to the attractor at the end, m), ``converged`` (fraction), ``duration_s``
        (mean learned-phase length), ``limit_violations`` (ticks with any joint outside its
        position limits or above its velocity limit, summed over demos; also split into
        ``position_violation_ticks`` / ``velocity_violation_ticks``), ``torque_saturation_ticks``
        (ticks where the commanded torque exceeded the effort limit and was clipped),
        ``qp_failures`` (ticks whose QP status was not ``solved``), ``qp_fallbacks`` (ticks whose
        solution was unusable), ``approach_failed``, ``tick_median_us``, ``tick_p99_us``,
        ``rate_hz`` (= 1e6 / tick_median_us), ``tick_{dynamics,ds,solve}_median_us``; with a push
        ``push_peak_deviation`` (m, from the unpushed path), ``push_displacement_at_release``,
        ``push_recovery_time`` (s after the force ends until the path stays within
        ``recovery_distance`` of the unpushed one), ``push_recovered`` (fraction converged); with
        an obstacle ``obstacle_min_clearance`` (m, min over demos), ``obstacle_collisions``.
    """
    settings = settings if settings is not None else SimulateSettings()
    demos = [d if isinstance(d, Demo) else Demo(np.asarray(d, float), None, f"demo_{i + 1}")
             for i, d in enumerate(demos)]
    if not demos:
        raise DataError("simulate needs at least one test demonstration")
    for d in demos:
        if d.positions.ndim != 2 or d.positions.shape[1] != 3 or len(d.positions) < 2:
            raise DataError(f"demonstration '{d.name}' must be an (N ≥ 2, 3) position array, "
                            f"got shape {d.positions.shape}")
    model = PandaModel(finger_position=settings.world.finger_position)
    out_dir = Path(out_dir) if out_dir is not None else None
    frames_dir = (out_dir / "frames") if (out_dir is not None and settings.frames > 0) else None
    episodes: list[Episode] = []
    nominals: list[Episode | None] = []
    per: list[dict[str, float]] = []
    with PandaWorld(settings.world) as world:
        if settings.obstacle.enabled:
            origin = np.asarray(settings.attractor) + np.asarray(settings.task_offset)
            world.add_sphere(origin + np.asarray(settings.obstacle.center), settings.obstacle.radius)
        controller = make_controller(settings.controller, model, settings.world.time_step)
        runs = 2 if settings.push.enabled else 1
        with _progress(settings.progress, len(demos) * runs, settings) as advance:
            for d in demos:
                nominal = None
                if settings.push.enabled:
                    quiet = _replace_push(settings, enabled=False)
                    nominal = run_episode(world, controller, ds_first, ds_second, d, quiet,
                                          advance)
                ep = run_episode(world, controller, ds_first, ds_second, d, settings, advance,
                                 frames_dir)
                episodes.append(ep)
                nominals.append(nominal)
                per.append(episode_metrics(ep, model, settings, nominal))
    ticks = np.concatenate([ep.tick_s for ep in episodes]) * 1e6
    metrics = _aggregate(per, ticks.sum(1), ticks, controller.name)
    if out_dir is not None:
        _write_outputs(out_dir, episodes, nominals, per, metrics, settings, model)
    return metrics


def _replace_push(settings: SimulateSettings, **kw) -> SimulateSettings:
    from dataclasses import replace

    return replace(settings, push=replace(settings.push, **kw))


class _progress:
    """rich progress over simulated time (stderr, transient), or a no-op."""

    def __init__(self, enabled: bool, episodes: int, settings: SimulateSettings):
        self.enabled = enabled
        self.total = episodes * int((settings.approach_timeout + settings.timeout)
                                    / settings.world.time_step)

    def __enter__(self):
        if not self.enabled:
            return None
        from rich.console import Console
        from rich.progress import Progress

        self._p = Progress(console=Console(stderr=True), transient=True)
        self._p.__enter__()
        task = self._p.add_task("simulating (upper bound: timeouts)", total=self.total)
        return lambda k: self._p.advance(task, k)

    def __exit__(self, *exc):
        if self.enabled:
            self._p.__exit__(*exc)


# ---------------------------------------------------------------------------- outputs
def _write_outputs(out_dir: Path, episodes: list[Episode], nominals: list[Episode | None],
                   per: list[dict[str, float]], metrics: dict[str, float],
                   settings: SimulateSettings, model: PandaModel) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n",
                                          encoding="utf-8")
    keys = sorted({k for d in per for k in d})
    with open(out_dir / "episodes.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["demo"] + keys)
        for ep, d in zip(episodes, per):
            w.writerow([ep.name] + [d.get(k, "") for k in keys])
    stride = max(1, int(round(1.0 / (settings.record_hz * settings.world.time_step))))
    arrays: dict[str, np.ndarray] = {}
    for ep, nom in zip(episodes, nominals):
        for key in ("t", "p", "q", "dq", "tau", "phase"):
            arrays[f"{ep.name}/{key}"] = getattr(ep, key)[::stride]
        arrays[f"{ep.name}/reference"] = ep.reference
        if nom is not None:
            arrays[f"{ep.name}/nominal_p"] = nom.p[::stride]
    np.savez_compressed(out_dir / "paths.npz", **arrays)
    (out_dir / "simulate_settings.json").write_text(
        json.dumps(asdict(settings), indent=2, default=str) + "\n", encoding="utf-8")
    if settings.figures:
        from geods_cli.robot.figures import write_figures

        write_figures(out_dir / "figures", episodes, nominals, metrics, settings, model)
