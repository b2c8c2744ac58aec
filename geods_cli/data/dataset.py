"""Demonstration containers: one :class:`Trajectory`, a :class:`Dataset` of them.

Shapes: ``T`` samples per demonstration, ``d`` the state dimension. Every array is float64.
Every inconsistency is raised as :class:`~geods_cli.errors.DataError` with one line that names
the demonstration and the fix. Files: :mod:`geods_cli.data.csv_io` (one demonstration as CSV),
:mod:`geods_cli.data.folder` (a dataset folder).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from geods_cli.errors import DataError

__all__ = ["MIN_SAMPLES", "Trajectory", "Dataset"]

MIN_SAMPLES = 10
"""Fewest samples a demonstration may have. Fewer cannot describe a motion (arc-length
subsampling, Savitzky–Golay derivatives and a 4/3 train/test split all need several points);
a shorter file is almost always a truncated export."""


@dataclass(frozen=True, eq=False)  # arrays: compare fields with numpy, not ==
class Trajectory:
    """One demonstration.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times in seconds, strictly increasing.
    x : ndarray, shape (T, d)
        Positions.
    v : ndarray, shape (T, d)
        Velocities.
    a : ndarray, shape (T, d), or None
        Accelerations, or None for first-order data.
    name : str
        Label of the demonstration (the CSV file stem when loaded from a folder).
    derived : tuple of str
        Which of ``"v"``, ``"a"`` were derived from the positions, not recorded (a reader fills the
        columns a file lacks: :func:`geods_cli.data.timing.derivatives`); empty otherwise.

    Raises
    ------
    DataError
        If the shapes disagree, a value is NaN/inf, time is not strictly increasing or there are
        fewer than :data:`MIN_SAMPLES` samples.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray | None = None
    name: str = ""
    derived: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        label = f"trajectory '{self.name}'" if self.name else "trajectory"
        object.__setattr__(self, "derived", tuple(self.derived))
        t = np.asarray(self.t, dtype=np.float64)
        x = np.asarray(self.x, dtype=np.float64)
        v = np.asarray(self.v, dtype=np.float64)
        a = None if self.a is None else np.asarray(self.a, dtype=np.float64)
        if t.ndim != 1:
            raise DataError(f"{label}: t must have shape (T,), got {t.shape}; pass 1-D times")
        if x.ndim != 2 or x.shape[0] != t.shape[0]:
            raise DataError(
                f"{label}: x must have shape (T, d) = ({t.shape[0]}, d), got {x.shape}; "
                "pass one position row per time sample"
            )
        for key, arr in (("v", v), ("a", a)):
            if arr is not None and arr.shape != x.shape:
                raise DataError(
                    f"{label}: {key} has shape {arr.shape} but x has {x.shape}; "
                    f"pass one {key} row of the same dimension per sample"
                )
        if x.shape[1] < 1:
            raise DataError(f"{label}: dimension is 0; pass at least one position column")
        if t.shape[0] < MIN_SAMPLES:
            raise DataError(
                f"{label} has {t.shape[0]} samples, fewer than the minimum {MIN_SAMPLES}; "
                "use a longer recording"
            )
        for key, arr in (("t", t), ("x", x), ("v", v), ("a", a)):
            if arr is not None and not np.all(np.isfinite(arr)):
                bad = int(np.nonzero(~np.isfinite(arr.reshape(arr.shape[0], -1)).any(axis=1))[0][0])
                raise DataError(
                    f"{label}: {key} has a NaN/inf value at sample {bad}; "
                    "remove or repair that sample"
                )
        dt = np.diff(t)
        if not np.all(dt > 0):
            bad = int(np.nonzero(~(dt > 0))[0][0]) + 1
            raise DataError(
                f"{label}: time is not strictly increasing at sample {bad} "
                f"(t={t[bad - 1]!r} then {t[bad]!r}); sort the samples and drop duplicates"
            )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "v", v)
        object.__setattr__(self, "a", a)

    @property
    def dim(self) -> int:
        """State dimension ``d``."""
        return int(self.x.shape[1])

    @property
    def dt(self) -> np.ndarray:
        """Per-step sampling periods ``np.diff(t)``, shape (T-1,)."""
        return np.diff(self.t)

    @property
    def has_acceleration(self) -> bool:
        """True when accelerations are stored."""
        return self.a is not None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def replace(self, **changes: Any) -> Trajectory:
        """Return a copy with some fields replaced (validated again)."""
        fields = {"t": self.t, "x": self.x, "v": self.v, "a": self.a, "name": self.name, "derived": self.derived}
        fields.update(changes)
        return Trajectory(**fields)


@dataclass(eq=False)
class Dataset:
    """A set of demonstrations of one task.

    Parameters
    ----------
    name : str
        Registry name (e.g. ``"arm2_demo1"``, ``"lasa/Angle"``).
    dim : int
        State dimension ``d`` shared by every trajectory.
    trajectories : list of Trajectory
        The demonstrations; all have dimension ``dim`` and either all or none store
        accelerations.
    attractor : ndarray, shape (d,)
        Target point of the motion.
    units : str
        Unit of the positions (``"m"``, ``"mm"``, ``"rad"``).
    source : str
        Where the data come from (one line, with attribution).
    meta : dict
        Free YAML-serialisable information (generator settings, preprocessing, split indices).
    """

    name: str
    dim: int
    trajectories: list[Trajectory]
    attractor: np.ndarray
    units: str = ""
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.dim = int(self.dim)
        self.trajectories = list(self.trajectories)
        self.attractor = np.asarray(self.attractor, dtype=np.float64).reshape(-1)
        if not self.trajectories:
            raise DataError(f"dataset '{self.name}' has no demonstrations; add at least one")
        if self.attractor.shape != (self.dim,):
            raise DataError(
                f"dataset '{self.name}': attractor has {self.attractor.size} values but the "
                f"dimension is {self.dim}; give one attractor coordinate per dimension"
            )
        if not np.all(np.isfinite(self.attractor)):
            raise DataError(f"dataset '{self.name}': attractor is not finite; fix its value")
        for i, tr in enumerate(self.trajectories):
            if tr.dim != self.dim:
                raise DataError(
                    f"dataset '{self.name}': demonstration {i} ('{tr.name}') has dimension "
                    f"{tr.dim}, the dataset {self.dim}; use demonstrations of one dimension"
                )
        with_acc = [tr.has_acceleration for tr in self.trajectories]
        if any(with_acc) and not all(with_acc):
            raise DataError(
                f"dataset '{self.name}': some demonstrations have accelerations and some do not; "
                "give a1..ad columns in every file or in none"
            )

    @property
    def has_acceleration(self) -> bool:
        """True when every demonstration stores accelerations."""
        return self.trajectories[0].has_acceleration

    def __len__(self) -> int:
        return len(self.trajectories)
