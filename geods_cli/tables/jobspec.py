"""The spec of one table job and its key (:mod:`geods_cli.tables.jobs` runs it).

A spec is the plain JSON of one (experiment, row, method, rep) cell: the fully resolved
``geods train`` config plus what to measure (evaluation, test MSE, the stability check) and how to
recover from a divergence. Its key is 8 hex digits of the SHA-1 of everything in it that determines
the result, that is all of it but the bookkeeping (``info``, the names) and the settings that change
nothing beyond float32 rounding (:data:`VOLATILE_TRAIN`, :data:`VOLATILE_SETTINGS`).

The key is versioned (:data:`FORMAT`) and hashes the whole resolved config, defaults included: a
new option, a changed default or a new format gives every job a new key, so a job folder is reused
only by the code that would have written it. An interrupted sweep is continued by rerunning it with
the same code.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from geods_cli import runs
from geods_cli.config import TrainConfig, to_dict
from geods_cli.tables.schema import REGRESSION_FACTOR

__all__ = ["FORMAT", "SPEC", "STABILITY", "VOLATILE_SETTINGS", "VOLATILE_TRAIN", "job_dir", "job_key", "make_spec",
           "record_spec", "regression_factor", "stability_file"]

FORMAT = 2
SPEC = "job.json"
STABILITY = "stability.npz"

#: Keys of the train config that do not change the result (and so do not enter the job key).
VOLATILE_TRAIN = ("run_dir", "name", "resume")
#: Training settings with equal results within float32 rounding.
VOLATILE_SETTINGS = ("threads", "checkpoint_every", "compile")


def make_spec(
    experiment: str, row: str, method: str, rep: int, train: TrainConfig, *,
    evaluate: bool = True, eval_dt: float = 0.01, eval_horizon: float = 20.0, test_mse: bool = False,
    stability: dict | None = None, recovery: dict | None = None, info: dict | None = None,
) -> dict:
    """The JSON spec of one job, its ``key`` included (see the module docstring)."""
    spec = {
        "format": FORMAT,
        "experiment": experiment, "row": row, "method": method, "rep": int(rep),
        "train": to_dict(train),
        "evaluate": bool(evaluate), "eval": {"dt": float(eval_dt), "horizon": float(eval_horizon)},
        "test_mse": bool(test_mse),
        "stability": stability if stability and stability.get("enabled") else None,
        "recovery": recovery or {"retries": 0, "lr_factor": 0.5, "grad_clip": None, "soft_factor": None,
                                 "regression_factor": None},
        "info": info or {},
    }
    spec["key"] = job_key(spec)
    return spec


def regression_factor(spec: dict) -> float | None:
    """The spec's ``recovery.regression_factor`` (the default where the recovery settings omit it; None: off)."""
    return spec["recovery"].get("regression_factor", REGRESSION_FACTOR)


def job_key(spec: dict) -> str:
    """8 hex digits of the SHA-1 of what determines the job's result: the spec's format, its train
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


def job_dir(jobs_root: Path, spec: dict) -> Path:
    """``<jobs_root>/<experiment>/<row>/<method>/rep<k>-<key>``."""
    safe = lambda s: runs._slug(str(s)) or "_"  # noqa: E731
    return Path(jobs_root) / safe(spec["experiment"]) / safe(spec["row"]) / safe(spec["method"]) / f"rep{spec['rep']}-{spec['key']}"


def record_spec(record: dict) -> dict:
    """The spec (``job.json``) of the job a finished record came from; a deployed record (see
    :mod:`geods_cli.lasa.deploy`) gives its base job's."""
    return json.loads((Path(record["train_run"]).parent / SPEC).read_text())


def stability_file(record: dict) -> Path:
    """Where a finished record's grid rollouts are: its own ``stability_npz`` (deployed records)
    or the job folder's ``stability.npz``."""
    return Path(record.get("stability_npz") or Path(record["train_run"]).parent / STABILITY)
