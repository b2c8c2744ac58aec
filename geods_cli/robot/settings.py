"""Settings of the simulation protocol (:func:`geods_cli.robot.simulate.simulate`): controller,
world, frames, approach and hand-over, convergence, scoring, and the push and obstacle scenarios."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from geods_cli.config import NonNegative, NonNegativeInt, Positive, PositiveInt
from geods_cli.robot.controllers.settings import ControllerSettings
from geods_cli.robot.demos import ATTRACTOR
from geods_cli.robot.world import WorldSettings

__all__ = ["ObstacleSettings", "PushSettings", "SimulateSettings", "TASK_OFFSET"]

TASK_OFFSET = (0.0, 0.0, 0.0)
"""Default shift of the task in simulation: none, the recordings are simulated where they were
recorded. A dataset declares another in its ``dataset.yaml`` (``meta: {sim_task_offset: [x, y,
z]}``; the shipped ``franka_demos`` the authors' 10 cm up), which ``geods simulate`` reads from the
run's saved data (:func:`geods_cli.robot.task.task_offset`)."""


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
    start: NonNegative = 1.5
    duration: NonNegative = 0.1
    recovery_distance: Positive = 0.01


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
    radius: Positive = 0.05


@dataclass
class SimulateSettings:
    """Settings of :func:`geods_cli.robot.simulate.simulate`.

    Attributes
    ----------
    controller : ControllerSettings
        ``controller.name`` picks the controller; its order picks ``ds_first`` or ``ds_second``.
    world : WorldSettings
    attractor : 3 floats
        Attractor in the robot frame before the offset (mean end point of the recordings).
    task_offset : 3 floats
        Shift of the task in simulation (m): :data:`TASK_OFFSET`, or what the dataset declares.
    align_demo_end : bool
        Shift each demonstration so its own last point is the attractor (the training
        preprocessing, docs/design.md §4); False keeps the recorded positions (+ offset).
    start : {"home", "demo", "middle"}
        Initial configuration (see :mod:`geods_cli.robot.episode`): the robot's home pose
        :data:`~geods_cli.robot.model.HOME_CONFIGURATION` (default), the demonstration's first
        recorded joints (without recorded joints: the approach's goal configuration, so the
        episode starts at the demonstration's start), or the middle of the joint ranges (the
        authors' choice).
    approach : {"joint", "linear"}
        How the flange is brought to the demonstration's start. ``"joint"`` (default): a
        minimum-jerk joint trajectory to an inverse-kinematics configuration of the start,
        tracked by a computed-torque joint PD (:class:`~geods_cli.robot.approach.ApproachPlan`).
        ``"linear"`` (the authors'): the task-space controller follows a linear DS toward the
        start.
    approach_joint_speed : float
        Joint speed cap (rad/s) of the joint approach: its duration is
        max(1 s, 1.875 max|Δq| / approach_joint_speed), so no joint's reference speed exceeds
        it; must be below every joint's velocity limit (2.175 rad/s).
    approach_gain, approach_speed : float
        Gain g (1/s) and speed cap (m/s) of the linear approach DS (``approach="linear"``).
    switch_distance, switch_speed : float
        Hand-over thresholds (m, m/s).
    approach_timeout : float
        Seconds allowed for the approach: the linear approach must hand over within them; the
        joint approach within its planned duration plus them (the hand-over test starts when
        the planned trajectory ends).
    timeout : float
        Seconds allowed for the learned phase.
    tolerance, settle_speed : float
        Convergence: distance to the attractor (m) and speed (m/s). 2 mm and 1 mm/s: the learned
        DS converges to x* exactly, so the arm must come to rest there, not near it (the paper's
        5 cm at any speed: :meth:`paper`).
    dtw_points : int
        Arc-length subsampling of both paths before DTW (authors 1000).
    record_hz : float
        Rate of the saved time series (metrics use every tick).
    push : PushSettings
    obstacle : ObstacleSettings
    figures : bool
        :func:`geods_cli.robot.report.write_simulation` also draws the figures (PNG + PDF).
    frames : int
        Rendered PNG frames per episode into the ``frames_dir`` given to ``simulate`` (0 = none;
        ER_TINY_RENDERER, slow).
    progress : bool
        Show a rich progress bar on stderr.
    """

    controller: ControllerSettings = field(default_factory=ControllerSettings)
    world: WorldSettings = field(default_factory=WorldSettings)
    attractor: tuple[float, float, float] = ATTRACTOR
    task_offset: tuple[float, float, float] = TASK_OFFSET
    align_demo_end: bool = True
    start: Literal["home", "demo", "middle"] = "home"
    approach: Literal["joint", "linear"] = "joint"
    approach_joint_speed: Positive = 0.5
    approach_gain: Positive = 2.0
    approach_speed: Positive = 0.25
    switch_distance: Positive = 0.005
    switch_speed: Positive = 0.01
    approach_timeout: Positive = 10.0
    timeout: Positive = 30.0
    tolerance: Positive = 0.002
    settle_speed: Positive = 0.001
    dtw_points: PositiveInt = 1000
    record_hz: Positive = 100.0
    push: PushSettings = field(default_factory=PushSettings)
    obstacle: ObstacleSettings = field(default_factory=ObstacleSettings)
    figures: bool = True
    frames: NonNegativeInt = 0
    progress: bool = True

    @classmethod
    def paper(cls, controller: str = "operational_space", **kw) -> "SimulateSettings":
        """The authors' simulation protocol (``src/sim_*.cpp``): start at the middle of the
        joint ranges, a linear approach DS with gain 5 (operational space), 1 (QP-IK), √3
        (QP-ID), hand over within 5 cm (1 cm for QP-IK) at any speed, stop within 5 cm of the
        attractor, and the controller settings of :meth:`ControllerSettings.paper`. Keyword
        arguments override."""
        gain = {"operational_space": 5.0, "qp_ik": 1.0, "qp_id": float(np.sqrt(3.0))}
        base = dict(
            controller=ControllerSettings.paper(controller), start="middle", approach="linear",
            approach_gain=gain.get(controller, 2.0), approach_speed=1e9,
            switch_distance=0.01 if controller == "qp_ik" else 0.05, switch_speed=1e9,
            tolerance=0.05, settle_speed=1e9, timeout=40.0)
        base.update(kw)
        return cls(**base)
