"""Figures of an obstacle scenario, as in the paper (2-D charts only), each as PNG and PDF.

* ``field``     streamlines of the modified field (first order: ẋ = f(x); second order: the
  acceleration from rest f(x, 0), the paper's convention), the obstacle discs, the rollouts with
  the obstacle (solid) and without it (dashed);
* ``metric``    det G of the deformed manifold (every velocity gate open) with the ellipses of
  the eigen-decomposition of G at a coarse grid;
* ``surface``   the embedded surface (x1, x2, f_1(x)) of the deformed embedding;
* ``ellipses``  along one streamline: ellipses of G⁻¹ and, for second-order motions, of the
  Christoffel matrix C^k_j = Γ^k_ij ẋ^i (real parts of its eigen-decomposition).

matplotlib is imported here only (the Agg backend), so the rest of the package stays light.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from geods_cli.dynamics.modifiers import manifold_of
from geods_cli.geometry import closed_form as gm

__all__ = ["scenario_figures"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _extent(sc, ro) -> tuple[np.ndarray, np.ndarray]:
    s = sc.settings.plots
    if s.lower is not None and s.upper is not None:
        return np.asarray(s.lower, float), np.asarray(s.upper, float)
    pts = np.concatenate([
        ro.x.reshape(-1, 2).numpy(), sc.obstacle.centres.numpy(),
        sc.field.system.attractor.detach().numpy()[None, :],
    ])
    lo, hi = np.percentile(pts, 0.5, axis=0), np.percentile(pts, 99.5, axis=0)
    lo = np.minimum(lo, pts[-1]) - 0.1 * (hi - lo).max()
    hi = np.maximum(hi, pts[-1]) + 0.1 * (hi - lo).max()
    c, half = 0.5 * (lo + hi), 0.5 * (hi - lo).max()
    return c - half, c + half


def _grid(lo, hi, n):
    xs, ys = np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    return xs, ys, torch.as_tensor(np.stack([gx.ravel(), gy.ravel()], 1), dtype=torch.float64)


def _draw_obstacle(ax, sc, **kw):
    plt = _plt()
    for c, r in zip(sc.obstacle.centres.numpy(), sc.obstacle.radii.numpy()):
        ax.add_patch(plt.Circle(c[:2], r, color="0.35", alpha=0.45, lw=0, **kw))


def _save(fig, out: Path, name: str, formats) -> list[str]:
    paths = []
    for fmt in formats:
        p = out / f"{name}.{fmt}"
        fig.savefig(p, dpi=150, bbox_inches="tight")
        paths.append(str(p))
    _plt().close(fig)
    return paths


def _ellipse(ax, centre, mat, scale, **kw):
    w, v = np.linalg.eig(mat)
    w, v = np.real(w), np.real(v)
    m = np.abs(w).max()
    if not np.isfinite(m) or m == 0:
        return
    t = np.linspace(0, 2 * np.pi, 60)
    pts = (v * (w / m)) @ np.stack([np.cos(t), np.sin(t)])
    ax.plot(centre[0] + scale * pts[0], centre[1] + scale * pts[1], **kw)


@torch.no_grad()
def scenario_figures(sc, ro, ro_free, out: Path) -> list[str]:
    """Write the scenario's figures into ``out``; returns the file paths."""
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    s = sc.settings
    fmts = s.plots.formats
    lo, hi = _extent(sc, ro)
    n = s.plots.resolution
    xs, ys, grid = _grid(lo, hi, n)
    system = sc.system
    man = manifold_of(system)
    att = sc.field.system.attractor.detach().numpy()
    written: list[str] = []

    # field + rollouts ------------------------------------------------------------------
    fig, ax = plt.subplots(figsize=(5.2, 5))
    field = system(grid) if system.order == 1 else system(grid, torch.zeros_like(grid))
    f = field.numpy().reshape(n, n, 2)
    speed = np.linalg.norm(f, axis=-1)
    ax.streamplot(xs, ys, f[..., 0], f[..., 1], color=np.log10(speed + 1e-12), cmap="viridis", density=1.2,
                  linewidth=0.6, arrowsize=0.6)
    _draw_obstacle(ax, sc)
    x, xf = ro.x.numpy(), ro_free.x.numpy()
    for b in range(x.shape[1]):
        ax.plot(xf[:, b, 0], xf[:, b, 1], color="0.6", lw=0.5, ls="--")
        ax.plot(x[:, b, 0], x[:, b, 1], color="C3" if sc.included[b] else "C1", lw=0.8)
        ax.plot(x[-1, b, 0], x[-1, b, 1], "k.", ms=2)
    ax.plot(att[0], att[1], "k*", ms=9)
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal", xlabel="$x^1$", ylabel="$x^2$",
           title=f"{s.name}: {s.motion}, {s.method}")
    written += _save(fig, out, "field", fmts)

    # det G + metric ellipses -------------------------------------------------------------
    jet = man.embedding.jet(grid)
    det = gm.metric_det(jet.grad).numpy().reshape(n, n)
    fig, ax = plt.subplots(figsize=(5.6, 5))
    im = ax.pcolormesh(xs, ys, np.log10(det), cmap="magma", shading="auto")
    fig.colorbar(im, ax=ax, label=r"$\log_{10}\det G$")
    coarse_n = 12
    cxs, cys, coarse = _grid(lo, hi, coarse_n)
    g = gm.metric(man.embedding.jet(coarse).grad).numpy()
    step = (hi - lo).max() / coarse_n * 0.4
    for p, m in zip(coarse.numpy(), g):
        _ellipse(ax, p, m, step, color="w", lw=0.6)
    _draw_obstacle(ax, sc, fill=False)
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal", xlabel="$x^1$", ylabel="$x^2$",
           title="metric determinant and ellipses of G")
    written += _save(fig, out, "metric", fmts)

    # embedded surface ----------------------------------------------------------------------
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    z = man.embedding(grid)[:, 0].numpy().reshape(n, n)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    ax.plot_surface(gx, gy, z, cmap="viridis", linewidth=0, antialiased=True, alpha=0.85)
    zt = man.embedding(ro.x[:, 0].to(torch.float64))[:, 0].numpy() if x.shape[1] else None
    if zt is not None:
        ax.plot(x[:, 0, 0], x[:, 0, 1], zt, color="C3", lw=1.2)
    ax.set(xlabel="$y^1$", ylabel="$y^2$", zlabel="$y^3$", title="deformed embedding")
    written += _save(fig, out, "surface", fmts)

    # ellipses along one streamline -----------------------------------------------------------
    b = int(np.flatnonzero(sc.included)[0])
    idx = np.linspace(0, x.shape[0] - 1, 25).astype(int)
    pts = ro.x[idx, b].to(torch.float64)
    vel = ro.v[idx, b].to(torch.float64)
    fig, ax = plt.subplots(figsize=(5.2, 5))
    _draw_obstacle(ax, sc)
    ax.plot(x[:, b, 0], x[:, b, 1], color="k", lw=0.8)
    ginv = gm.inverse_metric(man.embedding.jet(pts).grad).numpy()
    scale = (hi - lo).max() / 40
    for p, m in zip(pts.numpy(), ginv):
        _ellipse(ax, p, m, scale, color="C0", lw=0.7, ls="--")
    if system.order == 2:
        def f1(p):
            return man.embedding(p[None])[0]

        with torch.enable_grad():
            hess = torch.func.vmap(torch.func.hessian(f1))(pts)
        grad = man.embedding.jet(pts).grad
        gamma = gm.christoffel_symbols(grad, hess)  # [b, k, i, j]
        cmat = torch.einsum("bkij,bi->bkj", gamma, vel).numpy()
        for p, m in zip(pts.numpy(), cmat):
            _ellipse(ax, p, m, scale, color="C3", lw=0.7)
    ax.plot(att[0], att[1], "k*", ms=9)
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal", xlabel="$x^1$", ylabel="$x^2$",
           title="G⁻¹ (dashed)" + (" and Christoffel (solid)" if system.order == 2 else "") + " along a streamline")
    written += _save(fig, out, "ellipses", fmts)
    return written
