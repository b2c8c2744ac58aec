"""The record of one table job (:class:`JobRecord`): what :func:`geods_cli.tables.jobs.run_job`
measured, written as the job folder's ``metrics.json`` and read back from it.

On disk a record is one flat JSON object (:meth:`JobRecord.to_json`; the layout every version of
the job format wrote, so folders written before keep loading). In memory it is frozen: the fields
every job has are attributes (None where the job has no such value), and the families of fields
named by what was measured stay mappings keyed as on disk:

* ``metrics`` — the evaluation summary (``rmse_*``, ``cs_*``, ``dtwd_*``, ``final_distance``);
* ``stability`` — the grid check and its follow-ups (``stability_*``);
* ``directional`` — a deployed record's directional-dissipation settings (``directional*``);
* ``info`` — the spec's bookkeeping (``info_<name>`` on disk);
* ``extra`` — fields this version does not know, kept as read.

A record's ``status`` is ``done`` or ``diverged`` (finished: every attempt diverged), or, for a job
that did not finish in this sweep, ``error`` (with ``error`` and ``dir``) or ``locked`` (another
process runs it); only finished records are written.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from geods_cli import runs
from geods_cli.errors import RunError
from geods_cli.tables.jobspec import SPEC, STABILITY, JobSpec

__all__ = ["FINISHED", "JobRecord", "RecordError", "read_record", "record_spec", "stability_file"]

FINISHED = ("done", "diverged")
STATUSES = (*FINISHED, "error", "locked")

#: The training fields of a finished (``done``) record, written even when None.
TRAINING = ("train_run", "first_loss", "lr", "grad_clip", "final_loss", "epochs", "train_seconds", "seconds_per_epoch",
            "stop_reason", "n_parameters", "n_train_points", "order", "dim", "numerics", "converged", "loss_regression")
#: Fields written only when set (a measurement asked for, a deployment's settings).
OPTIONAL = ("kept_epoch", "eval_run", "test_mse", "deployed_from", "reference_method", "reference_run", "speed_floor",
            "eval_substeps", "job_seconds")
_METRICS = ("rmse_", "cs_", "dtwd_")

_STR, _NUM, _INT, _BOOL = (str,), (int, float), (int,), (bool,)
_TYPES = {
    "key": _STR, "experiment": _STR, "row": _STR, "method": _STR, "rep": _INT, "status": _STR, "format": _INT,
    "dataset": _STR, "seed": _INT, "attempts": _INT, "diverged": _BOOL, "recovered": _BOOL, "attempt_log": _STR,
    "reason": _STR, "train_run": _STR, "eval_run": _STR, "first_loss": _NUM, "lr": _NUM, "grad_clip": _NUM,
    "final_loss": _NUM, "epochs": _INT, "train_seconds": _NUM, "seconds_per_epoch": _NUM, "stop_reason": _STR,
    "n_parameters": _INT, "n_train_points": _INT, "order": _INT, "dim": _INT, "numerics": _STR, "converged": _BOOL,
    "kept_epoch": _INT, "loss_regression": _NUM, "test_mse": _NUM, "deployed_from": _STR, "reference_method": _STR,
    "reference_run": _STR, "speed_floor": _NUM, "eval_substeps": _INT, "job_seconds": _NUM, "error": _STR, "dir": _STR,
}
_REQUIRED = ("key", "experiment", "row", "method", "rep", "status")


class RecordError(RunError):
    """A job record that is not one (a ``metrics.json`` of the wrong shape): the message names the file."""


@dataclass(frozen=True)
class JobRecord:
    """One job's record (see the module docstring); the mappings are read-only by contract."""

    key: str
    experiment: str
    row: str
    method: str
    rep: int
    status: str
    format: int | None = None
    dataset: str | None = None
    seed: int | None = None
    attempts: int | None = None
    diverged: bool = False
    recovered: bool = False
    attempt_log: str | None = None  # JSON list of the attempts (lr, grad_clip, diverged, reason, epochs, final_loss)
    reason: str | None = None  # why the last attempt diverged (status diverged)
    train_run: str | None = None
    eval_run: str | None = None
    first_loss: float | None = None
    lr: float | None = None
    grad_clip: float | None = None
    final_loss: float | None = None
    epochs: int | None = None
    train_seconds: float | None = None
    seconds_per_epoch: float | None = None
    stop_reason: str | None = None
    n_parameters: int | None = None
    n_train_points: int | None = None
    order: int | None = None
    dim: int | None = None
    numerics: str | None = None
    converged: bool | None = None
    kept_epoch: int | None = None
    loss_regression: float | None = None  # final loss / the run's lowest (None: not known)
    test_mse: float | None = None
    deployed_from: str | None = None  # a deployed record: the trained method it deploys
    reference_method: str | None = None
    reference_run: str | None = None
    speed_floor: float | None = None
    eval_substeps: int | None = None
    job_seconds: float | None = None  # wall seconds of the run that finished the job (its trainings and measurements)
    error: str | None = None  # status error: the message
    dir: str | None = None  # status error or locked: the job folder
    metrics: dict = field(default_factory=dict)
    stability: dict = field(default_factory=dict)
    directional: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    @property
    def finished(self) -> bool:
        return self.status in FINISHED

    def value(self, name: str) -> Any:
        """The field called ``name`` in ``metrics.json`` (a training field, an evaluation metric or a
        grid-check field), or None: the quantity a table column shows."""
        if name in _TYPES:
            return getattr(self, name)
        for group in (self.metrics, self.stability):
            if name in group:
                return group[name]
        return None

    @classmethod
    def unfinished(cls, spec: JobSpec, status: str, folder: Path, error: str | None = None) -> JobRecord:
        """The record of a job of ``spec`` that did not finish here (``error`` or ``locked``)."""
        return cls(key=spec.key, experiment=spec.experiment, row=spec.row, method=spec.method, rep=spec.rep,
                   status=status, error=error, dir=str(folder))

    def to_json(self) -> dict:
        """The record as ``metrics.json`` holds it: the fields of its status (None included), the optional
        ones that are set, the mappings flattened."""
        if not self.finished:
            return {"status": self.status, "key": self.key, "experiment": self.experiment, "row": self.row,
                    "method": self.method, "rep": self.rep, "error": self.error, "dir": self.dir}
        out: dict[str, Any] = {
            "format": self.format, "key": self.key, "experiment": self.experiment, "row": self.row,
            "method": self.method, "rep": self.rep, "dataset": self.dataset, "seed": self.seed,
            "attempts": self.attempts, "diverged": self.diverged, "attempt_log": self.attempt_log,
            **{f"info_{k}": v for k, v in self.info.items()}, "status": self.status, "recovered": self.recovered,
        }
        if self.status == "diverged":
            out.update(reason=self.reason, final_loss=self.final_loss, epochs=self.epochs)
        else:
            out.update({k: getattr(self, k) for k in TRAINING})
        out.update({k: getattr(self, k) for k in OPTIONAL if getattr(self, k) is not None})
        return {**out, **self.metrics, **self.stability, **self.directional, **self.extra}

    @classmethod
    def from_json(cls, data: Any, source: Path | str | None = None) -> JobRecord:
        """The record of ``data`` (a parsed ``metrics.json``); one :class:`RecordError` naming ``source``
        and every field of the wrong type when it is not one."""
        where = f"{source}" if source else "job record"
        if not isinstance(data, Mapping):
            raise RecordError(f"{where}: not a job record (a JSON object expected, got {type(data).__name__})")
        problems = [f"no '{k}'" for k in _REQUIRED if data.get(k) is None]
        kwargs: dict[str, Any] = {"metrics": {}, "stability": {}, "directional": {}, "info": {}, "extra": {}}
        for k, v in data.items():
            if k in _TYPES:
                if v is not None and not _typed(v, _TYPES[k]):
                    problems.append(f"'{k}' is {v!r}")
                kwargs[k] = v
            elif k.startswith("info_"):
                kwargs["info"][k[len("info_"):]] = v
            elif k.startswith(_METRICS) or k == "final_distance":
                kwargs["metrics"][k] = v
            elif k.startswith("stability_"):
                kwargs["stability"][k] = v
            elif k.startswith("directional"):
                kwargs["directional"][k] = v
            else:
                kwargs["extra"][k] = v
        if data.get("status") is not None and data.get("status") not in STATUSES:
            problems.append(f"status '{data['status']}' is none of {', '.join(STATUSES)}")
        if problems:
            raise RecordError(f"{where}: not a job record: {'; '.join(problems)} (delete its job folder to run the "
                              "job again)")
        kwargs["diverged"] = bool(kwargs.get("diverged"))
        kwargs["recovered"] = bool(kwargs.get("recovered"))
        return cls(**kwargs)


def _typed(value: Any, kinds: tuple) -> bool:
    """Whether a JSON value is of one of ``kinds`` (a bool is no number)."""
    if isinstance(value, bool):
        return bool in kinds
    return isinstance(value, kinds)


def read_record(folder: Path) -> JobRecord | None:
    """The job record in ``folder/metrics.json``, or None when the job has not finished (no record, or
    one that does not parse: written whole or not at all, so a rerun redoes it); :class:`RecordError`
    naming the file when it parses but is not a job record."""
    path = Path(folder) / runs.METRICS
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return JobRecord.from_json(data, path)


def record_spec(record: JobRecord) -> JobSpec:
    """The spec (``job.json``) of the job a finished record came from; a deployed record (see
    :mod:`geods_cli.lasa.deploy`) gives its base job's."""
    path = Path(record.train_run).parent / SPEC
    return JobSpec.from_json(json.loads(path.read_text()), path)


def stability_file(record: JobRecord) -> Path:
    """Where a finished record's grid rollouts are: its own ``stability_npz`` (deployed records)
    or the job folder's ``stability.npz``."""
    return Path(record.stability.get("stability_npz") or Path(record.train_run).parent / STABILITY)
