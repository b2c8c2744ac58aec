"""Did a table's trainings end on one of Adam's loss spikes? (docs/reproduction.md, session 23)

At the protocol's constant learning rate (the plateau schedule rarely cuts it: the loss keeps falling by more
than its 0.1 % threshold per 200 iterations) Adam's full-batch loss jumps now and then by 5-20x for a few
dozen iterations and falls back. The model a training returns is its last iterate (as in the authors' code),
so a run that stops inside such a jump keeps a worse model than the one it had passed through:
``train.keep_best=true`` returns the lowest-loss iterate instead.

For every finished job of a table run (its ``jobs.csv``) this reads the final attempt's ``history.csv`` and
reports the last recorded loss, the lowest one and where it was, their ratio, and the spread of the last 50
iterations (their largest loss over their smallest: a spike near the end), then per method the ratio's median and how many
jobs ended above 1.5x and 3x their minimum. Jobs trained with ``train.keep_best`` report the loss of the
kept iterate as ``final_loss``; the history is the same either way.

Usage, from the repository root:

    .venv/bin/python docs/analysis/loss_spikes.py runs/tables/<stamp>_<name>

It prints Markdown and writes ``loss_spikes.{md,csv}`` into ``<table run>/analysis/`` (refusing to
overwrite an earlier analysis there).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

TAIL = 50  # iterations at the end searched for a spike in progress
COLUMNS = ("row", "method", "rep", "epochs", "last_loss", "min_loss", "min_epoch", "ratio", "tail_ratio", "dtwd")


def history_losses(train_run: Path) -> np.ndarray:
    """The per-iteration training loss of a run's ``history.csv``."""
    with (Path(train_run) / "history.csv").open() as fh:
        return np.array([float(r["loss"]) for r in csv.DictReader(fh)])


def spike_record(loss: np.ndarray) -> dict:
    """Last and lowest loss of one training, where the lowest was (1-based iteration) and the ratios."""
    if loss.size == 0:
        raise ValueError("empty loss history")
    k = int(np.argmin(loss))
    low = float(loss[k])
    return {"epochs": int(loss.size), "last_loss": float(loss[-1]), "min_loss": low, "min_epoch": k + 1,
            "ratio": float(loss[-1] / low), "tail_ratio": float(loss[-TAIL:].max() / loss[-TAIL:].min())}


def analyse(table: Path) -> str:
    table = Path(table)
    with (table / "jobs.csv").open() as fh:
        jobs = [j for j in csv.DictReader(fh) if j.get("status", "done") == "done" and j.get("train_run")]
    records, seen = [], set()
    for j in jobs:
        run = Path(j["train_run"])
        if run in seen or not (run / "history.csv").is_file():  # a deployed column shares its base's training
            continue
        seen.add(run)
        rec = {"row": j.get("row", "?"), "method": j.get("method", "?"), "rep": j.get("rep", ""),
               "dtwd": j.get("dtwd_paper_code", ""), **spike_record(history_losses(run))}
        records.append(rec)
    if not records:
        raise SystemExit(f"{table}/jobs.csv lists no finished job with a history.csv")

    lines = [f"# Loss at the end of training against its minimum ({table.name})", "",
             "| method | jobs | median last/min | last > 1.5 × min | last > 3 × min | largest last/min |",
             "|---|---|---|---|---|---|"]
    for method in sorted({r["method"] for r in records}):
        r = np.array([x["ratio"] for x in records if x["method"] == method])
        lines.append(f"| {method} | {r.size} | {np.median(r):.3f} | {int((r > 1.5).sum())} | {int((r > 3).sum())} "
                     f"| {r.max():.2f} |")
    lines += ["", f"Jobs that ended above 1.5 × their minimum (tail: the largest of the last {TAIL} losses over "
              "their smallest):", "", "| row | method | rep | last loss | min loss (iteration) | last/min | tail max/min | DTWD |",
              "|---|---|---|---|---|---|---|---|"]
    for x in sorted(records, key=lambda x: -x["ratio"]):
        if x["ratio"] > 1.5:
            lines.append(f"| {x['row']} | {x['method']} | {x['rep']} | {x['last_loss']:.3g} | {x['min_loss']:.3g} "
                         f"({x['min_epoch']}) | {x['ratio']:.2f} | {x['tail_ratio']:.2f} | {x['dtwd']} |")
    text = "\n".join(lines) + "\n"

    out = table / "analysis"
    out.mkdir(exist_ok=True)
    md, csv_path = out / "loss_spikes.md", out / "loss_spikes.csv"
    if md.exists() or csv_path.exists():
        raise SystemExit(f"{out} already holds a loss-spike analysis; move it away to write a new one")
    md.write_text(text)
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(records)
    return text


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit("usage: loss_spikes.py runs/tables/<stamp>_<name>")
    print(analyse(Path(sys.argv[1])))
