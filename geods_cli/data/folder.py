"""The on-disk dataset folder (docs/design.md §3): ``dataset.yaml`` plus one CSV per demonstration.

``dataset.yaml`` holds ``format``, ``name``, ``dimension``, ``units``, ``attractor``, ``source``,
``files`` (one CSV per demonstration, in order) and a free ``meta`` mapping; it is written and
read with ``yaml.safe_dump`` / ``yaml.safe_load`` only. The CSV files are
:mod:`geods_cli.data.csv_io`'s. Every problem is raised as :class:`~geods_cli.errors.DataError`
with one line that names the file and the fix.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from geods_cli.data.csv_io import csv_header, read_trajectory_csv, write_trajectory_csv
from geods_cli.data.dataset import Dataset
from geods_cli.data.timing import record_derived
from geods_cli.errors import DataError

__all__ = ["FORMAT", "KEPT_FILES", "save_dataset", "load_dataset"]

FORMAT = "geods-dataset/1"
"""Value of the ``format`` key written to every ``dataset.yaml``."""

_SAFE_NAME = re.compile(r"[^A-Za-z0-9_.-]+")


def _to_yaml_value(obj: Any) -> Any:
    """Convert numpy scalars/arrays (and tuples) to plain YAML types."""
    if isinstance(obj, dict):
        return {str(k): _to_yaml_value(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_yaml_value(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _to_yaml_value(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _file_names(ds: Dataset, compress: bool) -> list[str]:
    names: list[str] = []
    used: set[str] = set()
    ext = ".csv.gz" if compress else ".csv"
    for i, tr in enumerate(ds.trajectories):
        base = _SAFE_NAME.sub("_", tr.name).strip("._") or f"demo_{i + 1:02d}"
        cand, k = base, 2
        while cand.lower() in used:
            cand, k = f"{base}_{k}", k + 1
        used.add(cand.lower())
        names.append(cand + ext)
    return names


KEPT_FILES = ("README.md",)
"""Files of an existing dataset folder that :func:`save_dataset` carries over when it replaces
the folder (e.g. an attribution note); a folder holding only these counts as empty."""


def save_dataset(
    ds: Dataset, folder: Path, overwrite: bool = False, *, compress: bool = False,
    float_format: str | None = None,
) -> Path:
    """Write a dataset folder: ``dataset.yaml`` plus one CSV per demonstration.

    The folder is written next to its destination and moved into place, so a failure leaves
    no half-written dataset.

    Parameters
    ----------
    ds : Dataset
    folder : Path
        Destination folder.
    overwrite : bool
        Replace an existing dataset folder (one holding ``dataset.yaml``). A ``README.md`` in it
        (:data:`KEPT_FILES`) is carried over.
    compress : bool
        Write ``.csv.gz`` files instead of ``.csv``.
    float_format : str, optional
        printf-style number format; by default the shortest exact representation (lossless).

    Returns
    -------
    Path
        ``folder``.

    Raises
    ------
    DataError
        If ``folder`` exists and ``overwrite`` is False, or if it exists, is not empty and is not
        a dataset folder (never deleted, even with ``overwrite``).
    """
    folder = Path(folder)
    if folder.exists():
        if not folder.is_dir():
            raise DataError(f"{folder} exists and is not a folder; choose another destination")
        is_dataset = (folder / "dataset.yaml").is_file()
        empty = all(p.name in KEPT_FILES for p in folder.iterdir())
        if not overwrite and not empty:
            raise DataError(
                f"dataset folder {folder} already exists; pass overwrite=True (--overwrite) to "
                "replace it, or choose another destination"
            )
        if not (is_dataset or empty):
            raise DataError(
                f"{folder} exists, is not empty and holds no dataset.yaml; refusing to replace it, "
                "choose another destination"
            )
    files = _file_names(ds, compress)
    doc = {
        "format": FORMAT,
        "name": ds.name,
        "dimension": ds.dim,
        "units": ds.units,
        "attractor": [float(v) for v in ds.attractor],
        "source": ds.source,
        "columns": ",".join(csv_header(ds.dim, ds.has_acceleration)),
        "files": files,
        "meta": _to_yaml_value(dict(ds.meta)),
    }
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.parent / f".{folder.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp"
    tmp.mkdir()  # plain mkdir honours the umask (tempfile.mkdtemp would give mode 0700)
    try:
        for tr, fname in zip(ds.trajectories, files, strict=True):
            write_trajectory_csv(tr, tmp / fname, float_format)
        with open(tmp / "dataset.yaml", "w", encoding="utf-8") as fh:
            yaml.safe_dump(doc, fh, sort_keys=False, default_flow_style=None, width=100)
        if folder.exists():
            for keep in KEPT_FILES:
                if (folder / keep).is_file():
                    shutil.copy2(folder / keep, tmp / keep)
            shutil.rmtree(folder)
        tmp.rename(folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def _read_yaml(path: Path) -> dict:
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except FileNotFoundError:
        raise DataError(
            f"{path} not found; a dataset folder needs a dataset.yaml (generate the dataset or "
            "import the CSV files)"
        ) from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f", line {mark.line + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or "invalid YAML"
        raise DataError(f"{path}{where}: malformed YAML ({problem}); fix the file") from None
    except (OSError, ValueError) as err:  # a folder, not UTF-8, or a value such as the date 2001-13-01
        raise DataError(f"{path}: cannot be read as YAML ({err}); fix the file") from None
    if not isinstance(doc, dict):
        raise DataError(f"{path}: expected a mapping of keys (name, dimension, ...); fix the file")
    return doc


def load_dataset(folder: Path) -> Dataset:
    """Read a dataset folder written by :func:`save_dataset` (or by hand).

    Parameters
    ----------
    folder : Path
        Folder holding ``dataset.yaml`` and the CSV files it lists.

    Returns
    -------
    Dataset
        Velocities or accelerations its CSV files lack derived from their positions
        (:func:`geods_cli.data.timing.record_derived` says so).

    Raises
    ------
    DataError
        On malformed or incomplete ``dataset.yaml``, a missing CSV file, a CSV format problem, or a
        CSV whose dimension differs from ``dimension``.
    """
    folder = Path(folder)
    ypath = folder / "dataset.yaml"
    if not folder.is_dir():
        raise DataError(
            f"dataset folder {folder} not found; check the path or generate the dataset"
        )
    doc = _read_yaml(ypath)
    for key in ("name", "dimension", "attractor", "files"):
        if key not in doc:
            raise DataError(f"{ypath}: missing key '{key}'; add it (see docs/design.md §3)")
    dim = doc["dimension"]
    if not isinstance(dim, int) or isinstance(dim, bool) or dim < 1:
        raise DataError(f"{ypath}: 'dimension' must be a positive integer, got {dim!r}; fix it")
    files = doc["files"]
    if not isinstance(files, list) or not files or not all(isinstance(f, str) for f in files):
        raise DataError(f"{ypath}: 'files' must be a non-empty list of CSV file names; fix it")
    attractor = doc["attractor"]
    if (
        not isinstance(attractor, list)
        or len(attractor) != dim
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in attractor)
        or any(isinstance(v, int) and abs(v) > sys.float_info.max for v in attractor)  # no double
    ):
        raise DataError(
            f"{ypath}: 'attractor' must be a list of {dim} numbers, got {attractor!r}; fix it"
        )
    meta = doc.get("meta") or {}
    if not isinstance(meta, dict):
        raise DataError(f"{ypath}: 'meta' must be a mapping; fix it")
    trajs = []
    for fname in files:
        p = folder / fname
        if not os.path.isfile(p):  # False, not OSError, for a name too long for the file system
            raise DataError(f"{ypath} lists {fname}, which is missing from {folder}; restore it")
        tr = read_trajectory_csv(p)
        if tr.dim != dim:
            raise DataError(
                f"{p}: {tr.dim} position columns but {ypath} says dimension {dim}; "
                "fix the header or the dimension"
            )
        trajs.append(tr)
    return record_derived(Dataset(
        name=str(doc["name"]), dim=dim, trajectories=trajs, attractor=np.asarray(attractor, float),
        units=str(doc.get("units") or ""), source=str(doc.get("source") or ""), meta=meta,
    ))
