"""Hook for the robot table (issue 5): simulate-run metrics in, robot table out.

``geods simulate`` (``geods_cli.robot``) writes one ``metrics.json`` per run with ``controller``,
``dtwd``, ``dtwd_std`` and ``rate_hz``. :func:`write_robot_table` puts them beside the paper's
real-robot DTWD and control rates and the DTW of the authors' stored simulation runs (DESIGN §4)::

    from geods_cli.tables.robot import write_robot_table, robot_table_from_runs
    write_robot_table([m_os, m_ik, m_id], "runs/tables/<stamp>")          # metrics dicts
    robot_table_from_runs(["runs/simulate/…_os", "runs/simulate/…_qp_id"], "runs/tables/<stamp>")
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

from geods_cli import runs
from geods_cli.tables.builders import Table, robot_table, write_table

__all__ = ["write_robot_table", "robot_table_from_runs"]


def write_robot_table(sim_metrics: Sequence[Mapping], out_dir: str | Path, figures: bool = True) -> Table:
    """Write ``robot.{md,tex,csv}`` (and ``figures/robot``) into ``out_dir``; returns the table."""
    table = robot_table(sim_metrics)
    write_table(table, Path(out_dir))
    if figures:
        _figure(table, Path(out_dir) / runs.FIGURES)
    return table


def robot_table_from_runs(run_dirs: Sequence[str | Path], out_dir: str | Path, figures: bool = True) -> Table:
    """:func:`write_robot_table` from simulate run directories (their ``metrics.json``)."""
    return write_robot_table([runs.read_metrics(Path(d)) for d in run_dirs], out_dir, figures)


def _figure(table: Table, folder: Path) -> None:
    import numpy as np

    from geods_cli.plots import plt, save

    rows = table.rows
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    series = [("dtwd", "dtwd_std", "ours (simulation)", "tab:orange"),
              ("published_sim", "published_sim_std", "authors' simulation runs", "tab:gray"),
              ("published_real", "published_real_std", "paper, real robot", "tab:blue")]
    w = 0.8 / len(series)
    for j, (k, ks, label, color) in enumerate(series):
        ys = [r.get(k) if r.get(k) is not None else np.nan for r in rows]
        es = [r.get(ks) or 0.0 for r in rows]
        ax.bar(x + (j - 1) * w, ys, width=w, yerr=es, label=label, color=color, capsize=2)
    ax.set_xticks(x, [r["controller"] for r in rows])
    ax.set_ylabel("DTWD [m]")
    ax.legend(fontsize=8)
    ax.set_title("Robot experiments: DTWD per controller", fontsize=9)
    save(fig, folder, "robot")
