"""The Franka demonstrations the simulation replays, in the robot frame.

:func:`load_demos` reads the raw recordings (joint angles and flange positions) or a geods
dataset folder (positions only); :func:`straight_demo` is a synthetic straight line for tests.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from geods_cli.errors import DataError

__all__ = ["ATTRACTOR", "Demo", "find_demo_folder", "load_demos", "straight_demo"]

ATTRACTOR = (0.3828, -0.6745, 0.1027)
"""Mean end point of the seven Franka recordings (robot frame, m)."""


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
