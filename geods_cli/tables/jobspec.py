"""The spec of one table job and its key (:mod:`geods_cli.tables.jobs` runs it).

A spec (:class:`JobSpec`) is one (experiment, row, method, rep) cell: the fully resolved ``geods
train`` config plus what to measure (evaluation, test MSE, the stability check) and how to recover
from a divergence. Its JSON (``job.json``, :meth:`JobSpec.to_json`) is the plain layout below; its
key is 8 hex digits of the SHA-1 of everything in that JSON that determines the result, that is all
of it but the bookkeeping (``info``, the names) and the settings that change nothing beyond float32
rounding (:data:`VOLATILE_TRAIN`, :data:`VOLATILE_SETTINGS`).

The key is versioned (:data:`FORMAT`) and hashes the whole resolved config, defaults included: a
new option, a changed default or a new format gives every job a new key, so a job folder is reused
only by the code that would have written it. An interrupted sweep is continued by rerunning it with
the same code.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from geods_cli import runs
from geods_cli.config import TrainConfig, to_dict, typed
from geods_cli.errors import RunError
from geods_cli.tables.schema import REGRESSION_FACTOR

__all__ = ["FORMAT", "SPEC", "STABILITY", "VOLATILE_SETTINGS", "VOLATILE_TRAIN", "EvalWindow", "GridSettings",
           "JobSpec", "Recovery", "SpecError", "job_dir", "job_key", "make_spec"]

FORMAT = 2
SPEC = "job.json"
STABILITY = "stability.npz"

#: Keys of the train config that do not change the result (and so do not enter the job key).
VOLATILE_TRAIN = ("run_dir", "name", "resume")
#: Training settings with equal results within float32 rounding.
VOLATILE_SETTINGS = ("threads", "checkpoint_every", "compile")


class SpecError(RunError):
    """A job spec (``job.json``, a plan entry) that is not one: the message names the file."""


@dataclass(frozen=True)
class EvalWindow:
    """The job's ``geods evaluate`` rollouts: step and horizon (s)."""

    dt: float
    horizon: float


@dataclass(frozen=True)
class GridSettings:
    """The job's grid stability check (:class:`~geods_cli.tables.schema.StabilityConfig`'s fields,
    serialised as they are: the key hashes them)."""

    enabled: bool
    grid: int
    margin: float
    tol: float
    horizon: float
    dt: float
    method: str | None = None  # the integrator; None: by the model's order


@dataclass(frozen=True)
class Recovery:
    """How a diverged training is retried (:class:`~geods_cli.tables.schema.RecoveryConfig`'s fields).
    ``regression_factor`` None: the loss-regression check off; a spec written before the field
    existed reads as the default factor."""

    retries: int = 0
    lr_factor: float = 0.5
    grad_clip: float | None = None
    soft_factor: float | None = None
    regression_factor: float | None = REGRESSION_FACTOR


#: The recovery of a spec made without one: no retry, every divergence check but the initial-loss one off.
NO_RECOVERY = Recovery(retries=0, lr_factor=0.5, grad_clip=None, soft_factor=None, regression_factor=None)


@dataclass(frozen=True)
class JobSpec:
    """One job: its cell, its resolved train config (the JSON of a :class:`~geods_cli.config.TrainConfig`,
    as :func:`~geods_cli.config.to_dict` writes it) and what to measure. ``key`` is :func:`job_key` of
    :meth:`to_json` (computed when not given; a spec read back keeps the key it was written with).
    ``train`` and ``info`` are read-only by contract."""

    experiment: str
    row: str
    method: str
    rep: int
    train: dict
    evaluate: bool = True
    eval: EvalWindow = EvalWindow(0.01, 20.0)
    test_mse: bool = False
    stability: GridSettings | None = None
    recovery: Recovery = NO_RECOVERY
    info: dict = field(default_factory=dict)
    format: int = FORMAT
    key: str = ""

    def __post_init__(self) -> None:
        if not self.key:
            object.__setattr__(self, "key", job_key(self.to_json()))

    def train_config(self) -> TrainConfig:
        """The typed ``geods train`` config the job trains."""
        return typed(TrainConfig, dict(self.train))

    def to_json(self) -> dict:
        """The spec's JSON (``job.json``): the layout every version of format :data:`FORMAT` wrote."""
        out = {
            "format": self.format, "experiment": self.experiment, "row": self.row, "method": self.method,
            "rep": self.rep, "train": self.train, "evaluate": self.evaluate, "eval": asdict(self.eval),
            "test_mse": self.test_mse, "stability": None if self.stability is None else asdict(self.stability),
            "recovery": asdict(self.recovery), "info": self.info,
        }
        if self.key:
            out["key"] = self.key
        return out

    @classmethod
    def from_json(cls, data: Any, source: Path | str | None = None) -> JobSpec:
        """The spec of ``data`` (a parsed ``job.json`` or plan entry); :class:`SpecError` naming ``source``
        when it is not one."""
        where = f"{source}: " if source else ""
        try:
            if not isinstance(data, Mapping):
                raise TypeError(f"a JSON object expected, got {type(data).__name__}")
            ev, st, rec = data["eval"], data["stability"], data["recovery"]
            for name, kind in (("experiment", str), ("row", str), ("method", str), ("rep", int), ("train", Mapping),
                               ("evaluate", bool), ("test_mse", bool), ("key", str)):
                if not isinstance(data[name], kind) or (kind is int and isinstance(data[name], bool)):
                    raise TypeError(f"'{name}' is {data[name]!r}")
            return cls(
                experiment=data["experiment"], row=data["row"], method=data["method"], rep=data["rep"],
                train=dict(data["train"]), evaluate=data["evaluate"],
                eval=EvalWindow(float(ev["dt"]), float(ev["horizon"])), test_mse=data["test_mse"],
                stability=None if st is None else _settings(GridSettings, st),
                recovery=_settings(Recovery, rec), info=dict(data.get("info") or {}),
                format=int(data.get("format", FORMAT)), key=data["key"],
            )
        except KeyError as err:
            raise SpecError(f"{where}not a job spec: no {err}") from None
        except (TypeError, ValueError) as err:
            raise SpecError(f"{where}not a job spec: {err}") from None


def _settings(kind, data: Any):
    """``kind(**data)`` for a JSON object of its fields (a missing one takes its default)."""
    if not isinstance(data, Mapping):
        raise TypeError(f"{kind.__name__} settings are {data!r}")
    unknown = set(data) - {f.name for f in fields(kind)}
    if unknown:
        raise TypeError(f"unknown {kind.__name__} settings {sorted(unknown)}")
    return kind(**data)


def make_spec(
    experiment: str, row: str, method: str, rep: int, train: TrainConfig, *,
    evaluate: bool = True, eval_dt: float = 0.01, eval_horizon: float = 20.0, test_mse: bool = False,
    stability: GridSettings | Mapping | None = None, recovery: Recovery | Mapping | None = None,
    info: Mapping | None = None,
) -> JobSpec:
    """The spec of one job, its ``key`` included (see the module docstring). ``stability`` counts only
    when enabled; mappings are completed with the settings' defaults."""
    if isinstance(stability, Mapping):
        stability = _settings(GridSettings, stability) if stability.get("enabled") else None
    if isinstance(recovery, Mapping):
        recovery = _settings(Recovery, recovery)
    return JobSpec(
        experiment=experiment, row=row, method=method, rep=int(rep), train=to_dict(train), evaluate=bool(evaluate),
        eval=EvalWindow(float(eval_dt), float(eval_horizon)), test_mse=bool(test_mse),
        stability=stability if stability is not None and stability.enabled else None,
        recovery=recovery or NO_RECOVERY, info=dict(info or {}),
    )


def job_key(spec: Mapping) -> str:
    """8 hex digits of the SHA-1 of what determines the job's result: the spec JSON's format, its train
    config less the volatile keys, and its evaluation, test-MSE, stability and recovery settings."""
    train = json.loads(json.dumps(spec["train"]))
    for k in VOLATILE_TRAIN:
        train.pop(k, None)
    for k in VOLATILE_SETTINGS:
        train.get("train", {}).pop(k, None)
    relevant = {
        "format": spec.get("format", FORMAT), "train": train, "evaluate": spec["evaluate"], "eval": spec["eval"],
        "test_mse": spec["test_mse"], "stability": spec["stability"], "recovery": spec["recovery"],
    }
    blob = json.dumps(relevant, sort_keys=True, default=str).encode()
    return hashlib.sha1(blob).hexdigest()[:8]


def job_dir(jobs_root: Path, spec: JobSpec) -> Path:
    """``<jobs_root>/<experiment>/<row>/<method>/rep<k>-<key>``."""
    safe = lambda s: runs._slug(str(s)) or "_"  # noqa: E731
    return Path(jobs_root) / safe(spec.experiment) / safe(spec.row) / safe(spec.method) / f"rep{spec.rep}-{spec.key}"
