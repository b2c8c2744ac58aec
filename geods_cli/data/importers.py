"""Import a user's own demonstration files into a :class:`~geods_cli.data.dataset.Dataset`.

Two layouts are read, one demonstration per file, plain or gzip-compressed (``.gz``):

(a) **header format** (the dataset-folder format, docs/design.md §3): comma separated, header
    ``t,x1..xd[,v1..vd[,a1..ad]]`` (columns in any order). Without a ``t`` column the sampling
    period ``dt`` must be given.
(b) **headerless numeric format**, like the authors' arm files: whitespace- (or comma-)
    separated columns ``x1..xd [v1..vd [a1..ad]]`` with no time column, so the sampling period
    ``dt`` is required. The dimension ``d`` is given by ``dim`` or inferred from the column count
    ``n``: ``n = 3d`` (with accelerations) when only 3 divides ``n``, ``n = 2d`` when only 2
    does; a count divisible by 6 (e.g. the arm's 6 columns: d = 2 with accelerations, or d = 3
    without) is ambiguous and needs ``dim``, as do positions only (``n = d``).

Velocities and accelerations a file lacks are derived from its positions
(:func:`geods_cli.data.timing.derivatives`, Savitzky–Golay); the dataset says so in one line
and in ``meta["derived"]`` (:func:`geods_cli.data.timing.record_derived`).

Lines starting with ``#`` are comments. Every problem is a
:class:`~geods_cli.errors.DataError` naming the file, line or column and the fix.
"""

from __future__ import annotations

import glob
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from geods_cli.data.csv_io import (
    file_stem,
    first_data_line,
    is_float,
    parse_header,
    read_numeric_rows,
    read_text_lines,
    trajectory_from_columns,
)
from geods_cli.data.dataset import MIN_SAMPLES, Dataset, Trajectory
from geods_cli.data.folder import load_dataset
from geods_cli.data.timing import record_derived
from geods_cli.errors import DataError

__all__ = ["import_csv", "read_demonstration", "expand_sources", "DATA_SUFFIXES"]

DATA_SUFFIXES = (".csv", ".csv.gz", ".txt", ".txt.gz", ".dat", ".dat.gz")
"""File endings picked up when a folder is imported."""

PathLike = str | Path


def _has_glob(s: str) -> bool:
    return any(c in s for c in "*?[")


def expand_sources(source: PathLike | Sequence[PathLike]) -> list[Path]:
    """Resolve a file, a folder, a glob pattern, or a list of them to a sorted list of files.

    Parameters
    ----------
    source : str, Path or sequence of them
        A folder contributes its files ending in one of :data:`DATA_SUFFIXES` (sorted by name);
        a glob pattern its matches (sorted).

    Returns
    -------
    list of Path

    Raises
    ------
    DataError
        If a path does not exist, a pattern or folder matches nothing, or no file results.
    """
    items: Iterable[PathLike] = [source] if isinstance(source, (str, Path)) else source
    files: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.is_file() and f.name.endswith(DATA_SUFFIXES))
            if not found:
                raise DataError(
                    f"folder {p} holds no demonstration files ({', '.join(DATA_SUFFIXES)}); "
                    "point to the files themselves"
                )
            files.extend(found)
        elif p.is_file():
            files.append(p)
        elif _has_glob(str(item)):
            found = sorted(Path(f) for f in glob.glob(str(item)) if Path(f).is_file())
            if not found:
                raise DataError(f"pattern '{item}' matches no file; check the pattern")
            files.extend(found)
        else:
            raise DataError(f"{p}: file or folder not found; check the path")
    if not files:
        raise DataError("no demonstration file given; pass a file, a folder or a glob pattern")
    return files


def _headerless_layout(n: int, dim: int | None, path: Path) -> tuple[int, int]:
    """The dimension and how many time derivatives (0: x, 1: x,v, 2: x,v,a) ``n`` columns hold."""
    if dim is not None:
        if n in (dim, 2 * dim, 3 * dim):
            return dim, n // dim - 1
        raise DataError(
            f"{path}: {n} columns do not fit dimension {dim} (expected {dim} for x, {2 * dim} for x,v or "
            f"{3 * dim} for x,v,a); check dim or the file"
        )
    if n % 6 == 0:
        raise DataError(
            f"{path}: {n} headerless columns are ambiguous (d={n // 3} with accelerations or "
            f"d={n // 2} without); pass dim={n // 3} or dim={n // 2}"
        )
    if n % 3 == 0:
        return n // 3, 2
    if n % 2 == 0:
        return n // 2, 1
    raise DataError(
        f"{path}: {n} columns cannot be x1..xd v1..vd [a1..ad]; give 2d or 3d columns, pass dim={n} "
        "for positions only, or add a header"
    )


def _check_dt(dt: float | None, path: Path, why: str) -> float:
    if dt is None:
        raise DataError(f"{path}: {why}, so the sampling period is unknown; pass dt=<seconds>")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise DataError(f"dt must be a number of seconds, got {dt!r}; pass e.g. dt=0.001") from None
    if not (math.isfinite(dt) and dt > 0):
        raise DataError(f"dt must be a positive number of seconds, got {dt!r}; pass e.g. dt=0.001")
    return dt


def read_demonstration(
    path: PathLike, *, dt: float | None = None, dim: int | None = None,
    header: bool | None = None,
) -> Trajectory:
    """Read one demonstration file in the header or headerless layout.

    Parameters
    ----------
    path : str or Path
        The file (``.gz`` for gzip).
    dt : float, optional
        Sampling period in seconds; required when the file has no ``t`` column.
    dim : int, optional
        Dimension ``d`` of a headerless file (inferred when unambiguous); checked against the
        header of a header-format file.
    header : bool, optional
        Force the layout (True: header format, False: headerless); detected by default (a first
        line that is not all numbers is a header).

    Returns
    -------
    Trajectory
        Named after the file stem.

    Raises
    ------
    DataError
        On any format problem, naming the file and line.
    """
    path = Path(path)
    lines = read_text_lines(path, "CSV/text")
    first = first_data_line(lines)
    if first is None:
        raise DataError(f"{path}: file holds no data; give at least {MIN_SAMPLES} samples")
    line = lines[first]
    delimiter = "," if "," in line else None
    tokens = line.split(delimiter) if delimiter else line.split()
    is_header = not all(is_float(tok) for tok in tokens) if header is None else header
    name = file_stem(path)
    if is_header:
        names = [tok.strip() for tok in tokens]
        body = "\n".join(lines[first + 1:])
        data = read_numeric_rows(body, path, first + 2, delimiter, len(names), names)
        if "t" not in names:
            dt = _check_dt(dt, path, "the header has no t column")
            data = np.concatenate([np.arange(data.shape[0])[:, None] * dt, data], axis=1)
            names = ["t"] + names
        d, order, recorded = parse_header(names, str(path))
        if dim is not None and d != dim:
            raise DataError(
                f"{path}: header has {d} position columns but dim={dim}; fix dim or the header"
            )
        return trajectory_from_columns(data[:, order], d, recorded, name, path, first + 2)
    dt = _check_dt(dt, path, "the file has no header and no time column")
    data = read_numeric_rows("\n".join(lines[first:]), path, first + 1, delimiter, len(tokens))
    d, recorded = _headerless_layout(data.shape[1], dim, path)
    t = np.arange(data.shape[0], dtype=np.float64) * dt
    return trajectory_from_columns(data, d, recorded, name, path, first + 1, t=t)


def import_csv(
    source: PathLike | Sequence[PathLike], *, dt: float | None = None, dim: int | None = None,
    name: str | None = None, attractor: Sequence[float] | None = None, units: str = "",
    header: bool | None = None,
) -> Dataset:
    """Import demonstration files (one demonstration per file) as a Dataset.

    Parameters
    ----------
    source : str, Path or sequence of them
        A file, a folder, a glob pattern, or a list of them (see :func:`expand_sources`). A single
        folder holding ``dataset.yaml`` is loaded as a dataset folder.
    dt : float, optional
        Sampling period in seconds for files without a time column (required for headerless
        files).
    dim : int, optional
        Dimension of headerless files (see module docstring).
    name : str, optional
        Dataset name; the file stem (one file), the folder name (one folder) or ``"imported"``.
    attractor : sequence of float, optional
        Target point, shape (d,); the mean end point of the demonstrations by default.
    units : str
        Unit of the positions.
    header : bool, optional
        Force the layout of every file (see :func:`read_demonstration`).

    Returns
    -------
    Dataset

    Raises
    ------
    DataError
        On a missing file, a format problem, or files of different dimensions or columns.
    """
    single = source if isinstance(source, (str, Path)) else None
    if single is not None and Path(single).is_dir() and (Path(single) / "dataset.yaml").is_file():
        return load_dataset(Path(single))
    files = expand_sources(source)
    trajs = [read_demonstration(f, dt=dt, dim=dim, header=header) for f in files]
    ref = trajs[0]
    for f, tr in zip(files[1:], trajs[1:], strict=True):
        if tr.dim != ref.dim:
            raise DataError(
                f"{f}: dimension {tr.dim} differs from {ref.dim} in {files[0]}; import files of "
                "one dimension together"
            )
    if attractor is None:
        target = np.mean([tr.x[-1] for tr in trajs], axis=0)
        rule = "mean end point of the demonstrations"
    else:
        target = np.asarray(attractor, dtype=np.float64).reshape(-1)
        rule = "given"
        if target.shape != (ref.dim,):
            raise DataError(
                f"attractor has {target.size} values but the data have dimension {ref.dim}; "
                f"give {ref.dim} coordinates"
            )
    if name is None:
        if single is not None and Path(single).is_dir():
            name = Path(single).resolve().name
        elif len(files) == 1:
            name = file_stem(files[0])
        else:
            name = "imported"
    shown = ", ".join(str(f) for f in files[:3])
    if len(files) > 3:
        shown += f" and {len(files) - 3} more"
    return record_derived(Dataset(
        name=name, dim=ref.dim, trajectories=trajs, attractor=target, units=units,
        source=f"imported from {shown}",
        meta={"imported_from": [str(f) for f in files], "dt": dt, "attractor_rule": rule},
    ))
