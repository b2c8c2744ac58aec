"""Figures of the tables (PNG + PDF through :func:`geods_cli.plots.save`).

* :func:`evaluation_bars` — grouped DTWD (or any metric) bars per row, one group per row a–f,
  one bar per method with its std, the published mean ± std as black markers;
* :func:`ablation_heatmaps` — our training / test MSE and the published MSE over layers × width;
* :func:`lasa_streamlines` — per shape, one panel per method: the field's streamlines (first
  order) or grid rollouts (second order), the demonstrations and the stability-grid outcome.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from geods_cli.tables import published as P
from geods_cli.tables.builders import METHOD_LABEL

__all__ = ["evaluation_bars", "ablation_heatmaps", "lasa_streamlines", "lasa_overview"]

COLORS = {"euclideanizing_flow": "tab:gray", "first_order": "tab:blue", "second_order": "tab:orange",
          "second_order_euclidean": "tab:green", "euclideanizing_flow_rana": "tab:brown",
          "second_order_dd": "tab:purple", "first_order_sf": "tab:cyan"}


def _plt():
    from geods_cli.plots import plt, save

    return plt, save


def evaluation_bars(rows: Sequence[Mapping], folder: Path, metric: str = "dtwd",
                    conventions: Sequence[str] = ("paper_code", "paper_text"), name: str | None = None) -> list[Path]:
    """Grouped bars of ``metric`` per row from the evaluation table's CSV rows."""
    plt, save = _plt()
    sel = [r for r in rows if r["metric"] == metric]
    row_labels = list(dict.fromkeys(r["row"] for r in sel))
    methods = list(dict.fromkeys(r["method"] for r in sel))
    fig, axes = plt.subplots(1, len(conventions), figsize=(6.5 * len(conventions), 4), squeeze=False)
    width = 0.8 / max(len(methods), 1)
    for ax, conv in zip(axes[0], conventions):
        for j, m in enumerate(methods):
            xs, ys, es, marks = [], [], [], []
            for i, row in enumerate(row_labels):
                r = next((q for q in sel if q["row"] == row and q["method"] == m and q["convention"] == conv), None)
                if r is None or r["mean"] is None:
                    continue
                xs.append(i + (j - (len(methods) - 1) / 2) * width)
                ys.append(r["mean"])
                es.append(r["std"] or 0.0)
                marks.append(("†" * bool(r.get("recovered"))) + ("‡" * bool(r.get("excluded"))))
                if conv == P.PUBLISHED_CONVENTION and r.get("published") not in ("", None):
                    pub = r["published"]
                    if isinstance(pub, str) and pub.startswith(">"):
                        ax.annotate("", xy=(xs[-1], float(pub[1:]) * 1.6), xytext=(xs[-1], float(pub[1:])),
                                    arrowprops=dict(arrowstyle="->", color="k", lw=1))
                    else:
                        ax.errorbar(xs[-1], float(pub), yerr=r.get("published_std") or 0.0, fmt="D", color="k", ms=4,
                                    capsize=2, lw=1, zorder=5)
            if xs:
                lo = [min(e, 0.95 * y) for y, e in zip(ys, es)]  # keep the log axis positive
                ax.bar(xs, ys, width=width, yerr=[lo, es], color=COLORS.get(m, None), label=METHOD_LABEL.get(m, m),
                       capsize=2, alpha=0.9)
                for x, y, mk in zip(xs, ys, marks):
                    if mk:
                        ax.text(x, y * 1.15, mk, ha="center", fontsize=8, color="tab:red")
        ax.set_xticks(range(len(row_labels)), row_labels)
        ax.set_yscale("log")
        ax.set_xlabel("row (dataset)")
        ax.set_ylabel(f"{metric.upper()} ({conv})")
        title = f"{metric.upper()} per row, {conv}"
        if conv == P.PUBLISHED_CONVENTION:
            title += "; ◆ published (arrow: >10)"
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=8)
    return save(fig, Path(folder), name or f"evaluation_{metric}")


def ablation_heatmaps(rows: Sequence[Mapping], folder: Path, layers=P.ABLATION_LAYERS, widths=P.ABLATION_WIDTHS,
                      name: str = "ablation") -> list[Path]:
    """Heat maps of mean MSE (×1e-3, log colour) over layers × width: ours (train, test), paper."""
    plt, save = _plt()
    from matplotlib.colors import LogNorm

    def grid(metric, key="mean"):
        g = np.full((len(layers), len(widths)), np.nan)
        for r in rows:
            if r["metric"] == metric and r["layers"] in layers and r["width"] in widths and r.get(key) is not None:
                g[list(layers).index(r["layers"]), list(widths).index(r["width"])] = float(r[key]) / P.ABLATION_UNIT
        return g

    panels = [("ours: training MSE", grid("final_loss")), ("ours: test MSE", grid("test_mse")),
              ("paper (appendix)", grid("final_loss", "published"))]
    vals = np.concatenate([g[np.isfinite(g) & (g > 0)] for _, g in panels]) if panels else np.array([1.0])
    norm = LogNorm(vmin=max(vals.min(), 1e-6), vmax=vals.max()) if vals.size else None
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))
    for ax, (title, g) in zip(axes, panels):
        im = ax.imshow(np.where(g > 0, g, np.nan), norm=norm, cmap="viridis", origin="upper")
        for i in range(len(layers)):
            for j in range(len(widths)):
                if np.isfinite(g[i, j]):
                    ax.text(j, i, f"{g[i, j]:.2g}", ha="center", va="center", fontsize=7, color="w")
        ax.set_xticks(range(len(widths)), [str(w) for w in widths])
        ax.set_yticks(range(len(layers)), [str(l) for l in layers])
        ax.set_xlabel("neurons per layer")
        ax.set_ylabel("layers")
        ax.set_title(title + " (×1e-3)", fontsize=9)
    fig.colorbar(im, ax=list(axes), shrink=0.8, label="MSE ×1e-3")
    return save(fig, Path(folder), name)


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


def lasa_streamlines(shape: str, panels: Sequence[tuple[str, object, np.ndarray | None, np.ndarray | None, str]],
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


def lasa_overview(items: Sequence[tuple[str, object, np.ndarray | None, np.ndarray | None]], folder: Path, method: str,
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
