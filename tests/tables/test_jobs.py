"""Job keys, deterministic directories, reuse/skip of finished jobs, divergence recovery, and the
experiment configs composing into jobs."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from geods_cli.tables.experiment import compose_train, expand_rows, experiment_jobs
from geods_cli.tables.jobs import is_complete, read_record, run_job, run_job_safe
from geods_cli.tables.jobspec import FORMAT, JobSpec, SpecError, job_dir, job_key, make_spec
from geods_cli.tables.records import JobRecord, RecordError
from geods_cli.tables.sweep import launch, pending
from geods_cli.tables.schema import ExperimentConfig, GridConfig, SweepConfig

TINY = ["train=paper", "model=first_order", "data.n_points=60", "model.psi.hidden=[8,8]", "train.max_epochs=20",
        "train.checkpoint_every=10"]
RECOVERY = {"retries": 2, "lr_factor": 1e-4, "grad_clip": 1.0, "soft_factor": 1.0}


@pytest.fixture(scope="module")
def tiny_cfg(data_root):
    return compose_train([*TINY, f"data.root={data_root}"])


def _spec(cfg, **kw):
    return make_spec("t", "a", "first_order", 0, cfg, evaluate=False, recovery=RECOVERY, **kw)


def _record(spec, **fields):
    """A finished record of ``spec``'s job as ``metrics.json`` holds it (``fields`` added)."""
    return {"format": FORMAT, "key": spec.key, "experiment": spec.experiment, "row": spec.row, "method": spec.method,
            "rep": spec.rep, "status": "done", **fields}


#: A spec's JSON as the code before the typed specs wrote it (volatile keys included), and its key then.
PINNED = {
    "format": 2, "experiment": "evaluation", "row": "a", "method": "first_order", "rep": 3,
    "train": {"dataset": "arm2_demo1", "seed": 3, "run_dir": "/somewhere", "name": "x", "resume": None,
              "data": {"root": "datasets", "n_points": 100, "split_index": None},
              "model": {"kind": "first_order", "psi": {"hidden": [16, 16]}},
              "train": {"lr": 0.01, "max_epochs": 40, "threads": 1, "checkpoint_every": 20, "compile": False}},
    "evaluate": True, "eval": {"dt": 0.02, "horizon": 10.0}, "test_mse": False,
    "stability": {"enabled": True, "grid": 4, "margin": 0.3, "tol": 0.01, "horizon": 20.0, "dt": 0.02, "method": None},
    "recovery": {"retries": 1, "lr_factor": 0.5, "grad_clip": 1.0, "soft_factor": 1.0, "regression_factor": 10.0},
    "info": {"length_scale": 0.1, "shape": "Angle"},
}


def test_the_key_of_a_fixed_spec_is_the_one_the_dict_specs_gave():
    """The typed spec serialises to the JSON the plain-dict specs wrote, so its key (and every job
    folder's name) is unchanged bit for bit; a spec read back keeps its key and JSON."""
    assert job_key(PINNED) == "1c71fc95"
    spec = JobSpec.from_json({**PINNED, "key": "1c71fc95"})
    assert spec.key == "1c71fc95" and spec.to_json() == {**PINNED, "key": "1c71fc95"}
    fresh = JobSpec(**{k: getattr(spec, k) for k in ("experiment", "row", "method", "rep", "train", "evaluate", "eval",
                                                     "test_mse", "stability", "recovery", "info")})
    assert fresh.key == "1c71fc95" and fresh.stability.grid == 4 and fresh.recovery.regression_factor == 10.0
    bare = {**PINNED, "stability": None, "info": {},
            "recovery": {"retries": 0, "lr_factor": 0.5, "grad_clip": None, "soft_factor": None, "regression_factor": None}}
    assert job_key(bare) == "418e9229"
    assert JobSpec("evaluation", "a", "first_order", 3, PINNED["train"], eval=spec.eval).key == "418e9229"
    with pytest.raises(SpecError, match=r"plan\.json, job 0: not a job spec: 'rep' is '3'"):
        JobSpec.from_json({**PINNED, "key": "1c71fc95", "rep": "3"}, "plan.json, job 0")


def test_a_malformed_record_is_one_error_naming_its_file(tmp_path):
    folder = tmp_path / "job"
    folder.mkdir()
    (folder / "metrics.json").write_text(json.dumps({"status": "done", "key": "0123abcd", "row": "a", "rep": "0",
                                                     "final_loss": "low"}))
    with pytest.raises(RecordError) as err:
        read_record(folder)
    msg = str(err.value)
    assert msg.startswith(str(folder / "metrics.json") + ": not a job record: ")
    assert "no 'experiment'" in msg and "no 'method'" in msg and "'rep' is '0'" in msg and "'final_loss' is 'low'" in msg
    with pytest.raises(RecordError, match="is none of done, diverged"):
        JobRecord.from_json({"key": "k", "experiment": "e", "row": "a", "method": "m", "rep": 0, "status": "finished"})
    with pytest.raises(RecordError, match="a JSON object expected, got list"):
        JobRecord.from_json([1], folder / "metrics.json")
    (folder / "metrics.json").write_text("[1]")
    with pytest.raises(RecordError, match="metrics.json: not a job record"):
        is_complete(folder)


def test_key_ignores_volatile_settings_and_tracks_results(tiny_cfg):
    a = _spec(tiny_cfg)
    b = _spec(replace(tiny_cfg, run_dir="/elsewhere", name="x", train=replace(tiny_cfg.train, threads=4)))
    c = _spec(replace(tiny_cfg, train=replace(tiny_cfg.train, lr=0.02)))
    d = _spec(replace(tiny_cfg, seed=1))
    assert a.key == b.key == job_key(a.to_json())
    assert len({a.key, c.key, d.key}) == 3
    assert job_dir(Path("J"), a) == Path("J/t/a/first_order") / f"rep0-{a.key}"
    assert _spec(tiny_cfg, info={"shape": "x"}).key == a.key  # info is bookkeeping only


def test_the_key_is_versioned_and_hashes_every_setting_defaults_included(tiny_cfg):
    """A changed option at any depth, a new option (present at its default) and a new format each
    give a new key: a job folder is reused only by the code that would have written it."""
    a = _spec(tiny_cfg)
    assert a.format == FORMAT
    changed = [
        _spec(replace(tiny_cfg, data=replace(tiny_cfg.data, settle_tail=0.05))),
        _spec(replace(tiny_cfg, train=replace(tiny_cfg.train, keep_best=not tiny_cfg.train.keep_best))),
        make_spec("t", "a", "first_order", 0, tiny_cfg, evaluate=False, recovery={**RECOVERY, "regression_factor": 100.0}),
    ]
    assert len({a.key, *(c.key for c in changed)}) == 4
    older = json.loads(json.dumps(a.to_json()))
    del older["train"]["data"]["settle_tail"]  # a spec written before the option existed
    assert job_key(older) != a.key
    assert job_key({**a.to_json(), "format": FORMAT - 1}) != a.key


def test_a_cached_job_that_blew_up_is_retried_from_its_cached_attempt(tmp_path, tiny_cfg, workdir):
    """A record written before blow-ups counted as divergence (same key): its model ended 500 x above its
    run's lowest loss. With the regression check it is not finished; running it reads attempt 0 from the
    cache (not retrained), counts it as diverged and trains attempt 1 with the lower learning rate."""
    recovery = {"retries": 1, "lr_factor": 0.5, "grad_clip": 1.0, "soft_factor": 1.0, "regression_factor": 10.0}
    spec = make_spec("t", "a", "first_order", 0, tiny_cfg, evaluate=False, recovery=recovery)
    folder = job_dir(tmp_path, spec)
    train = folder / "train"
    train.mkdir(parents=True)
    (train / "history.csv").write_text("epoch,loss,lr,seconds\n1,1.0,0.01,0\n2,0.001,0.01,1\n3,0.5,0.01,2\n")
    (train / "metrics.json").write_text(json.dumps({"final_loss": 0.5, "epochs": 3, "diverged": False}))
    old = _record(spec, final_loss=0.5, train_run=str(train), attempts=1)
    (folder / "metrics.json").write_text(json.dumps(old))  # no loss_regression: computed from the history
    measured = [folder / "eval", folder / "deployed-0123abcd", folder / "followup-0123abcd", folder / "exact-0123abcd"]
    for m in measured:  # measured from attempt 0's model: stale once the job is redone
        m.mkdir()
        (m / "metrics.json").write_text("{}")
    (folder / "stability.npz").write_bytes(b"")
    assert not is_complete(folder, spec.key, 10.0) and is_complete(folder, spec.key, None)
    assert is_complete(folder, spec.key, 1000.0)
    assert pending([(spec, folder)]) == [0]
    rec = run_job(spec, folder)
    log = json.loads(rec.attempt_log)
    assert log[0]["diverged"] and "500 x the lowest of the run" in log[0]["reason"] and log[0]["epochs"] == 3
    assert json.loads((train / "metrics.json").read_text())["epochs"] == 3  # attempt 0 not retrained
    assert not any(m.exists() for m in measured) and not (folder / "stability.npz").exists()
    assert not log[1]["diverged"] and log[1]["lr"] == pytest.approx(0.5 * tiny_cfg.train.lr)
    assert rec.status == "done" and rec.recovered and rec.attempts == 2
    assert rec.train_run.endswith("train-retry1") and rec.loss_regression <= 10.0
    assert is_complete(folder, spec.key, 10.0) and pending([(spec, folder)]) == []


def test_loss_regression_from_the_history_and_filled_in_for_older_records(tmp_path):
    from geods_cli.tables.jobs import loss_regression, with_loss_regression

    run = tmp_path / "train"
    run.mkdir()
    (run / "history.csv").write_text("epoch,loss,lr,seconds\n1,5.0,0.01,0\n2,0.05,0.01,1\n3,3.0,0.01,2\n")
    assert loss_regression(run, 3.0) == pytest.approx(60.0)
    assert loss_regression(run, 0.05) == pytest.approx(1.0)  # a kept best iterate
    assert loss_regression(tmp_path / "nowhere", 3.0) is None and loss_regression(run, None) is None
    job = {"key": "0123abcd", "experiment": "t", "row": "a", "method": "first_order", "rep": 0}
    old = JobRecord.from_json({**job, "status": "done", "train_run": str(run), "final_loss": 3.0})
    assert with_loss_regression(old).loss_regression == pytest.approx(60.0) and old.loss_regression is None
    assert with_loss_regression(replace(old, loss_regression=2.0)).loss_regression == 2.0
    assert with_loss_regression(JobRecord.from_json({**job, "status": "diverged"})).loss_regression is None
    assert "loss_regression" not in JobRecord.from_json({**job, "status": "diverged"}).to_json()


def test_an_evaluation_of_another_attempts_model_is_not_reused(tmp_path, monkeypatch):
    from geods_cli.tables import jobs as J

    folder = tmp_path / "eval"
    folder.mkdir()
    (folder / "metrics.json").write_text(json.dumps({"dtwd_paper_code": 4.8}))
    (folder / "config.yaml").write_text("command: evaluate\nrun: job/train\n")
    calls = []

    def fake_evaluate(cfg):
        calls.append(cfg.run)
        Path(cfg.run_dir).mkdir(parents=True)
        (Path(cfg.run_dir) / "metrics.json").write_text(json.dumps({"dtwd_paper_code": 0.5}))

    monkeypatch.setattr("geods_cli.tasks.run_evaluate", fake_evaluate)
    spec = JobSpec("t", "a", "first_order", 0, {})
    assert J._evaluate(Path("job/train"), folder, spec)["dtwd_paper_code"] == 4.8 and calls == []  # its own: reused
    assert J._evaluate(Path("job/train-retry1"), folder, spec)["dtwd_paper_code"] == 0.5
    assert calls == ["job/train-retry1"]


def test_finished_record_is_reused_without_training(tmp_path, tiny_cfg):
    spec = _spec(tiny_cfg)
    folder = job_dir(tmp_path, spec)
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps(_record(spec, final_loss=0.5)))
    assert is_complete(folder, spec.key) and not is_complete(folder, "other")
    assert run_job(spec, folder).final_loss == 0.5
    assert not (folder / "train").exists()
    assert pending([(spec, folder)]) == []
    # a record of another key (changed settings) or an error is not complete
    (folder / "metrics.json").write_text(json.dumps({**_record(spec), "key": "deadbeef"}))
    assert pending([(spec, folder)]) == [0]
    (folder / "metrics.json").write_text("{not json")
    assert read_record(folder) is None


def test_job_trains_once_then_reuses_and_recovers_from_divergence(tmp_path, tiny_cfg, workdir):
    cfg = replace(tiny_cfg, train=replace(tiny_cfg.train, lr=1000.0))  # explodes at once
    spec = _spec(cfg, test_mse=True)
    folder = job_dir(tmp_path / "jobs", spec)
    rec = run_job(spec, folder)
    log = json.loads(rec.attempt_log)
    assert rec.status == "done" and rec.diverged and rec.recovered and rec.attempts == 2
    assert log[0]["diverged"] and not log[1]["diverged"]
    assert log[1]["lr"] == pytest.approx(0.1) and log[1]["grad_clip"] == 1.0
    assert (folder / "train" / "metrics.json").is_file() and (folder / "train-retry1" / "checkpoint.pt").is_file()
    assert rec.test_mse > 0 and rec.final_loss < rec.first_loss
    assert rec.loss_regression >= 1.0  # the last iterate's loss over the lowest of the run
    assert rec.job_seconds > 0  # both attempts and the test MSE, for the sweep's time on N workers
    from geods_cli.runs import numerics

    assert rec.numerics == numerics()  # trained in this process, under its threads
    stamp = (folder / "metrics.json").stat().st_mtime_ns
    assert run_job(spec, folder) == rec and (folder / "metrics.json").stat().st_mtime_ns == stamp
    # lost job record and lost train metrics (killed after the last checkpoint): trained again, same result
    (folder / "metrics.json").unlink()
    (folder / "train-retry1" / "metrics.json").unlink()
    again = run_job(spec, folder)
    assert again.final_loss == pytest.approx(rec.final_loss, rel=1e-6)


def test_every_attempt_diverging_is_reported_not_averaged(tmp_path, tiny_cfg, workdir):
    cfg = replace(tiny_cfg, train=replace(tiny_cfg.train, lr=1000.0))
    spec = make_spec("t", "a", "first_order", 0, cfg, evaluate=False,
                     recovery={"retries": 0, "lr_factor": 0.5, "grad_clip": None, "soft_factor": 1.0})
    rec = run_job(spec, job_dir(tmp_path, spec))
    assert rec.status == "diverged" and rec.final_loss is None and not rec.recovered
    assert is_complete(job_dir(tmp_path, spec), spec.key)  # final: not retried on the next run


def test_a_failing_job_is_recorded_and_retried(tmp_path, tiny_cfg):
    spec = _spec(replace(tiny_cfg, dataset="no_such_dataset"))
    folder = job_dir(tmp_path, spec)
    rec = run_job_safe(spec, folder)
    assert rec.status == "error" and "no_such_dataset" in rec.error
    assert (folder / "error.txt").is_file() and not is_complete(folder)
    res = launch([(spec, folder)], SweepConfig(launcher="inline"), tmp_path / "plan.json", tmp_path / "hydra")
    assert res[0].status == "error"
    assert json.loads((tmp_path / "plan.json").read_text())["jobs"][0]["dir"] == str(folder)


def test_rows_grid_and_experiment_jobs(tmp_path, data_root):
    exp = ExperimentConfig(name="abl", grid=GridConfig(layers=[1, 3], widths=[8]), methods={"m": TINY[:1]},
                           reps=2, common=TINY[1:], evaluate=False)
    rows = expand_rows(exp)
    assert rows == {"L1-W8": ["model.psi.hidden=[8]"], "L3-W8": ["model.psi.hidden=[8,8,8]"]}
    jobs = experiment_jobs(exp, tmp_path, str(data_root))
    assert [(s.row, s.rep) for s, _ in jobs] == [("L1-W8", 0), ("L3-W8", 0), ("L1-W8", 1), ("L3-W8", 1)]
    assert jobs[1][0].train["model"]["psi"]["hidden"] == [8, 8, 8]
    assert [s.train["seed"] for s, _ in jobs] == [0, 0, 1, 1]
    assert len({d for _, d in jobs}) == 4


def test_exhaustive_splits_set_the_split_index(tmp_path, data_root):
    """``splits: exhaustive``: rep r trains on the r-th train set (``data.split_index = r``), seeded
    ``seed_offset + r``; the random protocol's keys do not carry the (null) index."""
    from geods_cli.errors import ConfigError
    from geods_cli.tables.schema import check_experiment

    kw = dict(name="ev", rows={"a": ["dataset=arm2_demo1"]}, methods={"m": TINY[:1]}, reps=3, common=TINY[1:],
              evaluate=False)
    rand = experiment_jobs(ExperimentConfig(**kw), tmp_path, str(data_root))
    exh = experiment_jobs(ExperimentConfig(**kw, splits="exhaustive", seed_offset=10), tmp_path, str(data_root))
    assert [s.train["data"]["split_index"] for s, _ in rand] == [None] * 3
    assert [s.train["data"]["split_index"] for s, _ in exh] == [0, 1, 2]
    assert [s.train["seed"] for s, _ in exh] == [10, 11, 12]
    assert len({d for _, d in rand + exh}) == 6
    with pytest.raises(ConfigError, match=r"ev.splits = 'all' is not one of random, exhaustive"):
        check_experiment(ExperimentConfig(**kw, splits="all"), "ev")


def test_the_evaluation_table_says_what_its_repetitions_are():
    """The table's line under its title and its LaTeX caption: random splits and their seeds, or every split."""
    from geods_cli.tables import builders as B
    from geods_cli.tables.experiment import describe_repetitions

    rand = describe_repetitions(ExperimentConfig(reps=5))
    exh = describe_repetitions(ExperimentConfig(reps=35, splits="exhaustive", seed_offset=2))
    assert rand == "mean ± std over 5 repetitions, each a random train/test split drawn from its seed (seeds 0–4)"
    assert exh.startswith("mean ± std over 35 repetitions, repetition k trained on the k-th of all train/test splits")
    assert "k = 0–34" in exh and "model seeds 2–36" in exh
    assert describe_repetitions(ExperimentConfig(reps=1)).endswith("(seed 0)")
    rec = JobRecord.from_json({"key": "0123abcd", "experiment": "t", "row": "a", "method": "first_order", "rep": 0,
                               "status": "done", "dtwd_paper_code": 0.1})
    t = B.evaluation_table([rec], rows={"a": "arm2_demo1"}, methods=["first_order"], protocol=exh)
    assert t.markdown.startswith("# Evaluation results\n\n" + exh + ".\n")
    assert "mean $\\pm$ std over 35 repetitions" in t.latex and "k = 0--34" in t.latex and "–" not in t.latex
    plain = B.evaluation_table([rec], rows={"a": "arm2_demo1"}, methods=["first_order"])
    assert "mean $\\pm$ std over repetitions" in plain.latex and "repetitions" not in plain.markdown.split("##")[0]


def test_reproduce_configs_compose(data_root):
    """Every experiment of both profiles composes into valid train configs (the full ones are
    only composed here; the quick ones run end to end in the slow test)."""
    from geods_cli.compose import compose
    from geods_cli.config import typed
    from geods_cli.errors import ConfigError
    from geods_cli.tables.schema import ReproduceConfig, check_reproduce

    full = typed(ReproduceConfig, compose("reproduce", []))
    quick = typed(ReproduceConfig, compose("reproduce", ["profile=quick"]))
    lasa = typed(ReproduceConfig, compose("lasa", ["profile=quick"]))
    check_reproduce(full), check_reproduce(quick), check_reproduce(lasa)
    assert (full.evaluation.reps, len(full.evaluation.rows), full.ablation.grid.layers) == (5, 6, [1, 2, 3, 4, 5, 6])
    assert full.ablation.grid.widths == [8, 16, 32, 64, 128, 256] and full.lasa.reps == 3
    assert quick.profile == "quick" and quick.evaluation.name == "evaluation_quick"
    assert lasa.tables == ["lasa"] and lasa.lasa.lasa.shapes == ["Angle", "Sshape"]
    for profile in (full.lasa, lasa.lasa):  # the deployed column: x* its only equilibrium (the pull gate)
        d = profile.deploy.directional
        assert (d.gate_mode, d.gate_at_rest, d.speed_scale) == ("pull", 1.0, 0.1)
        assert profile.speed_floor.rho == 0.02 if profile is full.lasa else profile.speed_floor.rho == 0.1
    jobs = experiment_jobs(full.evaluation, Path("J"), str(data_root))
    assert len(jobs) == 6 * 4 * 5  # EF, first, second (Theorem 1), second (Euclidean damping)
    ef = next(s for s, _ in jobs if s.method == "euclideanizing_flow").train
    assert (ef["model"]["n_layers"], ef["model"]["n_features"], ef["model"]["lengthscale"]) == (10, 200, 1.5)
    assert ef["train"]["lr"] == 0.01 and ef["train"]["max_epochs"] == 5000
    for s, _ in jobs:  # the manifold methods start flat (the paper's text), the authors' network otherwise
        if s.method != "euclideanizing_flow":
            assert s.train["model"]["psi"]["init"] == "near_zero" and s.train["model"]["psi"]["hidden"] == [64, 64]
    abl = experiment_jobs(replace(full.ablation, reps=1), Path("J"), str(data_root))
    assert len(abl) == 36 and abl[-1][0].train["model"]["psi"]["hidden"] == [256] * 6
    assert not abl[0][0].train["model"]["stiffness"]["learnable"]
    assert abl[0][0].train["model"]["damping"]["structure"] == "spherical"
    with pytest.raises(ConfigError, match=r"tables\[0\] = 'nope' is not one of evaluation, training, ablation, lasa"):
        check_reproduce(replace(full, tables=["nope"]))
    # every setting of the LASA deployment columns can be overridden on the command line, in both profiles
    from dataclasses import fields

    from dataclasses import is_dataclass as dataclass_fields

    from geods_cli.config import DirectionalSpec
    from geods_cli.tables.schema import DeployConfig, SpeedFloorConfig

    for extra in ([], ["profile=quick"]):
        for group, schema in (("deploy", DeployConfig), ("speed_floor", SpeedFloorConfig),
                              ("deploy.directional", DirectionalSpec)):
            node = lasa.lasa
            for part in group.split("."):
                node = getattr(node, part)
            over = [f"lasa.{group}.{f.name}={getattr(node, f.name)}" for f in fields(schema)
                    if not dataclass_fields(getattr(node, f.name))]
            over = [o.replace("=None", "=null") for o in over]
            typed(ReproduceConfig, compose("lasa", extra + over))


def test_tables_from_finished_jobs_only_train_nothing(tmp_path, data_root, workdir):
    """sweep.run=false: the tables of a reproduction still running (or stopped), nothing trained;
    the jobs not finished are counted as missing."""
    import csv

    from geods_cli.compose import compose
    from geods_cli.config import typed
    from geods_cli.commands import COMMANDS

    schema, task = COMMANDS["reproduce"]
    cfg = typed(schema, compose("reproduce", [
        "profile=quick", f"jobs_dir={tmp_path / 'jobs'}", f"data_root={data_root}", "tables=[evaluation]",
        "evaluation.only_rows=[a]", "sweep.run=false", f"out_dir={tmp_path / 'tables'}", "figures=false"]))
    out = task(cfg)
    rows = list(csv.DictReader((out / "evaluation.csv").open()))
    assert rows and all(r["mean"] == "" and r["n"] == "0" and r["missing"] == "2" for r in rows)
    assert not list((tmp_path / "jobs").rglob("train"))
    assert "No job recorded its seconds" in (out / "sweep_time.md").read_text()


def test_the_sweep_time_is_estimated_from_the_records_seconds(tmp_path):
    """sweep_time.md: the finished records' job seconds, the longest job named, N workers' bounds."""
    from geods_cli.reproduce import _sweep_time
    from geods_cli.tables.records import JobRecord

    recs = [JobRecord(key=f"k{i}", experiment="evaluation", row="a", method="ef", rep=i, status="done", job_seconds=s)
            for i, s in enumerate((600.0, 300.0, 300.0))]
    recs.append(JobRecord(key="k9", experiment="evaluation", row="b", method="ef", rep=0, status="error"))
    summary = _sweep_time(recs, tmp_path)
    page = (tmp_path / "sweep_time.md").read_text()
    assert summary["sweep_longest_job"] == "evaluation/a/ef/rep0" and summary["sweep_job_seconds"] == 1200.0
    assert "3 of 4 jobs" in page and "| 2 | 10.0 min | 10.0 min |" in page and "| 1 | 20.0 min |" in page


def test_a_table_of_jobs_cached_under_different_numerics_says_so(tmp_path, data_root, workdir, capsys):
    """Cached jobs keep their key across machines (their settings are the same) but not their bits: a table
    whose trainings ran under different numerics (kernels, vendor, threads) says so in every table, in
    metrics.json and on stderr; one whose trainings agree names theirs."""
    from geods_cli.compose import compose
    from geods_cli.config import typed
    from geods_cli.commands import COMMANDS

    schema, task = COMMANDS["reproduce"]
    base = ["profile=quick", f"jobs_dir={tmp_path / 'jobs'}", f"data_root={data_root}", "tables=[evaluation]",
            "evaluation.only_rows=[a]", "evaluation.only_methods=[first_order]", "sweep.run=false", "figures=false"]
    cfg = typed(schema, compose("reproduce", [*base, f"out_dir={tmp_path / 't1'}"]))
    jobs = experiment_jobs(cfg.evaluation, Path(cfg.jobs_dir), cfg.data_root)
    assert len(jobs) == 2
    here, there = "torch 2.13.0+cpu, AVX2 kernels, AuthenticAMD, 1 thread", "torch 2.13.0+cpu, AVX512 kernels, GenuineIntel, 1 thread"

    def cache(numerics):
        for (spec, folder), num in zip(jobs, numerics):
            folder.mkdir(parents=True, exist_ok=True)
            rec = {"format": 1, "status": "done", "key": spec.key, "experiment": spec.experiment, "row": "a",
                   "method": "first_order", "rep": spec.rep, "diverged": False, "recovered": False, "attempts": 1,
                   "final_loss": 1e-4, "loss_regression": 1.0, "epochs": 10, "dtwd_paper_code": 0.1, "rmse_paper_code": 0.5}
            if num:
                rec["numerics"] = num
            (folder / "metrics.json").write_text(json.dumps(rec))

    cache([here, there])
    out = task(cfg)
    err = capsys.readouterr().err
    md = (out / "evaluation.md").read_text()
    assert f"**2 different** — {here} (1 job); {there} (1 job)" in md
    assert "ran under 2 different numerics" in err and "jobs_dir=" in err
    assert json.loads(json.loads((out / "metrics.json").read_text())["job_numerics"]) == {here: 1, there: 1}
    cache([here, None])  # a record from before records carried it
    out = task(typed(schema, compose("reproduce", [*base, f"out_dir={tmp_path / 't2'}"])))
    assert f"{here} (1 job); not recorded (1 job)" in (out / "evaluation.md").read_text()
    cache([here, here])
    capsys.readouterr()
    out = task(typed(schema, compose("reproduce", [*base, f"out_dir={tmp_path / 't3'}"])))
    assert f"Trainings' numerics: {here} (2 jobs).\n" in (out / "evaluation.md").read_text()
    assert "different numerics" not in capsys.readouterr().err


def test_sweep_measure_is_a_config_key():
    """sweep.measure=false (the LASA table's post-sweep measurements from the cache only) is a key of
    the reproduce config, true by default; a misspelt key is refused."""
    from geods_cli.compose import compose
    from geods_cli.config import typed
    from geods_cli.errors import ConfigError
    from geods_cli.commands import COMMANDS

    schema, _ = COMMANDS["reproduce"]
    assert typed(schema, compose("lasa", [])).sweep.measure is True
    assert typed(schema, compose("lasa", ["sweep.measure=false", "sweep.run=false"])).sweep.measure is False
    with pytest.raises(ConfigError, match="unknown config key 'sweep.measures'"):
        typed(schema, compose("lasa", ["sweep.measures=false"]))


def test_a_regression_factor_of_one_or_less_is_refused():
    from geods_cli.compose import compose
    from geods_cli.config import typed
    from geods_cli.errors import ConfigError
    from geods_cli.commands import COMMANDS
    from geods_cli.tables.schema import check_experiment

    schema, _ = COMMANDS["reproduce"]
    cfg = typed(schema, compose("reproduce", ["evaluation.recovery.regression_factor=null"]))
    check_experiment(cfg.evaluation, "evaluation")  # off: fine
    with pytest.raises(ConfigError, match=r"evaluation.recovery.regression_factor = 0.5 is out of range \(must be > 1\)"):
        typed(schema, compose("reproduce", ["evaluation.recovery.regression_factor=0.5"]))
