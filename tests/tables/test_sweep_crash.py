"""Table sweeps that survive crashes and company, and the cluster path run (slow: minutes).

The same tiny sweep of the quick profile (row a, the first order, two repetitions of 400 epochs,
evaluated) runs uninterrupted on a fresh jobs folder, and then:

- killed with SIGKILL (its whole process group, as a crash or an out-of-memory kill of the job
  would) at several moments on one jobs folder, then rerun to the end;
- as two processes on one jobs folder, the second started while the first runs its first job;
- through hydra-submitit-launcher's local executor (``sweep.launcher=submitit_local``), the code path
  of ``sweep.launcher=slurm`` on this machine;

and each ends with the same tables, byte for byte (``evaluation.{csv,md,tex}``), and the same job
records except their timings (``train_seconds``, ``seconds_per_epoch``, ``job_seconds``) and paths.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from geods_cli.tables.jobs import is_complete

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not hasattr(os, "killpg"), reason="kills process groups")]

METHOD = ('evaluation.methods.first_order=["model=first_order","model.psi.hidden=[16,16]",'
          '"train.max_epochs=400","train.checkpoint_every=20","train.tol=0"]')
TABLES = ("evaluation.csv", "evaluation.md", "evaluation.tex")
VOLATILE = ("train_seconds", "seconds_per_epoch", "job_seconds", "train_run", "eval_run")  # timings and paths
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


def _command(jobs: Path, out: Path, data_root: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "geods_cli.cli", "reproduce", "profile=quick", "tables=[evaluation]",
            "evaluation.only_rows=[a]", "evaluation.only_methods=[first_order]", "evaluation.reps=2", METHOD,
            f"jobs_dir={jobs}", f"data_root={data_root}", "figures=false", "sweep.n_jobs=1", f"out_dir={out}", *extra]


def _start(cmd: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(cmd, cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _finish(proc: subprocess.Popen, timeout: float = 600) -> str:
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0, err[-3000:]
    return err


def _tables(out: Path) -> dict[str, str]:
    return {name: (out / name).read_text() for name in TABLES}


def _records(out: Path) -> list[dict]:
    """The jobs' records (``jobs.csv``) without their timings and paths."""
    rows = list(csv.DictReader((out / "jobs.csv").open()))
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


def _job_folders(jobs: Path) -> list[Path]:
    return sorted(p.parent for p in jobs.rglob("rep*/job.json"))


@pytest.fixture(scope="module")
def baseline(tmp_path_factory, data_root):
    """The tables and records of the sweep run once, uninterrupted, on a fresh jobs folder."""
    tmp = tmp_path_factory.mktemp("baseline")
    _finish(_start(_command(tmp / "jobs", tmp / "out", data_root), tmp))
    return _tables(tmp / "out"), _records(tmp / "out")


def _kill_when(proc: subprocess.Popen, ready, what: str, timeout: float = 300) -> None:
    """SIGKILL ``proc``'s process group as soon as ``ready()``."""
    deadline = time.monotonic() + timeout
    while not ready() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, (f"the sweep ended before {what}", proc.communicate()[1][-2000:])
    assert ready(), f"no {what} within {timeout} s"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def test_kill_9_at_any_moment_then_a_rerun_gives_the_uninterrupted_tables(tmp_path, data_root, baseline):
    jobs = tmp_path / "jobs"
    records = lambda: [p for p in jobs.rglob("rep*/metrics.json")]  # noqa: E731
    training = lambda: [p for p in jobs.rglob("rep*/train/checkpoint.pt")  # noqa: E731
                        if not (p.parent / "metrics.json").exists()]
    t0 = time.monotonic()
    moments = [
        ("1 s after the start", lambda: time.monotonic() - t0 > 1.0),
        ("a training past its first checkpoint", lambda: bool(training())),
        ("the first job record", lambda: bool(records())),
    ]
    half_trained = set()
    for k, (what, ready) in enumerate(moments):
        t0 = time.monotonic()
        _kill_when(_start(_command(jobs, tmp_path / f"killed{k}", data_root), tmp_path), ready, what)
        half_trained |= {p.parent for p in training()}
        for folder in _job_folders(jobs):  # whatever is left: a record is whole and its runs are there
            if (folder / "metrics.json").exists():
                assert is_complete(folder, json.loads((folder / "job.json").read_text())["key"])
    assert len(records()) == 1, "the kill after the first record came after the second"
    assert half_trained
    _finish(_start(_command(jobs, tmp_path / "out", data_root), tmp_path))
    assert len(records()) == 2
    for d in half_trained:  # each training killed half-way continued from its checkpoint
        assert "resuming at epoch" in (d / "log.txt").read_text()
        assert json.loads((d / "metrics.json").read_text())["epochs"] == 400
    assert not list(jobs.rglob("*.partial")) and not list(jobs.rglob("train-retry*"))
    tables, recs = baseline
    assert _tables(tmp_path / "out") == tables
    assert _records(tmp_path / "out") == recs


def _watch(jobs: Path, stop: threading.Event, seen: dict) -> None:
    """Record every training start seen in ``jobs`` (its provenance: which process, and when)."""
    while not stop.is_set():
        for prov in jobs.rglob("rep*/train/provenance.json"):
            try:
                p = json.loads(prov.read_text())
            except (OSError, ValueError):
                continue
            plan = next(a for a in p["argv"] if a.startswith("plan="))
            seen.setdefault(prov.parent.parent, set()).add((plan, p["started"]))
        time.sleep(0.02)


def test_two_sweeps_on_one_jobs_folder_train_each_job_once(tmp_path, data_root, baseline):
    """The second sweep starts once the first runs its first job: it skips that one and trains the other;
    each reads (waiting where it must) the record of the job the other trained."""
    jobs = tmp_path / "jobs"
    seen: dict[Path, set] = {}
    stop = threading.Event()
    watcher = threading.Thread(target=_watch, args=(jobs, stop, seen), daemon=True)
    watcher.start()
    procs = [_start(_command(jobs, tmp_path / "out0", data_root), tmp_path)]
    try:
        deadline = time.monotonic() + 300
        while not _job_folders(jobs) and procs[0].poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)  # (job.json is written under the job's lock)
        procs.append(_start(_command(jobs, tmp_path / "out1", data_root), tmp_path))
        errs = [_finish(p) for p in procs]
    finally:
        stop.set()
        watcher.join()
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
    folders = _job_folders(jobs)
    assert len(folders) == 2 and set(seen) == set(folders)
    assert ": locked (another process is running it" in errs[1], errs[1][-3000:]
    assert len({plan for f in folders for plan, _ in seen[f]}) == 2  # one job trained by each sweep
    for folder in folders:  # trained once, never restarted or resumed
        assert len(seen[folder]) == 1, seen[folder]
        log = (folder / "train" / "log.txt").read_text()
        assert log.count("INFO trained 400 epochs") == 1 and "resuming" not in log
        assert is_complete(folder, json.loads((folder / "job.json").read_text())["key"])
    assert not list(jobs.rglob("train-retry*"))
    tables, recs = baseline
    for k in (0, 1):
        assert _tables(tmp_path / f"out{k}") == tables
        assert _records(tmp_path / f"out{k}") == recs


def test_the_submitit_launcher_gives_the_joblib_tables(tmp_path, data_root, baseline):
    """``sweep.launcher=submitit_local``: each job pickled to a process of its own by submitit, as on SLURM."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    out = tmp_path / "out"
    _finish(_start(_command(tmp_path / "jobs", out, data_root, "sweep.launcher=submitit_local", "sweep.n_jobs=2"),
                   tmp_path))
    logs = list((out / "hydra" / ".submitit").rglob("*_log.err"))
    assert len(logs) == 2 and all(": done" in p.read_text() for p in logs)  # the jobs ran in submitit's processes
    tables, recs = baseline
    assert _tables(out) == tables
    assert _records(out) == recs
