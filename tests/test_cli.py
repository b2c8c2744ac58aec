"""The command line end to end on tiny budgets, and every bad input it must reject cleanly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from geods_cli import runs
from geods_cli.cli import app

runner = CliRunner()


def geods(*args):
    res = runner.invoke(app, list(args))
    return res


def _ok(res) -> Path:
    assert res.exit_code == 0, (res.stdout, res.stderr, res.exception)
    return Path(res.stdout.strip().splitlines()[-1])


def _one_line_error(res, code=2, contains=""):
    assert res.exit_code == code, (res.exit_code, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout
    # progress bars may precede it on stderr; the message itself is exactly one line
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.startswith("geods ")]
    assert len(lines) == 1, res.stderr
    err = lines[0]
    assert contains.lower() in err.lower(), err
    return err


@pytest.fixture
def trained(workdir, tiny):
    first = _ok(geods("train", "model=first_order", *tiny))
    return first


def test_train_evaluate_first_and_second_order(workdir, tiny, trained):
    m = json.loads((trained / "metrics.json").read_text())
    for key in ("final_loss", "epochs", "train_seconds", "seconds_per_epoch"):
        assert key in m
    assert (trained / "history.csv").is_file() and (trained / "checkpoint.pt").is_file()
    assert (trained / "config.yaml").is_file() and (trained / "provenance.json").is_file()
    # incremental learning: second order from the first-order run
    second = _ok(geods("train", "model=second_order", f"init_from={trained}", *tiny))
    from geods_cli.runs import load_run

    a, b = load_run(trained), load_run(second)
    assert b.model.order == 2 and a.model.order == 1
    ev = _ok(geods("evaluate", f"run={second}", "eval.horizon=2.0", "eval.check_horizon=2.0", "eval.grid=8"))
    em = json.loads((ev / "metrics.json").read_text())
    assert em["convention"] == "paper_code" and all(np.isfinite(em[k]) for k in ("rmse", "cs", "dtwd"))
    for fig in ("streamlines", "metric", "surface", "potential"):
        assert (ev / "figures" / f"{fig}.png").is_file()
    ev2 = _ok(geods("evaluate", f"run={second}", "eval.convention=paper_text", "eval.horizon=2.0", "eval.check_horizon=2.0", "eval.figures=false"))
    em2 = json.loads((ev2 / "metrics.json").read_text())
    assert em2["convention"] == "paper_text" and em2["rmse"] < em["rmse"]  # a mean, not a sum
    # a first-order run in its deployed form, the speed floor: the same run evaluated faster (rho 2 > 1:
    # active everywhere on the tiny, nearly flat model); the second-order run steered toward its init_from
    # run; with deploy=none there is no deployed form, refused in one line
    plain = json.loads((_ok(geods("evaluate", f"run={trained}", "eval.horizon=2.0", "eval.check_horizon=2.0", "eval.figures=false")) / "metrics.json").read_text())
    floored = _ok(geods("evaluate", f"run={trained}", "eval.horizon=2.0", "eval.check_horizon=2.0", "eval.system=deployed", "deploy.speed_floor=2.0", "eval.grid=6"))
    fm = json.loads((floored / "metrics.json").read_text())
    assert fm["final_distance"] < plain["final_distance"] and fm["rmse"] != plain["rmse"]
    assert (floored / "figures" / "streamlines.png").is_file()
    assert fm["system"].startswith("speed floor (rho 2)")
    steered = _ok(geods("evaluate", f"run={second}", "eval.system=deployed", "eval.horizon=2.0", "eval.check_grid=0",
                        "eval.figures=false"))
    assert json.loads((steered / "metrics.json").read_text())["system"] == f"directional dissipation (lambda 20) toward {trained}"
    _one_line_error(geods("evaluate", f"run={second}", "eval.system=deployed", "deploy=none"), contains="no deployed form")


def test_load_api(trained):
    import geods_cli

    run = geods_cli.load(trained)
    x = np.array([[0.1, -0.2], [0.3, 0.0]])
    assert run.field(x).shape == (2, 2)
    assert run.psi(x).shape == (2, 1) and run.metric(x).shape == (2, 2, 2)
    assert run.K.shape == (2, 2) and np.allclose(run.attractor, 0)


@pytest.mark.parametrize("extra", [[], ["data.length_scale=0.5"]], ids=["data_units", "scaled"])
def test_interrupted_training_resumes_to_same_result(workdir, tiny, monkeypatch, extra):
    import geods_cli.training as training

    tiny = [*tiny, *extra]
    straight = _ok(geods("train", "model=first_order", *tiny))
    real_fit = training.fit

    def interrupted_fit(*args, **kw):
        inner = kw.get("on_epoch")

        def on_epoch(epoch, loss, lr):
            if inner:
                inner(epoch, loss, lr)
            if epoch == 17:
                raise KeyboardInterrupt

        kw["on_epoch"] = on_epoch
        return real_fit(*args, **kw)

    monkeypatch.setattr("geods_cli.tasks.fit", interrupted_fit)
    res = geods("train", "model=first_order", *tiny)
    err = _one_line_error(res, code=130, contains="resume=")
    run_dir = Path(err.split("resume=")[1].strip())
    assert (run_dir / "checkpoint.pt").is_file()
    monkeypatch.setattr("geods_cli.tasks.fit", real_fit)
    resumed = _ok(geods("train", f"resume={run_dir}"))
    assert resumed == run_dir
    a = json.loads((straight / "metrics.json").read_text())
    b = json.loads((resumed / "metrics.json").read_text())
    assert a["final_loss"] == b["final_loss"] and a["epochs"] == b["epochs"]
    assert a["length_scale"] == b["length_scale"] == (0.5 if extra else 1.0)
    _one_line_error(geods("train", f"resume={run_dir}"), contains="already finished")
    assert a["numerics"] == b["numerics"] == runs.numerics()  # resumed under the same numerics: one part


def test_a_training_resumed_under_other_numerics_records_both_parts(workdir, tiny, monkeypatch):
    """Interrupted at epoch 17 and resumed under other numerics (another machine's, faked): the run's
    metrics name both parts with their epochs, so a table counts it apart from either."""
    import geods_cli.training as training

    real_fit = training.fit

    def interrupted_fit(*args, **kw):
        def on_epoch(epoch, loss, lr):
            if epoch == 17:
                raise KeyboardInterrupt

        kw["on_epoch"] = on_epoch
        return real_fit(*args, **kw)

    monkeypatch.setattr("geods_cli.tasks.fit", interrupted_fit)
    err = _one_line_error(geods("train", "model=first_order", *tiny), code=130, contains="resume=")
    run_dir = Path(err.split("resume=")[1].strip())
    here = runs.numerics()
    monkeypatch.setattr("geods_cli.tasks.fit", real_fit)
    monkeypatch.setattr(runs, "numerics", lambda: "torch 0.0, OTHER kernels, SomeVendor, 3 threads")
    resumed = _ok(geods("train", f"resume={run_dir}"))
    m = json.loads((resumed / "metrics.json").read_text())
    assert m["numerics"] == (f"{here} (epochs 1-17) + torch 0.0, OTHER kernels, SomeVendor, 3 threads "
                             f"(epochs 18-{m['epochs']})")


def test_numerics_name_the_thread_count_the_training_ran_with(workdir, tiny):
    """``train.threads=2`` in a process at 1 thread: the recorded numerics are those fit trained under."""
    import torch

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        run = _ok(geods("train", "model=first_order", "train.threads=2", *tiny))
    finally:
        torch.set_num_threads(before)
    assert json.loads((run / "metrics.json").read_text())["numerics"].endswith(", 2 threads")


def test_numerics_of_a_run_in_parts():
    assert runs.numerics_of([], 10) == runs.NUMERICS_NOT_RECORDED
    assert runs.numerics_of([[0, "A"]], 10) == "A"
    assert runs.numerics_of([[0, "A"], [4, "B"], [7, "A"]], 10) == "A (epochs 1-4) + B (epochs 5-7) + A (epochs 8-10)"
    same = runs.add_numerics([[0, runs.numerics()]], 5)
    assert same == [[0, runs.numerics()]]  # the same numerics again: no new part
    assert runs.add_numerics([[0, "old"]], 5) == [[0, "old"], [5, runs.numerics()]]


def test_keep_best_run_records_the_kept_iterate(workdir, tiny, trained):
    kept = _ok(geods("train", "model=first_order", "train.keep_best=true", *tiny))
    a = json.loads((trained / "metrics.json").read_text())
    b = json.loads((kept / "metrics.json").read_text())
    assert "kept_epoch" not in a and 0 <= b["kept_epoch"] <= b["epochs"] == a["epochs"]
    assert b["final_loss"] <= a["final_loss"]  # the minimum over a superset of the iterates
    from geods_cli.runs import load_run

    assert load_run(kept).model.order == 1  # the checkpoint with the kept state loads safely


def test_unknown_key_and_wrong_type(workdir, tiny):
    _one_line_error(geods("train", "nosuchkey=1", *tiny), contains="unknown config key")
    _one_line_error(geods("train", "seed=abc", *tiny), contains="seed")
    _one_line_error(geods("train", "model=nosuchmodel", *tiny))
    _one_line_error(geods("evaluate", "eval.convention=bogus", "run=x"), contains="convention")
    _one_line_error(geods("evaluate"), contains="run")


@pytest.mark.parametrize("override,message", [
    ("sim.timeout=-1", "sim.timeout = -1 is out of range (must be > 0)"),
    ("sim.push.force=[0,1]", "sim.push.force has too few values (sim.push.force[2] is missing)"),
    ("sim.start=sofa", "sim.start = 'sofa' is not one of home, demo, middle (or null)"),
    ("+sim.controller.qp_ik.kp=[1,-2]", "sim.controller.qp_ik.kp[1] = -2 is out of range (must be >= 0)"),
    ("+sim.world.no_such_key=1", "unknown key sim.world.no_such_key; the keys of sim.world are time_step, gravity, "
                                 "gui, finger_position, finger_force, ground"),
    ("sim.no_such_key=1", "unknown config key 'sim.no_such_key' for geods simulate; see conf/simulate.yaml (add keys "
                          "with +key=value only if you know why)"),
])
def test_simulate_refuses_a_bad_sim_key_in_one_line_before_any_run(workdir, override, message):
    target = workdir / "never"
    err = _one_line_error(geods("simulate", "run=runs/train/none", override, f"run_dir={target}"))
    assert err == f"geods simulate: error: {message}"
    assert not target.exists() and not (workdir / "runs").exists()


def test_bad_settle_tail_refused_before_any_run_directory(workdir, tiny):
    target = workdir / "never"
    _one_line_error(geods("train", "data.settle_tail=1.5", f"run_dir={target}", *tiny), contains="settle_tail")
    assert not target.exists()


def test_evaluate_substeps_and_bad_rollout_settings(workdir, trained):
    ev = _ok(geods("evaluate", f"run={trained}", "eval.horizon=2.0", "eval.check_horizon=2.0", "eval.substeps=4", "eval.figures=false"))
    saved = np.load(ev / "rollouts.npz")
    assert int(saved["substeps"]) == 4 and saved["x"].shape[0] == 201  # still one sample per eval.dt
    for bad, key in [("eval.substeps=0", "substeps"), ("eval.dt=0", "eval.dt"), ("eval.horizon=-1", "eval.horizon")]:
        target = workdir / "never"
        _one_line_error(geods("evaluate", f"run={trained}", bad, f"run_dir={target}"), contains=key)
        assert not target.exists()


def test_existing_run_dir_is_never_overwritten(workdir, tiny):
    target = workdir / "mine"
    target.mkdir()
    (target / "precious.txt").write_text("keep me")
    _one_line_error(geods("train", f"run_dir={target}", *tiny), contains="already exists")
    assert (target / "precious.txt").read_text() == "keep me" and len(list(target.iterdir())) == 1


def test_missing_and_corrupt_checkpoint(workdir, trained):
    ck = trained / "checkpoint.pt"
    backup = ck.read_bytes()
    ck.write_bytes(b"not a checkpoint at all")
    _one_line_error(geods("evaluate", f"run={trained}"), contains="corrupt")
    ck.unlink()
    _one_line_error(geods("evaluate", f"run={trained}"), contains="missing")
    ck.write_bytes(backup[: len(backup) // 2])  # truncated
    _one_line_error(geods("evaluate", f"run={trained}"), contains="corrupt")
    _one_line_error(geods("evaluate", f"run={workdir / 'nope'}"), contains="does not exist")


def _write_csv(path: Path, rows, header="t,x1,x2,v1,v2"):
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


def _good_rows(n=40):
    t = np.linspace(0, 1, n)
    return [[ti, 1 - ti, 0.5 * (1 - ti) ** 2, -1.0, -(1 - ti)] for ti in t]


@pytest.mark.parametrize(
    "mutate,contains",
    [
        (lambda rows: rows.__setitem__(5, [rows[5][0], "nan", *rows[5][2:]]), "not finite"),
        (lambda rows: rows.__setitem__(5, rows[5][:-1]), "ragged"),
        (lambda rows: rows.__setitem__(5, [rows[3][0], *rows[5][1:]]), "not increase"),
        (lambda rows: rows.__delitem__(slice(4, None)), "fewer than the minimum"),
    ],
    ids=["nan", "ragged", "time", "too-short"],
)
def test_bad_csv_rejected(workdir, mutate, contains):
    rows = _good_rows()
    mutate(rows)
    path = _write_csv(workdir / "demo.csv", rows)
    original = path.read_text()
    _one_line_error(geods("train", f"dataset={path}", "model=first_order", "data.n_train=1"), contains=contains)
    assert path.read_text() == original


def test_missing_column_rejected(workdir):
    rows = [r[:-1] for r in _good_rows()]
    path = _write_csv(workdir / "demo.csv", rows, header="t,x1,x2,v1")
    _one_line_error(geods("train", f"dataset={path}", "model=first_order"), contains="column")


def test_dimension_mismatch_rejected(workdir, tiny, data_root):
    # a 3-D first-order run cannot seed a 2-D second-order model
    three = _ok(geods("train", "dataset=franka_demos", "model=first_order", "data.n_points=50",
                      "model.psi.hidden=[4]", "train.max_epochs=2"))
    _one_line_error(geods("train", "model=second_order", f"init_from={three}", *tiny), contains="dimension")


def test_split_index_chooses_the_train_set(workdir, tiny):
    """``data.split_index=34``: the last of the 35 train sets of 4 (demonstrations 4–7), the rest tested;
    one past the end is refused in one line naming the range."""
    run = _ok(geods("train", "model=first_order", "data.split_index=34", *tiny[:-2], "train.max_epochs=3"))
    names = lambda part: sorted(p.stem for p in (run / "data" / part).glob("*.csv"))  # noqa: E731
    assert names("train") == [f"demo1_{i}" for i in (4, 5, 6, 7)]
    assert names("test") == [f"demo1_{i}" for i in (1, 2, 3)]
    _one_line_error(geods("train", "model=first_order", "data.split_index=35", *tiny), contains="choose 0 to 34")


def test_second_order_trains_on_recordings_without_accelerations(workdir):
    paths = [_write_csv(workdir / f"d{i}.csv", _good_rows()) for i in range(3)]
    res = geods("train", f"dataset={workdir}", "model=second_order", "data.n_train=2", "train.max_epochs=2",
                "model.psi.hidden=[4]", "train.checkpoint_every=0")
    run = _ok(res)
    assert f"note: dataset '{workdir.name}': accelerations of every demonstration derived from the recorded positions" in res.stderr
    assert json.loads((run / "metrics.json").read_text())["order"] == 2
    assert all(p.is_file() for p in paths)


def test_main_job_writes_summary_beside_published(workdir, data_root):
    import csv

    from geods_cli.main_job import main

    out = main([f"data.root={data_root}", "train.max_epochs=5", "model.psi.hidden=[4]", "data.n_points=60",
                "train.checkpoint_every=5"])
    rows = list(csv.DictReader((out / "summary.csv").open()))
    cell = {(r["method"], r["metric"]): r for r in rows}
    assert cell[("second_order", "dtwd")]["published"] == "0.15 ± 0.06"  # row a of the paper's table
    assert float(cell[("first_order", "dtwd")]["value"]) > 0
    assert {"summary.md", "summary.tex", "summary.csv", "metrics.json"} <= {p.name for p in out.iterdir()}
    assert (out / "figures" / "comparison.png").is_file()


def test_a_wider_embedding_trains_evaluates_and_loads(workdir, tiny):
    """model.psi.n_out=2: ψ: R² → R², G = I + JᵀJ; trained, evaluated (with its grid check, through
    torch: the numpy closed forms take one component) and loaded with its two components."""
    import geods_cli

    run = _ok(geods("train", "model=first_order", "model.psi.n_out=2", *tiny))
    ev = _ok(geods("evaluate", f"run={run}", "eval.figures=false", "eval.check_grid=3", "eval.check_horizon=5"))
    metrics = json.loads((ev / "metrics.json").read_text())
    assert np.isfinite(metrics["dtwd"]) and metrics["check_starts"] == 9
    loaded = geods_cli.load(run)
    assert loaded.psi(np.array([[0.1, -0.2]])).shape == (1, 2)
    _one_line_error(geods("train", "model=first_order", "model.psi.n_out=0", *tiny), contains="n_out")
