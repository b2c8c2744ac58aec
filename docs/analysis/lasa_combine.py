"""Combine LASA tables written by separate runs into one (docs/reproduction.md, session 19).

The LASA benchmark takes ≈ 13 h on 2 cores, so it is often run in pieces: EF in one run and the
manifold methods in another, one seed at a time, or on different machines. ``geods lasa
sweep.run=false`` rebuilds the one table from the job cache (``runs/tables/jobs/``), which only
works where every piece ran; this script rebuilds it from the pieces' ``lasa.csv`` files instead
(those kept in ``docs/results/`` survive a fresh checkout), with geods's own table builder
(:func:`geods_cli.tables.builders.lasa_table`), so the wins, mean ranks and grid-start counts
follow the same rules as a single run's:

- each input's cell (shape, method) counts as one value, its mean (the inputs are normally one seed
  each); a cell present in several inputs is averaged over them, as seeds are in a single run;
- the grid-start counts add up over the inputs, as they do over seeds; a † (recovered) or ‡
  (excluded) mark counts the inputs in which the cell had one; the "(k div.)" of a grid cell (how many
  failed starts blew up) is not in the CSV and is left out;
- a cell an input lists without a value counts as missing, a method an input does not list is not
  part of it.

Usage, from the repository root:

    .venv/bin/python docs/analysis/lasa_combine.py OUT_DIR A/lasa.csv B/lasa.csv [...] [--methods m1,m2,...]

It writes ``OUT_DIR/lasa.{md,tex,csv}`` and ``OUT_DIR/sources.md`` (refusing an existing OUT_DIR) and
prints the Markdown table.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from geods_cli.tables import builders as B

_STABILITY = ("stability_failed", "stability_starts", "stability_followup_failed", "stability_followup_horizon",
              "stability_refined_failed", "stability_refined_dt", "stability_exact_failed", "stability_stuck_at_rest")


def _value(text: str | None) -> float | None:
    return None if text in (None, "") else float(text)


def read_cells(path: Path) -> tuple[str, dict[tuple[str, str], dict[str, dict]]]:
    """(convention, {(shape, method): {metric: csv row}}) of one ``lasa.csv`` (its summary rows left out)."""
    rows = list(csv.DictReader(open(path)))
    if not rows or "metric" not in rows[0] or "shape" not in rows[0]:
        raise SystemExit(f"{path} is not a LASA table (no shape/metric columns); pass the lasa.csv of a geods lasa run")
    conventions = {r["convention"] for r in rows}
    if len(conventions) != 1:
        raise SystemExit(f"{path} mixes conventions {sorted(conventions)}; pass a table of one convention")
    cells: dict[tuple[str, str], dict[str, dict]] = {}
    for r in rows:
        if r["shape"] != "summary":
            cells.setdefault((r["shape"], r["method"]), {})[r["metric"]] = r
    return conventions.pop(), cells


def records(cells: dict[tuple[str, str], dict[str, dict]], convention: str) -> list[dict]:
    """One job-like record per (shape, method) cell, as :func:`~geods_cli.tables.builders.lasa_table` reads them."""
    out = []
    for (shape, method), metrics in cells.items():
        means = {m: _value(r["mean"]) for m, r in metrics.items()}
        first = next(iter(metrics.values()))
        rec = {"row": shape, "method": method,
               "status": "done" if any(v is not None for v in means.values()) else "missing",
               "recovered": int(_value(first["recovered"]) or 0) > 0, "diverged": int(_value(first["diverged"]) or 0) > 0}
        if rec["status"] == "missing" and int(_value(first["excluded"]) or 0) > 0:
            rec["status"] = "diverged"
        for metric, value in means.items():
            rec[f"{metric}_{convention}"] = value
        for key in _STABILITY:
            v = _value(first.get(key))
            rec[key] = None if v is None else (v if key.endswith(("horizon", "_dt")) else int(v))
        if rec["stability_exact_failed"] is not None:
            rec["stability_exact_horizon"] = float("nan")  # not in the CSV; the table prints only the count
        out.append(rec)
    return out


def combine(paths: list[Path], methods: list[str] | None = None):
    """The combined :class:`~geods_cli.tables.builders.Table` and the methods and shapes of each input."""
    convention, recs, shapes, order, sources = None, [], [], [], []
    for p in paths:
        conv, cells = read_cells(p)
        if convention is not None and conv != convention:
            raise SystemExit(f"{p} is in convention {conv}, the earlier inputs in {convention}; combine one convention")
        convention = conv
        recs += records(cells, conv)
        shapes = list(dict.fromkeys(shapes + [s for s, _ in cells]))
        order = list(dict.fromkeys(order + [m for _, m in cells]))
        sources.append((p, sorted({m for _, m in cells}), len({s for s, _ in cells})))
    if methods:
        unknown = [m for m in methods if m not in order]
        if unknown:
            raise SystemExit(f"--methods {','.join(unknown)} not in any input (they hold {', '.join(order)})")
        order = methods
    return B.lasa_table(recs, shapes, methods=order, convention=convention), sources


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="output folder (must not exist)")
    ap.add_argument("tables", type=Path, nargs="+", help="lasa.csv files of geods lasa runs")
    ap.add_argument("--methods", default=None, help="comma-separated method columns, in order (default: all, as they appear)")
    args = ap.parse_args(argv)
    if args.out.exists():
        raise SystemExit(f"{args.out} exists; choose a new output folder (nothing was overwritten)")
    missing = [str(p) for p in args.tables if not p.is_file()]
    if missing:
        raise SystemExit(f"no such table: {', '.join(missing)}; pass the lasa.csv files of geods lasa runs")
    table, sources = combine(args.tables, args.methods.split(",") if args.methods else None)
    B.write_table(table, args.out)
    lines = ["# Sources", "", "| table | methods | shapes |", "|---|---|---|"]
    lines += [f"| `{p}` | {', '.join(ms)} | {n} |" for p, ms, n in sources]
    (args.out / "sources.md").write_text("\n".join(lines) + "\n")
    print(table.markdown)
    for note in table.notes:
        print(note)
    return args.out


if __name__ == "__main__":
    main(sys.argv[1:])
