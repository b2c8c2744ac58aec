"""Ctrl-C on a table sweep (`geods reproduce`) in the middle of a training: a prompt exit 130 that
says how to continue, no worker left running, the interrupted job not recorded as failed, and a
rerun that reuses every finished job, resumes the interrupted training from its checkpoint and
completes the rest.

The sweep runs in a child process that leads its own process group (setsid), with SIGINT at its default
disposition: a process started in the background by a non-interactive shell inherits SIGINT
ignored, and Python then installs no KeyboardInterrupt handler, so such a run never sees a
Ctrl-C at all (which is how an earlier manual check wrongly concluded that SIGINT does not stop a
sweep). The signal goes to the whole process group, as a terminal's Ctrl-C does.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process groups from /proc")

# long enough (≈ 3-5 s) that the signal, sent at the first checkpoint (epoch 50), lands in the training even on a
# loaded machine
METHOD = ('evaluation.methods.first_order=["model=first_order","model.psi.hidden=[16,16]",'
          '"train.max_epochs=2000","train.checkpoint_every=50","train.tol=0"]')


def _records(jobs: Path) -> dict[Path, str]:
    """The finished jobs' records (job folder -> metrics.json text)."""
    return {p.parent: p.read_text() for p in jobs.rglob("rep*/metrics.json")}


def _live_members(pgid: int) -> list[str]:
    """Processes of process group ``pgid`` that are not zombies (``pid state`` strings)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        fields = text.rsplit(")", 1)[1].split()  # after "pid (comm)": state ppid pgrp ...
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(f"{stat.parent.name} {fields[0]}")
    return out


def _in_training(jobs: Path) -> list[Path]:
    """Job folders whose training has a checkpoint and has not finished."""
    return [p.parent.parent for p in jobs.rglob("rep*/train/checkpoint.pt") if not (p.parent / "metrics.json").exists()]


def _sweep(tmp: Path, data_root: Path, n_jobs: int) -> list[str]:
    reps = n_jobs + 1  # one more job than workers: one finishes, and then another one trains
    return [sys.executable, "-m", "geods_cli.cli", "reproduce", "profile=quick", "tables=[evaluation]",
            "evaluation.only_rows=[a]", "evaluation.only_methods=[first_order]", f"evaluation.reps={reps}", METHOD,
            "evaluation.evaluate=false",  # no rollouts and DTW (numba compiles it in every process)
            f"jobs_dir={tmp / 'jobs'}", f"data_root={data_root}", f"sweep.n_jobs={n_jobs}", "figures=false"]


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# one process (joblib runs n_jobs=1 in the caller: the training's own Ctrl-C handling used to turn the
# interrupt into a failed job and go on with the next one), and two loky workers (the default)
@pytest.mark.parametrize("n_jobs", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_ctrl_c_stops_the_sweep_and_the_rerun_continues_it(tmp_path, data_root, n_jobs):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    jobs, reps = tmp_path / "jobs", n_jobs + 1
    proc = subprocess.Popen([*_sweep(tmp_path, data_root, n_jobs), f"out_dir={tmp_path / 'out1'}"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_default_sigint)
    try:
        deadline = time.monotonic() + 240
        while not (_records(jobs) and _in_training(jobs)) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert proc.poll() is None, ("the sweep ended before the signal", proc.communicate())
        assert _records(jobs) and _in_training(jobs), "no job finished and another one training within 240 s"
        os.killpg(proc.pid, signal.SIGINT)
        training = _in_training(jobs)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, (proc.returncode, err[-2000:])
    lines = [ln for ln in err.splitlines() if ln.startswith("geods reproduce:")]
    assert lines == ["geods reproduce: interrupted; rerun the same command to continue (finished jobs are reused, "
                     "an interrupted training resumes from its last checkpoint)"], err[-2000:]
    assert "Traceback" not in err, err[-3000:]
    assert not (tmp_path / "out1" / "evaluation.csv").exists()  # no table from half a sweep
    for _ in range(50):  # the workers go with the parent (joblib aborts its loky executor)
        left = _live_members(proc.pid)
        if not left:
            break
        time.sleep(0.1)
    assert not left, f"processes of the interrupted sweep still running: {left}"

    done = _records(jobs)
    assert 1 <= len(done) < reps, len(done)
    interrupted = _in_training(jobs)
    assert set(interrupted) == set(training), "a training finished after the signal: the machine was too slow for this test"
    assert not any((d / "error.txt").exists() for d in interrupted)  # stopped, not failed
    res = subprocess.run([*_sweep(tmp_path, data_root, n_jobs), f"out_dir={tmp_path / 'out2'}"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    after = _records(jobs)
    assert len(after) == reps
    assert {k: after[k] for k in done} == done  # the finished jobs were reused, not run again
    for d in interrupted:  # ... and the interrupted trainings resumed from their checkpoints
        assert "resuming at epoch" in (d / "train" / "log.txt").read_text()
        assert json.loads((d / "metrics.json").read_text())["epochs"] == 2000
    for d in after:  # every job's training logged to its own log.txt (Hydra's logging config used to silence it)
        assert "INFO trained 2000 epochs" in (d / "train" / "log.txt").read_text()
    ran = [ln for ln in res.stderr.splitlines() if ln.startswith("[geods tables] job ")]
    assert len(ran) == reps - len(done), res.stderr[-2000:]
    assert json.loads((tmp_path / "out2" / "metrics.json").read_text())["jobs_failed"] == 0
