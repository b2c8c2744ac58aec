"""Batched rollouts of first- and second-order systems, without an autograd graph.

Schemes (h = dt):

* ``euler``          x ← x + h f(x);            second order: x ← x + h v, v ← v + h a(x, v)
* ``semi_implicit``  second order: v ← v + h a(x, v), x ← x + h v  (symplectic Euler; for a
  first-order system it is the explicit Euler step)
* ``rk4``            classical Runge–Kutta on x (order 1) or on the state (x, v) (order 2)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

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
