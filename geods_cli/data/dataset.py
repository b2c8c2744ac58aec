"""Demonstration containers and the on-disk dataset folder format.

A dataset folder (DESIGN.md §3) holds

- ``dataset.yaml``: ``format``, ``name``, ``dimension``, ``units``, ``attractor``, ``source``,
  ``files`` (one CSV per demonstration, in order) and a free ``meta`` mapping; written and read
  with ``yaml.safe_dump`` / ``yaml.safe_load`` only;
- one CSV per demonstration with the header ``t,x1..xd,v1..vd[,a1..ad]`` (comma separated, one
  row per sample, floats written as Python's shortest round-trip representation, so a save/load
  round trip is exact). A file name ending in ``.gz`` is read and written gzip-compressed.

Shapes: ``T`` samples per demonstration, ``d`` the state dimension. Every array is float64.
Every problem in the files is raised as :class:`~geods_cli.errors.DataError` with one line that
names the file, the row or column, and the fix.
"""

from __future__ import annotations

import gzip
import io
import math
import os
import re
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from geods_cli.errors import DataError

__all__ = [
    "FORMAT",
    "MIN_SAMPLES",
    "Trajectory",
    "Dataset",
    "KEPT_FILES",
    "save_dataset",
    "load_dataset",
    "read_trajectory_csv",
    "write_trajectory_csv",
    "csv_header",
    "parse_header",
]

FORMAT = "geods-dataset/1"
"""Value of the ``format`` key written to every ``dataset.yaml``."""

MIN_SAMPLES = 10
"""Fewest samples a demonstration may have. Fewer cannot describe a motion (arc-length
subsampling, Savitzky–Golay derivatives and a 4/3 train/test split all need several points);
a shorter file is almost always a truncated export."""

_SAFE_NAME = re.compile(r"[^A-Za-z0-9_.-]+")


# --------------------------------------------------------------------------------------------
# Containers
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)  # arrays: compare fields with numpy, not ==
class Trajectory:
    """One demonstration.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times in seconds, strictly increasing.
    x : ndarray, shape (T, d)
        Positions.
    v : ndarray, shape (T, d)
        Velocities.
    a : ndarray, shape (T, d), or None
        Accelerations, or None for first-order data.
    name : str
        Label of the demonstration (the CSV file stem when loaded from a folder).

    Raises
    ------
    DataError
        If the shapes disagree, a value is NaN/inf, time is not strictly increasing or there are
        fewer than :data:`MIN_SAMPLES` samples.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray | None = None
    name: str = ""

    def __post_init__(self) -> None:
        label = f"trajectory '{self.name}'" if self.name else "trajectory"
        t = np.asarray(self.t, dtype=np.float64)
        x = np.asarray(self.x, dtype=np.float64)
        v = np.asarray(self.v, dtype=np.float64)
        a = None if self.a is None else np.asarray(self.a, dtype=np.float64)
        if t.ndim != 1:
            raise DataError(f"{label}: t must have shape (T,), got {t.shape}; pass 1-D times")
        if x.ndim != 2 or x.shape[0] != t.shape[0]:
            raise DataError(
                f"{label}: x must have shape (T, d) = ({t.shape[0]}, d), got {x.shape}; "
                "pass one position row per time sample"
            )
        for key, arr in (("v", v), ("a", a)):
            if arr is not None and arr.shape != x.shape:
                raise DataError(
                    f"{label}: {key} has shape {arr.shape} but x has {x.shape}; "
                    f"pass one {key} row of the same dimension per sample"
                )
        if x.shape[1] < 1:
            raise DataError(f"{label}: dimension is 0; pass at least one position column")
        if t.shape[0] < MIN_SAMPLES:
            raise DataError(
                f"{label} has {t.shape[0]} samples, fewer than the minimum {MIN_SAMPLES}; "
                "use a longer recording"
            )
        for key, arr in (("t", t), ("x", x), ("v", v), ("a", a)):
            if arr is not None and not np.all(np.isfinite(arr)):
                bad = int(np.nonzero(~np.isfinite(arr.reshape(arr.shape[0], -1)).any(axis=1))[0][0])
                raise DataError(
                    f"{label}: {key} has a NaN/inf value at sample {bad}; "
                    "remove or repair that sample"
                )
        dt = np.diff(t)
        if not np.all(dt > 0):
            bad = int(np.nonzero(~(dt > 0))[0][0]) + 1
            raise DataError(
                f"{label}: time is not strictly increasing at sample {bad} "
                f"(t={t[bad - 1]!r} then {t[bad]!r}); sort the samples and drop duplicates"
            )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "v", v)
        object.__setattr__(self, "a", a)

    @property
    def dim(self) -> int:
        """State dimension ``d``."""
        return int(self.x.shape[1])

    @property
    def dt(self) -> np.ndarray:
        """Per-step sampling periods ``np.diff(t)``, shape (T-1,)."""
        return np.diff(self.t)

    @property
    def has_acceleration(self) -> bool:
        """True when accelerations are stored."""
        return self.a is not None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def replace(self, **changes: Any) -> Trajectory:
        """Return a copy with some fields replaced (validated again)."""
        fields = {"t": self.t, "x": self.x, "v": self.v, "a": self.a, "name": self.name}
        fields.update(changes)
        return Trajectory(**fields)


@dataclass(eq=False)
class Dataset:
    """A set of demonstrations of one task.

    Parameters
    ----------
    name : str
        Registry name (e.g. ``"arm2_demo1"``, ``"lasa/Angle"``).
    dim : int
        State dimension ``d`` shared by every trajectory.
    trajectories : list of Trajectory
        The demonstrations; all have dimension ``dim`` and either all or none store
        accelerations.
    attractor : ndarray, shape (d,)
        Target point of the motion.
    units : str
        Unit of the positions (``"m"``, ``"mm"``, ``"rad"``).
    source : str
        Where the data come from (one line, with attribution).
    meta : dict
        Free YAML-serialisable information (generator settings, preprocessing, split indices).
    """

    name: str
    dim: int
    trajectories: list[Trajectory]
    attractor: np.ndarray
    units: str = ""
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.dim = int(self.dim)
        self.trajectories = list(self.trajectories)
        self.attractor = np.asarray(self.attractor, dtype=np.float64).reshape(-1)
        if not self.trajectories:
            raise DataError(f"dataset '{self.name}' has no demonstrations; add at least one")
        if self.attractor.shape != (self.dim,):
            raise DataError(
                f"dataset '{self.name}': attractor has {self.attractor.size} values but the "
                f"dimension is {self.dim}; give one attractor coordinate per dimension"
            )
        if not np.all(np.isfinite(self.attractor)):
            raise DataError(f"dataset '{self.name}': attractor is not finite; fix its value")
        for i, tr in enumerate(self.trajectories):
            if tr.dim != self.dim:
                raise DataError(
                    f"dataset '{self.name}': demonstration {i} ('{tr.name}') has dimension "
                    f"{tr.dim}, the dataset {self.dim}; use demonstrations of one dimension"
                )
        with_acc = [tr.has_acceleration for tr in self.trajectories]
        if any(with_acc) and not all(with_acc):
            raise DataError(
                f"dataset '{self.name}': some demonstrations have accelerations and some do not; "
                "give a1..ad columns in every file or in none"
            )

    @property
    def has_acceleration(self) -> bool:
        """True when every demonstration stores accelerations."""
        return self.trajectories[0].has_acceleration

    def __len__(self) -> int:
        return len(self.trajectories)


# --------------------------------------------------------------------------------------------
# CSV of one demonstration
# --------------------------------------------------------------------------------------------


def csv_header(dim: int, with_acceleration: bool) -> list[str]:
    """Column names ``t, x1..xd, v1..vd[, a1..ad]``."""
    cols = ["t"] + [f"x{i}" for i in range(1, dim + 1)] + [f"v{i}" for i in range(1, dim + 1)]
    if with_acceleration:
        cols += [f"a{i}" for i in range(1, dim + 1)]
    return cols


def parse_header(columns: list[str], where: str) -> tuple[int, list[int], bool]:
    """Map a header to the canonical column order.

    Parameters
    ----------
    columns : list of str
        Header fields as read (surrounding whitespace is ignored; any order is accepted).
    where : str
        File name used in error messages.

    Returns
    -------
    dim : int
        Number of position columns ``d``.
    order : list of int
        Indices into ``columns`` giving ``t, x1..xd, v1..vd[, a1..ad]``.
    with_acceleration : bool
        Whether ``a1..ad`` are present.

    Raises
    ------
    DataError
        On a missing, duplicated or unknown column.
    """
    names = [c.strip() for c in columns]
    expected = "expected the header t,x1..xd,v1..vd[,a1..ad]"
    seen: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in seen:
            raise DataError(f"{where}: column '{n}' appears twice in the header; {expected}")
        if not re.fullmatch(r"t|[xva][1-9][0-9]*", n):
            raise DataError(f"{where}: unexpected column '{n}' in the header; {expected}")
        seen[n] = i
    dim = sum(1 for n in names if n.startswith("x"))
    if dim == 0:
        raise DataError(f"{where}: no position column (x1) in the header; {expected}")
    with_acc = any(n.startswith("a") for n in names)
    for n in csv_header(dim, with_acc):
        if n not in seen:
            raise DataError(f"{where}: missing column '{n}' in the header; {expected}")
    if len(names) != len(csv_header(dim, with_acc)):
        extra = sorted(set(names) - set(csv_header(dim, with_acc)))
        raise DataError(
            f"{where}: column(s) {', '.join(extra)} do not fit dimension {dim}; {expected}"
        )
    return dim, [seen[n] for n in csv_header(dim, with_acc)], with_acc


def _open_text(path: Path, mode: str):
    # reading with utf-8-sig drops a byte-order mark that spreadsheet exports put before "t"
    encoding = "utf-8-sig" if mode == "r" else "utf-8"
    if path.name.endswith(".gz"):
        return gzip.open(path, mode + "t", encoding=encoding, newline="")
    return open(path, mode, encoding=encoding, newline="")


def read_numeric_rows(
    text: str, path: Path, first_line: int, delimiter: str | None, n_columns: int | None,
    column_names: list[str] | None = None,
) -> np.ndarray:
    """Parse numeric rows, reporting the first bad row by file line number.

    Parameters
    ----------
    text : str
        The data lines (no header).
    path : Path
        File name for messages.
    first_line : int
        1-based line number of the first line of ``text`` in the file.
    delimiter : str or None
        ``","`` or None for any whitespace.
    n_columns : int or None
        Required number of fields per row; None takes the first row's count.
    column_names : list of str, optional
        Names used when reporting a NaN/inf value.

    Returns
    -------
    ndarray, shape (N, n_columns)

    Raises
    ------
    DataError
        On a ragged row, a non-numeric field or a NaN/inf value.
    """
    try:
        with np.errstate(all="ignore"):
            fast = np.loadtxt(io.StringIO(text), delimiter=delimiter, comments="#", ndmin=2,
                              dtype=np.float64)
        if (
            fast.shape[0] > 0
            and (n_columns is None or fast.shape[1] == n_columns)
            and np.all(np.isfinite(fast))
        ):
            return fast
    except ValueError:
        pass
    # slow path: find the first offending line and name it
    rows: list[list[float]] = []
    width = n_columns
    for k, line in enumerate(text.splitlines()):
        lineno = first_line + k
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = stripped.split(delimiter) if delimiter else stripped.split()
        if width is None:
            width = len(fields)
        if len(fields) != width:
            raise DataError(
                f"{path}, line {lineno}: {len(fields)} values where {width} are expected "
                "(ragged row); give every row the same number of columns"
            )
        try:
            values = [float(f) for f in fields]
        except ValueError:
            bad = next(f for f in fields if not _is_float(f))
            raise DataError(
                f"{path}, line {lineno}: '{bad.strip()}' is not a number; fix or remove that row"
            ) from None
        for j, val in enumerate(values):
            if not math.isfinite(val):
                col = column_names[j] if column_names else str(j + 1)
                raise DataError(
                    f"{path}, line {lineno}, column {col}: value {fields[j].strip()} is not "
                    "finite; remove or repair that row"
                )
        rows.append(values)
    if not rows:
        raise DataError(f"{path}: no data rows; the file must hold at least {MIN_SAMPLES} samples")
    return np.asarray(rows, dtype=np.float64)


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def read_trajectory_csv(path: Path, name: str | None = None) -> Trajectory:
    """Read one demonstration in the header format ``t,x1..xd,v1..vd[,a1..ad]``.

    Parameters
    ----------
    path : Path
        CSV file, optionally gzip-compressed (``.gz``).
    name : str, optional
        Trajectory name; the file stem by default.

    Returns
    -------
    Trajectory

    Raises
    ------
    DataError
        On any format problem (missing/unknown column, ragged row, non-numeric or NaN/inf value,
        non-increasing time, too few samples), naming the file and line.
    """
    path = Path(path)
    try:
        with _open_text(path, "r") as fh:
            content = fh.read()
    except FileNotFoundError:
        raise DataError(f"{path}: file not found; check the path") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: cannot be read as text ({err}); give a CSV file") from None
    lines = content.splitlines()
    header_idx = _first_data_line(lines)
    if header_idx is None:
        raise DataError(f"{path}: file is empty; expected the header t,x1..xd,v1..vd[,a1..ad]")
    header = lines[header_idx].split(",")
    if all(_is_float(h) for h in header):
        raise DataError(
            f"{path}: no header line; add the header t,x1..xd,v1..vd[,a1..ad] or import it as a "
            "headerless file with a sampling period dt"
        )
    dim, order, with_acc = parse_header(header, str(path))
    data = read_numeric_rows(
        "\n".join(lines[header_idx + 1:]), path, header_idx + 2, ",", len(header),
        [h.strip() for h in header],
    )
    data = data[:, order]
    stem = name if name is not None else _stem(path)
    return _trajectory_from_columns(data, dim, with_acc, stem, path, first_line=header_idx + 2)


def _first_data_line(lines: list[str]) -> int | None:
    """Index of the first line that is neither blank nor a ``#`` comment."""
    return next((i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")),
                None)


def _stem(path: Path) -> str:
    n = path.name
    for suffix in (".gz", ".csv", ".txt", ".dat"):
        if n.endswith(suffix):
            n = n[: -len(suffix)]
    return n


def _trajectory_from_columns(
    data: np.ndarray, dim: int, with_acc: bool, name: str, path: Path, first_line: int,
    t: np.ndarray | None = None,
) -> Trajectory:
    """Build a Trajectory from canonical columns, with file-and-line error messages."""
    if t is None:
        t, data = data[:, 0], data[:, 1:]
    n = data.shape[0]
    if n < MIN_SAMPLES:
        raise DataError(
            f"{path}: {n} samples, fewer than the minimum {MIN_SAMPLES}; use a longer recording"
        )
    dt = np.diff(t)
    if not np.all(dt > 0):
        k = int(np.nonzero(~(dt > 0))[0][0]) + 1
        raise DataError(
            f"{path}, line {first_line + k}: time {float(t[k])!r} does not increase after {float(t[k - 1])!r}; "
            "sort the rows by time and drop duplicate samples"
        )
    x = data[:, :dim]
    v = data[:, dim : 2 * dim]
    a = data[:, 2 * dim : 3 * dim] if with_acc else None
    return Trajectory(t=t, x=x, v=v, a=a, name=name)


def _format_rows(arr: np.ndarray, float_format: str | None) -> str:
    if float_format is None:
        # repr(float) is the shortest string that reads back to the same double
        return "".join(",".join(map(repr, row)) + "\n" for row in arr.tolist())
    return "".join(",".join(float_format % v for v in row) + "\n" for row in arr.tolist())


def write_trajectory_csv(traj: Trajectory, path: Path, float_format: str | None = None) -> None:
    """Write one demonstration with the header ``t,x1..xd,v1..vd[,a1..ad]``.

    Parameters
    ----------
    traj : Trajectory
    path : Path
        Target file; gzip-compressed when the name ends in ``.gz``.
    float_format : str, optional
        printf-style format such as ``"%.17g"``; by default the shortest representation that
        reads back exactly.
    """
    cols = [traj.t[:, None], traj.x, traj.v] + ([traj.a] if traj.a is not None else [])
    arr = np.concatenate(cols, axis=1)
    header = ",".join(csv_header(traj.dim, traj.a is not None))
    text = header + "\n" + _format_rows(arr, float_format)
    with _open_text(Path(path), "w") as fh:
        fh.write(text)


# --------------------------------------------------------------------------------------------
# Folder
# --------------------------------------------------------------------------------------------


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
            raise DataError(f"{ypath}: missing key '{key}'; add it (see DESIGN.md §3)")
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
        if not p.is_file():
            raise DataError(f"{ypath} lists {fname}, which is missing from {folder}; restore it")
        tr = read_trajectory_csv(p)
        if tr.dim != dim:
            raise DataError(
                f"{p}: {tr.dim} position columns but {ypath} says dimension {dim}; "
                "fix the header or the dimension"
            )
        trajs.append(tr)
    return Dataset(
        name=str(doc["name"]), dim=dim, trajectories=trajs, attractor=np.asarray(attractor, float),
        units=str(doc.get("units") or ""), source=str(doc.get("source") or ""), meta=meta,
    )
