"""The paper's preprocessing, train/test split and stacking (docs/design.md §4).

- :func:`subsample_arclength`: keep about ``n_points`` samples evenly spaced in arc length;
- :func:`center_on_end`: shift a demonstration so that its own last point is the origin and set
  its last velocity and acceleration to zero;
- :func:`preprocess`: both, for every demonstration (the attractor becomes the origin);
- :func:`split`: seeded random permutation of the demonstrations, ``n_train`` / rest, or the
  ``index``-th of all ``C(n, n_train)`` train sets (every split of a dataset, enumerated);
- :func:`split_indices`: the indices alone (no dataset needed);
- :func:`settle_tail`: retime the end of a demonstration so that it comes to rest at its last point
  (training data only, ``data.settle_tail``);
- :func:`pause_share`, :func:`retime`, :func:`apply_timing`: the timing of human-timed
  recordings (pauses, a slow start and slow corners) replaced by a well-conditioned one, the path
  kept (``data.timing``; by default only for demonstrations that pause);
- :func:`savgol_derivatives`, :func:`derivatives`: velocities and accelerations of recorded
  positions by Savitzky–Golay differentiation (retiming, the Franka importer and every recording
  without v or a columns: :func:`record_derived`);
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

__all__ = ["start_distances", "subsample_arclength", "center_on_end", "preprocess", "split", "settle_tail", "settle_dataset", "stack",
           "pause_share", "retime", "retime_dataset", "apply_timing", "auto_length_scale", "extent", "end_spread",
           "savgol_derivatives", "derivatives", "record_derived", "N_POINTS", "END_SPREAD_WARNING"]

N_POINTS = 1000
"""Target number of samples per demonstration after arc-length subsampling (paper)."""
END_SPREAD_WARNING = 0.1
""":func:`preprocess` warns when the demonstrations' end points lie farther apart than this share
of the data's extent (``data.end_spread_warning``)."""

log = logging.getLogger("geods")


def _tell(kind: str, text: str) -> None:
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
        _tell("warning", f"dataset '{ds.name}': the demonstrations end up to {spread:.3g}{units} apart, "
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


def check_settle_tail(fraction: float) -> float:
    """``fraction`` as a float in [0, 1), else a DataError naming ``data.settle_tail``."""
    fraction = float(fraction)
    if not 0.0 <= fraction < 1.0:
        raise DataError(f"data.settle_tail must be in [0, 1) (a share of the path length), got {fraction}; "
                        "use e.g. 0.05, or 0 for off")
    return fraction


def settle_tail(traj: Trajectory, fraction: float) -> Trajectory:
    """Retime the last ``fraction`` of a demonstration's path so that it comes to rest at its end.

    Recordings that stop at the target while still moving (LASA's, often still accelerating
    towards it, some with a sub-millimetre hook past it; docs/findings.md §5) ask a second-order
    DS, whose equilibrium is (x*, 0), for the impossible. This keeps every
    position and retimes the tail: with ``s`` the arc length, ``L`` the path length and ``b`` the
    first sample with ``s_b ≥ (1 − fraction) L``, the speed along the path becomes

        ṡ(s) = |ẋ_b| (L − s) / (L − s_b),

    continuous at ``b`` and decaying like a critically damped approach (rate ``|ẋ_b| / (L − s_b)``,
    never overshooting). Velocities and accelerations are the exact kinematics of the retimed
    path, ẋ = ṡ x′(s) and ẍ = s̈ x′(s) + ṡ² x″(s) with s̈ = ṡ dṡ/ds (x′, x″ by finite differences in
    s); times follow from dt = ds/ṡ. Samples before ``b`` are unchanged.

    Parameters
    ----------
    traj : Trajectory
        Shape (T, d), ending at its target (as after :func:`center_on_end`).
    fraction : float
        Share of the path length retimed, ``0 ≤ fraction < 1``; 0 returns ``traj`` unchanged.

    Returns
    -------
    Trajectory
        Same positions; ``t``, ``v`` (and ``a`` where ``traj`` has accelerations) of the tail
        replaced; the last sample has ẋ = ẍ = 0.

    Raises
    ------
    DataError
        If ``fraction`` is outside [0, 1).
    """
    fraction = check_settle_tail(fraction)
    if fraction == 0.0:
        return traj
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(traj.x, axis=0), axis=1))])
    length = float(s[-1])
    b = int(np.searchsorted(s, (1.0 - fraction) * length))
    b = min(b, traj.x.shape[0] - 2)
    speed_b = float(np.linalg.norm(traj.v[b]))
    rest = length - s[b]
    if not (speed_b > 0 and rest > 0):
        return traj
    moving = np.concatenate([[True], np.diff(s) > 0])  # repeated positions have no tangent
    ss, xs = s[moving], traj.x[moving]
    d1 = np.gradient(xs, ss, axis=0)
    d1 /= np.maximum(np.linalg.norm(d1, axis=1, keepdims=True), 1e-300)
    d2 = np.gradient(d1, ss, axis=0)
    tangent = np.empty_like(traj.x)
    curve = np.empty_like(traj.x)
    tangent[moving], curve[moving] = d1, d2
    idx = np.nonzero(moving)[0]
    fill = idx[np.maximum(np.searchsorted(idx, np.arange(len(s)), side="right") - 1, 0)]
    tangent, curve = tangent[fill], curve[fill]

    rate = speed_b / rest                                   # 1/s
    tail = slice(b, None)
    sdot = rate * (length - s[tail])                        # ṡ, 0 at the end
    sddot = -rate * sdot                                    # s̈ = ṡ dṡ/ds
    v = traj.v.copy()
    v[tail] = sdot[:, None] * tangent[tail]
    a = None
    if traj.a is not None:
        a = traj.a.copy()
        a[tail] = sddot[:, None] * tangent[tail] + (sdot ** 2)[:, None] * curve[tail]
    t = traj.t.copy()
    with np.errstate(divide="ignore"):
        t[b:-1] = traj.t[b] + np.log(rest / (length - s[b:-1])) / rate
    t[-1] = t[-2] + 1.0 / rate                              # the rest sample: one time constant later
    for i in range(b + 1, len(t)):                          # a repeated position keeps time moving
        if not t[i] > t[i - 1]:
            t[i] = np.nextafter(t[i - 1], np.inf)
    return Trajectory(t=t, x=traj.x, v=v, a=a, name=traj.name)


def settle_dataset(ds: Dataset, fraction: float) -> Dataset:
    """:func:`settle_tail` on every demonstration; ``meta["settle_tail"]`` records the fraction."""
    if float(fraction) == 0.0:
        return ds
    meta = dict(ds.meta)
    meta["settle_tail"] = float(fraction)
    return Dataset(
        name=ds.name, dim=ds.dim, trajectories=[settle_tail(tr, fraction) for tr in ds.trajectories],
        attractor=ds.attractor.copy(), units=ds.units, source=ds.source, meta=meta,
    )


PAUSE_SPEED = 0.05
"""A sample *pauses* when its speed is below this share of its demonstration's peak speed."""
PAUSE_FAR = 0.2
"""Only samples farther from the demonstration's end than this share of its largest distance to it
count (every recording slows down as it arrives)."""
PAUSE_SHARE = 0.10
"""``data.timing=auto`` retimes a dataset whose demonstrations pause, on average, on more than
this share of their far samples. Kinesthetic recordings, with their slow start and corners, pause
on 13–23 % (the Franka demonstrations); hand-drawn LASA shapes on at most 4 % (their start from
rest), DS-generated sets on none."""
RETIME_GAIN = 1.0
"""Default α (1/s) of the retimed speed σ = min(α d, σ_max): the speed of a field with K = α I."""
RETIME_PEAK = 0.9
"""Default σ_max: this share of the median of the demonstrations' peak speeds."""
RETIME_FLOOR = 1e-3
"""σ never falls below α × this share of the path length, so the retimed motion arrives."""
SAVGOL_WINDOW = 21
"""Savitzky–Golay window (samples) smoothing and differentiating positions: 0.21 s at 100 Hz, long
enough to average quantisation and sensor noise in the second derivative, short against a motion
of seconds."""
SAVGOL_ORDER = 3
"""Savitzky–Golay polynomial order (cubic keeps the acceleration's shape within the window)."""
UNIFORM_TOL = 1e-3
"""Times count as uniformly sampled when every period is within this share of the median one."""
RESAMPLE_LIMIT = 100
"""A recording resampled for :func:`derivatives` may have at most this many times its samples
(an arc-length-subsampled demonstration, slow parts sparsely sampled, stays well within it)."""


def savgol_derivatives(x: np.ndarray, step: float, window: int = SAVGOL_WINDOW,
                       polyorder: int = SAVGOL_ORDER) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivative of uniformly sampled positions, by Savitzky–Golay.

    Each sample's derivative is that of the least-squares polynomial of order ``polyorder``
    fitted to the ``window`` samples centred on it (``scipy.signal.savgol_filter``, ``mode="interp"``:
    the first and last window's polynomial at the ends). The window is shortened to the longest
    odd one that fits; with no more samples than ``polyorder`` + 1, central differences
    (``numpy.gradient``) instead.

    Parameters
    ----------
    x : ndarray, shape (T, d)
        Positions at times ``t_0 + k step``.
    step : float
        Sampling period (s).
    window, polyorder : int
        Window (samples, odd) and polynomial order.

    Returns
    -------
    v, a : ndarray, shape (T, d)
    """
    from scipy.signal import savgol_filter

    x = np.asarray(x, float)
    w = min(window, x.shape[0] - (1 - x.shape[0] % 2))
    if w > polyorder:
        return (savgol_filter(x, w, polyorder, deriv=1, delta=step, axis=0),
                savgol_filter(x, w, polyorder, deriv=2, delta=step, axis=0))
    v = np.gradient(x, step, axis=0)
    return v, np.gradient(v, step, axis=0)


def derivatives(t: np.ndarray, x: np.ndarray, name: str = "recording", window: int = SAVGOL_WINDOW,
                polyorder: int = SAVGOL_ORDER) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations of positions recorded at times ``t``: :func:`savgol_derivatives`.

    Times whose periods differ from their median by more than ``UNIFORM_TOL`` of it (time stamps
    with jitter or rounding) are first interpolated linearly onto the uniform grid from ``t[0]``
    to ``t[-1]`` nearest that period, derived there, and the derivatives interpolated back to
    ``t``.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Strictly increasing times (s).
    x : ndarray, shape (T, d)
    name : str
        The recording, for the message.

    Returns
    -------
    v, a : ndarray, shape (T, d)

    Raises
    ------
    DataError
        If the uniform grid would need more than ``RESAMPLE_LIMIT`` × T samples (a recording with
        long gaps).
    """
    t, x = np.asarray(t, float), np.asarray(x, float)
    dt = np.diff(t)
    step = float(np.median(dt))
    if np.max(np.abs(dt - step)) <= UNIFORM_TOL * step:
        return savgol_derivatives(x, step, window, polyorder)
    with np.errstate(all="ignore"):
        span = (t[-1] - t[0]) / step
    if not 1 <= span <= RESAMPLE_LIMIT * len(t):  # False for NaN and inf too
        raise DataError(
            f"{name}: the sampling period varies from {dt.min():.3g} to {dt.max():.3g} s, too unevenly to derive "
            "velocities and accelerations from the positions; resample it to a constant period, or give "
            "v1..vd and a1..ad columns"
        )
    grid = np.linspace(t[0], t[-1], int(round(span)) + 1)
    xg = np.stack([np.interp(grid, t, x[:, k]) for k in range(x.shape[1])], axis=1)
    vg, ag = savgol_derivatives(xg, float(grid[1] - grid[0]), window, polyorder)
    back = lambda arr: np.stack([np.interp(t, grid, arr[:, k]) for k in range(arr.shape[1])], axis=1)  # noqa: E731
    return back(vg), back(ag)


_DERIVED = {"v": "velocities", "a": "accelerations"}


def record_derived(ds: Dataset) -> Dataset:
    """Say which demonstrations' velocities or accelerations were derived from their positions.

    Readers fill what a recording lacks with :func:`derivatives` and mark it in
    ``Trajectory.derived``; this states it in one line (stderr and the ``geods`` log) and records it
    in ``meta["derived"]`` (the quantities, the demonstrations, the method and its settings), which
    the dataset folders a run saves carry along. ``ds`` itself when nothing was derived.
    """
    names = {key: [tr.name for tr in ds.trajectories if key in tr.derived] for key in _DERIVED}
    names = {key: n for key, n in names.items() if n}
    if not names:
        return ds
    if all(len(n) == len(ds) for n in names.values()):
        what = " and ".join(_DERIVED[key] for key in names) + " of every demonstration"
    else:
        what = " and ".join(f"{_DERIVED[key]} of {len(n)} of the {len(ds)} demonstrations" for key, n in names.items())
    _tell("note", f"dataset '{ds.name}': {what} derived from the recorded positions by Savitzky–Golay "
                  f"differentiation (window {SAVGOL_WINDOW} samples, order {SAVGOL_ORDER})")
    meta = dict(ds.meta)
    meta["derived"] = {**{_DERIVED[key]: n for key, n in names.items()},
                       "method": "Savitzky-Golay differentiation of the recorded positions "
                                 "(scipy.signal.savgol_filter, geods_cli.data.preprocess.derivatives)",
                       "window": SAVGOL_WINDOW, "polyorder": SAVGOL_ORDER}
    return Dataset(name=ds.name, dim=ds.dim, trajectories=ds.trajectories, attractor=ds.attractor.copy(),
                   units=ds.units, source=ds.source, meta=meta)


def pause_share(traj: Trajectory) -> float:
    """Share of the samples farther than ``PAUSE_FAR`` × the largest distance to the end whose speed
    is below ``PAUSE_SPEED`` × the peak speed (0 for a demonstration that never pauses)."""
    speed = np.linalg.norm(traj.v, axis=1)
    d = np.linalg.norm(traj.x - traj.x[-1], axis=1)
    far = d > PAUSE_FAR * d.max()
    if not far.any() or not speed.max() > 0:
        return 0.0
    return float(np.count_nonzero(far & (speed < PAUSE_SPEED * speed.max())) / np.count_nonzero(far))


def retime(traj: Trajectory, gain: float, speed: float, window: int = SAVGOL_WINDOW,
           polyorder: int = SAVGOL_ORDER) -> Trajectory:
    """The demonstration's path traversed at a well-conditioned speed.

    The positions are smoothed by a Savitzky–Golay filter (``window``, ``polyorder``; the first
    and last sample kept), traversed at the speed σ(d) = max(min(α d, σ_max), α f L) with d the
    distance to the demonstration's own end point, L its path length, α = ``gain``, σ_max =
    ``speed`` and f = ``RETIME_FLOOR``, resampled at the recording's median sampling period and
    differentiated by the same filter, so ``t, x, v, a`` are consistent. Pauses, a slow start and
    slow corners disappear; the path is unchanged, so path scores (DTWD) are too.

    Why: a first-order manifold DS ẋ = −G⁻¹K(x − x*) can slow down far from x* only by aligning
    ∇ψ with K(x − x*), where the direction of the remaining velocity is ill-conditioned. A
    recording's near-zero speed far from its end asks for exactly that, and the learned
    streamlines leave the demonstrations (docs/findings.md §8); σ ≈ α d is the speed of a
    well-conditioned (K ≈ α I) field.

    Parameters
    ----------
    traj : Trajectory
        Shape (T, d), T ≥ 2.
    gain, speed : float
        α (1/s) and σ_max (units of the positions per second), both positive.
    window, polyorder : int
        Savitzky–Golay window (odd, shortened to the retimed length when needed) and order.

    Returns
    -------
    Trajectory
        Uniformly sampled ``t`` (from 0), ``x``, ``v``, ``a`` of shape (M, d); ``x[0]`` and
        ``x[-1]`` are the demonstration's first and last points.

    Raises
    ------
    DataError
        If ``gain`` or ``speed`` is not positive, or the demonstration does not move.
    """
    from scipy.signal import savgol_filter

    if not (gain > 0 and speed > 0):
        raise DataError(f"data.retime_gain and data.retime_speed must be positive, got {gain} and {speed}")
    x = np.asarray(traj.x, float)
    step = float(np.median(np.diff(traj.t)))
    w = min(window, x.shape[0] - (1 - x.shape[0] % 2))
    xs = savgol_filter(x, w, min(polyorder, w - 1), axis=0) if w > polyorder else x.copy()
    xs[0], xs[-1] = x[0], x[-1]
    seg = np.linalg.norm(np.diff(xs, axis=0), axis=1)
    length = float(seg.sum())
    if not length > 0:
        raise DataError(f"demonstration '{traj.name}' has zero path length; remove it from the dataset")
    d = np.linalg.norm(xs - x[-1], axis=1)
    sigma = np.maximum(np.minimum(gain * d, speed), gain * RETIME_FLOOR * length)
    tau = np.r_[0.0, np.cumsum(seg / (0.5 * (sigma[1:] + sigma[:-1])))]
    t = np.arange(0.0, tau[-1], step)
    if tau[-1] - t[-1] > 1e-9:
        t = np.r_[t, t[-1] + step]
    xr = np.stack([np.interp(t, tau, xs[:, k]) for k in range(xs.shape[1])], axis=1)
    v, a = savgol_derivatives(xr, step, window, polyorder)
    return Trajectory(t=t, x=xr, v=v, a=a, name=traj.name)


def retime_dataset(ds: Dataset, gain: float = RETIME_GAIN, speed: Optional[float] = None) -> Dataset:
    """:func:`retime` on every demonstration; ``speed`` None: ``RETIME_PEAK`` × the median of the
    demonstrations' peak speeds. ``meta["timing"]`` records the settings."""
    if speed is None:
        speed = RETIME_PEAK * float(np.median([np.linalg.norm(tr.v, axis=1).max() for tr in ds.trajectories]))
    meta = dict(ds.meta)
    meta["timing"] = {"timing": "retimed", "retime_gain": float(gain), "retime_speed": float(speed),
                      "rule": "speed min(retime_gain * distance to the end point, retime_speed) along the "
                              "Savitzky-Golay-smoothed path"}
    return Dataset(name=ds.name, dim=ds.dim, trajectories=[retime(tr, gain, speed) for tr in ds.trajectories],
                   attractor=ds.attractor.copy(), units=ds.units, source=ds.source, meta=meta)


def apply_timing(ds: Dataset, timing: str = "auto", gain: float = RETIME_GAIN,
                 speed: Optional[float] = None) -> tuple[Dataset, str]:
    """The demonstrations under ``data.timing``.

    ``"recorded"`` keeps them; ``"retimed"`` applies :func:`retime_dataset`; ``"auto"`` retimes
    when the demonstrations pause (mean :func:`pause_share` above ``PAUSE_SHARE``), as human-timed
    kinesthetic recordings do, and keeps them otherwise.

    Returns
    -------
    dataset, str
        The demonstrations and the timing applied, ``"recorded"`` or ``"retimed"``.
    """
    if timing not in ("auto", "recorded", "retimed"):
        raise DataError(f"data.timing={timing} is not one of auto, recorded, retimed; use auto")
    if timing == "auto":
        timing = "retimed" if np.mean([pause_share(tr) for tr in ds.trajectories]) > PAUSE_SHARE else "recorded"
    return (retime_dataset(ds, gain, speed) if timing == "retimed" else ds), timing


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
