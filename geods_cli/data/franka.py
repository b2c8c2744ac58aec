"""Seven real kinesthetic demonstrations on a Franka Emika robot (end-effector positions, 3-D).

The raw recordings (100 Hz, 1035–1204 samples each) come from the authors' public repository
nash169/learn-embedding (MIT licence, © Bernardo Fichera), converted to CSV with the header

    t, q1..q7, dq1..dq7, x, y, z, rx, ry, rz, vx, vy, vz, wx, wy, wz, tau1..tau7, gravity1..gravity7

(joint positions and velocities, end-effector position in m, axis-angle orientation, end-effector
twist, measured joint torques and gravity torques).

The shipped dataset ``datasets/franka_demos/`` keeps, per demonstration, ``t``, the recorded
positions ``x, y, z`` (rounded to 1e-6 m, the resolution of the recording), and velocities and
accelerations estimated from those positions by Savitzky–Golay differentiation
(:func:`geods_cli.data.timing.derivatives`, window 21 samples =
0.21 s, polynomial order 3, first and second derivative, ``mode="interp"`` at the ends), both
rounded to 1e-6. The filter derivative is used for the velocity rather than the recorded twist
``vx, vy, vz`` because it is consistent with the positions the DS is trained on (the twist is
J(q)·q̇ from the joint encoders and differs from the derivative of the recorded positions);
``velocity="twist"`` rebuilds with the twist instead. The attractor is the mean end point
(≈ (0.3828, −0.6745, 0.1027) m).

Shapes: ``T`` samples; positions (T, 3), joints (T, 7).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geods_cli.data.csv_io import read_numeric_rows
from geods_cli.data.dataset import Dataset, Trajectory
from geods_cli.data.folder import load_dataset, save_dataset
from geods_cli.data.timing import SAVGOL_ORDER, SAVGOL_WINDOW, derivatives
from geods_cli.errors import DataError

__all__ = [
    "FRANKA_NAME",
    "FRANKA_RAW_COLUMNS",
    "FrankaRecording",
    "load_franka_raw",
    "franka_trajectory",
    "build_franka_dataset",
    "build_franka_folder",
    "franka_dataset",
    "shipped_franka_folder",
    "default_raw_folder",
]

FRANKA_NAME = "franka_demos"
FRANKA_RAW_COLUMNS: tuple[str, ...] = (
    ("t",)
    + tuple(f"q{i}" for i in range(1, 8))
    + tuple(f"dq{i}" for i in range(1, 8))
    + ("x", "y", "z", "rx", "ry", "rz", "vx", "vy", "vz", "wx", "wy", "wz")
    + tuple(f"tau{i}" for i in range(1, 8))
    + tuple(f"gravity{i}" for i in range(1, 8))
)
"""Header of the raw recordings (41 columns)."""

DECIMALS = 6
"""Rounding of the shipped values (1e-6 m, the recording's resolution)."""

_SOURCE = (
    "7 kinesthetic demonstrations on a Franka Emika robot, 100 Hz, from nash169/learn-embedding "
    "(MIT licence, (c) Bernardo Fichera), converted to CSV"
)


@dataclass(frozen=True)
class FrankaRecording:
    """One raw Franka recording.

    Attributes
    ----------
    t : ndarray, shape (T,)
    q, dq : ndarray, shape (T, 7)
        Joint positions (rad) and velocities (rad/s).
    x : ndarray, shape (T, 3)
        End-effector position (m).
    rotvec : ndarray, shape (T, 3)
        End-effector orientation, axis-angle.
    twist : ndarray, shape (T, 6)
        End-effector linear and angular velocity ``vx, vy, vz, wx, wy, wz``.
    tau, gravity : ndarray, shape (T, 7)
        Measured joint torques and gravity torques (N m).
    name : str
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    x: np.ndarray
    rotvec: np.ndarray
    twist: np.ndarray
    tau: np.ndarray
    gravity: np.ndarray
    name: str = ""


def load_franka_raw(path: Path) -> FrankaRecording:
    """Read one raw recording (``demo_k.csv``, header :data:`FRANKA_RAW_COLUMNS`).

    Parameters
    ----------
    path : Path

    Returns
    -------
    FrankaRecording

    Raises
    ------
    DataError
        On a missing file or column, a ragged row, a NaN/inf value or non-increasing time.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(f"{path}: file not found; check the path to the raw Franka CSV") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: cannot be read as text ({err}); give a raw Franka CSV") from None
    lines = text.splitlines()
    if not lines:
        raise DataError(f"{path}: file is empty; expected a Franka recording with a header")
    header = [h.strip() for h in lines[0].split(",")]
    for col in FRANKA_RAW_COLUMNS:
        if col not in header:
            raise DataError(
                f"{path}: missing column '{col}'; the raw Franka header is "
                f"{','.join(FRANKA_RAW_COLUMNS)}"
            )
    data = read_numeric_rows("\n".join(lines[1:]), path, 2, ",", len(header), header)
    col = {c: data[:, header.index(c)] for c in FRANKA_RAW_COLUMNS}

    def block(*names: str) -> np.ndarray:
        return np.stack([col[n] for n in names], axis=1)

    t = col["t"]
    if not np.all(np.diff(t) > 0):
        k = int(np.nonzero(~(np.diff(t) > 0))[0][0]) + 1
        raise DataError(f"{path}, line {k + 2}: time does not increase; sort the rows by time")
    stem = path.name[: -len(".csv")] if path.name.endswith(".csv") else path.stem
    return FrankaRecording(
        t=t,
        q=block(*(f"q{i}" for i in range(1, 8))),
        dq=block(*(f"dq{i}" for i in range(1, 8))),
        x=block("x", "y", "z"),
        rotvec=block("rx", "ry", "rz"),
        twist=block("vx", "vy", "vz", "wx", "wy", "wz"),
        tau=block(*(f"tau{i}" for i in range(1, 8))),
        gravity=block(*(f"gravity{i}" for i in range(1, 8))),
        name=stem,
    )


def franka_trajectory(
    rec: FrankaRecording, *, velocity: str = "savgol", window: int = SAVGOL_WINDOW,
    polyorder: int = SAVGOL_ORDER, decimals: int | None = DECIMALS,
) -> Trajectory:
    """End-effector position trajectory of one recording.

    Parameters
    ----------
    rec : FrankaRecording
    velocity : {"savgol", "twist"}
        Savitzky–Golay derivative of the positions, or the recorded twist ``vx, vy, vz``. (The
        recordings' human timing, with its pauses, is replaced at training time:
        :func:`geods_cli.data.timing.apply_timing`.)
    window, polyorder : int
        Savitzky–Golay window (samples, odd) and polynomial order
        (:func:`geods_cli.data.timing.derivatives`).
    decimals : int or None
        Round every value to this many decimals (None keeps full precision).

    Returns
    -------
    Trajectory
        ``x``, ``v``, ``a`` of shape (T, 3); ``a`` is the Savitzky–Golay second derivative.
    """
    if velocity not in ("savgol", "twist"):
        raise DataError(f"unknown Franka velocity source '{velocity}'; use 'savgol' or 'twist'")
    v, a = derivatives(rec.t, rec.x, f"recording '{rec.name}'", window, polyorder)
    if velocity == "twist":
        v = rec.twist[:, :3].copy()
    x, t = rec.x, rec.t
    if decimals is not None:
        t, x, v, a = (np.round(arr, decimals) for arr in (t, x, v, a))
    return Trajectory(t=t, x=x, v=v, a=a, name=rec.name)


def default_raw_folder() -> Path:
    """Folder of the raw recordings: ``$GEODS_SHARED/data/franka-demos`` or the ``shared/``
    folder next to the repository."""
    env = os.environ.get("GEODS_SHARED")
    shared = Path(env) if env else Path(__file__).resolve().parents[3] / "shared"
    return shared / "data" / "franka-demos"


def shipped_franka_folder() -> Path:
    """The dataset folder shipped with the repository (``<repo>/datasets/franka_demos``)."""
    return Path(__file__).resolve().parents[2] / "datasets" / FRANKA_NAME


def build_franka_dataset(raw_folder: Path | None = None, **kw) -> Dataset:
    """Build the Franka dataset from the raw recordings ``demo_1.csv`` .. ``demo_7.csv``.

    Parameters
    ----------
    raw_folder : Path, optional
        Folder of the raw CSVs; :func:`default_raw_folder` by default.
    **kw
        Passed to :func:`franka_trajectory` (``velocity``, ``window``, ``polyorder``,
        ``decimals``).

    Returns
    -------
    Dataset
        7 trajectories, dimension 3, units m, attractor = mean end point.
    """
    raw_folder = Path(raw_folder) if raw_folder is not None else default_raw_folder()
    files = sorted(raw_folder.glob("demo_*.csv"), key=lambda p: int(p.stem.split("_")[-1]))
    if not files:
        raise DataError(
            f"no raw Franka recordings demo_*.csv in {raw_folder}; pass the folder that holds them"
        )
    trajs = [franka_trajectory(load_franka_raw(p), **kw) for p in files]
    attractor = np.mean([tr.x[-1] for tr in trajs], axis=0)
    settings = {"velocity": "savgol", "window": SAVGOL_WINDOW, "polyorder": SAVGOL_ORDER,
                "decimals": DECIMALS}
    settings.update(kw)
    return Dataset(
        name=FRANKA_NAME, dim=3, trajectories=trajs, attractor=attractor,
        units="m", source=_SOURCE,
        meta={"sampling_hz": 100,
              "positions": "recorded end-effector x, y, z",
              "derivatives": "scipy.signal.savgol_filter of the positions", **settings,
              "attractor_rule": "mean end point of the demonstrations",
              "raw_files": [p.name for p in files],
              "sim_task_offset": [0, 0, 0.1]},  # geods simulate raises the task 10 cm (the authors' simulation)
    )


def build_franka_folder(
    raw_folder: Path | None = None, out: Path | None = None, overwrite: bool = False, **kw
) -> Path:
    """Rebuild the shipped folder ``datasets/franka_demos`` from the raw recordings.

    Parameters
    ----------
    raw_folder : Path, optional
        Folder of the raw CSVs (default :func:`default_raw_folder`).
    out : Path, optional
        Destination (default :func:`shipped_franka_folder`).
    overwrite : bool
        Replace an existing dataset folder.
    **kw
        Passed to :func:`franka_trajectory`.

    Returns
    -------
    Path
        The folder written. Its README.md (attribution) is kept when the folder is replaced.
    """
    out = Path(out) if out is not None else shipped_franka_folder()
    ds = build_franka_dataset(raw_folder, **kw)
    return save_dataset(ds, out, overwrite=overwrite)


def franka_dataset(folder: Path | None = None) -> Dataset:
    """Load the Franka demonstrations from the shipped folder.

    Parameters
    ----------
    folder : Path, optional
        Dataset folder (default :func:`shipped_franka_folder`).

    Returns
    -------
    Dataset
        7 trajectories of shape (T, 3) with t, x, v, a; units m.
    """
    folder = Path(folder) if folder is not None else shipped_franka_folder()
    if not (folder / "dataset.yaml").is_file():
        raw = default_raw_folder()
        if raw.is_dir():
            return build_franka_dataset(raw)
        raise DataError(
            f"Franka dataset folder {folder} not found; restore datasets/franka_demos from the "
            "repository or rebuild it with geods_cli.data.franka.build_franka_folder(raw_folder)"
        )
    return load_dataset(folder)
