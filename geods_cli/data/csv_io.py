"""One demonstration as a CSV file: header ``t,x1..xd[,v1..vd[,a1..ad]]``, one row per sample.

A file without velocity or acceleration columns (positions only, as motion capture or a
teleoperation log records them; or positions and velocities) is read with the missing ones
derived from its positions (:func:`geods_cli.data.timing.derivatives`, Savitzky–Golay), marked
in ``Trajectory.derived``; files are written with ``v`` (and ``a``) always. Comma separated, floats written as Python's shortest round-trip representation (a write/read
round trip is exact); a file name ending in ``.gz`` is read and written gzip-compressed. Every
problem in a file is raised as :class:`~geods_cli.errors.DataError` with one line that names the
file, the row or column, and the fix. The parsing helpers (:func:`read_numeric_rows`,
:func:`parse_header`, :func:`trajectory_from_columns`, ...) serve the importers of other
layouts too (:mod:`geods_cli.data.importers`, :mod:`geods_cli.data.franka`).
"""

from __future__ import annotations

import gzip
import io
import math
import re
import zlib
from pathlib import Path

import numpy as np

from geods_cli.data.dataset import MIN_SAMPLES, Trajectory
from geods_cli.data.timing import derivatives
from geods_cli.errors import DataError

__all__ = [
    "csv_header",
    "parse_header",
    "open_text",
    "read_text_lines",
    "UNREADABLE",
    "read_numeric_rows",
    "is_float",
    "read_trajectory_csv",
    "first_data_line",
    "file_stem",
    "trajectory_from_columns",
    "write_trajectory_csv",
]


def csv_header(dim: int, with_acceleration: bool) -> list[str]:
    """Column names ``t, x1..xd, v1..vd[, a1..ad]``."""
    cols = ["t"] + [f"x{i}" for i in range(1, dim + 1)] + [f"v{i}" for i in range(1, dim + 1)]
    if with_acceleration:
        cols += [f"a{i}" for i in range(1, dim + 1)]
    return cols


def parse_header(columns: list[str], where: str) -> tuple[int, list[int], int]:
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
        Indices into ``columns`` giving ``t, x1..xd[, v1..vd[, a1..ad]]``.
    recorded : int
        How many time derivatives the columns hold: 0 (``x``), 1 (``x, v``) or 2 (``x, v, a``).

    Raises
    ------
    DataError
        On a missing, duplicated or unknown column.
    """
    names = [c.strip() for c in columns]
    expected = "expected the header t,x1..xd[,v1..vd[,a1..ad]]"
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
    recorded = 2 if any(n.startswith("a") for n in names) else 1 if any(n.startswith("v") for n in names) else 0
    wanted = ["t"] + [f"{k}{i}" for k in "xva"[: 1 + recorded] for i in range(1, dim + 1)]
    for n in wanted:
        if n not in seen:
            raise DataError(f"{where}: missing column '{n}' in the header; {expected}")
    if len(names) != len(wanted):
        extra = sorted(set(names) - set(wanted))
        raise DataError(
            f"{where}: column(s) {', '.join(extra)} do not fit dimension {dim}; {expected}"
        )
    return dim, [seen[n] for n in wanted], recorded


def open_text(path: Path, mode: str):
    # reading with utf-8-sig drops a byte-order mark that spreadsheet exports put before "t"
    encoding = "utf-8-sig" if mode == "r" else "utf-8"
    if path.name.endswith(".gz"):
        return gzip.open(path, mode + "t", encoding=encoding, newline="")
    return open(path, mode, encoding=encoding, newline="")


UNREADABLE = (OSError, UnicodeDecodeError, EOFError, zlib.error)
"""What reading a file opened with :func:`open_text` raises when it is not readable text: an
unreadable path (a folder, no permission), bytes that are not UTF-8, a gzip stream that is not
gzip (OSError), truncated (EOFError) or corrupt (zlib.error)."""


def read_text_lines(path: Path, kind: str = "CSV") -> list[str]:
    """The lines of a text file (``.gz`` too), or a one-line :class:`DataError` naming the file:
    missing, or not readable as text (``kind`` names the file type the message asks for)."""
    try:
        with open_text(path, "r") as fh:
            return fh.read().splitlines()
    except FileNotFoundError:
        raise DataError(f"{path}: file not found; check the path") from None
    except UNREADABLE as err:
        raise DataError(f"{path}: cannot be read as text ({err}); give a {kind} file") from None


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
            bad = next(f for f in fields if not is_float(f))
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


def is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def read_trajectory_csv(path: Path, name: str | None = None) -> Trajectory:
    """Read one demonstration in the header format ``t,x1..xd[,v1..vd[,a1..ad]]``.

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
    lines = read_text_lines(path)
    header_idx = first_data_line(lines)
    if header_idx is None:
        raise DataError(f"{path}: file is empty; expected the header t,x1..xd[,v1..vd[,a1..ad]]")
    header = lines[header_idx].split(",")
    if all(is_float(h) for h in header):
        raise DataError(
            f"{path}: no header line; add the header t,x1..xd[,v1..vd[,a1..ad]] or import it as a "
            "headerless file with a sampling period dt"
        )
    dim, order, recorded = parse_header(header, str(path))
    data = read_numeric_rows(
        "\n".join(lines[header_idx + 1:]), path, header_idx + 2, ",", len(header),
        [h.strip() for h in header],
    )
    data = data[:, order]
    stem = name if name is not None else file_stem(path)
    return trajectory_from_columns(data, dim, recorded, stem, path, first_line=header_idx + 2)


def first_data_line(lines: list[str]) -> int | None:
    """Index of the first line that is neither blank nor a ``#`` comment."""
    return next((i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")),
                None)


def file_stem(path: Path) -> str:
    n = path.name
    for suffix in (".gz", ".csv", ".txt", ".dat"):
        if n.endswith(suffix):
            n = n[: -len(suffix)]
    return n


def trajectory_from_columns(
    data: np.ndarray, dim: int, recorded: int, name: str, path: Path, first_line: int,
    t: np.ndarray | None = None,
) -> Trajectory:
    """Build a Trajectory from canonical columns (``x``, then ``recorded`` = 0, 1 or 2 derivative
    blocks ``v``, ``a``), with file-and-line error messages; the derivatives the columns lack are
    derived from the positions (:func:`geods_cli.data.timing.derivatives`)."""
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
    if recorded == 2:
        return Trajectory(t=t, x=x, v=data[:, dim:2 * dim], a=data[:, 2 * dim:3 * dim], name=name)
    v, a = derivatives(t, x, str(path))
    if recorded == 1:
        v = data[:, dim:2 * dim]
    return Trajectory(t=t, x=x, v=v, a=a, name=name, derived=("v", "a")[recorded:])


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
    with open_text(Path(path), "w") as fh:
        fh.write(text)
