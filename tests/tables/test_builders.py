"""Table builders from synthetic job records: published column, divergence marking, the three
renderings and their shapes (no training)."""

from __future__ import annotations

import csv
import io

import pytest

from geods_cli.runs import NUMERICS_NOT_RECORDED
from geods_cli.tables import builders as B
from geods_cli.tables import published as P
from geods_cli.tables.records import JobRecord


def _job(**fields):
    """A synthetic job record: ``fields`` as ``metrics.json`` would hold them (a job key and
    experiment filled in)."""
    return JobRecord.from_json({"key": "0123abcd", "experiment": "evaluation", "row": "a", "method": "first_order",
                                "rep": 0, **fields})


def _rec(row, method, rep, status="done", diverged=False, recovered=False, value=1.0, **extra):
    r = {"experiment": "evaluation", "row": row, "method": method, "rep": rep, "status": status,
         "diverged": diverged, "recovered": recovered}
    if status == "done":
        for m in ("rmse", "cs", "dtwd"):
            for c in ("paper_code", "paper_text"):
                r[f"{m}_{c}"] = value * (10 if c == "paper_code" else 1)
        r.update(final_loss=1e-3 * value, seconds_per_epoch=0.01 * value, epochs=100, converged=True, train_seconds=1.0)
    r.update(extra)
    return _job(**r)


def _records():
    recs = []
    for row in "abcdef":
        for method, base in (("euclideanizing_flow", 0.3), ("first_order", 0.01), ("second_order", 0.012)):
            for rep in range(3):
                recs.append(_rec(row, method, rep, value=base * (1 + rep)))
    # row c, EF: one repetition recovered after a divergence, one diverged on every attempt
    recs = [r for r in recs if not (r.row == "c" and r.method == "euclideanizing_flow" and r.rep > 0)]
    recs.append(_rec("c", "euclideanizing_flow", 1, diverged=True, recovered=True, value=0.5))
    recs.append(_rec("c", "euclideanizing_flow", 2, status="diverged", diverged=True))
    # row f, second order: one job failed (missing)
    recs = [r for r in recs if not (r.row == "f" and r.method == "second_order" and r.rep == 2)]
    recs.append(_job(row="f", method="second_order", rep=2, status="error", error="boom"))
    return recs


def _csv_rows(table):
    return list(csv.DictReader(io.StringIO(table.csv())))


def test_evaluation_csv_columns_published_and_counts():
    t = B.evaluation_table(_records())
    rows = _csv_rows(t)
    assert list(rows[0]) == B.EVAL_COLUMNS
    assert set(["row", "method", "metric", "convention", "mean", "std", "published", "diverged"]) <= set(rows[0])
    assert len(rows) == 6 * 3 * 3 * 2  # rows x methods x metrics x conventions
    get = {(r["row"], r["method"], r["metric"], r["convention"]): r for r in rows}
    a2 = get[("a", "second_order", "dtwd", "paper_code")]
    assert float(a2["published"]) == 0.15 and float(a2["published_std"]) == 0.06
    assert a2["published_convention"] == "paper_code"
    # mean over the 3 reps of 10 * 0.012 * (1, 2, 3)
    assert float(a2["mean"]) == pytest.approx(0.24) and a2["n"] == "3"
    # the paper's ">10" bounds stay strings; DTWD of 0.24 > 0.15 + 0.06 is outside
    assert get[("c", "euclideanizing_flow", "rmse", "paper_code")]["published"] == ">10"
    assert a2["within_published"] == "false"
    assert get[("a", "first_order", "dtwd", "paper_code")]["within_published"] == "true"  # 0.2 <= 0.36
    # divergence never averaged away: counted and excluded
    c_ef = get[("c", "euclideanizing_flow", "dtwd", "paper_code")]
    assert (c_ef["diverged"], c_ef["recovered"], c_ef["excluded"], c_ef["n"]) == ("2", "1", "1", "2")
    assert float(c_ef["mean"]) == pytest.approx(10 * (0.3 + 0.5) / 2)
    f2 = get[("f", "second_order", "dtwd", "paper_code")]
    assert (f2["missing"], f2["n"]) == ("1", "2")


def test_evaluation_markdown_and_latex_mark_divergence():
    t = B.evaluation_table(_records())
    md = t.markdown
    assert "## Convention `paper_code`" in md and "## Convention `paper_text`" in md
    table_lines = [ln for ln in md.splitlines() if ln.startswith("| ")]
    assert len(table_lines) == 2 * (1 + 6)  # header + 6 rows per convention
    header = table_lines[0].split("|")[1:-1]
    assert all(len(ln.split("|")[1:-1]) == len(header) for ln in table_lines)  # no stray pipes
    row_c = next(ln for ln in table_lines if ln.startswith("| c |"))
    assert "†1" in row_c and "‡1" in row_c
    assert "[>10]" in row_c and "[0.15 ± 0.06]" in md
    assert "(1 missing)" in next(ln for ln in table_lines if ln.startswith("| f |"))
    marks = sum(ln.count("✗") + ln.count("✓") for ln in table_lines)
    assert marks == 6 * 2 + 4  # DTWD under paper_code: 1st and 2nd order, EF where the paper has no ">10"
    tex = t.latex
    assert tex.count("\\begin{tabular}") == 2 and tex.count("\\end{tabular}") == 2
    assert "$^{\\dagger1}$" in tex and "$^{\\ddagger1}$" in tex and "$\\pm$" in tex


def test_a_run_that_ended_far_above_its_lowest_loss_is_marked_and_kept_in_the_mean():
    recs = [_rec("b", "euclideanizing_flow", 0, value=0.2, loss_regression=63.0),
            _rec("b", "euclideanizing_flow", 1, value=0.4, loss_regression=9.9),  # below the factor: not marked
            _rec("b", "first_order", 0, value=0.01)]  # an older record without the field: not marked
    t = B.evaluation_table(recs, rows={"b": "arm2_demo2"})
    get = {(r["method"], r["metric"], r["convention"]): r for r in _csv_rows(t)}
    ef = get[("euclideanizing_flow", "dtwd", "paper_code")]
    assert (ef["regressed"], ef["n"], ef["diverged"]) == ("1", "2", "0")
    assert float(ef["mean"]) == pytest.approx(10 * 0.3)
    assert get[("first_order", "dtwd", "paper_code")]["regressed"] == "0"
    row_b = next(ln for ln in t.markdown.splitlines() if ln.startswith("| b |"))
    assert row_b.count("↑1") == 3  # RMSE, CS and DTWD of EF
    assert "$^{\\uparrow1}$" in t.latex and "↑k" in t.markdown


def test_missing_cell_reads_dash():
    t = B.evaluation_table([_rec("a", "first_order", 0)], rows={"a": "arm2_demo1"})
    assert "—" in t.markdown  # EF and 2nd order have no run
    rows = _csv_rows(t)
    ef = next(r for r in rows if r["method"] == "euclideanizing_flow" and r["metric"] == "dtwd")
    assert ef["mean"] == "" and ef["n"] == "0"


def test_training_table_with_side_by_side_ratios():
    timing = {"euclideanizing_flow": {"seconds_per_epoch": 0.06, "rounds": 5},
              "first_order": {"seconds_per_epoch": 0.01, "rounds": 5},
              "second_order": {"seconds_per_epoch": 0.03, "rounds": 5}}
    t = B.training_table(_records(), timing, {"cpu": "test cpu", "cores": 2, "torch": "x", "n_jobs": 2, "threads_per_job": 1})
    rows = _csv_rows(t)
    ratio = {r["method"]: r for r in rows if r["quantity"] == "ef_time_ratio_side_by_side"}
    assert float(ratio["first_order"]["mean"]) == pytest.approx(6.0)
    assert float(ratio["second_order"]["mean"]) == pytest.approx(2.0)
    assert float(ratio["first_order"]["published"]) == pytest.approx(0.017 / 0.003)
    assert ratio["euclideanizing_flow"]["mean"] == ""
    assert "test cpu" in t.markdown and "2 cores" in t.markdown
    loss = next(r for r in rows if r["method"] == "second_order" and r["quantity"] == "final_loss")
    assert float(loss["published"]) == pytest.approx(1.1e-3)
    lines = [ln for ln in t.markdown.splitlines() if ln.startswith("| ")]
    assert all(len(ln.split("|")) == len(lines[0].split("|")) for ln in lines)


def test_ablation_table_grid_and_units():
    recs = []
    for l in P.ABLATION_LAYERS:
        for w in P.ABLATION_WIDTHS:
            for rep in range(2):
                recs.append(_job(row=f"L{l}-W{w}", method="second_order", rep=rep, status="done",
                                 final_loss=1e-4 * l * (1 + rep), test_mse=2e-4 * l))
    t = B.ablation_table(recs)
    rows = _csv_rows(t)
    assert len(rows) == 36 * 2
    cell = next(r for r in rows if r["layers"] == "2" and r["width"] == "32" and r["metric"] == "final_loss")
    assert float(cell["mean"]) == pytest.approx(3e-4) and float(cell["published"]) == pytest.approx(0.133e-3)
    md_rows = [ln for ln in t.markdown.splitlines() if ln.startswith("| 2 |")]
    assert md_rows and "0.3 ± 0.1 [0.133 ± 0.020]" in md_rows[0]


def test_write_table_three_files(tmp_path):
    t = B.evaluation_table(_records())
    paths = B.write_table(t, tmp_path / "out")
    assert [p.suffix for p in paths] == [".md", ".tex", ".csv"]
    assert all(p.stat().st_size > 0 for p in paths)


def test_euclidean_damping_variant_is_compared_with_the_published_second_order():
    recs = [_rec("b", "second_order_euclidean", k, value=0.05) for k in range(2)]
    t = B.evaluation_table(recs, rows={"b": "arm2_demo2"}, methods=["second_order_euclidean"])
    get = {(r["metric"], r["convention"]): r for r in _csv_rows(t)}
    cell = get[("dtwd", "paper_code")]
    assert float(cell["published"]) == 0.70 and float(cell["published_std"]) == 0.24
    assert cell["within_published"] == "true"  # 0.5 <= 0.70 + 0.24
    assert "2nd (Eucl. damping)" in t.markdown
    assert P.published_method("first_order") == "first_order"


def test_machine_description_names_the_cpu_kernels(monkeypatch, tmp_path):
    """machine.json records what makes the same job's floats differ between machines: the CPU's
    identity, its SIMD extensions and torch's kernel set; the training table's caption names the kernels."""
    import torch

    from geods_cli import runs
    from geods_cli.tables import timing

    fake = tmp_path / "cpuinfo"
    fake.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 1\n"
                    "model name\t: AMD EPYC\nstepping\t: 1\nflags\t\t: fpu sse4_2 avx avx2 fma sha_ni\n\n"
                    "processor\t: 1\nflags\t\t: avx512f\n")
    monkeypatch.setattr(runs, "CPUINFO", fake)
    m = timing.describe_machine(n_jobs=2, threads_per_job=1)
    assert m["cpu"] == "AMD EPYC"
    assert m["cpu_id"] == "vendor_id AuthenticAMD, cpu family 25, model 1, stepping 1"
    assert m["cpu_simd"] == "sse4_2 avx avx2 fma"  # the first processor's flags only, in SIMD_FLAGS order
    assert m["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    text = B._machine_text(m)
    assert f"{m['torch_cpu_capability']} kernels" in text and "AMD EPYC" in text
    assert "kernels" not in B._machine_text({k: v for k, v in m.items() if k != "torch_cpu_capability"})


def test_numerics_names_torch_its_kernels_the_cpu_vendor_and_the_threads(monkeypatch, tmp_path):
    """The string a job record carries: what decides a training's bits (docs/findings.md §4)."""
    import torch

    from geods_cli import runs

    fake = tmp_path / "cpuinfo"
    fake.write_text("processor\t: 0\nvendor_id\t: GenuineIntel\n\n")
    monkeypatch.setattr(runs, "CPUINFO", fake)
    old = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = runs.numerics()
        torch.set_num_threads(2)
        two = runs.numerics()
    finally:
        torch.set_num_threads(old)
    capability = torch.backends.cpu.get_cpu_capability()
    assert one == f"torch {torch.__version__}, {capability} kernels, GenuineIntel, 1 thread"
    assert two == f"torch {torch.__version__}, {capability} kernels, GenuineIntel, 2 threads"
    monkeypatch.setattr(runs, "CPUINFO", tmp_path / "none")  # no /proc/cpuinfo: the architecture instead
    assert runs.platform.machine() in runs.numerics()


def test_numerics_note_says_when_a_tables_jobs_ran_under_different_numerics():
    a, b = "torch 2.13.0+cpu, AVX2 kernels, AuthenticAMD, 1 thread", "torch 2.13.0+cpu, AVX512 kernels, GenuineIntel, 1 thread"
    recs = [_job(status="done", numerics=a), _job(status="done", numerics=a), _job(status="done", numerics=b),
            _job(status="done"), _job(status="diverged", numerics=b), _job(status="error")]
    counts = B.numerics_counts(recs)
    assert counts == {a: 2, b: 1, NUMERICS_NOT_RECORDED: 1} and list(counts)[0] == a  # finished jobs only, most frequent first
    note = B.numerics_note(counts)
    assert "**3 different**" in note and f"{a} (2 jobs)" in note and f"{NUMERICS_NOT_RECORDED} (1 job)" in note
    same = B.numerics_note(B.numerics_counts(recs[:2]))
    assert same == f"Trainings' numerics: {a} (2 jobs)." and "different" not in same
    assert B.numerics_note({}) == ""


def test_regressed_is_the_one_rule_for_the_mark_and_the_retry():
    r = _job(status="done", loss_regression=50.0)
    assert B.regressed(r) and B.regressed(r, 20.0) and not B.regressed(r, 100.0)
    assert not B.regressed(r, None) and not B.regressed(_job(status="done", loss_regression=None))
    assert B.loss_regressed(50.0, 20.0) and not B.loss_regressed(None) and not B.loss_regressed(float("nan"))
