"""What a user gets on LASA with the default options: ``geods train dataset=lasa/<Shape>
model=first_order`` then ``geods evaluate``, for every shape, one seed.

``geods reproduce tables=[lasa_defaults] [lasa_defaults.seed=0] [lasa_defaults.shapes=[Angle,...]]
[docs_dir=docs/results]``

For each shape it trains with the command's defaults (``train=fast``) and evaluates with the
defaults, so the grid-start check runs (10×10 starts over the data box enlarged 30 %, 300 s;
:func:`geods_cli.tasks.grid_check`) for the trained flow and its deployed form (the speed floor).
It writes ``lasa_defaults.{md,tex,csv}`` in the reproduction's folder: per shape, DTWD (the
authors' convention), the shares of grid starts that reach x* (plain, deployed), the diverged starts
and the training time; ``docs_dir=DIR`` also rewrites the results page ``DIR/lasa_defaults.md``.
Runs land under ``runs/`` like any other.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import Sequence

COLUMNS = ("shape", "dtwd", "check_reached", "check_reached_deployed", "check_diverged", "check_diverged_deployed",
           "epochs", "train_seconds")
"""One row per shape, in this order (``lasa_defaults.csv``)."""


def check_shape(shape: str, seed: int, train_overrides: Sequence[str] = (), evaluate_overrides: Sequence[str] = ()) -> dict:
    """Train and evaluate one LASA shape with the default options (plus the overrides, none for the
    results page); returns its :data:`COLUMNS`."""
    from geods_cli.compose import compose_typed
    from geods_cli.config import EvaluateConfig, TrainConfig
    from geods_cli.tasks import run_evaluate, run_train

    train = run_train(compose_typed(TrainConfig, "train", [f"dataset=lasa/{shape}", "model=first_order", f"seed={seed}",
                                                           *train_overrides]))
    ev = run_evaluate(compose_typed(EvaluateConfig, "evaluate", [f"run={train}", "eval.figures=false",
                                                                 *evaluate_overrides]))
    tm = json.loads((train / "metrics.json").read_text())
    em = json.loads((ev / "metrics.json").read_text())
    return {"shape": shape, "dtwd": em["dtwd"], "check_reached": em["check_reached"],
            "check_reached_deployed": em["check_reached_deployed"], "check_diverged": em["check_diverged"],
            "check_diverged_deployed": em["check_diverged_deployed"], "epochs": tm["epochs"],
            "train_seconds": tm["train_seconds"]}


def write_table(rows: Sequence[dict], out: Path) -> Path:
    """``lasa_defaults.{md,tex,csv}`` in ``out`` (a summary line first in the Markdown)."""
    from geods_cli.report import fmt, markdown_table

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "lasa_defaults.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    header = ["shape", "DTWD", "grid starts reaching x*, trained", "deployed (speed floor)", "diverged", "epochs",
              "train s"]
    body = [[r["shape"], fmt(r["dtwd"]), f"{r['check_reached']:.0%}", f"{r['check_reached_deployed']:.0%}",
             str(r["check_diverged"]), str(r["epochs"]), f"{r['train_seconds']:.1f}"] for r in rows]
    all_deployed = sum(r["check_reached_deployed"] == 1.0 for r in rows)
    all_plain = sum(r["check_reached"] == 1.0 for r in rows)
    summary = (f"Every grid start reaches x* on {all_deployed} of {len(rows)} shapes with the deployed first "
               f"order, on {all_plain} with the trained flow alone.")
    (out / "lasa_defaults.md").write_text(summary + "\n\n" + markdown_table(header, body), encoding="utf-8")
    tex = ["\\begin{tabular}{l" + "r" * (len(header) - 1) + "}", " & ".join(header).replace("%", "\\%") + " \\\\",
           "\\hline"]
    tex += [" & ".join(c.replace("%", "\\%") for c in row) + " \\\\" for row in body]
    (out / "lasa_defaults.tex").write_text("\n".join([*tex, "\\end{tabular}", ""]), encoding="utf-8")
    return out


def run_defaults(cfg, out: Path) -> tuple[Path, list[dict]]:
    """Every shape of ``cfg`` (a :class:`~geods_cli.tables.schema.LasaDefaultsConfig`) trained and
    evaluated with the default options, one line each on stderr; the table in ``out``
    (:func:`write_table`). An interrupt keeps the shapes done so far in the table, then re-raises."""
    from geods_cli.data.lasa import lasa_shapes

    shapes = list(cfg.shapes) or lasa_shapes()
    rows: list[dict] = []
    try:
        for i, shape in enumerate(shapes, 1):
            rows.append(check_shape(shape, cfg.seed, cfg.train, cfg.evaluate))
            r = rows[-1]
            print(f"[lasa defaults {i}/{len(shapes)}] {shape}: DTWD {r['dtwd']:.3g}, reached {r['check_reached']:.0%} "
                  f"trained, {r['check_reached_deployed']:.0%} deployed", file=sys.stderr, flush=True)
    finally:
        if rows:
            write_table(rows, out)
    return out, rows
