"""What a user gets on LASA with the default options: ``geods train dataset=lasa/<Shape>
model=first_order`` then ``geods evaluate``, for every shape, one seed.

``python -m geods_cli.lasa.defaults [--seed 0] [--shapes Angle ...] [--docs docs/results]``

For each shape it trains with the command's defaults (``train=fast``) and evaluates with the
defaults, so the grid-start check runs (10×10 starts over the data box enlarged 30 %, 300 s;
:func:`geods_cli.tasks.grid_check`) for the trained flow and its deployed form (the speed floor).
It writes ``lasa_defaults.{md,tex,csv}`` under ``runs/tables/lasa_defaults_<timestamp>/`` (its
last line on stdout): per shape, DTWD (the authors' convention), the shares of grid starts that
reach x* (plain, deployed), the diverged starts and the training time; ``--docs DIR`` also
rewrites the results page ``DIR/lasa_defaults.md``. Runs land under ``runs/`` like any other.
"""

from __future__ import annotations

import argparse
import csv
import json
import shlex
import sys
from datetime import datetime
from pathlib import Path
from typing import Sequence

COLUMNS = ("shape", "dtwd", "check_reached", "check_reached_deployed", "check_diverged", "check_diverged_deployed",
           "epochs", "train_seconds")
"""One row per shape, in this order (``lasa_defaults.csv``)."""


def check_shape(shape: str, seed: int) -> dict:
    """Train and evaluate one LASA shape with the default options; returns its :data:`COLUMNS`."""
    from geods_cli.compose import compose_typed
    from geods_cli.config import EvaluateConfig, TrainConfig
    from geods_cli.tasks import run_evaluate, run_train

    train = run_train(compose_typed(TrainConfig, "train", [f"dataset=lasa/{shape}", "model=first_order", f"seed={seed}"]))
    ev = run_evaluate(compose_typed(EvaluateConfig, "evaluate", [f"run={train}", "eval.figures=false"]))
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


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m geods_cli.lasa.defaults`` (see the module docstring)."""
    import os

    os.environ.setdefault("MPLBACKEND", "Agg")
    from geods_cli.data.lasa import lasa_shapes
    from geods_cli.errors import GeodsError

    p = argparse.ArgumentParser(prog="python -m geods_cli.lasa.defaults", description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--shapes", nargs="+", help="LASA shapes (default: all 30)")
    p.add_argument("--out", help="output folder (default runs/tables/lasa_defaults_<timestamp>)")
    p.add_argument("--docs", metavar="DIR", help="also rewrite the results page DIR/lasa_defaults.md")
    args = p.parse_args(argv)
    shapes = args.shapes or lasa_shapes()
    unknown = sorted(set(shapes) - set(lasa_shapes()))
    if unknown:
        print(f"lasa defaults: error: unknown shape(s) {', '.join(unknown)}; choose from {', '.join(lasa_shapes())}",
              file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / "tables" / f"lasa_defaults_{datetime.now():%Y-%m-%d_%H-%M-%S}"
    rows = []
    try:
        for i, shape in enumerate(shapes, 1):
            rows.append(check_shape(shape, args.seed))
            r = rows[-1]
            print(f"[{i}/{len(shapes)}] {shape}: DTWD {r['dtwd']:.3g}, reached {r['check_reached']:.0%} trained, "
                  f"{r['check_reached_deployed']:.0%} deployed", file=sys.stderr)
    except GeodsError as err:
        print(f"lasa defaults: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lasa defaults: interrupted after {len(rows)} shapes", file=sys.stderr)
        if not rows:
            return 130
    folder = write_table(rows, out)
    if args.docs and len(rows) == len(shapes):
        from geods_cli.results_page import this_machine, write_results_page

        command = "python -m geods_cli.lasa.defaults " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
        write_results_page(Path(args.docs), "lasa_defaults", "LASA with default options", command.strip(),
                           this_machine(), [(f"First order, seed {args.seed}, default options",
                                             (folder / "lasa_defaults.md").read_text(encoding="utf-8"))],
                           run_dir=folder)
    print(folder)
    return 0 if len(rows) == len(shapes) else 130


if __name__ == "__main__":
    sys.exit(main())
