"""Figures of simulated episodes (matplotlib, Agg backend; PNG + PDF)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from geods_cli.robot.model import PandaModel
    from geods_cli.robot.episode import Episode
    from geods_cli.robot.settings import SimulateSettings

__all__ = ["write_figures"]


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path.with_suffix(".png"), dpi=120, bbox_inches="tight")
    fig.savefig(path.with_suffix(".pdf"), bbox_inches="tight")


def write_figures(folder: Path, episodes: list["Episode"], nominals: list["Episode | None"],
                  metrics: dict, settings: "SimulateSettings", model: "PandaModel") -> list[Path]:
    """Write ``paths3d``, ``joints`` and ``tick_hist`` (.png/.pdf) into ``folder``.

    Returns the written stems.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    folder = Path(folder)
    written = []
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    # 3-D executed paths vs demonstrations
    fig = plt.figure(figsize=(6.5, 5.5))
    ax = fig.add_subplot(111, projection="3d")
    for i, (ep, nom) in enumerate(zip(episodes, nominals)):
        c = colors[i % len(colors)]
        ref = ep.reference
        ax.scatter(ref[::10, 0], ref[::10, 1], ref[::10, 2], s=6, color=c, alpha=0.35)
        sl = ep.learned
        ax.plot(*ep.p[: ep.switch or len(ep.t)].T, color=c, lw=0.8, ls=":")
        ax.plot(*ep.p[sl].T, color=c, lw=1.6, label=ep.name)
        if nom is not None:
            ax.plot(*nom.p[nom.learned].T, color=c, lw=0.8, ls="--")
        if ep.push_window is not None:
            i0, i1 = ep.push_window
            ax.plot(*ep.p[i0:i1].T, color="k", lw=3)
    o = episodes[0].origin
    ax.scatter([o[0]], [o[1]], [o[2]], marker="*", s=150, color="gold", edgecolors="k",
               label="attractor")
    if settings.obstacle.enabled:
        c = o + np.asarray(settings.obstacle.center)
        u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
        r = settings.obstacle.radius
        ax.plot_wireframe(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                          c[2] + r * np.cos(v), color="r", lw=0.4)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{metrics.get('controller', '')}: DTWD {metrics.get('dtwd', float('nan')):.2f}"
                 " (dots: demonstrations, lines: executed)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    _save(fig, folder / "paths3d")
    plt.close(fig)
    written.append(folder / "paths3d")

    # joint trajectories (normalised to the position limits)
    lim = model.limits
    fig, axes = plt.subplots(len(episodes), 2, figsize=(10, 2.4 * len(episodes)), squeeze=False)
    for row, ep in enumerate(episodes):
        qn = (ep.q - lim.lower) / (lim.upper - lim.lower)
        vn = ep.dq / lim.velocity
        for j in range(7):
            axes[row, 0].plot(ep.t, qn[:, j], lw=0.8, label=f"q{j + 1}")
            axes[row, 1].plot(ep.t, vn[:, j], lw=0.8)
        for a in axes[row]:
            if ep.switch is not None:
                a.axvline(ep.t[min(ep.switch, len(ep.t) - 1)], color="k", lw=0.5, ls="--")
        axes[row, 0].set_ylim(-0.05, 1.05)
        axes[row, 1].set_ylim(-1.05, 1.05)
        axes[row, 0].set_ylabel(f"{ep.name}\n(q − q⁻)/(q⁺ − q⁻)", fontsize=8)
        axes[row, 1].set_ylabel("q̇ / q̇⁺", fontsize=8)
    axes[0, 0].legend(fontsize=6, ncol=7, loc="upper center")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.tight_layout()
    _save(fig, folder / "joints")
    plt.close(fig)
    written.append(folder / "joints")

    # per-tick compute time
    ticks = np.concatenate([ep.tick_s for ep in episodes]) * 1e6
    fig, ax = plt.subplots(figsize=(6, 3.5))
    total = ticks.sum(1)
    hi = np.percentile(total, 99.5)
    bins = np.linspace(0, max(hi, 1.0), 80)
    for j, name in enumerate(("dynamics", "ds", "solve")):
        ax.hist(np.clip(ticks[:, j], 0, hi), bins=bins, histtype="step", label=name)
    ax.hist(np.clip(total, 0, hi), bins=bins, histtype="step", color="k", lw=1.5, label="total")
    ax.axvline(metrics["tick_median_us"], color="k", ls="--", lw=0.8)
    ax.set_xlabel("µs per control tick")
    ax.set_ylabel("ticks")
    ax.set_title(f"median {metrics['tick_median_us']:.0f} µs, p99 {metrics['tick_p99_us']:.0f} µs",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, folder / "tick_hist")
    plt.close(fig)
    written.append(folder / "tick_hist")
    return written
