"""How much of each LASA shape's demonstrations climbs the first-order model's potential, against
how far our better deployed column is behind EF on DTWD (docs/reproduction.md, session 17).

A first-order model is a gradient flow of φ = ½(x − x*)ᵀK(x − x*) in the metric G of the learned
graph, so φ̇ = −∇φᵀG⁻¹∇φ ≤ 0 along its paths whatever ψ is: the arc length of the demonstrations
along which the learned φ rises is a part of them no first-order model of the method can follow
(EF's potential lives in its latent space and has no such constraint).

Usage, from the repository root, over a LASA table with the EF, speed-floor and deployed columns:

    .venv/bin/python docs/analysis/lasa_potential_climb.py runs/tables/<stamp>_<name> [seed]
"""

from __future__ import annotations

import csv
import glob
import json
import sys

import numpy as np

from geods_cli import runs


def climb_fraction(loaded) -> tuple[float, float]:
    """Fractions of the demonstrations' arc length along which φ (learned K) and |x − x*| rise."""
    K = loaded.model.stiffness().detach().numpy()
    xs = np.asarray(loaded.attractor, dtype=float)
    up_phi = up_dist = total = 0.0
    for tr in loaded.train.trajectories + loaded.test.trajectories:
        e = tr.x - xs
        phi = 0.5 * np.einsum("ni,ij,nj->n", e, K, e)
        seg = np.linalg.norm(np.diff(tr.x, axis=0), axis=1)
        up_phi += seg[np.diff(phi) > 0].sum()
        up_dist += seg[np.diff(np.linalg.norm(e, axis=1)) > 0].sum()
        total += seg.sum()
    return up_phi / total, up_dist / total


def main(table: str, seed: int = 0) -> None:
    rows = list(csv.DictReader(open(f"{table}/lasa.csv")))
    dtwd = {(r["shape"], r["method"]): float(r["mean"]) for r in rows
            if r["metric"] == "dtwd" and r["shape"] != "summary" and r["mean"]}
    out = []
    for job in sorted(glob.glob("runs/tables/jobs/lasa/*/first_order/rep0-*")):
        metrics = json.load(open(f"{job}/metrics.json"))
        shape = job.split("/")[4]
        if metrics.get("seed") != seed or (shape, "euclideanizing_flow") not in dtwd:
            continue
        phi, dist = climb_fraction(runs.load_run(metrics["train_run"]))
        ours = min(dtwd[(shape, "first_order_sf")], dtwd[(shape, "second_order_dd")])
        out.append((shape, phi, dist, ours / dtwd[(shape, "euclideanizing_flow")]))
    out.sort(key=lambda o: -o[1])
    print(f"{'shape':18s} climbs φ  moves away  ours / EF (DTWD)")
    for shape, phi, dist, ratio in out:
        print(f"{shape:18s} {phi:8.3f} {dist:11.3f} {ratio:9.2f}")
    phi, dist, ratio = (np.array([o[k] for o in out]) for k in (1, 2, 3))
    rank = lambda v: np.argsort(np.argsort(v))  # noqa: E731
    print(f"Spearman (climbs φ, ours/EF) {np.corrcoef(rank(phi), rank(ratio))[0, 1]:.2f}; "
          f"(moves away, ours/EF) {np.corrcoef(rank(dist), rank(ratio))[0, 1]:.2f}")
    for name, sel in (("climbs φ > 5 %", phi > 0.05), ("climbs φ ≤ 5 %", phi <= 0.05)):
        print(f"{name}: {sel.sum()} shapes, median ours/EF {np.median(ratio[sel]):.2f}, "
              f"EF better on {(ratio[sel] > 1).sum()}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 0)
