"""Obstacle geometry, kernels placed on it, and the seeded initial states of a scenario.

An obstacle is a union of discs (balls in d dimensions) with centres x̄_i (N, d) and radii r_i
(N,): a ``ball`` is one disc, the concave ``semicircle`` and ``horseshoe`` and the ``square``
outline are point sets (the paper's concave obstacles), ``custom`` lists them. The same discs
carry the kernels of the deformation (one kernel per disc) and define penetration: a state is
inside the obstacle when |x − x̄_i| < r_i for some i.

Shapes: d is the chart dimension; ``count`` starts give x0, v0 of shape (count, d).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from geods_cli.errors import ConfigError
from geods_cli.geometry.kernels import BumpProfile, ChartKernels, GaussianProfile, sigma_from_radius
from geods_cli.obstacles.settings import KernelSettings, ObstacleSpec, StartSettings

__all__ = ["Obstacle", "Starts", "build_obstacle", "build_kernels", "build_starts", "point_on_trajectory"]

DEFAULT_SPAN = {"semicircle": 90.0, "horseshoe": 135.0}


@dataclass(frozen=True)
class Obstacle:
    """Discs x̄_i (N, d) with radii r_i (N,), plus the reference centre and shape name."""

    centres: Tensor
    radii: Tensor
    center: Tensor
    shape: str

    def clearance(self, x: Tensor) -> Tensor:
        """Signed distance to the obstacle, min_i |x − x̄_i| − r_i; x (..., d) → (...)."""
        flat = x.reshape(-1, x.shape[-1])
        out = []
        for chunk in flat.split(4096):
            d = torch.cdist(chunk, self.centres.to(chunk.dtype)) - self.radii.to(chunk.dtype)
            out.append(d.min(-1).values)
        return torch.cat(out).reshape(x.shape[:-1])


def point_on_trajectory(x: np.ndarray, fraction: float) -> np.ndarray:
    """The point at ``fraction`` ∈ [0, 1] of the arc length of a path x (T, d)."""
    if not 0.0 <= fraction <= 1.0:
        raise ConfigError(f"obstacle.on_demo fraction must lie in [0, 1], got {fraction}")
    seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    target = fraction * s[-1]
    i = int(np.clip(np.searchsorted(s, target, side="right") - 1, 0, len(seg) - 1))
    w = 0.0 if seg[i] == 0 else (target - s[i]) / seg[i]
    return x[i] + w * (x[i + 1] - x[i])


def _facing_angle(spec: ObstacleSpec, center: np.ndarray, attractor: np.ndarray) -> float:
    if isinstance(spec.facing, str):
        dx = attractor[:2] - center[:2]
        return math.atan2(dx[1], dx[0]) if np.linalg.norm(dx) > 0 else 0.0
    return math.radians(float(spec.facing))


def build_obstacle(spec: ObstacleSpec, dim: int, attractor: np.ndarray, center: np.ndarray | None = None) -> Obstacle:
    """Discs of an obstacle spec in a ``dim``-dimensional chart.

    ``semicircle``, ``horseshoe`` and ``square`` are planar: they lie in the (x1, x2) plane
    through ``center`` (higher coordinates equal to the centre's).
    """
    c = np.asarray(spec.center if center is None else center, dtype=np.float64).reshape(-1)
    if spec.shape != "custom" and c.size != dim:
        raise ConfigError(f"obstacle.center has {c.size} values but the field is {dim}-D")
    if spec.shape == "ball":
        centres = c[None, :]
        radii = np.array([spec.radius])
    elif spec.shape in ("semicircle", "horseshoe"):
        if dim < 2:
            raise ConfigError(f"a {spec.shape} obstacle needs a chart of dimension ≥ 2")
        span = math.radians(DEFAULT_SPAN[spec.shape] if spec.span is None else float(spec.span))
        phi = _facing_angle(spec, c, np.asarray(attractor, dtype=np.float64))
        th = np.linspace(-span, span, spec.points) + phi
        centres = np.repeat(c[None, :], spec.points, 0)
        centres[:, 0] += spec.size * np.cos(th)
        centres[:, 1] += spec.size * np.sin(th)
        radii = np.full(spec.points, spec.radius)
    elif spec.shape == "square":
        if dim < 2:
            raise ConfigError("a square obstacle needs a chart of dimension ≥ 2")
        per_side = max(1, spec.points // 4)
        t = np.linspace(-0.5, 0.5, per_side + 1)[:-1] * spec.size
        h = 0.5 * spec.size
        outline = np.concatenate([
            np.stack([t, np.full_like(t, -h)], 1), np.stack([np.full_like(t, h), t], 1),
            np.stack([-t, np.full_like(t, h)], 1), np.stack([np.full_like(t, -h), -t], 1),
        ])
        centres = np.repeat(c[None, :], len(outline), 0)
        centres[:, :2] += outline
        radii = np.full(len(outline), spec.radius)
    else:  # custom
        if not spec.centers:
            raise ConfigError("obstacle.shape=custom needs obstacle.centers (a list of points)")
        centres = np.asarray(spec.centers, dtype=np.float64)
        if centres.ndim != 2 or centres.shape[1] != dim:
            raise ConfigError(f"obstacle.centers must be a list of {dim}-D points")
        radii_in = spec.radii if spec.radii else [spec.radius]
        radii = np.asarray(radii_in, dtype=np.float64).reshape(-1)
        if radii.size == 1:
            radii = np.full(len(centres), radii[0])
        if radii.size != len(centres):
            raise ConfigError(f"obstacle.radii has {radii.size} values for {len(centres)} centres; give one or one per centre")
        if (radii <= 0).any():
            raise ConfigError("obstacle.radii must be positive")
        c = centres.mean(0)
    return Obstacle(torch.as_tensor(centres), torch.as_tensor(radii), torch.as_tensor(c), spec.shape)


def build_kernels(obstacle: Obstacle, settings: KernelSettings, n_out: int = 1) -> ChartKernels:
    """One kernel per disc: Gaussian with σ_i from r_k = radius_scale·r_i and ε, or a compact bump.

    The kernels add η = ``settings.weight`` to the first graph component (n_out columns, the
    others zero), so the direct deformation of an n-component ψ lifts ψ_1 only.
    """
    radii = obstacle.radii * settings.radius_scale
    if settings.type == "gaussian":
        profile = GaussianProfile(sigma_from_radius(radii, settings.epsilon))
    else:
        profile = BumpProfile(obstacle.radii * settings.support_scale)
    weights = torch.zeros(len(obstacle.radii), n_out, dtype=obstacle.centres.dtype)
    weights[:, 0] = settings.weight
    return ChartKernels(obstacle.centres, profile, weights)


@dataclass(frozen=True)
class Starts:
    """Initial states x0, v0 (B, d) and, per start, its angle (degrees) to the obstacle axis."""

    x0: Tensor
    v0: Tensor
    axis_angle: Tensor


def _axis_angles(x0: np.ndarray, center: np.ndarray, attractor: np.ndarray) -> np.ndarray:
    """Angle at the obstacle centre between x0 − x̄ and x̄ − x* (0: on the line behind the obstacle)."""
    a = x0 - center
    b = center - attractor
    nb = np.linalg.norm(b)
    if nb == 0:
        return np.full(len(x0), 180.0)
    cos = (a @ b) / np.maximum(np.linalg.norm(a, axis=1) * nb, 1e-300)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def build_starts(settings: StartSettings, obstacle: Obstacle, attractor: np.ndarray, seed: int,
                 demo_starts: np.ndarray | None = None) -> Starts:
    """Seeded initial states (see :class:`~geods_cli.obstacles.settings.StartSettings`)."""
    rng = np.random.default_rng(seed)
    center = obstacle.center.numpy()
    attractor = np.asarray(attractor, dtype=np.float64)
    dim = center.size
    if settings.kind == "ring":
        if dim < 2:
            raise ConfigError("ring starts need a chart of dimension ≥ 2")
        n = max(settings.count, 1)
        away = center[:2] - attractor[:2]
        base = math.atan2(away[1], away[0]) if np.linalg.norm(away) > 0 else math.pi
        edges = np.linspace(-settings.half_angle, settings.half_angle, n + 1)
        ang = edges[:-1] + rng.uniform(0.0, 1.0, n) * np.diff(edges)
        th = base + np.radians(ang)
        x0 = np.repeat(center[None, :], n, 0)
        x0[:, 0] += settings.radius * np.cos(th)
        x0[:, 1] += settings.radius * np.sin(th)
    elif settings.kind == "grid":
        lo = np.asarray(settings.lower, dtype=np.float64)
        hi = np.asarray(settings.upper, dtype=np.float64)
        if lo.size != dim or hi.size != dim:
            raise ConfigError(f"starts.lower/upper must have {dim} values")
        per = max(1, math.ceil(settings.count ** (1.0 / dim)))
        axes = [np.linspace(lo[i], hi[i], per) for i in range(dim)]
        x0 = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, dim)
        inside = obstacle.clearance(torch.as_tensor(x0)).numpy() <= 0
        x0 = x0[~inside][: settings.count]
    elif settings.kind == "demos":
        if demo_starts is None or len(demo_starts) == 0:
            raise ConfigError("starts.kind=demos needs a trained field with test demonstrations")
        count = settings.count if settings.count > 0 else len(demo_starts)
        idx = np.arange(count) % len(demo_starts)
        x0 = np.asarray(demo_starts, dtype=np.float64)[idx].copy()
        extra = np.arange(count) >= len(demo_starts)
        if settings.jitter > 0:
            x0[extra] += rng.normal(0.0, settings.jitter, size=(int(extra.sum()), dim))
    else:  # list
        if not settings.points:
            raise ConfigError("starts.kind=list needs starts.points")
        x0 = np.asarray(settings.points, dtype=np.float64)
        if x0.ndim != 2 or x0.shape[1] != dim:
            raise ConfigError(f"starts.points must be a list of {dim}-D points")
    if len(x0) == 0:
        raise ConfigError("no initial state is left outside the obstacle; widen starts.lower/upper")
    to_att = attractor - x0
    norm = np.linalg.norm(to_att, axis=1, keepdims=True)
    v0 = settings.speed * to_att / np.maximum(norm, 1e-300)
    return Starts(torch.as_tensor(x0), torch.as_tensor(v0), torch.as_tensor(_axis_angles(x0, center, attractor)))
