"""The measurement scripts under docs/analysis/ (their arithmetic; the measurements are in docs/reproduction.md)."""

from __future__ import annotations

import csv
import importlib.util
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest

from geods_cli.data import Dataset, Trajectory, split
from geods_cli.tables.published import EVALUATION

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "docs" / "analysis" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


splits = _load("arm_split_distribution")


def test_protocol_seeds_map_to_the_splits_geods_draws():
    t = np.linspace(0.0, 1.0, 20)
    line = lambda k: Trajectory(t=t, x=np.outer(1 - t, [k + 1.0, 1.0]), v=np.outer(-np.ones(20), [k + 1.0, 1.0]),  # noqa: E731
                                a=None, name=f"d{k}")
    ds = Dataset(name="lines", dim=2, trajectories=[line(k) for k in range(7)], attractor=np.zeros(2))
    for seed in range(8):
        train = tuple(sorted(split(ds, seed=seed)[0].meta["split"]["train"]))
        k = splits.random_protocol_index(seed)
        assert splits.SPLITS[k] == train
        assert split(ds, seed=0, index=k)[0].meta["split"]["train"] == list(train)


def test_chance_below_exact_and_monte_carlo():
    rng = np.random.default_rng(1)
    v = np.array([0.0, 1.0])
    # mean of k fair coin flips <= 0.5: k = 3 -> P(at most 1 one) = 4/8, k = 5 -> P(at most 2) = 16/32
    assert splits.chance_below(v, 0.5, 3, rng) == pytest.approx(0.5)
    assert splits.chance_below(v, 0.5, 5, rng) == pytest.approx(0.5, abs=0.005)
    assert splits.chance_below(v, 0.2, 3, rng) == pytest.approx(1 / 8)
    assert splits.chance_below(np.array([2.0, 3.0, 7.0]), 1.0, 3, rng) == 0.0


def _fake_table(tmp_path: Path, row: str, costs: dict[int, dict[int, float]]) -> Path:
    """A table run whose jobs.csv and per-trajectory CSVs give split k's test demo j the cost costs[k][j]."""
    table = tmp_path / "table"
    table.mkdir()
    records = []
    for k, per in costs.items():
        ev = tmp_path / f"job{k}" / "eval"
        ev.mkdir(parents=True)
        with (ev / "per_trajectory.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["trajectory", "dtwd_paper_code"])
            for j, c in per.items():
                w.writerow([f"demo2_{j + 1}", c])
        records.append({"row": row, "method": "first_order", "rep": k, "status": "done",
                        "dtwd_paper_code": np.mean(list(per.values())), "eval_run": str(ev)})
    with (table / "jobs.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(records[0]))
        w.writeheader()
        w.writerows(records)
    return table


def test_split_analysis_end_to_end(tmp_path):
    """Demo 7 (index 6) costs 1.0 as a test trajectory, every other 0.1: the per-demo table finds it,
    and the shares of splits within the published bound follow from which splits test it."""
    costs = {k: {j: (1.0 if j == 6 else 0.1) for j in range(7) if j not in tr}
             for k, tr in enumerate(combinations(range(7), 4))}
    table = _fake_table(tmp_path, "b", costs)
    text = splits.analyse(table)
    d = np.array([np.mean(list(c.values())) for c in costs.values()])
    pub = EVALUATION["b"]["dtwd"]["first_order"]
    assert f"| b | 35 | {d.mean():.2f} ± {d.std():.2f} |" in text
    assert f"| {(d <= pub.mean + pub.std).mean():.2f} |" in text
    assert "| 7 | 1.00 (15) |" in text and "| 1 | 0.10 (15) |" in text
    assert (table / "analysis" / "split_distribution.png").stat().st_size > 0
    with pytest.raises(SystemExit, match="already holds a split analysis"):
        splits.analyse(table)


combine = _load("lasa_combine")


def _lasa_records(shapes, methods, seed):
    """Job records as a geods lasa run has them (mm), with a grid check on every cell."""
    rng = np.random.default_rng(seed)
    out = []
    for s in shapes:
        for m in methods:
            out.append({"row": s, "method": m, "status": "done", "recovered": bool(rng.random() < 0.3),
                        "diverged": False, "dtwd_paper_code": float(rng.uniform(10, 100)),
                        "rmse_paper_code": float(rng.uniform(1, 5)), "cs_paper_code": float(rng.uniform(0, 0.1)),
                        "stability_failed": int(rng.integers(0, 5)), "stability_starts": 100})
    return out


def _summary(rows):
    return {(r["method"], r["metric"]): (r.get("mean"), r.get("stability_failed")) for r in rows if r["shape"] == "summary"}


def test_lasa_combine_rebuilds_the_single_run_table(tmp_path):
    """EF and ours in separate tables, two seeds each: the combined table has the wins, mean ranks,
    per-cell means and grid counts of the one table built from every job record."""
    from geods_cli.tables import builders as B

    shapes, ef, ours = ["Angle", "Sine", "Worm"], ["euclideanizing_flow"], ["first_order", "second_order"]
    recs = {seed: _lasa_records(shapes, ef + ours, seed) for seed in (0, 1)}
    paths = []
    for seed, rs in recs.items():
        for name, ms in (("ef", ef), ("ours", ours)):
            t = B.lasa_table([r for r in rs if r["method"] in ms], shapes, methods=ms, name="lasa")
            folder = tmp_path / f"{name}{seed}"
            B.write_table(t, folder)
            paths.append(folder / "lasa.csv")
    whole = B.lasa_table(recs[0] + recs[1], shapes, methods=ef + ours)
    combined, sources = combine.combine(paths)
    assert _summary(combined.rows) == _summary(whole.rows)
    cells = lambda t: {(r["shape"], r["method"], r["metric"]): (round(r["mean"], 9), r["stability_failed"])  # noqa: E731
                       for r in t.rows if r["shape"] != "summary"}
    assert cells(combined) == cells(whole)
    assert combined.markdown == whole.markdown  # the same cells, marks (†) and summary line, to the digit
    assert [(len(ms), n) for _, ms, n in sources] == [(1, 3), (2, 3), (1, 3), (2, 3)]
    # the command: a new folder with the tables and the sources, refusing to overwrite
    out = combine.main([str(tmp_path / "both"), *map(str, paths), "--methods", "first_order,euclideanizing_flow"])
    assert {p.name for p in out.iterdir()} == {"lasa.md", "lasa.tex", "lasa.csv", "sources.md"}
    header = next(line for line in (out / "lasa.md").read_text().splitlines() if line.startswith("| shape"))
    assert header.index("DTWD 1st") < header.index("DTWD EF") and "2nd" not in header
    with pytest.raises(SystemExit, match="exists"):
        combine.main([str(out), str(paths[0])])
    with pytest.raises(SystemExit, match="not in any input"):
        combine.main([str(tmp_path / "x"), str(paths[0]), "--methods", "second_order"])
    (tmp_path / "bad.csv").write_text("row,method\nb,first_order\n")
    with pytest.raises(SystemExit, match="not a LASA table"):
        combine.main([str(tmp_path / "y"), str(tmp_path / "bad.csv")])


tail = _load("arm_rollout_tail")


def test_rollout_tail_share_and_entry_time():
    """A rollout that creeps near x* for its last half against a demonstration that does not: the pairs
    near x* carry the cost of the creep, and the entry time is where the rollout crosses the ball."""
    demo = np.linspace([1.0, 0.0], [0.0, 0.0], 101)
    rollout = np.concatenate([np.linspace([1.0, 0.0], [0.03, 0.0], 100), np.tile([[0.03, 0.01]], (100, 1))])
    s = tail_share(rollout, demo, np.zeros(2), dt=0.1)
    dist = np.linalg.norm(rollout - demo[-1], axis=-1)
    assert s["pairs"] >= 200 and s["dtwd"] > 0
    assert 0.5 < s["near_share"] <= 1.0          # the creep's 100 points at 0.032 from x* dominate
    assert s["enters_ball_s"] == float("inf") and dist.min() > 0.02
    s2 = tail_share(rollout, demo, np.zeros(2), dt=0.1, ball=0.035)
    assert s2["enters_ball_s"] == pytest.approx(9.9)   # sample 99 (x = 0.030); sample 98 is at 0.0398
    flat = tail_share(demo, demo, np.zeros(2), dt=0.1)
    assert flat["dtwd"] == 0.0 and flat["near_share"] == 0.0


tail_share = tail.tail_share


spikes = _load("loss_spikes")


def test_loss_spikes_finds_a_run_that_ended_on_a_spike(tmp_path):
    smooth = np.geomspace(1.0, 1e-3, 100)
    spiky = smooth.copy()
    spiky[-3:] = [5e-3, 4e-3, 3e-3]  # ends 3x above its minimum 1e-3 · (1e3)^(-96/99)
    rec = spikes.spike_record(spiky)
    assert rec["min_epoch"] == 97 and rec["epochs"] == 100
    assert rec["ratio"] == pytest.approx(3e-3 / smooth[96]) and rec["tail_ratio"] == pytest.approx(smooth[50] / smooth[96])
    assert spikes.spike_record(smooth)["ratio"] == 1.0
    table = tmp_path / "table"
    table.mkdir()
    rows = []
    for k, loss in enumerate((smooth, spiky)):
        run = tmp_path / f"job{k}" / "train"
        run.mkdir(parents=True)
        with (run / "history.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["epoch", "loss", "lr", "seconds"])
            w.writerows([i + 1, v, 0.01, i] for i, v in enumerate(loss))
        rows.append({"row": "b", "method": "first_order", "rep": k, "status": "done", "train_run": str(run),
                     "dtwd_paper_code": 0.4})
    rows.append({**rows[1], "method": "deployed"})  # shares job 1's training: counted once
    with (table / "jobs.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    text = spikes.analyse(table)
    assert "| first_order | 2 | " in text and "deployed" not in text
    assert text.count("| b | first_order | 1 |") == 1 and "| b | first_order | 0 |" not in text
    assert (table / "analysis" / "loss_spikes.csv").read_text().count("\n") == 3
    with pytest.raises(SystemExit, match="already holds"):
        spikes.analyse(table)


jobs_cmp = _load("compare_jobs")


def test_compare_jobs_matches_by_key_and_finds_the_differing_ones(tmp_path):
    cols = ["key", "row", "method", "rep", "status", "final_loss", "dtwd_paper_code", "numerics"]
    a = [["k1", "b", "first_order", 0, "done", "2.5e-05", "0.40", ""],
         ["k2", "b", "first_order", 1, "done", "3.0e-05", "0.50", ""],
         ["k3", "d", "first_order", 0, "done", "1.0e-04", "3.00", ""],
         ["k1", "b", "first_order+sf", 0, "done", "2.5e-05", "0.30", ""]]  # a deployed column on k1's training
    b = [["k1", "b", "first_order", 0, "done", "2.5e-05", "0.40", "torch X, AVX2 kernels, AuthenticAMD, 1 thread"],
         ["k2", "b", "first_order", 1, "done", "3.0e-05", "0.55", "torch X, AVX2 kernels, AuthenticAMD, 1 thread"],
         ["k4", "e", "first_order", 0, "done", "1.0e-04", "0.30", ""]]
    paths = []
    for name, rows in (("a", a), ("b", b)):
        p = tmp_path / f"{name}.csv"
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            w.writerows(rows)
        paths.append(p)
    assert jobs_cmp.rel_diff("0.50", "0.55") == pytest.approx(0.05 / 0.55) and jobs_cmp.rel_diff("1", "1.0") == 0.0
    text = jobs_cmp.compare(*paths)
    assert "2 jobs in both; 1 only in A, 1 only in B." in text
    assert f"| first_order | 2 | 1 | 0 | {0.05 / 0.55:.3g} |" in text  # k1 identical, k2's DTWD differs
    assert "| b | first_order | 1 | 3.0e-05 | 3.0e-05 | 0.50 | 0.55 |" in text and "first_order+sf" not in text
    assert "Numerics recorded in A: not recorded." in text and "recorded in B: torch X, AVX2" in text
    other = tmp_path / "c.csv"
    other.write_text("key,status\nzz,done\n")
    with pytest.raises(SystemExit, match="share no job key"):
        jobs_cmp.compare(paths[0], other)


def test_deploy_probe_reads_none_and_refuses_unfinished_or_missing_jobs(tmp_path):
    probe = _load("deploy_probe")
    assert probe._value("none") is None and probe._value("NULL") is None and probe._value("0.5") == 0.5
    base, ref = tmp_path / "second", tmp_path / "first"
    base.mkdir()
    ref.mkdir()
    with pytest.raises(SystemExit, match="has no metrics.json"):
        probe.main(["Snake", str(base), str(ref)])
    (base / "metrics.json").write_text('{"status": "done"}')
    (ref / "metrics.json").write_text('{"status": "failed"}')
    with pytest.raises(SystemExit, match="must be finished"):
        probe.main(["Snake", str(base), str(ref), "--descent-budget", "none"])
