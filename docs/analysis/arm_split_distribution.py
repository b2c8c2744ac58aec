"""How much of an arm row's DTWD is the draw of the 4/3 split (docs/reproduction.md, session 18).

The protocol draws 5 random splits per row (the authors' stored results used 3; DESIGN.md §4); with 7
demonstrations there are only C(7, 4) = 35 train sets. An evaluation table run with
``evaluation.splits=exhaustive evaluation.reps=35`` trains a method once on each, so a row's published
mean can be placed in the distribution of what the method gives over *all* splits:

- per row: the 35 splits' DTWD (``paper_code``), their mean, median and spread, the share of splits at or
  below the published mean and the published mean + 1 std;
- the probability that the mean over k splits drawn at random (independently, as k seeds draw them:
  with replacement) is at or below the published mean + 1 std, for k = 3 (the authors' stored runs) and 5
  (the paper's text and our protocol), exact for 3 (35³ draws), Monte Carlo for 5;
- the splits our random protocol draws for seeds 0–4 (``numpy.random.default_rng(seed).permutation(7)``)
  and their mean in this run;
- per demonstration: its mean DTWD as a test trajectory (15 splits each) and the split mean with it in
  the training set and without.

Usage, from the repository root, over the table run's directory (its ``jobs.csv``):

    .venv/bin/python docs/analysis/arm_split_distribution.py runs/tables/<stamp>_<name> [method]

It prints Markdown and writes ``split_distribution.{md,png}`` into ``<table run>/analysis/`` (refusing to
overwrite an earlier analysis there).
"""

from __future__ import annotations

import csv
import sys
from math import comb
from pathlib import Path

import numpy as np

from geods_cli.data.preprocess import split_indices
from geods_cli.tables.published import EVALUATION, published_method

N_DEMOS, N_TRAIN = 7, 4
SPLITS = [tuple(split_indices(N_DEMOS, 0, N_TRAIN, k)[0]) for k in range(comb(N_DEMOS, N_TRAIN))]


def random_protocol_index(seed: int) -> int:
    """The exhaustive index of the train set the random protocol draws for ``seed``."""
    return SPLITS.index(tuple(sorted(split_indices(N_DEMOS, seed, N_TRAIN)[0])))


def per_trajectory(eval_run: str) -> dict[int, float]:
    """Test demonstration (0-based index) → its DTWD (paper_code), from the job's evaluation run."""
    out = {}
    for r in csv.DictReader(open(Path(eval_run) / "per_trajectory.csv")):
        out[int(r["trajectory"].rsplit("_", 1)[1]) - 1] = float(r["dtwd_paper_code"])
    return out


def chance_below(values: np.ndarray, bound: float, k: int, rng: np.random.Generator) -> float:
    """P(mean of k values drawn uniformly with replacement ≤ bound); exact for k ≤ 3."""
    if k <= 3:
        grids = np.meshgrid(*([values] * k), indexing="ij")
        return float((sum(grids) / k <= bound).mean())
    draws = rng.choice(values, size=(400_000, k), replace=True)
    return float((draws.mean(axis=1) <= bound).mean())


def analyse(table: Path, method: str = "first_order") -> str:
    jobs = [r for r in csv.DictReader(open(table / "jobs.csv"))
            if r["method"] == method and r.get("status") == "done" and r.get("dtwd_paper_code")]
    rows = sorted({r["row"] for r in jobs})
    if not jobs:
        raise SystemExit(f"{table}/jobs.csv has no finished {method} job; run the exhaustive table first")
    rng = np.random.default_rng(0)
    protocol = [random_protocol_index(s) for s in range(5)]
    pubs = {row: EVALUATION[row]["dtwd"][published_method(method)] for row in rows}
    lines = [f"# {method}: DTWD (paper_code) over every 4/3 split", "", f"Table run: `{table}`", ""]
    lines += ["| row | splits | mean ± std | median | min – max | published | ≤ mean | ≤ mean + std "
              "| P(3-split mean ≤ mean + std) | P(5-split mean ≤ mean + std) | protocol's seeds 0–4 here |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    detail, per_row = [], {}
    for row in rows:
        rec = {int(r["rep"]): r for r in jobs if r["row"] == row}
        reps = sorted(rec)
        d = np.array([float(rec[k]["dtwd_paper_code"]) for k in reps])
        per_row[row] = (reps, d)
        pub = pubs[row]
        upper = pub.mean + pub.std
        have = [k for k in protocol if k in rec]
        proto = np.mean([float(rec[k]["dtwd_paper_code"]) for k in have]) if have else float("nan")
        lines.append(
            f"| {row} | {len(d)} | {d.mean():.2f} ± {d.std():.2f} | {np.median(d):.2f} | {d.min():.2f} – "
            f"{d.max():.2f} | {pub.text()} | {(d <= pub.mean).mean():.2f} | {(d <= upper).mean():.2f} | "
            f"{chance_below(d, upper, 3, rng):.3f} | {chance_below(d, upper, 5, rng):.3f} | "
            f"{proto:.2f} (splits {', '.join(map(str, protocol))}; {len(have)} of 5 here) |")
        # per demonstration: as a test trajectory, and in or out of the training set
        test_cost = {j: [] for j in range(N_DEMOS)}
        with_j = {j: [] for j in range(N_DEMOS)}
        without_j = {j: [] for j in range(N_DEMOS)}
        for k, v in zip(reps, d):
            for j, c in per_trajectory(rec[k]["eval_run"]).items():
                test_cost[j].append(c)
            for j in range(N_DEMOS):
                (with_j if j in SPLITS[k] else without_j)[j].append(v)
        detail += ["", f"Row {row}, per demonstration (1-based as in the dataset):", "",
                   "| demo | mean DTWD as a test trajectory | split mean, demo in training | split mean, demo tested |",
                   "|---|---|---|---|"]
        for j in range(N_DEMOS):
            f = lambda v: f"{np.mean(v):.2f} ({len(v)})" if v else "–"  # noqa: E731
            detail.append(f"| {j + 1} | {f(test_cost[j])} | {f(with_j[j])} | {f(without_j[j])} |")
        worst = sorted(zip(d, reps), reverse=True)[:5]
        detail += ["", f"Row {row}, the five worst splits: " + ", ".join(
            f"{v:.2f} (train {'+'.join(str(i + 1) for i in SPLITS[k])})" for v, k in worst)]
    text = "\n".join(lines + detail) + "\n"

    out = table / "analysis"
    out.mkdir(exist_ok=True)
    md, png = out / "split_distribution.md", out / "split_distribution.png"
    if md.exists() or png.exists():
        raise SystemExit(f"{out} already holds a split analysis; move it away to write a new one")
    md.write_text(text)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rows), figsize=(4.2 * len(rows), 3.6), squeeze=False)
    for ax, row in zip(axes[0], rows):
        reps, d = per_row[row]
        pub = pubs[row]
        ax.axhspan(pub.mean - pub.std, pub.mean + pub.std, color="tab:orange", alpha=0.25, label="published ± std")
        ax.axhline(pub.mean, color="tab:orange")
        mine = np.array([k in protocol for k in reps])
        ax.scatter(np.array(reps)[~mine], d[~mine], c="tab:blue", s=18, label="one split")
        ax.scatter(np.array(reps)[mine], d[mine], c="tab:red", s=18, label="the random protocol's (seeds 0–4)")
        ax.axhline(d.mean(), color="tab:blue", ls="--", label=f"mean over {len(d)} splits")
        ax.set(title=f"row {row}, {method}", xlabel="split index (lexicographic train set)", ylabel="DTWD (paper_code)",
               yscale="log")  # a few splits cost 10-50x the median
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(png, dpi=130)
    return text


if __name__ == "__main__":
    print(analyse(Path(sys.argv[1]), sys.argv[2] if len(sys.argv) > 2 else "first_order"))
