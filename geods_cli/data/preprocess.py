"""The paper's preprocessing, train/test split and stacking (docs/design.md §4).

- :func:`subsample_arclength`: keep about ``n_points`` samples evenly spaced in arc length;
- :func:`center_on_end`: shift a demonstration so that its own last point is the origin and set
  its last velocity and acceleration to zero;
- :func:`preprocess`: both, for every demonstration (the attractor becomes the origin);
- :func:`split`: seeded random permutation of the demonstrations, ``n_train`` / rest, or the
  ``index``-th of all ``C(n, n_train)`` train sets (every split of a dataset, enumerated);
- :func:`split_indices`: the indices alone (no dataset needed);
- the timing of recordings (settle tail, retiming) and the derivatives of recorded positions:
  :mod:`geods_cli.data.timing`;
- :func:`end_spread`: how far apart the demonstrations end, against the data's extent
  (:func:`preprocess` warns above ``data.end_spread_warning``);
- :func:`stack`: concatenated training arrays.

Shapes: ``T`` samples of a demonstration, ``d`` the dimension, ``N`` the total number of samples
of a dataset. Subsampled demonstrations keep the time stamps of the kept samples, so the
per-step Δt (``Trajectory.dt``) after subsampling is available, as the authors' second-order
metric uses it.
"""

from __future__ import annotations

import logging
import sys
from itertools import combinations, islice
from math import comb
from typing import Optional

import numpy as np

from geods_cli.data.dataset import Dataset, Trajectory
from geods_cli.errors import DataError

__all__ = ["start_distances", "subsample_arclength", "center_on_end", "preprocess", "split", "stack",
           "auto_length_scale", "extent", "end_spread", "N_POINTS", "END_SPREAD_WARNING"]

N_POINTS = 1000
"""Target number of samples per demonstration after arc-length subsampling (paper)."""
END_SPREAD_WARNING = 0.1
""":func:`preprocess` warns when the demonstrations' end points lie farther apart than this share
of the data's extent (``data.end_spread_warning``)."""

log = logging.getLogger("geods")


def tell(kind: str, text: str) -> None:
    """One line for the user: ``<kind>: <text>`` on stderr, and the ``geods`` log."""
    log.info(text)
    print(f"{kind}: {text}", file=sys.stderr)


def _arclength_indices(x: np.ndarray, n_points: int) -> np.ndarray:
    seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
    step = float(seg.sum()) / (n_points - 1)
    keep = [0]
    last = x[0]
    # the distance is measured to the last *kept* point, so the loop is sequential
    for i in range(1, x.shape[0] - 1):
        diff = x[i] - last
        if float(np.sqrt(diff @ diff)) >= step:
            keep.append(i)
            last = x[i]
    keep.append(x.shape[0] - 1)
    return np.asarray(keep, dtype=np.int64)


def subsample_arclength(traj: Trajectory, n_points: int = N_POINTS) -> Trajectory:
    """Subsample a demonstration evenly in arc length.

    With ``L`` the total path length, a sample is kept when its Euclidean distance to the last
    kept sample reaches ``L / (n_points − 1)``; the first and the last sample are always kept.
    The result has at most about ``n_points`` samples (fewer where the path curves, since a chord
    is shorter than the arc).

    Parameters
    ----------
    traj : Trajectory
        Shape (T, d).
    n_points : int
        Target number of samples (≥ 2).

    Returns
    -------
    Trajectory
        Shape (M, d) with M ≈ ``n_points`` (M ≤ T); ``t``, ``v``, ``a`` of the kept samples.

    Raises
    ------
    DataError
        If ``n_points`` < 2 or the demonstration does not move.
    """
    if int(n_points) < 2:
        raise DataError(f"n_points must be at least 2, got {n_points}; use e.g. 1000")
    length = float(np.linalg.norm(np.diff(traj.x, axis=0), axis=1).sum())
    if not length > 0:
        raise DataError(
            f"demonstration '{traj.name}' has zero path length; remove it from the dataset"
        )
    idx = _arclength_indices(traj.x, int(n_points))
    return Trajectory(
        t=traj.t[idx], x=traj.x[idx], v=traj.v[idx],
        a=None if traj.a is None else traj.a[idx], name=traj.name,
    )


def center_on_end(traj: Trajectory) -> Trajectory:
    """Shift a demonstration so that its last point is the origin; zero its last v and a.

    Parameters
    ----------
    traj : Trajectory
        Shape (T, d).

    Returns
    -------
    Trajectory
        ``x − x[-1]``, with ``v[-1] = 0`` and ``a[-1] = 0``.
    """
    v = traj.v.copy()
    v[-1] = 0.0
    a = None
    if traj.a is not None:
        a = traj.a.copy()
        a[-1] = 0.0
    return Trajectory(t=traj.t, x=traj.x - traj.x[-1], v=v, a=a, name=traj.name)


def extent(ds: Dataset) -> float:
    """The data's extent: the largest side of the bounding box of all demonstrations' positions."""
    x = np.concatenate([tr.x for tr in ds.trajectories])
    return float((x.max(0) - x.min(0)).max())


def end_spread(ds: Dataset) -> float:
    """The spread of the demonstrations' end points: the largest distance between two of them."""
    ends = np.stack([tr.x[-1] for tr in ds.trajectories])
    return float(np.linalg.norm(ends[:, None, :] - ends[None, :, :], axis=-1).max())


def check_end_spread(share: float) -> float:
    """``share`` as a non-negative float, else a DataError naming ``data.end_spread_warning``."""
    share = float(share)
    if not share >= 0.0:
        raise DataError(f"data.end_spread_warning must be a share of the data's extent (≥ 0), got {share}; "
                        f"use e.g. {END_SPREAD_WARNING}")
    return share


def preprocess(ds: Dataset, n_points: int = N_POINTS, end_spread_warning: float = END_SPREAD_WARNING) -> Dataset:
    """Arc-length subsampling and centring of every demonstration (the paper's protocol).

    Centring shifts every demonstration onto one attractor. Demonstrations that end at clearly
    different points (:func:`end_spread` above ``end_spread_warning`` × :func:`extent`) are
    shifted all the same, with one warning line: they may not record one task.

    Parameters
    ----------
    ds : Dataset
    n_points : int
        Target samples per demonstration.
    end_spread_warning : float
        Share of the data's extent above which the end points' spread is warned of (≥ 0).

    Returns
    -------
    Dataset
        Same name and units; every demonstration ends at the origin with zero velocity (and
        acceleration); attractor = origin. ``meta["preprocess"]`` records the settings, the
        original attractor and end points, and the end points' spread as a share of the extent.
    """
    share = check_end_spread(end_spread_warning)
    trajs = [center_on_end(subsample_arclength(tr, n_points)) for tr in ds.trajectories]
    spread, size = end_spread(ds), extent(ds)
    spread_share = spread / size if size > 0 else 0.0
    if spread_share > share:
        units = f" {ds.units}" if ds.units else " units"
        tell("warning", f"dataset '{ds.name}': the demonstrations end up to {spread:.3g}{units} apart, "
                         f"{100 * spread_share:.0f} % of the data's extent ({size:.3g}{units}), and are each "
                         "shifted to end at one attractor; check that they record one task and drop those "
                         f"that end elsewhere (data.end_spread_warning={share:g} sets this threshold)")
    meta = dict(ds.meta)
    meta["preprocess"] = {
        "subsample": "arc length",
        "n_points": int(n_points),
        "centre": "each demonstration on its own last point",
        "original_attractor": [float(v) for v in ds.attractor],
        "original_end_points": [[float(v) for v in tr.x[-1]] for tr in ds.trajectories],
        "end_spread_share": spread_share,
    }
    return Dataset(
        name=ds.name, dim=ds.dim, trajectories=trajs, attractor=np.zeros(ds.dim),
        units=ds.units, source=ds.source, meta=meta,
    )


def split_indices(n: int, seed: int, n_train: int = 4, index: Optional[int] = None) -> tuple[list[int], list[int]]:
    """The train and test indices :func:`split` takes from ``n`` demonstrations (same arguments)."""
    if index is None:
        perm = np.random.default_rng(int(seed)).permutation(n)
        return [int(i) for i in perm[: int(n_train)]], [int(i) for i in perm[int(n_train):]]
    count = comb(n, int(n_train))
    if not 0 <= int(index) < count:
        raise DataError(
            f"data.split_index={index} is out of range: {n} demonstrations have {count} train sets of "
            f"{n_train}; choose 0 to {count - 1}, or null for the seeded random split"
        )
    train = list(next(islice(combinations(range(n), int(n_train)), int(index), None)))
    return train, [i for i in range(n) if i not in train]


def split(ds: Dataset, seed: int, n_train: int = 4, index: Optional[int] = None) -> tuple[Dataset, Dataset]:
    """Train/test split of the demonstrations: seeded random, or the ``index``-th of all.

    ``perm = numpy.random.default_rng(seed).permutation(len(ds))``; the first ``n_train``
    demonstrations of ``perm`` train, the rest test, in permutation order. With ``index`` the
    train set is instead the ``index``-th ``n_train``-subset of ``range(len(ds))`` in
    lexicographic order (``itertools.combinations``; ``0 … C(n, n_train) − 1``, e.g. 35 for 4 of
    7), the test set the others in ascending order, and ``seed`` plays no part: looping ``index``
    over the range trains on every split once (``data.split_index``; the protocols'
    ``splits: exhaustive``).

    Parameters
    ----------
    ds : Dataset
    seed : int
        Seed of the permutation (deterministic).
    n_train : int
        Number of training demonstrations (4 of 7 in the paper).
    index : int, optional
        Enumerated split instead of the random one.

    Returns
    -------
    train, test : Dataset
        Named ``<name>`` each; ``meta["split"]`` holds ``seed``, ``role``, ``index`` (None for the
        random split) and the ``train`` and ``test`` indices into ``ds.trajectories``.

    Raises
    ------
    DataError
        If ``n_train`` is not between 1 and ``len(ds) − 1``, or ``index`` not in ``0 … C(n, n_train) − 1``.
    """
    n = len(ds)
    if not 1 <= int(n_train) <= n - 1:
        raise DataError(
            f"n_train={n_train} leaves no train or no test demonstration out of {n}; "
            f"choose 1 to {n - 1}"
        )
    train_idx, test_idx = split_indices(n, seed, n_train, index)

    def part(idx: list[int], role: str) -> Dataset:
        meta = dict(ds.meta)
        meta["split"] = {"seed": int(seed), "role": role, "index": None if index is None else int(index),
                         "train": train_idx, "test": test_idx}
        return Dataset(
            name=ds.name, dim=ds.dim, trajectories=[ds.trajectories[i] for i in idx],
            attractor=ds.attractor.copy(), units=ds.units, source=ds.source, meta=meta,
        )

    return part(train_idx, "train"), part(test_idx, "test")


def auto_length_scale(ds: Dataset) -> float:
    """The factor c that training multiplies positions (and their derivatives) by, a power of ten:
    1 when the largest side of the demonstrations' bounding box lies in [0.1, 10], else the one
    that brings it into (1, 10] from above or [0.1, 1) from below (LASA's ≈ 50 mm: c = 0.1, cm).
    ψ's initialisation and the optimiser's step suit an extent of order 1 (docs/design.md §4.2)."""
    size = extent(ds)
    if not np.isfinite(size) or size <= 0:
        return 1.0
    if size > 10.0:
        return 10.0 ** -int(np.ceil(np.log10(size / 10.0)))
    if size < 0.1:
        return 10.0 ** int(np.ceil(np.log10(0.1 / size)))
    return 1.0


def stack(ds: Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Concatenate the samples of all demonstrations for training.

    Parameters
    ----------
    ds : Dataset

    Returns
    -------
    X, V : ndarray, shape (N, d)
        Positions and velocities, demonstrations one after the other.
    A : ndarray, shape (N, d), or None
        Accelerations, None when the dataset has none.
    """
    X = np.concatenate([tr.x for tr in ds.trajectories], axis=0)
    V = np.concatenate([tr.v for tr in ds.trajectories], axis=0)
    A = np.concatenate([tr.a for tr in ds.trajectories], axis=0) if ds.has_acceleration else None
    return X, V, A


def start_distances(train: Dataset, test: Dataset) -> dict[str, float]:
    """How far a split asks the model to extrapolate: ``test_start_distance``, the largest distance
    from a test demonstration's start to the nearest training start, and ``train_start_spacing``,
    the median distance from a training start to the nearest other one (0 with one training
    demonstration), both as shares of the data's extent (the largest side of the bounding box of
    every position of both sets)."""
    starts = lambda ds: np.stack([np.asarray(t.x[0], float) for t in ds.trajectories])  # noqa: E731
    a, b = starts(train), starts(test)
    pos = np.concatenate([np.asarray(t.x, float) for t in (*train.trajectories, *test.trajectories)])
    extent = float((pos.max(0) - pos.min(0)).max()) or 1.0
    near = lambda p, q: np.linalg.norm(p[:, None, :] - q[None, :, :], axis=-1)  # noqa: E731
    to_train = near(b, a).min(1)
    own = near(a, a) + np.diag(np.full(len(a), np.inf))
    spacing = float(np.median(own.min(1))) if len(a) > 1 else 0.0
    return {"test_start_distance": float(to_train.max()) / extent, "train_start_spacing": spacing / extent}
