"""The timing of recorded demonstrations and the derivatives of recorded positions (docs/design.md §4).

- :func:`settle_tail`: retime the end of a demonstration so that it comes to rest at its last point
  (training data only, ``data.settle_tail``);
- :func:`pause_share`, :func:`retime`, :func:`apply_timing`: the timing of human-timed
  recordings (pauses, a slow start and slow corners) replaced by a well-conditioned one, the path
  kept (``data.timing``; by default only for demonstrations that pause);
- :func:`savgol_derivatives`, :func:`derivatives`: velocities and accelerations of recorded
  positions by Savitzky–Golay differentiation (retiming, the Franka importer and every recording
  without v or a columns: :func:`record_derived`).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from geods_cli.data.dataset import Dataset, Trajectory
from geods_cli.data.preprocess import tell
from geods_cli.errors import DataError

__all__ = ["PAUSE_SHARE", "RETIME_GAIN", "SAVGOL_ORDER", "SAVGOL_WINDOW", "apply_timing", "check_settle_tail",
           "derivatives", "pause_share", "record_derived", "retime", "retime_dataset", "savgol_derivatives",
           "settle_dataset", "settle_tail"]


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
    tell("note", f"dataset '{ds.name}': {what} derived from the recorded positions by Savitzky–Golay "
                  f"differentiation (window {SAVGOL_WINDOW} samples, order {SAVGOL_ORDER})")
    meta = dict(ds.meta)
    meta["derived"] = {**{_DERIVED[key]: n for key, n in names.items()},
                       "method": "Savitzky-Golay differentiation of the recorded positions "
                                 "(scipy.signal.savgol_filter, geods_cli.data.timing.derivatives)",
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
