"""Where along the rollout an arm row's DTWD comes from (docs/reproduction.md, "Every split", row b).

For the first ``N`` jobs of an every-split table run (``evaluation.splits=exhaustive``), re-runs each
test trajectory's DTWD rollout (20 s at dt 0.01 from the test start, as ``geods evaluate`` does) and
reports, per test trajectory: the DTWD (``paper_code``), the number of aligned pairs, the share of the
summed squared distances carried by pairs whose rollout point is within ``near`` of x*, and the time
the rollout enters the ball of radius ``ball`` around x* (against the demonstration's duration).

Usage, from the repository root:

    .venv/bin/python docs/analysis/arm_rollout_tail.py runs/tables/<stamp>_<name> ROW [N]
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

from geods_cli.metrics import _dtw_path


def tail_share(rollout: np.ndarray, demo: np.ndarray, attractor: np.ndarray, dt: float,
               near: float = 0.05, ball: float = 0.02) -> dict:
    """DTWD of ``rollout`` (T, d) against ``demo`` (S, d), its pair count, the share of the summed squares
    on pairs whose rollout point lies within ``near`` of ``attractor``, and when the rollout enters ``ball``."""
    path, cost = _dtw_path(rollout, demo)
    idx = np.asarray(path)
    sq = ((rollout[idx[:, 0]] - demo[idx[:, 1]]) ** 2).sum(-1)
    close = np.linalg.norm(rollout[idx[:, 0]] - attractor, axis=-1) < near
    inside = np.flatnonzero(np.linalg.norm(rollout - attractor, axis=-1) < ball)
    return {"dtwd": float(cost), "pairs": len(idx), "near_share": float(sq[close].sum() / sq.sum()) if sq.sum() else 0.0,
            "enters_ball_s": float(inside[0] * dt) if len(inside) else float("inf")}


def main(argv: list[str]) -> None:
    import torch

    from geods_cli import load
    from geods_cli.evaluation import streamlines

    table, row, n = Path(argv[0]), argv[1], int(argv[2]) if len(argv) > 2 else 6
    jobs = sorted((r for r in csv.DictReader(open(table / "jobs.csv")) if r["row"] == row and r["status"] == "done"),
                  key=lambda r: int(r["rep"]))[:n]
    if not jobs:
        raise SystemExit(f"{table}/jobs.csv has no finished job of row {row}")
    torch.set_num_threads(1)
    print("| rep | test trajectory | DTWD | pairs | share within 0.05 of x* | enters 0.02 ball (s) | demo (s) |")
    print("|---|---|---|---|---|---|---|")
    for r in jobs:
        run = load(r["train_run"])
        starts = np.stack([t.x[0] for t in run.test.trajectories])
        paths = streamlines(run.model.double(), starts, 0.01, 20.0)
        for i, t in enumerate(run.test.trajectories):
            s = tail_share(paths[:, i], t.x, run.model.attractor.detach().numpy(), 0.01)
            print(f"| {r['rep']} | {t.name} | {s['dtwd']:.3f} | {s['pairs']} | {s['near_share']:.3f} | "
                  f"{s['enters_ball_s']:.1f} | {t.t[-1] - t.t[0]:.1f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
