"""Figures of trained systems and runs (matplotlib, headless). Each figure is saved as PNG + PDF."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from geods_cli.dynamics.systems import ManifoldDS  # noqa: E402


def save(fig, folder: Path, name: str) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"{name}.png", folder / f"{name}.pdf"]
    fig.savefig(paths[0], dpi=130, bbox_inches="tight")
    fig.savefig(paths[1], bbox_inches="tight")
    plt.close(fig)
    return paths


def _bounds(arrays, margin=0.15):
    pts = np.concatenate([np.asarray(a).reshape(-1, np.asarray(a).shape[-1]) for a in arrays])
    lo, hi = pts.min(0), pts.max(0)
    pad = margin * (hi - lo).max() + 1e-9
    return lo - pad, hi + pad


def _grid(lo, hi, n):
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    return gx, gy, np.stack([gx.ravel(), gy.ravel()], -1)


def _t(a):
    return torch.as_tensor(np.asarray(a), dtype=torch.float64)


def label_axes(ax, units: str, dims: int = 2) -> None:
    """Axis labels ``x1``, ``x2`` (and ``x3`` on a 3-D axis) with the data's units."""
    unit = f" ({units})" if units else ""
    setters = ([ax.set_xlabel, ax.set_ylabel] + ([ax.set_zlabel] if dims >= 3 else []))[:dims]
    for i, set_label in enumerate(setters, start=1):
        set_label(f"x{i}{unit}")


def demonstrations_and_rollouts(ax, train, test, rollouts: np.ndarray, attractor, dims: int = 2,
                                extra: list | None = None) -> None:
    """The train (blue) and test (green) demonstrations, the DS rollouts from the test starts (red,
    dashed) and x* on ``ax`` (their first ``dims`` coordinates), labelled in the data's units, with
    a legend; ``extra``: more legend handles (e.g. the streamlines)."""
    for tr in train.trajectories:
        ax.plot(*tr.x[:, :dims].T, color="tab:blue", lw=1.5, alpha=0.8)
    for tr in test.trajectories:
        ax.plot(*tr.x[:, :dims].T, color="tab:green", lw=1.5, alpha=0.8)
    for i in range(rollouts.shape[1]):
        ax.plot(*rollouts[:, i, :dims].T, color="tab:red", lw=1.2, ls="--")
    ax.scatter(*np.asarray(attractor)[:dims], marker="*", s=160, c="k", zorder=5)
    handles = [Line2D([], [], color="tab:blue", lw=1.5, label=f"train demonstrations ({len(train)})"),
               Line2D([], [], color="tab:green", lw=1.5, label=f"test demonstrations ({len(test)})"),
               Line2D([], [], color="tab:red", lw=1.2, ls="--", label="DS rollouts from the test starts"),
               Line2D([], [], color="k", marker="*", ms=11, ls="", label="attractor x*")] + list(extra or [])
    ax.legend(handles=handles, fontsize=7, loc="best", framealpha=0.85)
    label_axes(ax, train.units, dims)


def loss_curve(history: dict, folder: Path) -> list[Path]:
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.semilogy(np.arange(1, len(history["loss"]) + 1), history["loss"], lw=1)
    ax.set_xlabel("epoch")
    ax.set_ylabel("training loss (MSE)")
    ax2 = ax.twinx()
    ax2.semilogy(np.arange(1, len(history["lr"]) + 1), history["lr"], color="tab:orange", lw=0.8, alpha=0.7)
    ax2.set_ylabel("learning rate", color="tab:orange")
    ax.set_title("training")
    return save(fig, folder, "loss")


def demonstrations(ds, folder: Path, name: str = "demonstrations") -> list[Path]:
    d = ds.dim
    fig = plt.figure(figsize=(5, 4.5))
    ax = fig.add_subplot(111, projection="3d" if d == 3 else None)
    for tr in ds.trajectories:
        ax.plot(*tr.x[:, : min(d, 3)].T, lw=1.2)
    ax.scatter(*np.asarray(ds.attractor)[: min(d, 3)], marker="*", s=120, c="k", zorder=5, label="attractor x*")
    ax.legend(fontsize=8, loc="best")
    label_axes(ax, ds.units, min(d, 3))
    ax.set_title(f"{ds.name}: {len(ds.trajectories)} demonstrations")
    return save(fig, folder, name)


def model_figures(model, train, test, rollouts: np.ndarray, folder: Path, n: int = 25) -> list[Path]:
    """Streamlines, det G with metric ellipses, the embedded surface and potential isolines."""
    model = model.to(torch.float64).eval()
    att = model.attractor.numpy()
    demos = [t.x for t in train.trajectories] + [t.x for t in test.trajectories]
    if model.dim != 2:
        return _figures_3d(model, train, test, rollouts, folder)
    lo, hi = _bounds(demos + [rollouts.reshape(-1, 2)])
    gx, gy, pts = _grid(lo, hi, n)
    out: list[Path] = []
    with torch.no_grad():
        if model.order == 1:
            field = model(_t(pts)).numpy()
            label = "velocity field"
        else:
            field = model(_t(pts), torch.zeros(len(pts), 2, dtype=torch.float64)).numpy()
            label = "acceleration at rest"
    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.streamplot(gx, gy, field[:, 0].reshape(gx.shape), field[:, 1].reshape(gx.shape), color="0.6", density=1.2, linewidth=0.7)
    demonstrations_and_rollouts(ax, train, test, rollouts, att,
                                extra=[Line2D([], [], color="0.6", lw=0.7, label=f"streamlines of the {label}")])
    ax.set_title(f"{train.name}: {label} of the learned DS", fontsize=9)
    ax.set_xlim(lo[0], hi[0]), ax.set_ylim(lo[1], hi[1])
    out += save(fig, folder, "streamlines")

    if isinstance(model, ManifoldDS):
        with torch.no_grad():
            det = model.metric_det(_t(pts)).numpy().reshape(gx.shape)
            psi = model.psi(_t(pts)).numpy()[:, 0].reshape(gx.shape)
            sel = _grid(lo, hi, 7)[2]
            gsel = model.metric(_t(sel)).numpy()
        fig, ax = plt.subplots(figsize=(5.5, 5))
        im = ax.pcolormesh(gx, gy, det, shading="auto", cmap="viridis")
        fig.colorbar(im, ax=ax, label="det G")
        scale = 0.06 * (hi - lo).max()
        for p, g in zip(sel, gsel):
            w, vecs = np.linalg.eigh(np.linalg.inv(g))  # unit ball of the metric: xᵀGx = 1
            ang = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
            ax.add_patch(Ellipse(p, 2 * scale * np.sqrt(w[1]), 2 * scale * np.sqrt(w[0]), angle=ang, fill=False, color="w", lw=1))
        for tr in train.trajectories:
            ax.plot(*tr.x.T, color="w", lw=0.8, alpha=0.6)
        label_axes(ax, train.units)
        ax.set_title("metric determinant and metric ellipses (xᵀGx = const)", fontsize=9)
        out += save(fig, folder, "metric")

        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(111, projection="3d")
        ax.plot_surface(gx, gy, psi, cmap="coolwarm", alpha=0.75, linewidth=0)
        with torch.no_grad():
            for tr in train.trajectories:
                ax.plot(tr.x[:, 0], tr.x[:, 1], model.psi(_t(tr.x)).numpy()[:, 0], color="k", lw=1.2)
        label_axes(ax, train.units)
        ax.set_zlabel("ψ")
        ax.set_title("embedded surface Ψ(x) = [x, ψ(x)] with the demonstrations", fontsize=9)
        out += save(fig, folder, "surface")

        with torch.no_grad():
            pot = model.potential(_t(pts)).numpy().reshape(gx.shape)
        fig, ax = plt.subplots(figsize=(5.5, 5))
        cs = ax.contour(gx, gy, pot, levels=15, cmap="magma")
        ax.clabel(cs, fontsize=6)
        ax.contourf(gx, gy, psi, levels=30, cmap="coolwarm", alpha=0.35)
        for tr in train.trajectories:
            ax.plot(*tr.x.T, color="tab:blue", lw=1)
        ax.scatter(*att, marker="*", s=160, c="k", zorder=5)
        label_axes(ax, train.units)
        ax.set_title("potential isolines φ = ½(x−x*)ᵀK(x−x*) over ψ (shaded)", fontsize=9)
        out += save(fig, folder, "potential")
    return out


def _figures_3d(model, train, test, rollouts, folder: Path) -> list[Path]:
    fig = plt.figure(figsize=(6, 5))
    dims = min(model.dim, 3)
    ax = fig.add_subplot(111, projection="3d" if dims == 3 else None)
    demonstrations_and_rollouts(ax, train, test, rollouts, model.attractor.numpy(), dims)
    ax.set_title(f"{train.name}: the learned DS's rollouts" + (f" (first {dims} of {model.dim} coordinates)"
                                                               if model.dim > dims else ""), fontsize=9)
    return save(fig, folder, "streamlines")
