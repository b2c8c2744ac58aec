"""Fixtures for the simulated-Franka tests: one pinocchio model per test run, a fresh pybullet
world per test, and a short straight-line task near the ready pose."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

SHORT_ATTRACTOR = (0.5, 0.15, 0.3)
SHORT_START = (0.45, -0.15, 0.42)


@pytest.fixture(scope="session")
def model():
    from geods_cli.robot.model import PandaModel

    return PandaModel()


@pytest.fixture
def world():
    from geods_cli.robot.world import PandaWorld

    w = PandaWorld()
    yield w
    w.close()


@pytest.fixture(scope="session")
def franka_demos():
    """The recorded Franka demonstrations; skips when no data folder is present."""
    from geods_cli.robot.demos import find_demo_folder, load_demos

    folder = find_demo_folder()
    if folder is None:
        pytest.skip("no Franka demonstration data found (shared/data/franka-demos or "
                    "datasets/franka_demos)")
    return load_demos(folder)


@pytest.fixture
def short_demo():
    """A synthetic 0.34 m straight-line demonstration (no joints: the start pose comes from IK)."""
    from geods_cli.robot.demos import straight_demo

    return straight_demo(start=SHORT_START, end=SHORT_ATTRACTOR, n=300, name="short")


def _short_settings(name: str, **kw):
    """SimulateSettings for a few-second run of controller ``name`` on ``short_demo``."""
    from geods_cli.robot.controllers import ControllerSettings
    from geods_cli.robot.settings import SimulateSettings

    base = dict(controller=ControllerSettings(name=name), attractor=SHORT_ATTRACTOR,
                task_offset=(0.0, 0.0, 0.0), timeout=6.0, approach_timeout=3.0,
                progress=False, figures=False, dtw_points=200)
    base.update(kw)
    return SimulateSettings(**base)


@pytest.fixture
def short_settings():
    """Factory ``short_settings(name, **overrides) -> SimulateSettings``."""
    return _short_settings


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
