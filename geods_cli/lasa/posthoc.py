"""Measurements made after the sweep from finished jobs, cached one folder each.

Parts of the LASA table are measured without training, from the models the sweep left behind:
the deployed columns (:mod:`geods_cli.lasa.deploy`: second order + directional dissipation,
first order + speed floor) and the re-runs of failed grid starts
(:mod:`geods_cli.lasa.followup`). Both follow one rule: a measurement
lives in its own folder (``<folder>/metrics.json`` present = finished), is read back instead of
being measured again, and runs in its own process when there are several (joblib, one
per core), each writing only its own folder.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Sequence

from geods_cli import runs
from geods_cli.tables.lock import Lock

__all__ = ["cached", "measure_all", "pending"]

_PENDING: list[tuple[str, int, int]] = []  # (what, not measured, of) since the last pending() call


def pending() -> list[tuple[str, int, int]]:
    """The measurements a cache-only :func:`measure_all` left out since the last call, as
    ``(what, left out, of)``; the list is cleared."""
    out = list(_PENDING)
    _PENDING.clear()
    return out


def cached(folder: Path) -> dict | None:
    """The record in ``folder/metrics.json``, or None when absent or unreadable (measured again)."""
    if not (Path(folder) / runs.METRICS).is_file():
        return None
    try:
        return runs.read_metrics(folder)
    except Exception:  # noqa: BLE001 - an unreadable cache is measured again
        return None


def _locked(measure: Callable, args: tuple, folder: Path, read: Callable[[Path], Any] = cached) -> Any:
    """``measure(*args, folder)`` under ``folder/lock``: another process measuring the same folder
    (two sweeps on one cache) is waited for and its record read back; a holder that died leaves the
    lock free (:class:`~geods_cli.tables.lock.Lock`), and the folder is measured here."""
    folder.mkdir(parents=True, exist_ok=True)
    with Lock(folder / "lock") as lock:
        if not lock.held:
            lock.acquire(wait=True)
        rec = read(folder)
        return rec if rec is not None else measure(*args, folder)


def _in_worker(measure: Callable, args: tuple, folder: str, read: Callable[[Path], Any]) -> Any:
    import torch

    torch.set_num_threads(1)
    return _locked(measure, args, Path(folder), read)


def measure_all(tasks: Sequence[tuple[Path, tuple]], measure: Callable, n_jobs: int | None = None,
                what: str = "measurements", compute: bool = True, read: Callable[[Path], Any] = cached) -> list[Any]:
    """``measure(*args, folder) -> record`` for every ``(folder, args)`` whose folder holds no
    record yet; the others are read back (``read(folder)``: the record, None when there is none;
    :func:`cached` by default, or e.g. :func:`geods_cli.tables.records.read_record`). Returns the
    records in the order of ``tasks``.

    ``measure`` must be a module-level function (it is sent to worker processes); ``n_jobs``
    processes at once (None or -1: one per core; 1: in this process). ``compute`` False (a table
    built from the cache, ``sweep.measure=false``): nothing is measured, and the tasks not cached yet
    come back as None (the caller leaves them out; :func:`pending` counts them).
    """
    out = [read(folder) for folder, _ in tasks]
    todo = [i for i, r in enumerate(out) if r is None]
    if not todo:
        return out
    if not compute:
        runs.log.info("%s: %d of %d not measured yet, left out (cache only)", what, len(todo), len(tasks))
        _PENDING.append((what, len(todo), len(tasks)))
        return out
    runs.log.info("%s: measuring %d of %d", what, len(todo), len(tasks))
    workers = min(len(todo), n_jobs if n_jobs and n_jobs > 0 else os.cpu_count() or 1)
    if workers <= 1:
        results = [_locked(measure, tasks[i][1], Path(tasks[i][0]), read) for i in todo]
    else:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=workers)(delayed(_in_worker)(measure, tasks[i][1], str(tasks[i][0]), read)
                                           for i in todo)
    for i, rec in zip(todo, results):
        out[i] = rec
    return out
