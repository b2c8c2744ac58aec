"""Figures of the tables (PNG + PDF through :func:`geods_cli.plots.save`).

* :func:`evaluation_bars` — grouped DTWD (or any metric) bars per row, one group per row a–f,
  one bar per method with its std, the published mean ± std as black markers;
* :func:`ablation_heatmaps` — our training / test MSE and the published MSE over layers × width.

The LASA figures are :mod:`geods_cli.lasa.figures`'.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from geods_cli.tables import published as P
from geods_cli.tables.builders import METHOD_LABEL

__all__ = ["evaluation_bars", "ablation_heatmaps"]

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
