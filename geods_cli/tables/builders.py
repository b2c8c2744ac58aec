"""Tables from job records: numbers in, Markdown / LaTeX / CSV out (no training, no Hydra).

Every builder takes job records (:class:`~geods_cli.tables.records.JobRecord`: those of
:func:`geods_cli.tables.jobs.run_job`, read back from ``metrics.json`` files, or synthetic ones in
tests) and returns a :class:`Table`.

Divergence is never averaged away. Per (row, method):

* ``n`` — repetitions in the mean (finished, not diverged on every attempt);
* ``diverged`` — repetitions whose training diverged at least once (detected by ``fit`` or by a
  final loss above the initial one), whether or not a recovery attempt then succeeded;
* ``excluded`` — repetitions that diverged on every attempt: left out of the mean;
* ``missing`` — repetitions that did not finish (an error; rerun the command to retry them);
* ``regressed`` — finished repetitions whose model's training loss is more than
  :data:`REGRESSION_FACTOR` × the lowest loss its run reached (``loss_regression`` of the record:
  the loss jumped, in a blow-up too small for the divergence checks, and did not come back down;
  ``train.keep_best`` returns the lowest-loss iterate instead). Kept in the mean.

In Markdown/LaTeX a cell with divergences carries ``†k`` (k diverged, recovered) and ``‡k``
(k diverged and excluded), one with regressed runs ``↑k``; a cell without any finished run reads
"—". Means and standard deviations are over repetitions (population std, ``ddof=0``, like the
metrics' own spread).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from operator import attrgetter
from typing import Iterable, Mapping, Sequence

import numpy as np

from geods_cli.report import Table, fmt, markdown_table, tex_escape, write_table  # noqa: F401 - write_table re-exported
from geods_cli.runs import NUMERICS_NOT_RECORDED
from geods_cli.tables import published as P
from geods_cli.tables.records import JobRecord
from geods_cli.tables.schema import REGRESSION_FACTOR  # noqa: F401 - re-exported: the ↑k mark's threshold

__all__ = [
    "Table",
    "Cell",
    "cell",
    "fmt",
    "evaluation_table",
    "training_table",
    "ablation_table",
    "write_table",
    "EVAL_COLUMNS",
]

CONVENTIONS = ("paper_code", "paper_text")
METHOD_LABEL = {"euclideanizing_flow": "EF", "first_order": "1st", "second_order": "2nd",
                "second_order_euclidean": "2nd (Eucl. damping)", "euclideanizing_flow_rana": "EF (Rana)",
                "second_order_dd": "2nd + dir. diss.", "first_order_sf": "1st + speed floor"}
EVAL_COLUMNS = ["row", "method", "metric", "convention", "mean", "std", "published", "published_std",
                "published_convention", "n", "diverged", "recovered", "excluded", "missing", "within_published", "dataset", "regressed"]


# --------------------------------------------------------------------------- cells


@dataclass
class Cell:
    """Aggregate of one (row, method, quantity) over repetitions."""

    mean: float | None
    std: float | None
    n: int
    diverged: int = 0
    recovered: int = 0
    excluded: int = 0
    missing: int = 0
    regressed: int = 0

    def text(self, latex: bool = False) -> str:
        body = "—" if self.mean is None else f"{fmt(self.mean)} ± {fmt(self.std)}"
        if latex:
            body = body.replace("±", "$\\pm$")
        marks = []
        if self.recovered:
            marks.append(("$^{\\dagger" + str(self.recovered) + "}$") if latex else f"†{self.recovered}")
        if self.excluded:
            marks.append(("$^{\\ddagger" + str(self.excluded) + "}$") if latex else f"‡{self.excluded}")
        if self.regressed:
            marks.append(("$^{\\uparrow" + str(self.regressed) + "}$") if latex else f"↑{self.regressed}")
        if self.missing:
            marks.append(f"({self.missing} missing)")
        return body + ("" if not marks else " " + " ".join(marks))


def cell(records: Sequence[JobRecord], key: str) -> Cell:
    """Mean ± std of the field ``key`` (:meth:`JobRecord.value`) over the finished, non-excluded records
    of one (row, method)."""
    done = [r for r in records if r.status == "done"]
    vals = [float(v) for v in (r.value(key) for r in done) if v is not None and _finite(v)]
    return Cell(
        mean=float(np.mean(vals)) if vals else None,
        std=float(np.std(vals)) if vals else None,
        n=len(vals),
        diverged=sum(bool(r.diverged) for r in records if r.finished),
        recovered=sum(bool(r.recovered) for r in done),
        excluded=sum(r.status == "diverged" for r in records),
        missing=sum(not r.finished for r in records),
        regressed=sum(regressed(r) for r in done),
    )


def regressed(record: JobRecord, factor: float | None = REGRESSION_FACTOR) -> bool:
    """The record's model ended more than ``factor`` × above its run's lowest training loss (its
    ``loss_regression``; :func:`loss_regressed`)."""
    return loss_regressed(record.loss_regression, factor)


def loss_regressed(ratio: float | None, factor: float | None = REGRESSION_FACTOR) -> bool:
    """A final loss ``ratio`` × its run's lowest is more than ``factor``; never when ``factor`` is None (the
    check off). The one rule behind the ↑k mark and the recovery's retry of such runs (:mod:`geods_cli.tables.jobs`)."""
    return factor is not None and _finite(ratio) and float(ratio) > factor


def numerics_counts(records: Sequence[JobRecord]) -> dict[str, int]:
    """How many of the finished trainings ran under each numerics (:func:`geods_cli.runs.numerics`).

    Records written before job records carried it count as :data:`~geods_cli.runs.NUMERICS_NOT_RECORDED`. Most frequent first
    (:data:`~geods_cli.runs.NUMERICS_NOT_RECORDED` last among equals).
    """
    counts: dict[str, int] = {}
    for r in records:
        if r.status == "done":
            key = r.numerics or NUMERICS_NOT_RECORDED
            counts[key] = counts.get(key, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0] == NUMERICS_NOT_RECORDED, kv[0])))


def numerics_note(counts: Mapping[str, int]) -> str:
    """One Markdown line saying under which numerics the table's trainings ran ("" if none finished).

    The same job gives the same bits under the same numerics and differs in the last bits under
    others, which training amplifies; a table whose cached jobs mix them says so.
    """
    if not counts:
        return ""
    parts = "; ".join(f"{k} ({v} job{'s' if v != 1 else ''})" for k, v in counts.items())
    if len(counts) == 1:
        return f"Trainings' numerics: {parts}."
    return (f"Trainings' numerics: **{len(counts)} different** — {parts}: jobs cached under other numerics (another "
            "machine's kernels or another thread count) reproduce their own numbers, not this machine's.")


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def _group(records: Iterable[JobRecord], *fields: str) -> dict[tuple, list[JobRecord]]:
    """The records by the values of their ``fields`` (e.g. ``row``, ``method``)."""
    out: dict[tuple, list[JobRecord]] = defaultdict(list)
    get = attrgetter(*fields)
    for r in records:
        value = get(r)
        out[value if len(fields) > 1 else (value,)].append(r)
    return out


_md, _tex_escape = markdown_table, tex_escape


def _tex(header: list[str], body: list[list[str]], caption: str, label: str, align: str | None = None) -> str:
    align = align or ("l" + "c" * (len(header) - 1))
    lines = ["\\begin{table}[ht]", "\\centering", "\\resizebox{\\textwidth}{!}{%", f"\\begin{{tabular}}{{{align}}}", "\\toprule",
             " & ".join(_tex_escape(h) for h in header) + " \\\\", "\\midrule"]
    lines += [" & ".join(r) + " \\\\" for r in body]
    lines += ["\\bottomrule", "\\end{tabular}}", f"\\caption{{{_tex_escape(caption)}}}", f"\\label{{{label}}}", "\\end{table}"]
    return "\n".join(lines) + "\n"


LEGEND = ("†k: k repetitions diverged (the loss exploded or became NaN, or ended above its start or more than "
          f"{REGRESSION_FACTOR:g} × the lowest its run reached) and were recovered by a retry with a lower learning rate "
          "and clipped gradients (kept in the mean); ‡k: k repetitions diverged on every attempt (excluded "
          f"from the mean); ↑k: k repetitions ended with a training loss more than {REGRESSION_FACTOR:g} × the lowest "
          "their run reached and were not retried (recovery.regression_factor off or larger; the last iterate kept, "
          "in the mean); —: no finished run.")


# --------------------------------------------------------------------------- evaluation


def evaluation_table(
    records: Sequence[JobRecord], rows: Mapping[str, str] | None = None, methods: Sequence[str] = P.METHODS,
    conventions: Sequence[str] = CONVENTIONS, name: str = "evaluation", protocol: str = "",
) -> Table:
    """The paper's "Evaluation results" table: RMSE, CS, DTWD per row and method, both conventions.

    Parameters
    ----------
    records : job records with ``row``, ``method``, ``status`` and ``<metric>_<convention>`` keys.
    rows : row label -> dataset (default the paper's a–f).
    methods : method labels, in column order.
    protocol : what the repetitions are (e.g. :func:`geods_cli.tables.experiment.describe_repetitions`),
        printed under the title and in the LaTeX captions; empty: "mean ± std over repetitions".

    Returns
    -------
    Table
        CSV columns :data:`EVAL_COLUMNS`; ``published`` holds the paper's mean (``>10`` for its
        bounds), empty where the paper has none; ``within_published`` (DTWD under
        ``paper_code``) is whether our mean is at most the published mean + 1 std.
    """
    rows = dict(P.ROWS if rows is None else rows)
    groups = _group(records, "row", "method")
    csv_rows: list[dict] = []
    md_parts, tex_parts = [f"# Evaluation results\n" + (f"\n{protocol}.\n" if protocol else "")], []
    over = protocol or "mean ± std over repetitions"
    for conv in conventions:
        header = ["row", "dataset"] + [f"{m.upper()} {METHOD_LABEL.get(me, me)}" for m in P.METRICS for me in methods]
        md_body, tex_body = [], []
        for row, dataset in rows.items():
            md_cells, tex_cells = [row, dataset], [row, _tex_escape(dataset)]
            for metric in P.METRICS:
                for method in methods:
                    c = cell(groups.get((row, method), []), f"{metric}_{conv}")
                    pub = P.EVALUATION.get(row, {}).get(metric, {}).get(P.published_method(method))
                    within = None
                    if (pub is not None and not pub.bound and metric == "dtwd" and conv == P.PUBLISHED_CONVENTION
                            and c.mean is not None):
                        within = c.mean <= pub.upper()
                    csv_rows.append({
                        "row": row, "method": method, "metric": metric, "convention": conv, "mean": c.mean, "std": c.std,
                        "published": "" if pub is None else (f">{pub.mean:g}" if pub.bound else pub.mean),
                        "published_std": None if pub is None else pub.std,
                        "published_convention": "" if pub is None else P.PUBLISHED_CONVENTION,
                        "n": c.n, "diverged": c.diverged, "recovered": c.recovered, "excluded": c.excluded, "missing": c.missing,
                        "within_published": "" if within is None else within, "dataset": dataset, "regressed": c.regressed,
                    })
                    ptxt = "" if pub is None else f" [{pub.text()}]"
                    check = "" if within is None else (" ✓" if within else " ✗")
                    md_cells.append(c.text() + ptxt + check)
                    tex_cells.append(c.text(latex=True) + ("" if pub is None else f" {{\\scriptsize [{_tex_escape(pub.text())}]}}"))
            md_body.append(md_cells)
            tex_body.append(tex_cells)
        note = ("published values (in brackets) are the paper's, computed by the authors' code (paper_code); "
                "they are repeated here for reference only" if conv != P.PUBLISHED_CONVENTION else
                "published values in brackets; ✓/✗: our DTWD mean within the published mean + 1 std")
        md_parts.append(f"## Convention `{conv}`\n\n{note}.\n\n" + _md(header, md_body))
        tex_parts.append(_tex(header, tex_body, f"Evaluation results ({conv}); {over}, published in brackets.",
                              f"tab:evaluation_{conv}"))
    md_parts.append(LEGEND + "\n")
    return Table(name, "Evaluation results", EVAL_COLUMNS, csv_rows, "\n".join(md_parts), "\n".join(tex_parts))


# --------------------------------------------------------------------------- training


TRAIN_COLUMNS = ["method", "quantity", "mean", "std", "n", "diverged", "recovered", "excluded", "missing",
                 "published", "published_std", "note", "regressed"]


def training_table(
    records: Sequence[JobRecord], timing: Mapping[str, Mapping] | None = None, machine: Mapping | None = None,
    methods: Sequence[str] = P.METHODS, name: str = "training",
) -> Table:
    """The paper's "Training results": final loss, seconds per epoch, epochs to convergence.

    Parameters
    ----------
    records : the evaluation protocol's job records (``final_loss``, ``seconds_per_epoch``,
        ``epochs``, ``converged``).
    timing : method -> ``{"seconds_per_epoch": median, ...}`` measured side by side in one
        process (:func:`geods_cli.tables.timing.side_by_side`); the ratios EF / method come from it.
    machine : a description of this machine (:func:`geods_cli.tables.timing.describe_machine`).
    """
    groups = _group(records, "method")
    timing = timing or {}
    csv_rows: list[dict] = []
    header = ["quantity"] + [METHOD_LABEL.get(m, m) for m in methods]
    quantities = [
        ("final_loss", "final loss (training MSE)"),
        ("seconds_per_epoch", "seconds / epoch (protocol runs)"),
        ("epochs", "epochs (to convergence or the budget)"),
        ("train_seconds", "seconds / run"),
    ]
    md_body, tex_body = [], []
    for key, label in quantities:
        md_cells, tex_cells = [label], [_tex_escape(label)]
        for m in methods:
            c = cell(groups.get((m,), []), key)
            pub = P.TRAINING.get(P.published_method(m), {}).get(key)
            csv_rows.append({"method": m, "quantity": key, "mean": c.mean, "std": c.std, "n": c.n, "diverged": c.diverged,
                             "recovered": c.recovered, "excluded": c.excluded, "missing": c.missing,
                             "published": None if pub is None else pub.mean, "published_std": None if pub is None else pub.std,
                             "note": "" if pub is None else P.TRAINING_MACHINE, "regressed": c.regressed})
            ptxt = "" if pub is None else f" [{fmt(pub.mean)} ± {fmt(pub.std)}]"
            if key == "train_seconds":
                ptxt = f" [{P.AUTHORS_RUN_SECONDS.get(P.published_method(m), '')} s, authors' runs]"
            md_cells.append(c.text() + ptxt)
            tex_cells.append(c.text(latex=True) + ("" if not ptxt else f" {{\\scriptsize {_tex_escape(ptxt.strip())}}}"))
        md_body.append(md_cells)
        tex_body.append(tex_cells)
    # converged fraction
    md_cells, tex_cells = ["converged (Δloss within tol) / finished"], ["converged / finished"]
    for m in methods:
        rs = [r for r in groups.get((m,), []) if r.status == "done"]
        k = sum(bool(r.converged) for r in rs)
        csv_rows.append({"method": m, "quantity": "converged_fraction", "mean": (k / len(rs)) if rs else None, "n": len(rs)})
        md_cells.append(f"{k}/{len(rs)}")
        tex_cells.append(f"{k}/{len(rs)}")
    md_body.append(md_cells)
    tex_body.append(tex_cells)
    # side-by-side timing and ratios
    ref = timing.get("euclideanizing_flow", {}).get("seconds_per_epoch")
    if timing:
        md_cells, tex_cells = ["seconds / epoch, side by side (median)"], ["s/epoch side by side"]
        md_r, tex_r = ["EF ÷ method (side by side) [paper]"], ["EF / method [paper]"]
        for m in methods:
            t = timing.get(m, {}).get("seconds_per_epoch")
            csv_rows.append({"method": m, "quantity": "seconds_per_epoch_side_by_side", "mean": t,
                             "n": timing.get(m, {}).get("rounds"), "note": "median over rounds, one process"})
            md_cells.append(fmt(t))
            tex_cells.append(fmt(t))
            ratio = (ref / t) if (ref and t and m != "euclideanizing_flow") else None
            pub_ratio = (P.TRAINING["euclideanizing_flow"]["seconds_per_epoch"].mean / P.TRAINING[m]["seconds_per_epoch"].mean
                         if m in P.TRAINING and m != "euclideanizing_flow" else None)
            csv_rows.append({"method": m, "quantity": "ef_time_ratio_side_by_side", "mean": ratio, "published": pub_ratio,
                             "note": "EF seconds/epoch divided by this method's"})
            md_r.append(f"{fmt(ratio)} [{fmt(pub_ratio)}]")
            tex_r.append(f"{fmt(ratio)} {{\\scriptsize [{fmt(pub_ratio)}]}}")
        md_body += [md_cells, md_r]
        tex_body += [tex_cells, tex_r]
    mach = _machine_text(machine)
    md = ("# Training results\n\n" + (f"Measured on: {mach}.\n\n" if mach else "")
          + f"Published values in brackets ({P.TRAINING_MACHINE}).\n\n" + _md(header, md_body) + "\n" + LEGEND + "\n")
    tex = _tex(header, tex_body, f"Training results, measured on {mach or 'this machine'}; published ({P.TRAINING_MACHINE}) in brackets.",
               "tab:training")
    return Table(name, "Training results", TRAIN_COLUMNS, csv_rows, md, tex)


def _machine_text(machine: Mapping | None) -> str:
    if not machine:
        return ""
    parts = [machine.get("cpu", ""), f"{machine.get('cores', '?')} cores",
             f"torch {machine.get('torch', '?')} ("
             + (f"{machine['torch_cpu_capability']} kernels, " if machine.get("torch_cpu_capability") else "")
             + f"{machine.get('threads_per_job', '?')} thread(s) per job, "
             f"{machine.get('n_jobs', '?')} job(s) at once)"]
    if machine.get("load_average"):
        parts.append(f"load average at start {machine['load_average']}")
    return ", ".join(p for p in parts if p)


# --------------------------------------------------------------------------- ablation


ABL_COLUMNS = ["layers", "width", "metric", "mean", "std", "n", "diverged", "recovered", "excluded", "missing",
               "published", "published_std", "unit", "regressed"]


def ablation_table(records: Sequence[JobRecord], layers: Sequence[int] = P.ABLATION_LAYERS,
                   widths: Sequence[int] = P.ABLATION_WIDTHS, name: str = "ablation") -> Table:
    """The appendix ablation: second-order MSE over layers × width (K, D spherical and fixed).

    Records carry ``row = "L<l>-W<w>"`` (see :func:`geods_cli.tables.experiment.expand_rows`),
    ``final_loss`` (training MSE) and ``test_mse``. The CSV is in plain MSE units; Markdown and
    LaTeX show MSE / 1e-3 like the paper. Which MSE the paper reports is not stated; its values
    are printed beside the training MSE.
    """
    groups = _group(records, "row")
    unit = P.ABLATION_UNIT
    csv_rows: list[dict] = []
    parts_md, parts_tex = ["# Ablation: second-order MSE (×1e-3), K and D spherical and fixed\n"], []
    for key, label in (("final_loss", "training MSE"), ("test_mse", "test MSE")):
        header = ["layers \\ width"] + [str(w) for w in widths]
        md_body, tex_body = [], []
        for l in layers:
            md_cells, tex_cells = [str(l)], [str(l)]
            for w in widths:
                c = cell(groups.get((f"L{l}-W{w}",), []), key)
                pub = P.ABLATION.get((l, w)) if key == "final_loss" else None
                csv_rows.append({"layers": l, "width": w, "metric": key, "mean": c.mean, "std": c.std, "n": c.n,
                                 "diverged": c.diverged, "recovered": c.recovered, "excluded": c.excluded, "missing": c.missing,
                                 "published": None if pub is None else pub.mean * unit,
                                 "published_std": None if pub is None else pub.std * unit, "unit": "MSE",
                                 "regressed": c.regressed})
                scaled = Cell(None if c.mean is None else c.mean / unit, None if c.std is None else c.std / unit,
                              c.n, c.diverged, c.recovered, c.excluded, c.missing, c.regressed)
                ptxt = "" if pub is None else f" [{pub.text(3)}]"
                md_cells.append(scaled.text() + ptxt)
                tex_cells.append(scaled.text(latex=True) + ("" if pub is None else f" {{\\scriptsize [{_tex_escape(pub.text(3))}]}}"))
            md_body.append(md_cells)
            tex_body.append(tex_cells)
        note = "published (paper appendix, 10 runs) in brackets" if key == "final_loss" else "no published counterpart"
        parts_md.append(f"## {label} ({note})\n\n" + _md(header, md_body))
        parts_tex.append(_tex(header, tex_body, f"Ablation, {label} / 1e-3 ({note}).", f"tab:ablation_{key}"))
    parts_md.append(LEGEND + "\n")
    return Table(name, "Ablation", ABL_COLUMNS, csv_rows, "\n".join(parts_md), "\n".join(parts_tex))
