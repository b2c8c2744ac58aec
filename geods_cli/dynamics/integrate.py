"""Batched rollouts of first- and second-order systems, without an autograd graph.

Schemes (h = dt):

* ``euler``          x ← x + h f(x);            second order: x ← x + h v, v ← v + h a(x, v)
* ``semi_implicit``  second order: v ← v + h a(x, v), x ← x + h v  (symplectic Euler; for a
  first-order system it is the explicit Euler step)
* ``rk4``            classical Runge–Kutta on x (order 1) or on the state (x, v) (order 2)

:func:`rollout` steps torch tensors (any system). The grid stability check steps numpy arrays and
takes out of the batch the starts that have arrived: :func:`fixed_rollout` (the schemes above) and
:func:`adaptive_rollout` (Dormand–Prince 5(4) with a step per start, under a local error tolerance).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from torch import Tensor

METHODS = ("euler", "semi_implicit", "rk4")


@dataclass(frozen=True)
class Rollout:
    """Recorded states. ``t`` (S,), ``x`` and ``v`` (S, B, d)."""

    t: Tensor
    x: Tensor
    v: Tensor


def _step1(f: Callable, x: Tensor, h: float, method: str) -> Tensor:
    if method == "rk4":
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        return x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x + h * f(x)


def _step2(f: Callable, x: Tensor, v: Tensor, h: float, method: str) -> tuple[Tensor, Tensor]:
    if method == "semi_implicit":
        v = v + h * f(x, v)
        return x + h * v, v
    if method == "euler":
        return x + h * v, v + h * f(x, v)
    a1 = f(x, v)
    x2, v2 = x + 0.5 * h * v, v + 0.5 * h * a1
    a2 = f(x2, v2)
    x3, v3 = x + 0.5 * h * v2, v + 0.5 * h * a2
    a3 = f(x3, v3)
    x4, v4 = x + h * v3, v + h * a3
    a4 = f(x4, v4)
    xn = x + (h / 6.0) * (v + 2 * v2 + 2 * v3 + v4)
    vn = v + (h / 6.0) * (a1 + 2 * a2 + 2 * a3 + a4)
    return xn, vn


@torch.no_grad()
def rollout(
    system: Callable,
    x0: Tensor,
    v0: Tensor | None = None,
    *,
    order: int | None = None,
    dt: float = 0.01,
    steps: int = 2000,
    method: str = "euler",
    record_every: int = 1,
) -> Rollout:
    """Integrate ``system`` from a batch of initial states.

    Parameters
    ----------
    system : callable
        f(x) → ẋ (order 1) or f(x, v) → ẍ (order 2), on (B, d) tensors; a
        :class:`~geods_cli.dynamics.systems.Field` (a DynamicalSystem, a numpy twin) carries its ``order``.
    x0, v0 : Tensor, shape (B, d)
        Initial positions and (order 2) velocities; v0 defaults to zero.
    order : int, optional
        Needed only when ``system`` has no ``order`` attribute.
    dt, steps, method, record_every
        Step size, number of steps, scheme (see module docstring), record every k-th state.

    Returns
    -------
    Rollout
        States 0, k, 2k, … (always including the initial one), velocities for order 1 are f(x).
    """
    if method not in METHODS:
        raise ValueError(f"unknown integration method {method!r}; choose one of {METHODS}")
    from geods_cli.dynamics.systems import Field

    order = system.order if isinstance(system, Field) else order
    if order not in (1, 2):
        raise ValueError("rollout needs order=1 or order=2 for a plain callable")
    x = x0.clone()
    v = torch.zeros_like(x) if v0 is None else v0.clone()
    xs, vs, ts = [], [], []
    for i in range(steps + 1):
        if order == 1:
            k = system(x)  # velocity at state i, reused by the Euler step
            if i % record_every == 0 or i == steps:
                xs.append(x), vs.append(k), ts.append(i * dt)
            if i < steps:
                x = x + dt * k if method != "rk4" else _step1(system, x, dt, method)
        else:
            if i % record_every == 0 or i == steps:
                xs.append(x), vs.append(v), ts.append(i * dt)
            if i < steps:
                x, v = _step2(system, x, v, dt, method)
    return Rollout(torch.tensor(ts, dtype=x0.dtype), torch.stack(xs), torch.stack(vs))


# --------------------------------------------------------------------------------------------
# numpy rollouts that stop starts early: an error-controlled Dormand–Prince 5(4) integrator with a
# step per start, and the fixed-step schemes above, both on (B, d) float64 arrays
# --------------------------------------------------------------------------------------------

_DP_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),  # = the 5th-order weights (FSAL)
)
_DP_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)  # 5th − 4th order weights


@dataclass(frozen=True)
class StoppedRollout:
    """Positions recorded at ``t`` (T,), ``x`` (T, B, d), NaN after a start stopped; each start's
    state when it stopped (``final_x``, ``final_v``; NaN for a blow-up), its time ``stop_time`` (the
    horizon unless it ``arrived`` or ``blew_up``), and the work done (``evaluations`` of the field,
    summed over starts; ``steps``, loop iterations)."""

    t: np.ndarray
    x: np.ndarray
    final_x: np.ndarray
    final_v: np.ndarray
    stop_time: np.ndarray
    arrived: np.ndarray
    blew_up: np.ndarray
    evaluations: int
    steps: int


def _record(xs, rec, rows, t0, t1, y0, y1, m0, m1, d, nxt):
    """Fill the record slots with times in (t0, t1] of the starts ``rows`` by cubic Hermite
    interpolation of the positions (values y[:, :d], derivatives m[:, :d]); returns the next slots."""
    end = np.searchsorted(rec, t1 * (1 + 1e-12) + 1e-300, side="right")
    counts = np.maximum(end - nxt, 0)
    total = int(counts.sum())
    if total:
        which = np.repeat(np.arange(len(rows)), counts)
        slot = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts) + nxt[which]
        h = (t1 - t0)[which]
        th = ((rec[slot] - t0[which]) / np.where(h > 0, h, 1.0)).clip(0.0, 1.0)[:, None]
        th2, th3 = th * th, th * th * th
        xs[slot, rows[which]] = ((2 * th3 - 3 * th2 + 1) * y0[which, :d] + (th3 - 2 * th2 + th) * h[:, None] * m0[which, :d]
                                 + (3 * th2 - 2 * th3) * y1[which, :d] + (th3 - th2) * h[:, None] * m1[which, :d])
    return np.maximum(end, nxt)


def adaptive_rollout(
    field: Callable,
    x0: np.ndarray,
    v0: np.ndarray | None = None,
    *,
    order: int,
    horizon: float,
    record: np.ndarray,
    atol: float | np.ndarray,
    rtol: float = 1e-8,
    h0: float = 0.01,
    h_max: float | None = None,
    arrived: Callable | None = None,
    max_steps: int = 200_000,
) -> StoppedRollout:
    """Integrate ``field`` (numpy, f(x) → ẋ or f(x, v) → ẍ on (n, d) arrays) from each start to
    ``horizon`` with an error-controlled Dormand–Prince 5(4) pair, each start with its own step.

    The step's local error estimate, scaled componentwise by ``atol + rtol |y|`` (state y = x, or
    (x, v)), is kept below 1 in RMS norm; a rejected step shrinks, an accepted one grows by at most
    5×. A non-finite trial state is rejected like a large error; a start whose step falls below
    1e-12 × the horizon (a blow-up: the field is non-finite or grows without bound) stops there,
    ``blew_up``. Positions are recorded at the times ``record`` (sorted, from 0 to the horizon) by
    cubic Hermite interpolation within each step. ``arrived(x, v)`` (v None for order 1), called
    after each accepted step on the starts still running, returns which of them stop now (an
    arrival that is known to be permanent). ``max_steps`` bounds the loop; starts still running
    then stop where they are (their ``stop_time`` short of the horizon, neither arrived nor blown up).
    """
    x0 = np.asarray(x0, dtype=np.float64)
    B, d = x0.shape
    if order == 1:
        y = x0.copy()
        F = field
    else:
        y = np.concatenate([x0, np.zeros_like(x0) if v0 is None else np.asarray(v0, dtype=np.float64)], 1)

        def F(s):
            return np.concatenate([s[:, d:], field(s[:, :d], s[:, d:])], 1)

    T = float(horizon)
    rec = np.asarray(record, dtype=np.float64)
    xs = np.full((len(rec), B, d), np.nan)
    xs[0] = x0
    h_max = T if h_max is None else float(h_max)
    h_min = 1e-12 * max(T, 1e-300)
    atol = np.broadcast_to(np.asarray(atol, dtype=np.float64), (y.shape[1],))
    final = np.full((B, y.shape[1]), np.nan)
    stop_time = np.full(B, T)
    is_arrived, blew = np.zeros(B, bool), np.zeros(B, bool)
    rows = np.arange(B)
    t = np.zeros(B)
    h = np.full(B, min(float(h0), h_max))
    nxt = np.ones(B, dtype=np.int64)
    with np.errstate(all="ignore"):
        k1 = F(y)
        evaluations, steps = B, 0
        while rows.size and steps < max_steps:
            steps += 1
            last = h >= T - t
            h = np.where(last, T - t, h)
            hc = h[:, None]
            ks = [k1]
            for a in _DP_A[1:]:
                ks.append(F(y + hc * sum(c * k for c, k in zip(a, ks) if c)))
            evaluations += 6 * rows.size
            y5, k7 = y + hc * sum(c * k for c, k in zip(_DP_A[6], ks) if c), ks[6]
            err = hc * sum(c * k for c, k in zip(_DP_E, ks) if c)
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(y5))
            en = np.sqrt(np.mean((err / scale) ** 2, axis=1))
            ok = np.isfinite(en) & np.isfinite(y5).all(1) & np.isfinite(k7).all(1)
            accept = ok & (en <= 1.0)
            grow = np.where(ok, np.clip(0.9 * np.maximum(en, 1e-10) ** -0.2, 0.2, 5.0), 0.1)
            grow = np.where(accept, grow, np.minimum(grow, 0.9))
            t1 = np.where(last, T, t + h)
            if accept.any():
                a = np.flatnonzero(accept)
                nxt[a] = _record(xs, rec, rows[a], t[a], t1[a], y[a], y5[a], k1[a], k7[a], d, nxt[a])
                y[a], k1[a], t[a] = y5[a], k7[a], t1[a]
            h = np.minimum(h * grow, h_max)
            done = accept & last
            gone = ~accept & (h < h_min)
            stop = done | gone
            if arrived is not None and accept.any():
                cand = accept & ~done
                if cand.any():
                    c = np.flatnonzero(cand)
                    hit = np.asarray(arrived(y[c, :d], None if order == 1 else y[c, d:]), dtype=bool)
                    is_arrived[rows[c[hit]]] = True
                    stop[c[hit]] = True
            if stop.any():
                s = np.flatnonzero(stop)
                final[rows[s]] = np.where(gone[s, None], np.nan, y[s])
                stop_time[rows[s]] = t[s]
                blew[rows[s[gone[s]]]] = True
                keep = ~stop
                rows, y, k1, t, h, nxt = rows[keep], y[keep], k1[keep], t[keep], h[keep], nxt[keep]
        if rows.size:  # out of steps
            final[rows], stop_time[rows] = y, t
    fv = np.zeros((B, d)) if order == 1 else final[:, d:]
    return StoppedRollout(rec, xs, final[:, :d], fv, stop_time, is_arrived, blew, int(evaluations), steps)


def fixed_rollout(
    field: Callable,
    x0: np.ndarray,
    v0: np.ndarray | None = None,
    *,
    order: int,
    dt: float,
    steps: int,
    method: str = "euler",
    record_every: int = 1,
    arrived: Callable | None = None,
) -> StoppedRollout:
    """The fixed-step schemes of :func:`rollout` (same updates, same recorded steps) in numpy, on
    ``field`` (f(x) or f(x, v) on (n, d) arrays), with the starts that ``arrived(x, v)`` declares
    arrived at a recorded step taken out of the batch there (``final_x`` their state then)."""
    if method not in METHODS:
        raise ValueError(f"unknown integration method {method!r}; choose one of {METHODS}")
    x = np.array(x0, dtype=np.float64)
    B, d = x.shape
    v = np.zeros_like(x) if v0 is None else np.array(v0, dtype=np.float64)
    idx = [i for i in range(steps + 1) if i % record_every == 0 or i == steps]
    xs = np.full((len(idx), B, d), np.nan)
    xs[0] = x
    final_x, final_v = np.full((B, d), np.nan), np.full((B, d), np.nan)
    stop_time = np.full(B, steps * dt)
    is_arrived = np.zeros(B, bool)
    rows = np.arange(B)
    evaluations, slot = 0, 1
    f = field
    with np.errstate(all="ignore"):
        for i in range(1, steps + 1):
            n = rows.size
            if not n:
                break
            if order == 1:
                x = _step1(f, x, dt, method)
            else:
                x, v = _step2(f, x, v, dt, method)
            evaluations += (4 if method == "rk4" else 1) * n
            if i % record_every == 0 or i == steps:
                xs[slot, rows] = x
                slot += 1
                if arrived is not None and i < steps:
                    hit = np.asarray(arrived(x, None if order == 1 else v), dtype=bool)
                    if hit.any():
                        r = rows[hit]
                        final_x[r], final_v[r], stop_time[r], is_arrived[r] = x[hit], v[hit], i * dt, True
                        rows, x, v = rows[~hit], x[~hit], v[~hit]
        final_x[rows], final_v[rows] = x, v
    t = np.asarray([i * dt for i in idx])
    return StoppedRollout(t, xs, final_x, final_v, stop_time, is_arrived, np.zeros(B, bool), int(evaluations), steps)
