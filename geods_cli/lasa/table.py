"""The LASA table: a row per shape, DTWD, RMSE, CS and grid-stability failures per method, a
summary line with wins on DTWD and mean ranks (Markdown, LaTeX and a long-format CSV), and its
caption's account of the grid check and the deployed columns.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from geods_cli.report import Table, fmt, markdown_table, tex_escape
from geods_cli.tables import published as P
from geods_cli.tables.builders import LEGEND, METHOD_LABEL, _group, _tex, cell
from geods_cli.tables.records import JobRecord
from geods_cli.tables.schema import ExperimentConfig

__all__ = ["LASA_COLUMNS", "LASA_METRICS", "lasa_table", "stability_note"]

LASA_METRICS = ("dtwd", "rmse", "cs")  # column order of the LASA table
LASA_COLUMNS = ["shape", "method", "metric", "convention", "mean", "std", "n", "diverged", "recovered", "excluded",
                "missing", "stability_failed", "stability_starts", "stability_followup_failed", "stability_followup_horizon",
                "stability_refined_failed", "stability_refined_dt", "stability_exact_failed", "stability_stuck_at_rest",
                "dtwd_rank", "regressed"]


def _followup(rs: Sequence[JobRecord], kind: str = "followup") -> tuple[int, float] | None:
    """(starts still failing in the follow-up, its horizon (``followup``, ``exact``) or step
    (``refined``)) over ``rs``, or None unless every record has it (:mod:`geods_cli.lasa.followup`)."""
    what = "dt" if kind == "refined" else "horizon"
    if not rs or any(r.value(f"stability_{kind}_failed") is None for r in rs):
        return None
    return sum(int(r.value(f"stability_{kind}_failed")) for r in rs), float(rs[0].value(f"stability_{kind}_{what}"))


def _stuck(rs: Sequence[JobRecord]) -> int | None:
    """Grid starts held at rest by the directional term's friction, summed over ``rs`` (None unless
    every record has the count: :func:`geods_cli.lasa.deploy.deployed_records`)."""
    if not rs or any(r.value("stability_stuck_at_rest") is None for r in rs):
        return None
    return sum(int(r.value("stability_stuck_at_rest")) for r in rs)


def _unstable_cell(failed: int, starts: int, diverged: int = 0, later: tuple[int, float] | None = None,
                   refined: tuple[int, float] | None = None, stuck: int | None = None,
                   exact: tuple[int, float] | None = None, latex: bool = False) -> str:
    """``failed/starts`` [``(k div.)``] [``[s held]``] [``→ n at T s``] [``→ m at dt h``]
    [``→ e in the exact flow``]: the grid check's cell."""
    if not starts:
        return "--" if latex else "—"
    text = f"{failed}/{starts}" + (f" ({diverged} div.)" if diverged else "") + (f" [{stuck} held]" if stuck else "")
    arrow = r" $\to$ " if latex else " → "
    if later is not None and failed:
        text += arrow + f"{later[0]} at {later[1]:g} s"
    if refined is not None and failed:
        text += ("; " if later is not None else arrow) + f"{refined[0]} at dt {refined[1]:g} s"
    if exact is not None and failed:
        text += ("; " if later is not None or refined is not None else arrow) + f"{exact[0]} in the exact flow"
    return text


def lasa_table(records: Sequence[JobRecord], shapes: Sequence[str], methods: Sequence[str] = P.METHODS,
               convention: str = "paper_code", name: str = "lasa", stability_note: str = "") -> Table:
    """LASA benchmark: one row per shape; DTWD, RMSE, CS and grid-stability failures per method.

    Metric values are expected in mm (the LASA task scales them back from the training units).
    The summary line counts, per method, the shapes it wins on DTWD (lowest mean; ties shared)
    and its mean DTWD rank (1 = best; a method without a finished run on a shape ranks last there). A method
    with no finished run on any shape (a deployment not measured yet) has neither: "—" in the table, None in the CSV.
    """
    groups = _group(records, "row", "method")
    csv_rows: list[dict] = []
    header = ["shape"] + [f"DTWD {METHOD_LABEL.get(m, m)}" for m in methods] + \
             [f"RMSE {METHOD_LABEL.get(m, m)}" for m in methods] + [f"CS {METHOD_LABEL.get(m, m)}" for m in methods] + \
             [f"unstable {METHOD_LABEL.get(m, m)}" for m in methods]
    md_body, tex_body = [], []
    wins: dict[str, float | None] = {m: 0.0 for m in methods}
    ranks: dict[str, list[float]] = {m: [] for m in methods}
    measured = {m: False for m in methods}
    unstable_total = {m: [0, 0] for m in methods}
    checked: dict[tuple[str, str], list] = {}  # (shape, method) -> finished records with a grid check
    for shape in shapes:
        cells = {(metric, m): cell(groups.get((shape, m), []), f"{metric}_{convention}") for metric in P.METRICS for m in methods}
        dt = {m: cells[("dtwd", m)].mean for m in methods}
        finite = [m for m in methods if dt[m] is not None]
        measured.update({m: True for m in finite})
        shape_rank: dict[str, float] = {}
        if finite:
            best = min(dt[m] for m in finite)
            winners = [m for m in finite if dt[m] == best]
            for m in winners:
                wins[m] += 1.0 / len(winners)
            vals = sorted(dt[m] for m in finite)
            for m in methods:
                if dt[m] is None:
                    shape_rank[m] = float(len(methods))
                else:  # average 1-based position of ties
                    shape_rank[m] = vals.index(dt[m]) + 1 + (vals.count(dt[m]) - 1) / 2
                ranks[m].append(shape_rank[m])
        stab = {}
        for m in methods:
            rs = checked[(shape, m)] = [r for r in groups.get((shape, m), [])
                                        if r.status == "done" and r.value("stability_starts") is not None]
            failed = sum(int(r.value("stability_failed")) for r in rs)
            starts = sum(int(r.value("stability_starts")) for r in rs)
            diverged = sum(int(r.value("stability_diverged") or 0) for r in rs)
            later, refined = _followup(rs), _followup(rs, "refined")
            stab[m] = (failed, starts, diverged, later, refined, _stuck(rs), _followup(rs, "exact"))
            unstable_total[m][0] += failed
            unstable_total[m][1] += starts
        for metric in P.METRICS:
            for m in methods:
                c = cells[(metric, m)]
                csv_rows.append({"shape": shape, "method": m, "metric": metric, "convention": convention, "mean": c.mean,
                                 "std": c.std, "n": c.n, "diverged": c.diverged, "recovered": c.recovered,
                                 "excluded": c.excluded, "missing": c.missing, "regressed": c.regressed,
                                 "stability_failed": stab[m][0] if stab[m][1] else None,
                                 "stability_starts": stab[m][1] if stab[m][1] else None,
                                 "stability_followup_failed": stab[m][3][0] if stab[m][3] else None,
                                 "stability_followup_horizon": stab[m][3][1] if stab[m][3] else None,
                                 "stability_refined_failed": stab[m][4][0] if stab[m][4] else None,
                                 "stability_refined_dt": stab[m][4][1] if stab[m][4] else None,
                                 "stability_exact_failed": stab[m][6][0] if stab[m][6] else None,
                                 "stability_stuck_at_rest": stab[m][5],
                                 "dtwd_rank": shape_rank.get(m) if metric == "dtwd" else None})
        md_cells = [shape]
        for metric in LASA_METRICS:
            best = min((cells[(metric, m)].mean for m in methods if cells[(metric, m)].mean is not None), default=None)
            for m in methods:
                t = cells[(metric, m)].text()
                md_cells.append(f"**{t}**" if metric == "dtwd" and best is not None and cells[(metric, m)].mean == best else t)
        md_cells += [_unstable_cell(*stab[m]) for m in methods]
        md_body.append(md_cells)
        tex_body.append([tex_escape(shape)] + [cells[(metric, m)].text(latex=True) for metric in LASA_METRICS for m in methods]
                        + [_unstable_cell(*stab[m], latex=True) for m in methods])
    # measured[m] implies ranks[m] is non-empty; a column never measured has neither wins nor a rank
    mean_rank = {m: (float(np.mean(ranks[m])) if measured[m] else None) for m in methods}
    wins = {m: (wins[m] if measured[m] else None) for m in methods}

    def summary(m: str, rank_label: str = "mean rank") -> str:
        return f"wins {wins[m]:g}, {rank_label} {fmt(mean_rank[m])}" if measured[m] else "—"

    every = {m: [r for shape in shapes for r in checked[(shape, m)]] for m in methods}
    later_total = {m: _followup(every[m]) for m in methods}
    refined_total = {m: _followup(every[m], "refined") for m in methods}
    exact_total = {m: _followup(every[m], "exact") for m in methods}
    stuck_total = {m: _stuck(every[m]) for m in methods}
    summary_md = ["**summary**"] + [summary(m) for m in methods] + \
                 [""] * (2 * len(methods)) + [_unstable_cell(*unstable_total[m], 0, later_total[m], refined_total[m],
                                                             stuck_total[m], exact_total[m]) for m in methods]
    md_body.append(summary_md)
    tex_body.append(["summary"] + [summary(m, "rank") for m in methods] + [""] * (2 * len(methods))
                    + [_unstable_cell(*unstable_total[m], 0, later_total[m], refined_total[m], stuck_total[m],
                                      exact_total[m], latex=True) for m in methods])
    for m in methods:
        csv_rows.append({"shape": "summary", "method": m, "metric": "dtwd_wins", "convention": convention, "mean": wins[m]})
        csv_rows.append({"shape": "summary", "method": m, "metric": "dtwd_mean_rank", "convention": convention, "mean": mean_rank[m]})
        csv_rows.append({"shape": "summary", "method": m, "metric": "unstable_starts", "convention": convention,
                         "stability_failed": unstable_total[m][0], "stability_starts": unstable_total[m][1],
                         "stability_followup_failed": later_total[m][0] if later_total[m] else None,
                         "stability_followup_horizon": later_total[m][1] if later_total[m] else None,
                         "stability_refined_failed": refined_total[m][0] if refined_total[m] else None,
                         "stability_refined_dt": refined_total[m][1] if refined_total[m] else None,
                         "stability_exact_failed": exact_total[m][0] if exact_total[m] else None,
                         "stability_stuck_at_rest": stuck_total[m]})
    md = ("# LASA handwriting benchmark\n\n"
          f"Mean ± std over seeds; DTWD and RMSE in mm and mm/s (`{convention}` convention), CS dimensionless; "
          "bold: best DTWD of the row. unstable: grid starts (bounding box enlarged by 30 %) ending farther than 1 % "
          "of the data's extent from the attractor, summed over seeds (k div.: k of them blew up or ended farther than "
          "one extent; the rest stalled; [s held]: s of the grid starts are held at rest for ever by the directional "
          "term's friction in the exact flow (|F| ≤ λ_dir at ẋ = 0), whether or not the time-stepped check lets them "
          "creep out; → k at T s: the failed starts run again to T s, k still failing; "
          "→ k at dt h s: the failed starts run again with the finer step h, k still failing; "
          "→ k in the exact flow: the failed starts through the model's closed-form solution, no time step)."
          + (f" {stability_note}" if stability_note else "") + "\n\n" + markdown_table(header, md_body) + "\n" + LEGEND + "\n")
    tex = _tex(header, tex_body, f"LASA benchmark ({convention}); mean ± std over seeds.", "tab:lasa")
    t = Table(name, "LASA benchmark", LASA_COLUMNS, csv_rows, md, tex)
    t.notes = [f"{METHOD_LABEL.get(m, m)}: " + (f"{wins[m]:g} wins, mean rank {fmt(mean_rank[m])}, " if measured[m] else "not measured, ")
               + f"{unstable_total[m][0]}/{unstable_total[m][1]} unstable starts"
               + (f" ({later_total[m][0]} at {later_total[m][1]:g} s)" if later_total[m] else "")
               + (f" ({refined_total[m][0]} at dt {refined_total[m][1]:g} s)" if refined_total[m] else "")
               + (f" ({exact_total[m][0]} in the exact flow)" if exact_total[m] else "")
               + (f" [{stuck_total[m]} held at rest]" if stuck_total[m] else "") for m in methods]
    return t


def stability_note(exp: ExperimentConfig) -> str:
    """The grid-check settings, for the table's caption (horizon, step, integrator)."""
    from geods_cli.dynamics.directional import PULL_ALLOWANCE

    st = exp.stability
    if not st.enabled:
        return ""
    method = st.method or "explicit Euler (1st order) / semi-implicit Euler (2nd order)"
    note = (f"Grid check: {st.grid}×{st.grid} starts, {st.horizon:g} s from rest, dt {st.dt:g} s, {method}, "
            "no modifier (the trained system as is)")
    name = lambda m: METHOD_LABEL.get(m, m)  # noqa: E731
    deployed = []
    sf, d = exp.speed_floor, exp.deploy
    if sf.enabled:
        deployed.append(f"{name(sf.label)}: the {name(sf.base)} model never slower than {sf.rho:g} × |K(x − x*)| "
                        "(same paths, time reparametrised)")
    if d.enabled:
        o = d.directional
        deployed.append(f"{name(d.label)}: the {name(d.base)} model of the same split plus directional dissipation "
                        f"toward its {name(d.reference)} model, λ_dir = {o.strength:g}"
                        + (" inside G⁻¹" if o.in_metric else "")
                        + (" (unit vectors in the metric G)" if o.norm == "metric" else "")
                        + (f", not raising the energy above {o.energy_cap:g} × the training data's largest"
                           if o.energy_cap is not None else "")
                        + (f", nor below {o.energy_floor:g} × that energy (no cycle through x*'s neighbourhood)"
                           if o.energy_floor is not None else "")
                        + (f", its power at most {o.descent_budget:g} (× the data's largest V over {name(d.reference)}'s "
                           "largest potential φ₁) times the rate φ₁ falls (V + κφ₁ never rises: no cycle)"
                           if o.descent_budget is not None else "")
                        + (f", ẋ/|ẋ| smoothed at {o.speed_scale:g} × the data's median speed"
                           if o.speed_scale is not None else "")
                        + (f", its push along f₁ without an uphill part at rest (gate at {o.gate_at_rest:g} × that speed)"
                           if o.gate_at_rest is not None and o.gate_mode == "push" else "")
                        + (f", the base's pull against f₁ at rest capped at {PULL_ALLOWANCE:g} × the push (gate at {o.gate_at_rest:g} × that speed)"
                           if o.gate_at_rest is not None and o.gate_mode == "pull" else "")
                        + (f", its test rollouts in {d.eval_substeps} steps per sample" if d.eval_substeps != 1 else ""))
    if deployed:
        note += ", except (no retraining) " + "; ".join(deployed)
    return note + "."
