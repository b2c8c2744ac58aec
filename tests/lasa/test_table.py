"""The LASA table (a row per shape, wins and mean ranks on DTWD, the grid check's cells with their
follow-ups) and its caption."""

from __future__ import annotations

import csv
import io

import pytest

from geods_cli.lasa.table import lasa_table as _lasa_table, stability_note
from geods_cli.tables import published as P
from geods_cli.config import DirectionalSpec
from geods_cli.tables.records import JobRecord
from geods_cli.tables.schema import DeployConfig, ExperimentConfig, SpeedFloorConfig, StabilityConfig


def lasa_table(records, *args, **kwargs):
    """The LASA table of synthetic records given as ``metrics.json`` would hold them (key and experiment filled in)."""
    return _lasa_table([JobRecord.from_json({"key": "0123abcd", "experiment": "lasa", **r}) for r in records],
                       *args, **kwargs)


def _csv_rows(table):
    return list(csv.DictReader(io.StringIO(table.csv())))


def _rec(shape, method, rep, value=1.0, **extra):
    r = {"row": shape, "method": method, "rep": rep, "status": "done", "diverged": False, "recovered": False}
    for m in ("rmse", "cs", "dtwd"):
        for c in ("paper_code", "paper_text"):
            r[f"{m}_{c}"] = value * (10 if c == "paper_code" else 1)
    r.update(extra)
    return r


def test_lasa_table_wins_and_ranks():
    recs = []
    for shape, vals in (("Angle", (3.0, 1.0, 2.0)), ("Sshape", (3.0, 2.0, 1.0)), ("GShape", (1.0, 1.0, 5.0))):
        for m, v in zip(P.METHODS, vals):
            recs.append({"row": shape, "method": m, "rep": 0, "status": "done", "dtwd_paper_code": v, "rmse_paper_code": v,
                         "cs_paper_code": 0.1, "stability_failed": 1 if m == "euclideanizing_flow" else 0, "stability_starts": 100})
    t = lasa_table(recs, ["Angle", "Sshape", "GShape"])
    rows = _csv_rows(t)
    summ = {(r["method"], r["metric"]): r for r in rows if r["shape"] == "summary"}
    assert float(summ[("first_order", "dtwd_wins")]["mean"]) == pytest.approx(1.5)   # Angle + half of the GShape tie
    assert float(summ[("second_order", "dtwd_wins")]["mean"]) == pytest.approx(1.0)
    assert float(summ[("euclideanizing_flow", "dtwd_wins")]["mean"]) == pytest.approx(0.5)
    assert float(summ[("first_order", "dtwd_mean_rank")]["mean"]) == pytest.approx((1 + 2 + 1.5) / 3)
    assert summ[("euclideanizing_flow", "unstable_starts")]["stability_failed"] == "3"
    assert "**1 ± 0**" in t.markdown
    lines = [ln for ln in t.markdown.splitlines() if ln.startswith("| ")]
    assert len(lines) == 1 + 3 + 1 and all(len(ln.split("|")) == len(lines[0].split("|")) for ln in lines)


def test_lasa_table_column_never_measured_has_no_wins_or_rank():
    """A column with no finished cell on any shape (e.g. a deployment not measured yet) is "—" in the
    summary and None in the CSV, not "wins 0, mean rank <last>": it was not beaten, it is missing."""
    recs = []
    for shape, vals in (("Angle", (3.0, 1.0)), ("Sshape", (1.0, 2.0))):
        for m, v in zip(P.METHODS[:2], vals):
            recs.append({"row": shape, "method": m, "rep": 0, "status": "done", "dtwd_paper_code": v, "rmse_paper_code": v,
                         "cs_paper_code": 0.1, "stability_failed": 0, "stability_starts": 100})
    t = lasa_table(recs, ["Angle", "Sshape"], methods=list(P.METHODS))
    summ = {(r["method"], r["metric"]): r for r in _csv_rows(t) if r["shape"] == "summary"}
    absent = P.METHODS[2]
    assert summ[(absent, "dtwd_wins")]["mean"] == "" and summ[(absent, "dtwd_mean_rank")]["mean"] == ""
    assert float(summ[(P.METHODS[0], "dtwd_wins")]["mean"]) == pytest.approx(1.0)
    assert float(summ[(P.METHODS[0], "dtwd_mean_rank")]["mean"]) == pytest.approx(1.5)
    line = next(ln for ln in t.markdown.splitlines() if ln.startswith("| **summary**"))
    assert line.split("|")[2 + 2].strip() == "—" and "wins 1, mean rank 1.5" in line


def test_lasa_table_marks_a_run_that_ended_far_above_its_lowest_loss():
    recs = [_rec("Angle", "euclideanizing_flow", 0, value=0.2, loss_regression=63.0),
            _rec("Angle", "euclideanizing_flow", 1, value=0.4, loss_regression=9.9),  # below the factor: not marked
            _rec("Angle", "first_order", 0, value=0.01)]  # an older record without the field: not marked
    lasa = lasa_table(recs, ["Angle"], methods=["euclideanizing_flow", "first_order"])
    assert "↑1" in lasa.markdown and {r["regressed"] for r in _csv_rows(lasa) if r["method"] == "euclideanizing_flow"
                                       and r["shape"] == "Angle"} == {"1"}


def test_lasa_table_shows_the_followup():
    recs = [{"row": s, "method": "first_order", "rep": k, "status": "done", "dtwd_paper_code": 1.0,
             "rmse_paper_code": 1.0, "cs_paper_code": 0.1, "stability_failed": f, "stability_starts": 100,
             "stability_followup_failed": g, "stability_followup_horizon": 3000.0}
            for s, k, f, g in (("Angle", 0, 18, 0), ("Angle", 1, 5, 2), ("Sshape", 0, 0, 0))]
    t = lasa_table(recs, ["Angle", "Sshape"], methods=["first_order"])
    assert "23/200 → 2 at 3000 s" in t.markdown
    assert "0/100 →" not in t.markdown  # nothing to follow up
    summary = [r for r in t.rows if r["shape"] == "summary" and r["metric"] == "unstable_starts"][0]
    assert summary["stability_followup_failed"] == 2 and summary["stability_followup_horizon"] == 3000.0
    assert r"$\to$ 2 at 3000 s" in t.latex
    # a record without the follow-up: the cell and the summary say nothing about it
    t2 = lasa_table(recs[:1] + [{**recs[1], "stability_followup_failed": None}], ["Angle"], methods=["first_order"])
    assert not [ln for ln in t2.markdown.splitlines() if ln.startswith("| ") and "→" in ln]
    # the finer-step re-run, alone or after the longer horizon
    fine = [{**r, "stability_refined_failed": g // 2, "stability_refined_dt": 0.0005} for r, g in zip(recs, (0, 2, 0))]
    t3 = lasa_table(fine, ["Angle", "Sshape"], methods=["first_order"])
    assert "23/200 → 2 at 3000 s; 1 at dt 0.0005 s" in t3.markdown
    alone = [{k: v for k, v in r.items() if "followup" not in k} for r in fine]
    assert "23/200 → 1 at dt 0.0005 s" in lasa_table(alone, ["Angle"], methods=["first_order"]).markdown
    row = [r for r in t3.rows if r["shape"] == "summary" and r["metric"] == "unstable_starts"][0]
    assert row["stability_refined_failed"] == 1 and row["stability_refined_dt"] == 0.0005
    # the exact-flow re-run, after the finer step or alone
    both = [{**r, "stability_exact_failed": 0, "stability_exact_horizon": 300.0} for r in alone]
    assert "23/200 → 1 at dt 0.0005 s; 0 in the exact flow" in lasa_table(both, ["Angle"], methods=["first_order"]).markdown
    exact = [{k: v for k, v in r.items() if "refined" not in k} for r in both]
    t4 = lasa_table(exact, ["Angle", "Sshape"], methods=["first_order"])
    assert "23/200 → 0 in the exact flow" in t4.markdown and "(0 in the exact flow)" in t4.notes[0]
    assert [r for r in t4.rows if r["shape"] == "summary" and r["metric"] == "unstable_starts"][0]["stability_exact_failed"] == 0


def test_lasa_table_shows_the_starts_held_at_rest():
    recs = [{"row": s, "method": "second_order_dd", "rep": 0, "status": "done", "dtwd_paper_code": 1.0,
             "rmse_paper_code": 1.0, "cs_paper_code": 0.1, "stability_failed": f, "stability_starts": 100,
             "stability_stuck_at_rest": h} for s, f, h in (("Angle", 0, 27), ("Sshape", 2, 0))]
    t = lasa_table(recs, ["Angle", "Sshape"], methods=["second_order_dd"])
    assert "0/100 [27 held]" in t.markdown and "2/100 |" in t.markdown and "2/200 [27 held]" in t.markdown
    row = [r for r in t.rows if r["shape"] == "summary" and r["metric"] == "unstable_starts"][0]
    assert row["stability_stuck_at_rest"] == 27 and "[27 held at rest]" in t.notes[0]
    # a record without the count (e.g. a trained method): nothing said
    plain = lasa_table([{k: v for k, v in r.items() if k != "stability_stuck_at_rest"} for r in recs],
                         ["Angle", "Sshape"], methods=["second_order_dd"])
    assert not [ln for ln in plain.markdown.splitlines() if ln.startswith("| ") and "held]" in ln]


def test_lasa_caption_names_the_grid_settings():
    note = stability_note(ExperimentConfig(stability=StabilityConfig(enabled=True, horizon=1500.0, method="rk4")))
    assert "1500 s" in note and "rk4" in note and "no modifier" in note
    assert stability_note(ExperimentConfig()) == ""
    printed = DirectionalSpec(energy_cap=None, descent_budget=None, speed_scale=None, gate_at_rest=None)
    both = stability_note(ExperimentConfig(stability=StabilityConfig(enabled=True),
                                           deploy=DeployConfig(enabled=True, directional=printed),
                                           speed_floor=SpeedFloorConfig(enabled=True, floor=0.25)))
    assert "except (no retraining)" in both and "0.25 × |K(x − x*)|" in both and "λ_dir = 20" in both
    assert "energy" not in both and "steps per sample" not in both
    opts = stability_note(ExperimentConfig(stability=StabilityConfig(enabled=True),
                                           deploy=DeployConfig(enabled=True, directional=DirectionalSpec(
                                               descent_budget=None, speed_scale=None, gate_at_rest=None),
                                               eval_substeps=5)))
    # the default column: the deploy group's settings, each named
    default = stability_note(ExperimentConfig(stability=StabilityConfig(enabled=True), deploy=DeployConfig(enabled=True)))
    assert "energy above 0.25 ×" in default and "0.1 × the data's median speed" in default and "capped" in default
    assert "energy above 0.25 ×" in opts and "in 5 steps per sample" in opts
