"""The LASA figures (PNG + PDF through :func:`geods_cli.plots.save`): per shape, one panel per
method with the field's streamlines (first order) or the grid rollouts (second order), the
demonstrations and the stability grid's outcome; per method, all shapes as small multiples.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from geods_cli.report import fmt
from geods_cli.tables.builders import METHOD_LABEL
from geods_cli.tables.records import JobRecord, stability_file

__all__ = ["overview", "streamlines", "write_figures"]


def _plt():
    from geods_cli.plots import plt, save

    return plt, save


def write_figures(records: Sequence[JobRecord], shapes: Sequence[str], methods: Sequence[str], rep: int,
                  out: Path) -> list[Path]:
    """A streamline figure per shape and an overview per method (for repetition ``rep``)."""
    from geods_cli import runs

    chosen = {(r.row, r.method): r for r in records if r.rep == rep and r.status == "done"}
    paths: list[Path] = []
    per_method: dict[str, list] = {m: [] for m in methods}
    cache: dict = {}
    for shape in shapes:
        panels = []
        for m in methods:
            r = chosen.get((shape, m))
            if r is None:
                panels.append((m, None, None, None, ""))
                per_method[m].append((shape, None, None, None))
                continue
            loaded = runs.load_run(r.train_run)
            grid = stability_file(r)
            p = f = None
            if grid.is_file():
                z = np.load(grid)
                p, f = z["paths"], z["failed"]
            k = r.info.get("length_scale") or 1.0
            unstable = "/".join(str(r.stability.get(f"stability_{n}", "—")) for n in ("failed", "starts"))
            title = f"{METHOD_LABEL.get(m, m)}: DTWD {fmt((r.value('dtwd_paper_code') or float('nan')) / k)} mm, unstable {unstable}"
            panels.append((m, loaded, p, f, title))
            per_method[m].append((shape, loaded, p, f))
            cache[(shape, m)] = k
        scale = next((cache[(shape, m)] for m in methods if (shape, m) in cache), 1.0)
        paths += streamlines(shape, panels, out, scale=scale)
    for m in methods:
        ks = [cache[(s, m)] for s in shapes if (s, m) in cache]
        paths += overview(per_method[m], out, m, scale=ks[0] if ks else 1.0)
    return paths


def _panel(ax, loaded, paths: np.ndarray | None, failed: np.ndarray | None, title: str, scale: float, n: int = 30) -> None:
    import torch

    from geods_cli.plots import _bounds, _grid

    model = loaded.model.to(torch.float64).eval()
    demos = [t.x for t in loaded.train.trajectories] + [t.x for t in loaded.test.trajectories]
    lo, hi = _bounds(demos, margin=0.2)
    if model.order == 1:
        gx, gy, pts = _grid(lo, hi, n)
        with torch.no_grad():
            f = model(torch.as_tensor(pts)).numpy()
        ok = np.isfinite(f).all(-1)
        f[~ok] = 0.0
        ax.streamplot(gx / scale, gy / scale, f[:, 0].reshape(gx.shape), f[:, 1].reshape(gx.shape), color="0.65",
                      density=1.0, linewidth=0.6, arrowsize=0.7)
    if paths is not None:
        for i in range(paths.shape[1]):
            bad = failed is not None and bool(failed[i])
            ax.plot(paths[:, i, 0] / scale, paths[:, i, 1] / scale, color="tab:red" if bad else "0.35",
                    lw=0.9 if bad else 0.4, alpha=0.9 if bad else 0.5, zorder=2)
        ax.scatter(paths[0, :, 0] / scale, paths[0, :, 1] / scale, s=3, c="0.3", zorder=3)
    for tr in loaded.train.trajectories:
        ax.plot(*(tr.x.T / scale), color="tab:blue", lw=1.4, zorder=4)
    for tr in loaded.test.trajectories:
        ax.plot(*(tr.x.T / scale), color="tab:green", lw=1.4, zorder=4)
    att = loaded.attractor / scale
    ax.scatter(*att, marker="*", s=120, c="k", zorder=6)
    pad_lo, pad_hi = lo, hi
    if paths is not None:
        p0 = paths[0]
        pad_lo, pad_hi = np.minimum(lo, p0.min(0)), np.maximum(hi, p0.max(0))
    ax.set_xlim(pad_lo[0] / scale, pad_hi[0] / scale)
    ax.set_ylim(pad_lo[1] / scale, pad_hi[1] / scale)
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(title, fontsize=8)


def streamlines(shape: str, panels: Sequence[tuple[str, object, np.ndarray | None, np.ndarray | None, str]],
                folder: Path, scale: float = 1.0) -> list[Path]:
    """One figure for ``shape``: a panel per (method, loaded run, grid paths, failed mask, title).

    Positions are divided by ``scale`` (training units → mm)."""
    plt, save = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.2), squeeze=False)
    for ax, (method, loaded, paths, failed, title) in zip(axes[0], panels):
        if loaded is None:
            ax.set_title(f"{METHOD_LABEL.get(method, method)}: no finished run", fontsize=8)
            ax.axis("off")
            continue
        _panel(ax, loaded, paths, failed, title, scale)
    fig.suptitle(f"LASA {shape}: train (blue), test (green), grid rollouts (grey; red: not converged)", fontsize=9)
    return save(fig, Path(folder), shape)


def overview(items: Sequence[tuple[str, object, np.ndarray | None, np.ndarray | None]], folder: Path, method: str,
             scale: float = 1.0) -> list[Path]:
    """All shapes of one method as small multiples."""
    plt, save = _plt()
    n = len(items)
    cols = min(6, max(n, 1))
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(2.6 * cols, 2.6 * nrows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (shape, loaded, paths, failed) in zip(axes.ravel(), items):
        if loaded is None:
            continue
        ax.axis("on")
        _panel(ax, loaded, paths, failed, shape, scale, n=20)
        ax.set_xticks([]), ax.set_yticks([])
    fig.suptitle(f"LASA, {METHOD_LABEL.get(method, method)} ({method})", fontsize=10)
    return save(fig, Path(folder), f"overview_{method}")
