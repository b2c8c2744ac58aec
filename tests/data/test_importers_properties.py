"""Property tests: malformed demonstration files never raise anything but a one-line DataError.

Hypothesis writes files that start from a valid demonstration (header or headerless layout, a
dataset folder's ``dataset.yaml``, a raw Franka recording) and breaks them: truncated text, ragged
rows, NaN/inf and non-numeric cells, bad or duplicated header names, rows out of time order,
random lines, wrong encodings, gzip that is truncated or corrupt, or random bytes outright. Every
loader must then either return its result or raise :class:`~geods_cli.errors.DataError` whose
message is one line. Examples are derandomised: a run is deterministic.
"""

from __future__ import annotations

import gzip
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from geods_cli.data import Dataset, Trajectory, import_csv, load_dataset, load_franka_raw, read_demonstration
from geods_cli.data.franka import FRANKA_RAW_COLUMNS
from geods_cli.errors import DataError

pytestmark = pytest.mark.filterwarnings("ignore:loadtxt. input contained no data")

PROPERTY = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])

NON_FINITE = ["nan", "NaN", "inf", "-inf", "1e400", "-1e999"]
BAD_CELLS = ["abc", "", " ", "1.2.3", "0x10", "1_0", "1e",
             "--1", "None", "True", "'1'", '"1"', "∞", "١٢", "\x00", "1\x002", "#", "1 # c", "½", "\t"]
BAD_NAMES = ["x0", "t", "x1", "T", "time", "", "a1", "v9", "x1 x2", "#", "x01", "ü", "x1\x00", "t,t"]
ENCODINGS = ["utf-8", "utf-8-sig", "utf-16", "latin-1", "cp1252", "utf-32"]


def _check(load):
    """Run ``load``; a DataError must be one line, anything else escapes and fails the test."""
    try:
        return load()
    except DataError as err:
        msg = str(err)
        assert msg and msg == msg.strip() and len(msg.splitlines()) == 1, repr(msg)
        return None


@st.composite
def tables(draw, header=None, d=None):
    """A table of cells (first row the header, unless ``header`` is False) of a valid demonstration
    ``t,x1..xd,v1..vd[,a1..ad]`` (headerless: ``x,v[,a]``), then broken by random edits."""
    d = draw(st.integers(1, 3)) if d is None else d
    acc = draw(st.booleans())
    n_rows = draw(st.sampled_from([12, 20, 10, 9, 0]))
    names = ["t"] + [f"{k}{i}" for k in ("xva" if acc else "xv") for i in range(1, d + 1)]
    if header is None:
        header = draw(st.booleans())
    if header and draw(st.booleans()):
        names = draw(st.permutations(names))
    if not header or draw(st.booleans()):  # no t column
        names = [n for n in names if n != "t"]
    rows = [[repr(0.01 * r) if n == "t" else repr(float(r + len(n))) for n in names] for r in range(n_rows)]
    if header:
        rows.insert(0, list(names))
    return _edit(draw, rows, BAD_NAMES if header else NON_FINITE + BAD_CELLS, header)


def _edit(draw, rows, header_cells, header=True):
    """Apply up to 4 random edits to the table ``rows`` (lists of cells; the first the header when
    ``header``); none a third of the time. Only the "header" edit touches the header."""
    start = 1 if header else 0
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2, 4]))):
        kind = draw(st.sampled_from(["nonfinite", "cell", "drop", "add", "swap", "line", "header", "dup"]))
        if kind == "header":
            if rows and rows[0]:
                rows[0][draw(st.integers(0, len(rows[0]) - 1))] = draw(st.sampled_from(header_cells))
            continue
        if len(rows) <= start:
            continue
        i = draw(st.integers(start, len(rows) - 1))
        row = rows[i]
        if kind == "nonfinite" and row:
            row[draw(st.integers(0, len(row) - 1))] = draw(st.sampled_from(NON_FINITE))
        elif kind == "cell" and row:
            row[draw(st.integers(0, len(row) - 1))] = draw(st.sampled_from(BAD_CELLS) | st.text(max_size=5))
        elif kind == "drop" and row:
            del row[draw(st.integers(0, len(row) - 1))]
        elif kind == "add":
            row.append(draw(st.sampled_from(NON_FINITE + BAD_CELLS) | st.floats().map(repr)))
        elif kind == "swap":
            j = draw(st.integers(start, len(rows) - 1))
            rows[i], rows[j] = rows[j], rows[i]
        elif kind == "line":
            rows.insert(i, [draw(st.text(max_size=20))])
        elif kind == "dup":
            rows.insert(i, list(row))
    return rows


@st.composite
def encoded(draw, text_strategy):
    """Bytes of a text from ``text_strategy``: encoded (UTF-8 more than half of the time), or, one
    time in ten, random bytes instead."""
    if draw(st.integers(0, 9)) == 9:
        return draw(st.binary(max_size=200))
    text = draw(text_strategy)
    if draw(st.booleans()):
        text = text.replace("\n", "\r\n")
    if draw(st.integers(0, 4)) == 4:
        text = text[: draw(st.integers(0, len(text)))]  # truncated
    return text.encode(draw(st.just("utf-8") | st.sampled_from(ENCODINGS)), errors="replace")


def _join(rows, delimiter):
    return "".join(delimiter.join(row) + "\n" for row in rows)


@st.composite
def demonstration_files(draw):
    """(bytes, suffix): a broken demonstration file, plain or gzip (whole, truncated or corrupt)."""
    delimiter = draw(st.sampled_from([",", " ", "\t"]))
    if draw(st.integers(0, 9)) == 9:
        data = draw(st.sampled_from([b"", b"\n\n", b"# only a comment\n", b"   \n"]))
    else:
        data = draw(encoded(tables().map(lambda rows: _join(rows, delimiter))))
    suffix = draw(st.sampled_from([".csv", ".csv.gz", ".txt", ".dat"]))
    if suffix.endswith(".gz"):
        how = draw(st.sampled_from(["gzip", "corrupt", "truncated", "plain"]))
        if how != "plain":
            data = gzip.compress(data, mtime=0)
        if how == "truncated":
            data = data[: draw(st.integers(0, len(data) - 1))]
        elif how == "corrupt":  # a byte of the deflate stream, between the 10-byte header and the trailer
            k = draw(st.integers(10, len(data) - 9))
            data = data[:k] + bytes([data[k] ^ draw(st.integers(1, 255))]) + data[k + 1:]
    return data, suffix


def _corrupt_gzip():
    good = gzip.compress(b"t,x1,v1\n" + b"".join(b"%d,%d,1\n" % (i, i) for i in range(20)), mtime=0)
    return good[:15] + bytes([good[15] ^ 0xFF]) + good[16:20] + bytes([good[20] ^ 0x55]) + good[21:]


OPTIONS = dict(dt=st.sampled_from([0.01, None, 0.0, -1.0, float("nan")]),
               dim=st.sampled_from([None, 1, 2, 3, 6]), header=st.sampled_from([None, True, False]))


@PROPERTY
@given(file=demonstration_files(), **OPTIONS)
@example(file=(_corrupt_gzip(), ".csv.gz"), dt=None, dim=None, header=None)  # zlib.error inside gzip
def test_read_demonstration_raises_only_data_error(file, dt, dim, header):
    data, suffix = file
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"demo{suffix}"
        path.write_bytes(data)
        out = _check(lambda: read_demonstration(path, dt=dt, dim=dim, header=header))
        assert out is None or isinstance(out, Trajectory)


@PROPERTY
@given(files=st.lists(demonstration_files(), min_size=1, max_size=3), **OPTIONS)
def test_importing_a_folder_raises_only_data_error(files, dt, dim, header):
    with tempfile.TemporaryDirectory() as tmp:
        for k, (data, suffix) in enumerate(files):
            (Path(tmp) / f"demo{k}{suffix}").write_bytes(data)
        out = _check(lambda: import_csv(tmp, dt=dt, dim=dim, header=header))
        assert out is None or isinstance(out, Dataset)


WEIRD = [None, True, 0, -1, 2, 1.5, float("nan"), float("inf"), "x", "", [], {}, [1, "a"], [0.0], 10**400,
         "2001-13-01", ["a.csv", 3]]
NUMBERS = [0.0, 1, -2.5, 10**400, -(10**310), float("nan"), float("inf"), True, "1", None]
FILE_NAMES = ["a.csv", "a" * 300, "missing.csv", "", ".", "..", "/", "a\x00b", "dataset.yaml", "sub/a.csv",
              "a.csv.gz"]
YAML_LINES = ["dimension: !!int abc", "meta: {d: 2001-13-01}", "name: 2001-02-30", "attractor: !!float x",
              "name: &a [*a]", "files: !!binary '!!'", "meta: !!python/object:os.system x", "name: [unclosed",
              "\tname: a", "name: a: b", "%YAML 9.9", "--- !!set {a}", "? [a]\n: b"]


@st.composite
def dataset_yamls(draw):
    """(text, d): a dataset.yaml of dimension d for one file ``a.csv``, with keys dropped, values of
    the wrong type, odd attractor entries or file names, and lines of YAML that do not parse or
    construct."""
    d = draw(st.integers(1, 3))
    doc = {"format": "geods-dataset/1", "name": "demo", "dimension": d, "units": "m",
           "attractor": [0.0] * d, "source": "test", "files": ["a.csv"], "meta": {}}
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.sampled_from(sorted(doc)))
        what = draw(st.sampled_from(["drop", "weird", "attractor", "file"]))
        if what == "drop":
            doc.pop(key, None)
        elif what == "weird":
            doc[key] = draw(st.sampled_from(WEIRD))
        elif what == "attractor":
            doc["attractor"] = draw(st.lists(st.sampled_from(NUMBERS), min_size=d, max_size=d))
        else:
            doc["files"] = draw(st.lists(st.sampled_from(FILE_NAMES) | st.text(max_size=8), min_size=1, max_size=3))
    text = yaml.safe_dump(doc, sort_keys=False)
    lines = text.splitlines()
    for _ in range(draw(st.integers(0, 2))):
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(YAML_LINES) | st.text(max_size=12)))
    return "\n".join(lines) + "\n", d


@st.composite
def dataset_folders(draw):
    """(dataset.yaml, a.csv) as bytes, both broken at random, the CSV of the yaml's dimension."""
    text, d = draw(dataset_yamls())
    return draw(encoded(st.just(text))), draw(encoded(tables(header=True, d=d).map(lambda rows: _join(rows, ","))))


@PROPERTY
@given(dataset_folders())
@example((b"name: a\ndimension: 1\nattractor: [1]\nfiles: [a.csv]\nmeta: {d: 2001-13-01}\n", b""))  # no such date
@example(("name: \xff".encode("latin-1"), b""))  # not UTF-8
@example((b"name: a\ndimension: 1\nattractor: [1]\nfiles: ['" + b"a" * 300 + b"']\n", b""))  # too long a name
@example((b"name: a\ndimension: 1\nattractor: [1" + b"0" * 400 + b"]\nfiles: [a.csv]\n",
          b"t,x1,v1\n" + b"".join(b"%d,%d,1\n" % (i, i) for i in range(12))))  # no double this large
def test_loading_a_dataset_folder_raises_only_data_error(files):
    yaml_bytes, csv_bytes = files
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "dataset.yaml").write_bytes(yaml_bytes)
        (Path(tmp) / "a.csv").write_bytes(csv_bytes)
        out = _check(lambda: load_dataset(Path(tmp)))
        assert out is None or isinstance(out, Dataset)
        out = _check(lambda: import_csv(tmp))  # a folder with dataset.yaml is loaded as one
        assert out is None or isinstance(out, Dataset)


@st.composite
def franka_files(draw):
    """A raw Franka recording (header FRANKA_RAW_COLUMNS, 41 columns), broken by random edits."""
    names = list(FRANKA_RAW_COLUMNS)
    n_rows = draw(st.sampled_from([5, 0, 1]))
    rows = [names] + [[repr(0.01 * r if n == "t" else float(r)) for n in names] for r in range(n_rows)]
    return _join(_edit(draw, rows, BAD_NAMES + ["q8", "tau1"]), ",")


@PROPERTY
@given(encoded(franka_files()) | st.just(b""))
@example("t,q1\n\xe9".encode("latin-1"))  # not UTF-8
def test_loading_a_raw_franka_recording_raises_only_data_error(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "demo_1.csv"
        path.write_bytes(data)
        _check(lambda: load_franka_raw(path))


def test_a_folder_where_a_file_should_be_is_a_data_error(tmp_path):
    """dataset.yaml, a listed CSV or a demonstration that is a folder: one-line DataErrors."""
    (tmp_path / "dataset.yaml").mkdir()
    assert _check(lambda: load_dataset(tmp_path)) is None  # None: a DataError was raised
    other = tmp_path / "other"
    other.mkdir()
    (other / "dataset.yaml").write_text("name: a\ndimension: 1\nattractor: [0]\nfiles: [sub]\n")
    (other / "sub").mkdir()
    assert _check(lambda: load_dataset(other)) is None
    for loader in (read_demonstration, load_franka_raw):
        assert _check(lambda: loader(other / "sub")) is None
