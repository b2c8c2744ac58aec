"""Did two table runs' trainings give the same numbers? (docs/reproduction.md, "The machine, not the code")

Each job of a table has a key (a hash of its settings: dataset, split, method, seed, training budget), the
same on every machine, so two ``jobs.csv`` files, say one stored under ``docs/results/`` from an earlier
machine and one just measured, can be matched job by job. For every key in both this compares the final
training loss and the DTWD (``paper_code``) exactly and reports, per method, how many are bit-identical and
the largest relative difference of those that are not; then the jobs that differ, and the numerics each
side recorded (``numerics`` column: torch version, kernel set, CPU vendor, threads; empty before session 24).

Usage, from the repository root:

    .venv/bin/python docs/analysis/compare_jobs.py A/jobs.csv B/jobs.csv

It prints Markdown and writes nothing.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

FIELDS = ("final_loss", "dtwd_paper_code")


def read_jobs(path: Path) -> dict[str, dict]:
    """The finished trained jobs of a ``jobs.csv`` by key (a deployed column sharing its base's key is dropped)."""
    with Path(path).open() as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("status", "done") == "done" and r.get("key")]
    out: dict[str, dict] = {}
    for r in rows:
        out.setdefault(r["key"], r)  # the trained job comes first; deployed columns reuse its training
    return out


def _float(v: str) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def rel_diff(a: str, b: str) -> float:
    """|a − b| / max(|a|, |b|) of two CSV numbers: 0 when identical (NaN when either is missing)."""
    x, y = _float(a), _float(b)
    if x == y:
        return 0.0
    scale = max(abs(x), abs(y))
    return abs(x - y) / scale if scale > 0 else math.nan


def compare(a_path: Path, b_path: Path) -> str:
    a, b = read_jobs(a_path), read_jobs(b_path)
    common = sorted(set(a) & set(b), key=lambda k: (a[k].get("method", ""), a[k].get("row", ""), str(a[k].get("rep", ""))))
    if not common:
        raise SystemExit(f"{a_path} and {b_path} share no job key: different settings, nothing to compare")
    lines = [f"# Same jobs, two runs: `{a_path}` (A) against `{b_path}` (B)", "",
             f"{len(common)} jobs in both; {len(set(a) - set(b))} only in A, {len(set(b) - set(a))} only in B.", "",
             "| method | jobs | bit-identical (loss and DTWD) | largest relative difference, loss | … DTWD |",
             "|---|---|---|---|---|"]
    differing = []
    for method in sorted({a[k].get("method", "?") for k in common}):
        keys = [k for k in common if a[k].get("method", "?") == method]
        diffs = {f: [rel_diff(a[k].get(f, ""), b[k].get(f, "")) for k in keys] for f in FIELDS}
        same = sum(all(diffs[f][i] == 0.0 for f in FIELDS) for i in range(len(keys)))
        worst = {f: max((d for d in diffs[f] if not math.isnan(d)), default=math.nan) for f in FIELDS}
        lines.append(f"| {method} | {len(keys)} | {same} | {worst['final_loss']:.3g} | {worst['dtwd_paper_code']:.3g} |")
        differing += [k for i, k in enumerate(keys) if not all(diffs[f][i] == 0.0 for f in FIELDS)]
    if differing:
        lines += ["", "| row | method | rep | loss A | loss B | DTWD A | DTWD B |", "|---|---|---|---|---|---|---|"]
        for k in differing:
            ra, rb = a[k], b[k]
            lines.append(f"| {ra.get('row', '?')} | {ra.get('method', '?')} | {ra.get('rep', '')} | {ra.get('final_loss', '')} | "
                         f"{rb.get('final_loss', '')} | {ra.get('dtwd_paper_code', '')} | {rb.get('dtwd_paper_code', '')} |")
    for name, jobs in (("A", a), ("B", b)):
        seen = sorted({jobs[k].get("numerics") or "not recorded" for k in common})
        lines.append(f"\nNumerics recorded in {name}: {'; '.join(seen)}.")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit("usage: compare_jobs.py A/jobs.csv B/jobs.csv")
    print(compare(Path(sys.argv[1]), Path(sys.argv[2])))
