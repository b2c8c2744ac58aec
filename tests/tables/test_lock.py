"""The job lock (one process at a time per job, dropped by the kernel when its holder dies) and what
a rerun trusts after a crash: a training is finished only with its whole history, a record only
with its runs, an evaluation only once renamed into place."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

from geods_cli.tables.experiment import compose_train
from geods_cli.tables.jobs import JobLocked, finished_training, is_complete, read_record, run_job, run_job_safe
from geods_cli.tables.jobspec import job_dir, make_spec
from geods_cli.tables.lock import Lock
from geods_cli.tables.schema import SweepConfig
from geods_cli.tables.sweep import launch

TINY = ["model=first_order", "data.n_points=60", "model.psi.hidden=[8,8]", "train.max_epochs=20",
        "train.checkpoint_every=10"]


def _holder(path: Path, then: str = "import time; time.sleep(120)") -> subprocess.Popen:
    """A child process holding the lock on ``path`` (it prints ``held`` once it does), then running ``then``."""
    code = textwrap.dedent(f"""
        import sys
        from geods_cli.tables.lock import Lock
        lock = Lock({str(path)!r})
        assert lock.acquire()
        print("held", flush=True)
    """) + then
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_lock_killed_with_its_holder_is_free(tmp_path):
    path = tmp_path / "lock"
    child = _holder(path)
    try:
        assert not Lock(path).acquire()  # held elsewhere: refused at once, not waited for
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
        lock = Lock(path)
        assert lock.acquire() and lock.held  # the kernel dropped the dead holder's lock
        assert not Lock(path).acquire()  # a second open conflicts even within one process
        lock.release()
        assert Lock(path).acquire()
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


def test_waiting_for_a_lock_returns_when_it_is_released(tmp_path):
    held = Lock(tmp_path / "lock")
    assert held.acquire()
    threading.Timer(0.3, held.release).start()
    waiter = Lock(tmp_path / "lock")
    assert waiter.acquire(wait=True)
    assert not held.held and waiter.held
    waiter.release()


@pytest.fixture(scope="module")
def tiny_cfg(data_root):
    return compose_train([*TINY, f"data.root={data_root}"])


def _spec(cfg, rep=0):
    return make_spec("t", "a", "first_order", rep, cfg, evaluate=False)


def test_a_job_another_process_runs_is_skipped_untouched(tmp_path, tiny_cfg):
    spec = _spec(tiny_cfg)
    folder = job_dir(tmp_path, spec)
    folder.mkdir(parents=True)
    child = _holder(folder / "lock")
    try:
        with pytest.raises(JobLocked):
            run_job(spec, folder)
        rec = run_job_safe(spec, folder)
        assert rec.status == "locked" and rec.dir == str(folder)
        assert sorted(p.name for p in folder.iterdir()) == ["lock"]  # no spec, no error, no training
    finally:
        child.kill()
        child.wait()


def test_a_sweep_waits_for_a_job_another_process_finishes(tmp_path, tiny_cfg, capsys):
    """The job another process holds is skipped, waited for, and its record read: not trained here."""
    spec = _spec(tiny_cfg)
    folder = job_dir(tmp_path, spec)
    folder.mkdir(parents=True)
    record = {"format": 2, "key": spec.key, "experiment": spec.experiment, "row": spec.row, "method": spec.method,
              "rep": spec.rep, "status": "done", "final_loss": 0.25}
    finish = (f"import json, os, time; time.sleep(1.0)\n"
              f"open({str(folder / 'm.tmp')!r}, 'w').write({json.dumps(json.dumps(record))})\n"
              f"os.replace({str(folder / 'm.tmp')!r}, {str(folder / 'metrics.json')!r})\n")
    child = _holder(folder / "lock", finish)
    res = launch([(spec, folder)], SweepConfig(launcher="inline"), tmp_path / "plan.json", tmp_path / "hydra")
    child.wait(timeout=30)
    assert res[0].status == "done" and res[0].final_loss == 0.25
    assert not (folder / "train").exists()
    assert "waiting for 1 jobs another process is running" in capsys.readouterr().err


def test_a_sweep_runs_a_job_whose_holder_died(tmp_path, tiny_cfg, workdir):
    """The other process was killed holding the job: once its lock is gone, the job runs here."""
    spec = _spec(tiny_cfg)
    folder = job_dir(tmp_path / "jobs", spec)
    folder.mkdir(parents=True)
    child = _holder(folder / "lock")
    threading.Timer(1.0, child.kill).start()
    res = launch([(spec, folder)], SweepConfig(launcher="inline"), tmp_path / "plan.json", tmp_path / "hydra")
    child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL
    assert res[0].status == "done" and is_complete(folder, spec.key)
    assert json.loads((folder / "train" / "metrics.json").read_text())["epochs"] == 20


def test_a_training_with_a_cut_history_is_not_finished(tmp_path, tiny_cfg, workdir):
    """Killed between its metrics and the end of its history.csv: trained again, same result; a record whose
    training or evaluation is gone is not finished either."""
    spec = _spec(tiny_cfg)
    folder = job_dir(tmp_path, spec)
    rec = run_job(spec, folder)
    train = folder / "train"
    assert finished_training(train)["epochs"] == 20
    history = (train / "history.csv").read_text()
    for cut in (history[:-1], "".join(history.splitlines(keepends=True)[:-1]), ""):
        (train / "history.csv").write_text(cut)
        assert finished_training(train) is None
    (folder / "metrics.json").unlink()
    again = run_job(spec, folder)
    assert (train / "history.csv").read_text().count("\n") == 21
    assert again.final_loss == rec.final_loss and again.first_loss == rec.first_loss
    assert again.loss_regression == rec.loss_regression
    assert is_complete(folder, spec.key)
    (train / "metrics.json").unlink()
    assert not is_complete(folder, spec.key) and read_record(folder) is not None
    diverged = {**again.to_json(), "status": "diverged"}  # a job no attempt of which trained names no run
    del diverged["train_run"]
    (folder / "metrics.json").write_text(json.dumps(diverged))
    assert is_complete(folder, spec.key)
    (folder / "metrics.json").write_text(json.dumps({**again.to_json(), "eval_run": str(folder / "eval")}))
    (train / "metrics.json").write_text(json.dumps({"epochs": 20}))
    assert not is_complete(folder, spec.key)  # names an evaluation the folder does not hold


def test_an_evaluation_counts_once_renamed_into_place(tmp_path, monkeypatch):
    from geods_cli.tables import jobs as J

    calls = []

    def fake_evaluate(cfg, fail=False):
        calls.append(cfg.run_dir)
        Path(cfg.run_dir).mkdir(parents=True)
        (Path(cfg.run_dir) / "config.yaml").write_text(f"command: evaluate\nrun: {cfg.run}\n")
        (Path(cfg.run_dir) / "metrics.json").write_text(json.dumps({"dtwd_paper_code": 0.5}))
        if fail:
            raise KeyboardInterrupt  # killed after its metrics, before its tables and rollouts

    folder = tmp_path / "eval"
    from geods_cli.tables.jobspec import EvalWindow, JobSpec

    spec = JobSpec("t", "a", "first_order", 0, {"dataset": "arm2_demo1"}, eval=EvalWindow(0.01, 20.0))
    monkeypatch.setattr("geods_cli.tasks.run_evaluate", lambda cfg: fake_evaluate(cfg, fail=True))
    with pytest.raises(KeyboardInterrupt):
        J._evaluate(Path("job/train"), folder, spec)
    assert not folder.exists() and (tmp_path / "eval.partial" / "metrics.json").is_file()
    monkeypatch.setattr("geods_cli.tasks.run_evaluate", fake_evaluate)
    assert J._evaluate(Path("job/train"), folder, spec)["dtwd_paper_code"] == 0.5  # run again, not reused
    assert calls == [str(tmp_path / "eval.partial")] * 2
    assert folder.is_dir() and not (tmp_path / "eval.partial").exists()
    assert J._evaluate(Path("job/train"), folder, spec)["dtwd_paper_code"] == 0.5 and len(calls) == 2  # reused
