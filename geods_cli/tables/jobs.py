"""One table job = one (experiment, row, method, rep) cell: train (with divergence recovery),
then evaluate, test MSE and the stability check, each as configured.

A job is a :class:`~geods_cli.tables.jobspec.JobSpec` (the fully resolved ``geods train`` config plus
what to measure); its result a :class:`~geods_cli.tables.records.JobRecord`. Its directory is deterministic::

    <jobs_dir>/<experiment>/<row>/<method>/rep<k>-<key>/
        lock              held (``flock``) by the process running the job: one at a time (see below)
        job.json          the spec
        stability.npz     grid rollouts of the stability check (when asked)
        train/            the geods train run (attempt 0)
        train-retry<k>/   recovery attempts after a divergence (lower lr, clipped gradients)
        eval/             the geods evaluate run of the final attempt (run in eval.partial/, then renamed)
        metrics.json      the job's record, written last (atomically): present = finished
        error.txt         the last exception, when the job failed for another reason

The spec and its versioned ``key`` are :mod:`geods_cli.tables.jobspec`'s: the key hashes everything
that determines the result, so a changed hyperparameter, profile or code version never reuses a
stale run, while an interrupted reproduction reuses every finished job and resumes an interrupted
training from its checkpoint (``geods train resume=``). Only this module knows the folder's layout;
the atomic writes are :mod:`geods_cli.tables.atomic`'s.

A process killed at any moment (``kill -9``) leaves nothing a rerun trusts but should not: every
file the rerun decides "finished" from is written whole or not at all (a temporary file moved into
place, or a folder renamed), after the files it vouches for, which are flushed to disk first
(``fsync``). The record is finished when it names the job's key and the training and evaluation
it points to are in the folder; a training is finished when its metrics and its whole loss
history are there (:func:`finished_training`); anything less is resumed (a training, from its last
checkpoint) or run again.

Several processes may run the same sweep on one jobs folder: a process runs a job only while it
holds the job's ``lock`` (:class:`~geods_cli.tables.lock.Lock`, taken without waiting); finding it
held, it skips the job (:class:`JobLocked`) and comes back to it after its other jobs
(:func:`wait_until_free`). The kernel drops the lock of a process that dies.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
import traceback
from dataclasses import replace
from pathlib import Path
import numpy as np
import torch

from geods_cli import runs
from geods_cli.config import EvalSettings, EvaluateConfig, TrainConfig
from geods_cli.errors import GeodsError, Interrupted, RunError, TrainingDiverged
from geods_cli.tables.atomic import fsync, sync_tree, write_atomic
from geods_cli.tables.builders import loss_regressed, regressed
from geods_cli.tables.jobspec import FORMAT, SPEC, STABILITY, GridSettings, JobSpec, Recovery, job_dir, job_key, make_spec
from geods_cli.tables.lock import Lock
from geods_cli.tables.records import JobRecord, read_record, record_spec, stability_file

__all__ = [
    "RECORD",
    "record_spec",
    "stability_file",
    "job_key",
    "job_dir",
    "is_complete",
    "read_record",
    "run_job",
    "run_job_safe",
    "make_spec",
    "finished_training",
    "wait_until_free",
    "JobLocked",
]

RECORD = runs.METRICS
ERROR = "error.txt"
LOCK = "lock"
EVAL = "eval"

def _run_metrics(folder: Path) -> dict | None:
    """The ``metrics.json`` of a train or evaluate run in ``folder``, or None (absent or unreadable)."""
    try:
        metrics = json.loads((Path(folder) / RECORD).read_text())
    except (OSError, ValueError):
        return None
    return metrics if isinstance(metrics, dict) else None


def is_complete(folder: Path, key: str | None = None, regression_factor: float | None = None) -> bool:
    """True when ``folder`` holds a finished job record (of ``key``, when given) whose training and
    evaluation are in the folder (:func:`_points_inside`).

    With ``regression_factor``, a record whose model ended more than that × above its run's lowest
    loss is not finished: it was written before blow-ups counted as divergence (same key, the
    default factor), and running the job again retries it from its cached attempts.
    """
    rec = read_record(folder)
    if rec is None or not rec.finished:
        return False
    if key is not None and rec.key != key:
        return False
    if not _points_inside(Path(folder), rec):
        return False
    if not regression_factor or rec.status != "done":  # (no history read when the check is off)
        return True
    return not regressed(with_loss_regression(rec), regression_factor)


def _points_inside(folder: Path, record: JobRecord) -> bool:
    """Whether the runs a record names are in its job folder, finished: its training attempt (by
    name: the jobs folder may have moved) and its evaluation. They are written before the record,
    so a record without them is one whose folder was partly deleted or copied; it is run again."""
    if record.train_run and not (folder / Path(record.train_run).name / runs.METRICS).is_file():
        return False
    return not record.eval_run or (folder / EVAL / runs.METRICS).is_file()


def wait_until_free(folder: Path) -> None:
    """Return once no process runs the job in ``folder`` (at once when none does)."""
    if (Path(folder) / LOCK).is_file():
        lock = Lock(Path(folder) / LOCK)
        lock.acquire(wait=True)
        lock.release()


class JobLocked(Exception):
    """The job is being run by another process (it holds the job folder's lock)."""


# --------------------------------------------------------------------------- training attempts


def _attempt_config(cfg: TrainConfig, attempt: int, recovery: Recovery, folder: Path) -> TrainConfig:
    settings = cfg.train
    if attempt > 0:
        settings = replace(
            settings,
            lr=settings.lr * recovery.lr_factor ** attempt,
            grad_clip=recovery.grad_clip if recovery.grad_clip else settings.grad_clip,
        )
    return replace(cfg, train=settings, run_dir=str(folder), resume=None)


def _first_loss(folder: Path) -> float:
    try:
        with (folder / runs.HISTORY).open() as fh:
            next(fh)
            return float(next(fh).split(",")[1])
    except (OSError, StopIteration, ValueError, IndexError):
        return float("nan")


def loss_regression(train_dir: Path, final_loss) -> float | None:
    """The returned model's training loss over the lowest loss of its run (``history.csv``): 1 when
    the run ended at its best, ≫ 1 when the loss jumped and stayed up; None without a history."""
    try:
        with (Path(train_dir) / runs.HISTORY).open() as fh:
            next(fh)
            low = min(float(line.split(",")[1]) for line in fh)
        final = float(final_loss)
    except (OSError, StopIteration, ValueError, IndexError, TypeError):
        return None
    if not (math.isfinite(low) and math.isfinite(final)) or low <= 0:
        return None
    return final / low


def with_loss_regression(record: JobRecord) -> JobRecord:
    """``record`` with its ``loss_regression`` (computed from its training's history when an older
    record lacks it; unchanged otherwise). Not written back: the cached record stays as it was
    trained; the re-read costs ≈ 6 ms per record (LASA seed 2's 93: 0.5 s of a 10-s table)."""
    if record.status == "done" and record.loss_regression is None and record.train_run:
        record = replace(record, loss_regression=loss_regression(Path(record.train_run), record.final_loss))
    return record


def finished_training(folder: Path) -> dict | None:
    """The train metrics of the finished training in ``folder``, or None (unfinished, or absent).

    ``geods train`` writes its ``metrics.json`` (atomically) and then its ``history.csv`` (not), so a
    training is finished when its metrics say it diverged (it writes no history then) or when its
    history holds a whole line for every one of its epochs."""
    metrics = _run_metrics(folder)
    if metrics is None or metrics.get("diverged"):
        return metrics
    try:
        text = (Path(folder) / runs.HISTORY).read_text()
    except OSError:
        return None
    epochs = metrics.get("epochs")
    whole = text.endswith("\n") and isinstance(epochs, int) and len(text.splitlines()) == epochs + 1
    return metrics if whole else None


def _train_once(cfg: TrainConfig, folder: Path) -> dict:
    """Train (or resume, or reuse) one attempt in ``folder``; returns its train metrics."""
    from geods_cli.tasks import run_train

    done = finished_training(folder)
    if done is not None:
        return done
    if folder.exists():
        if (folder / runs.CHECKPOINT).is_file() and (folder / runs.CONFIG).is_file():
            try:
                run_train(replace(cfg, resume=str(folder)), progress=False)
                return runs.read_metrics(folder)
            except TrainingDiverged:
                return runs.read_metrics(folder)
            except RunError:
                pass  # finished checkpoint without metrics or whole history, or unreadable: start again
        shutil.rmtree(folder)
    try:
        run_train(cfg, progress=False)
    except TrainingDiverged:
        pass  # run_train wrote {"diverged": True, ...}
    return runs.read_metrics(folder)


def _diverged(metrics: dict, folder: Path, recovery: Recovery) -> str:
    """Why this attempt counts as diverged ('' when it does not)."""
    if metrics.get("diverged"):
        return "loss exploded or became NaN (fit stopped)"
    loss = metrics.get("final_loss")
    if loss is None or not math.isfinite(float(loss)):
        return "final loss is not finite"
    soft = recovery.soft_factor
    first = _first_loss(folder)
    if soft and math.isfinite(first) and float(loss) > soft * first:
        return f"final loss {float(loss):.3g} above {soft:g} x the initial loss {first:.3g}"
    ratio = loss_regression(folder, loss)
    if loss_regressed(ratio, recovery.regression_factor):
        return f"final loss {float(loss):.3g} is {ratio:.3g} x the lowest of the run (blew up and stayed up)"
    return ""


# --------------------------------------------------------------------------- measurements


def _evaluated_run(folder: Path) -> str | None:
    """The training run an evaluation folder evaluated (its ``config.yaml``'s ``run``)."""
    try:
        return str(runs.read_yaml(Path(folder) / runs.CONFIG).get("run"))
    except Exception:  # noqa: BLE001 - unreadable: evaluated again
        return None


#: What is measured from a job's model after its training, in the job folder: redone when the model is.
_MEASURED_PREFIXES = ("deployed-", "followup-", "refined-", "exact-")


def _drop_measurements(folder: Path) -> None:
    """Remove what was measured from a finished job's model (its evaluation, grid rollouts, deployments and
    follow-ups): the job is being redone with another model (a cached record whose model regressed)."""
    for p in Path(folder).iterdir():
        if p.name == EVAL or p.name.startswith(_MEASURED_PREFIXES):
            shutil.rmtree(p)
        elif p.name == STABILITY:
            p.unlink()


def _evaluate(train_dir: Path, folder: Path, spec: JobSpec) -> dict:
    """Evaluate ``train_dir``'s model into ``folder`` (or reuse the evaluation there of that model).

    The evaluation runs in ``<folder>.partial`` (named so in its ``config.yaml``) and is renamed to
    ``folder`` once whole: ``folder`` present = a finished evaluation."""
    from geods_cli.tasks import run_evaluate

    done = _run_metrics(folder)
    if done is not None and _evaluated_run(folder) == str(train_dir):
        return done
    partial = folder.with_name(folder.name + ".partial")
    for p in (folder, partial):  # the evaluation of another attempt's model, or an unfinished one
        if p.exists():
            shutil.rmtree(p)
    cfg = EvaluateConfig(
        run=str(train_dir), run_dir=str(partial),
        # no grid-start check here: the experiment's own `stability` section runs it (stability.json)
        eval=EvalSettings(dt=spec.eval.dt, horizon=spec.eval.horizon, figures=False, check_grid=0),
    )
    run_evaluate(cfg)
    os.replace(partial, folder)
    return runs.read_metrics(folder)


def test_mse(loaded) -> float:
    """MSE of the predicted velocity (order 1) or acceleration (order 2) on the test split, the
    training loss's definition evaluated on held-out demonstrations."""
    from geods_cli.data import stack

    x, v, a = stack(loaded.test)
    t = lambda z: torch.as_tensor(z, dtype=torch.float64)  # noqa: E731
    model = loaded.model.to(torch.float64).eval()
    with torch.no_grad():
        if model.order == 1:
            pred, ref = model(t(x)), t(v)
        else:
            pred, ref = model(t(x), t(v)), t(a)
    return float(torch.nn.functional.mse_loss(pred, ref))




def _stability(loaded, settings: GridSettings, folder: Path) -> dict:
    """Grid stability check; the rollouts (every 0.4 s, float32) go to ``stability.npz``."""
    from geods_cli.stability import stability_check

    pts = np.concatenate([tr.x for tr in loaded.train.trajectories + loaded.test.trajectories])
    res = stability_check(
        loaded.model, pts, loaded.attractor, grid=settings.grid, margin=settings.margin,
        tol=settings.tol, horizon=settings.horizon, dt=settings.dt,
        record_every=max(1, int(round(0.1 / settings.dt))),  # a recorded state every 0.1 s
        method=settings.method,
    )
    keep = np.r_[np.arange(0, len(res.paths) - 1, 4), len(res.paths) - 1]
    write_atomic(folder / STABILITY, lambda fh: np.savez_compressed(
        fh, paths=res.paths[keep].astype(np.float32), failed=res.failed, starts=res.starts, threshold=res.threshold))
    return res.as_metrics()


# --------------------------------------------------------------------------- the job


def run_job(spec: JobSpec, folder: Path) -> JobRecord:
    """Run (or reuse) one job; returns its record (also written to ``folder/metrics.json``).

    The record holds the train metrics of the final attempt (``final_loss``, ``epochs``,
    ``seconds_per_epoch``, ...), the evaluation summary under both conventions
    (``rmse_paper_code``, ``dtwd_paper_text``, ...), ``test_mse`` and ``stability_*`` when
    asked, and the divergence bookkeeping: ``attempts``, ``diverged`` (some attempt diverged),
    ``recovered`` (a later attempt succeeded), ``status`` (``done`` or ``diverged`` = every
    attempt diverged: such a job is excluded from every mean and counted in the tables).

    The job runs while this process holds its lock; :class:`JobLocked` when another process holds it.
    A failure is written to ``error.txt`` (under the lock) and raised.
    """
    folder = Path(folder)
    if is_complete(folder, spec.key, spec.recovery.regression_factor):
        return read_record(folder)  # type: ignore[return-value]
    folder.mkdir(parents=True, exist_ok=True)
    with Lock(folder / LOCK) as lock:
        if not lock.held:
            raise JobLocked(f"job {folder} is being run by another process")
        if is_complete(folder, spec.key, spec.recovery.regression_factor):  # finished by that process meanwhile
            return read_record(folder)  # type: ignore[return-value]
        try:
            return _run_locked(spec, folder)
        except Interrupted:
            raise  # stopped (Ctrl-C), not failed: the rerun continues it
        except Exception as err:
            text = f"{type(err).__name__}: {err}\n\n{traceback.format_exc()}"
            write_atomic(folder / ERROR, lambda fh: fh.write(text.encode()))
            raise


def _run_locked(spec: JobSpec, folder: Path) -> JobRecord:
    """:func:`run_job`'s work, in a folder whose lock this process holds."""
    t0 = time.perf_counter()
    old = read_record(folder)
    if old is not None and old.key == spec.key and old.finished:
        _drop_measurements(folder)  # a finished record redone (its model regressed): its measurements go with it
    write_atomic(folder / SPEC, lambda fh: fh.write(json.dumps(spec.to_json(), indent=2, sort_keys=True).encode()))
    (folder / ERROR).unlink(missing_ok=True)
    cfg = spec.train_config()
    recovery = spec.recovery
    attempts: list[dict] = []
    train_dir, train_metrics = None, None
    for attempt in range(int(recovery.retries) + 1):
        tdir = folder / ("train" if attempt == 0 else f"train-retry{attempt}")
        acfg = _attempt_config(cfg, attempt, recovery, tdir)
        metrics = _train_once(acfg, tdir)
        why = _diverged(metrics, tdir, recovery)
        attempts.append({
            "attempt": attempt, "dir": tdir.name, "lr": acfg.train.lr, "grad_clip": acfg.train.grad_clip,
            "diverged": bool(why), "reason": why, "epochs": metrics.get("epochs"),
            "final_loss": metrics.get("final_loss"),
        })
        if not why:
            train_dir, train_metrics = tdir, metrics
            break
    job = dict(format=FORMAT, key=spec.key, experiment=spec.experiment, row=spec.row, method=spec.method, rep=spec.rep,
               dataset=cfg.dataset, seed=cfg.seed, attempts=len(attempts), diverged=any(a["diverged"] for a in attempts),
               attempt_log=json.dumps(attempts), info=dict(spec.info))
    if train_dir is None:
        last = attempts[-1]
        record = JobRecord(**job, status="diverged", recovered=False, reason=last["reason"], final_loss=None,
                           epochs=last["epochs"], job_seconds=time.perf_counter() - t0)
        _write_record(folder, record)
        return record
    trained = {k: train_metrics.get(k) for k in ("final_loss", "epochs", "train_seconds", "seconds_per_epoch",
                                                 "stop_reason", "n_parameters", "n_train_points", "order", "dim",
                                                 "numerics", "kept_epoch")}  # kept_epoch: train.keep_best's iterate
    measured: dict = {}
    if spec.evaluate:
        em = _evaluate(train_dir, folder / "eval", spec)
        measured["metrics"] = {k: v for k, v in em.items()
                               if any(k.startswith(m + "_paper_") for m in ("rmse", "cs", "dtwd")) or k == "final_distance"}
        measured["eval_run"] = str(folder / "eval")
    if spec.test_mse or spec.stability:
        loaded = runs.load_run(train_dir)
        if spec.test_mse:
            measured["test_mse"] = test_mse(loaded)
        if spec.stability:
            measured["stability"] = _stability(loaded, spec.stability, folder)
    record = JobRecord(**job, status="done", recovered=job["diverged"], train_run=str(train_dir),
                       first_loss=_first_loss(train_dir), lr=attempts[-1]["lr"], grad_clip=attempts[-1]["grad_clip"],
                       **trained, converged=train_metrics.get("stop_reason") == "converged",
                       loss_regression=loss_regression(train_dir, trained["final_loss"]), **measured,
                       job_seconds=time.perf_counter() - t0)
    _write_record(folder, record)
    return record


def _write_record(folder: Path, record: JobRecord) -> None:
    """The job's record, last: what it vouches for flushed to disk first, then the record (atomic)."""
    sync_tree(folder)
    runs.write_metrics(folder, record.to_json())
    fsync(folder / RECORD)
    fsync(folder)


def run_job_safe(spec: JobSpec, folder: Path) -> JobRecord:
    """:func:`run_job` that raises only on Ctrl-C: a failure (written to ``error.txt``) is returned
    as a record of status ``error`` (the job is not complete and runs again next time), a job another
    process is running as one of status ``locked`` (nothing written).

    A Ctrl-C stops the sweep, not just this job: a training converts it into
    :class:`~geods_cli.errors.Interrupted` after saving its checkpoint, which is re-raised here as
    ``KeyboardInterrupt`` (without it a sweep run in one process, ``sweep.n_jobs=1`` or the
    ``basic``/``inline`` launchers, would record the job as failed and start the next one). The rerun
    resumes that training from the checkpoint (:func:`_train_once`)."""
    folder = Path(folder)
    try:
        return run_job(spec, folder)
    except KeyboardInterrupt:
        raise
    except Interrupted:
        raise KeyboardInterrupt from None
    except JobLocked:
        return JobRecord.unfinished(spec, "locked", folder)
    except Exception as err:  # noqa: BLE001 - one failed job must not stop a sweep
        msg = str(err) if isinstance(err, GeodsError) else f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
        return JobRecord.unfinished(spec, "error", folder, msg)
