"""Tables as files: Markdown, LaTeX and CSV renderings of formatted rows (no numbers computed).

- :func:`fmt` — a number in a few significant digits, "—" when missing;
- :func:`markdown_table`, :func:`tex_escape` — a GitHub Markdown table, a LaTeX-safe cell;
- :func:`csv_value` — a value as a CSV field (missing and non-finite: empty; booleans: true/false);
- :class:`Table`, :func:`write_table` — one table in three renderings, written as
  ``<name>.md``, ``<name>.tex``, ``<name>.csv``;
- :func:`write_tables` — the same three files straight from a list of row dicts.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

__all__ = ["Table", "csv_value", "fmt", "markdown_table", "tex_escape", "write_table", "write_tables"]


def fmt(x: float | None, digits: int = 3) -> str:
    """A number in ``digits`` significant digits (scientific outside [1e-3, 1e4)); "—" if missing."""
    if x is None or isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return "—"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e4:
        return f"{x:.{digits}g}"
    return f"{x:.2e}"


def markdown_table(header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured Markdown table from already formatted cells."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines) + "\n"


_TEX = {"\\": r"\textbackslash{}", "_": r"\_", "%": r"\%", "&": r"\&", "±": r"$\pm$", "≈": r"$\approx$",
        "—": "--", "–": "--", "µ": r"$\mu$", ">": r"$>$"}


def tex_escape(s: str) -> str:
    """Escape a cell for a LaTeX tabular (underscores, %, &, ±, ≈, µ, >, em and en dashes)."""
    return "".join(_TEX.get(c, c) for c in s)


def csv_value(v):
    """``v`` as a CSV field: None and non-finite floats empty, floats exact (``repr``), booleans
    ``true``/``false``, anything else as it is."""
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    return v


@dataclass
class Table:
    """One table in three renderings plus the long-format CSV rows behind it."""

    name: str
    title: str
    columns: list[str]
    rows: list[dict]
    markdown: str
    latex: str
    notes: list[str] = field(default_factory=list)

    def csv(self) -> str:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.columns, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: csv_value(r.get(k)) for k in self.columns})
        return buf.getvalue()


def write_table(table: Table, folder: Path) -> list[Path]:
    """Write ``<name>.md``, ``<name>.tex`` and ``<name>.csv`` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"{table.name}.{ext}" for ext in ("md", "tex", "csv")]
    paths[0].write_text(table.markdown)
    paths[1].write_text(table.latex)
    paths[2].write_text(table.csv())
    return paths


def _cell(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def write_tables(folder: Path, stem: str, rows: list[dict], keys: list[str]) -> None:
    """``<stem>.md``, ``<stem>.tex`` and ``<stem>.csv`` of ``rows`` (dicts) in column order ``keys``
    (Markdown and LaTeX cells: floats in 4 significant digits; CSV: the values as they are)."""
    body = [[_cell(r.get(k, "")) for k in keys] for r in rows]
    (folder / f"{stem}.md").write_text(markdown_table(keys, body))
    tex = ["\\begin{tabular}{" + "l" * len(keys) + "}", " & ".join(tex_escape(k) for k in keys) + " \\\\ \\hline"]
    tex += [" & ".join(tex_escape(c) for c in row) + " \\\\" for row in body]
    (folder / f"{stem}.tex").write_text("\n".join(tex + ["\\end{tabular}"]) + "\n")
    with (folder / f"{stem}.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
