"""Dataset folder format: exact round trip, and every bad input named in one DataError line."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from geods_cli.data import Dataset, Trajectory, load_dataset, save_dataset
from geods_cli.data.csv_io import read_trajectory_csv
from geods_cli.data.dataset import MIN_SAMPLES
from geods_cli.errors import DataError


def make_dataset(n=5, T=40, d=2, acc=True, seed=0) -> Dataset:
    rng = np.random.default_rng(seed)
    trajs = []
    for k in range(n):
        t = np.cumsum(rng.uniform(0.001, 0.01, T))
        x, v = rng.standard_normal((T, d)) * 1e3, rng.standard_normal((T, d)) * 1e-7
        a = rng.standard_normal((T, d)) if acc else None
        trajs.append(Trajectory(t=t, x=x, v=v, a=a, name=f"demo {k}/x"))
    return Dataset(name="toy", dim=d, trajectories=trajs, attractor=rng.standard_normal(d),
                   units="m", source="test", meta={"seed": np.int64(3), "arr": np.ones(2)})


def write_folder(tmp_path, body: str, header="t,x1,x2,v1,v2", dim=2):
    folder = tmp_path / "ds"
    folder.mkdir()
    (folder / "dataset.yaml").write_text(
        f"name: bad\ndimension: {dim}\nattractor: {[0.0] * dim}\nfiles: [d1.csv]\n"
    )
    (folder / "d1.csv").write_text(header + "\n" + body)
    return folder


def good_rows(n=12, width=5) -> list[list[float]]:
    return [[0.1 * i] + [float(i + j) for j in range(width - 1)] for i in range(n)]


def rows_text(rows) -> str:
    return "".join(",".join(str(v) for v in r) + "\n" for r in rows)


@pytest.mark.parametrize("acc", [True, False])
@pytest.mark.parametrize("compress", [False, True])
def test_round_trip_is_exact(tmp_path, acc, compress):
    ds = make_dataset(acc=acc)
    folder = save_dataset(ds, tmp_path / "toy", compress=compress)
    back = load_dataset(folder)
    assert (back.name, back.dim, back.units, back.source) == ("toy", 2, "m", "test")
    derived = back.meta.pop("derived", None)  # a folder without a1..ad: accelerations derived on loading
    assert back.meta == {"seed": 3, "arr": [1.0, 1.0]}
    assert (derived is None) == acc
    np.testing.assert_array_equal(back.attractor, ds.attractor)
    assert len(back) == len(ds)
    for a, b in zip(ds.trajectories, back.trajectories, strict=True):
        for key in "txv":
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        assert b.derived == (() if acc else ("a",))
        if acc:
            np.testing.assert_array_equal(a.a, b.a)
    assert len({tr.name for tr in back.trajectories}) == len(ds)  # unique safe file names


def test_printf_format_is_honoured(tmp_path):
    ds = make_dataset(n=1)
    folder = save_dataset(ds, tmp_path / "toy", float_format="%.17g")
    back = load_dataset(folder)
    np.testing.assert_array_equal(back.trajectories[0].x, ds.trajectories[0].x)


def test_overwrite_refused_then_allowed_and_readme_kept(tmp_path):
    folder = save_dataset(make_dataset(n=2), tmp_path / "toy")
    (folder / "README.md").write_text("attribution")
    with pytest.raises(DataError, match=r"already exists; pass overwrite=True"):
        save_dataset(make_dataset(n=3), folder)
    save_dataset(make_dataset(n=3), folder, overwrite=True)
    assert len(load_dataset(folder)) == 3
    assert (folder / "README.md").read_text() == "attribution"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp folder left


def test_never_replaces_a_foreign_folder(tmp_path):
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    with pytest.raises(DataError, match="holds no dataset.yaml; refusing"):
        save_dataset(make_dataset(n=1), other, overwrite=True)
    assert (other / "notes.txt").read_text() == "keep me"


def test_nan_names_file_line_and_column(tmp_path):
    rows = good_rows()
    rows[4][3] = float("nan")
    folder = write_folder(tmp_path, rows_text(rows))
    with pytest.raises(DataError, match=r"d1\.csv, line 6, column v1: value nan is not finite"):
        load_dataset(folder)


def test_inf_is_rejected(tmp_path):
    rows = good_rows()
    rows[2][1] = float("inf")
    with pytest.raises(DataError, match=r"line 4, column x1: value inf"):
        load_dataset(write_folder(tmp_path, rows_text(rows)))


def test_missing_column(tmp_path):
    folder = write_folder(tmp_path, rows_text([r[:4] for r in good_rows()]), header="t,x1,x2,v1")
    with pytest.raises(DataError, match=r"d1\.csv: missing column 'v2'"):
        load_dataset(folder)


def test_unknown_column(tmp_path):
    folder = write_folder(tmp_path, rows_text(good_rows()), header="t,x1,x2,v1,speed")
    with pytest.raises(DataError, match=r"unexpected column 'speed'"):
        load_dataset(folder)


def test_ragged_row(tmp_path):
    text = rows_text(good_rows()).splitlines()
    text[7] = text[7] + ",1.0"
    with pytest.raises(DataError, match=r"d1\.csv, line 9: 6 values where 5 are expected \(ragged"):
        load_dataset(write_folder(tmp_path, "\n".join(text) + "\n"))


def test_non_numeric_value(tmp_path):
    text = rows_text(good_rows()).splitlines()
    text[2] = "0.2,1,2,abc,4"
    with pytest.raises(DataError, match=r"line 4: 'abc' is not a number"):
        load_dataset(write_folder(tmp_path, "\n".join(text) + "\n"))


def test_non_increasing_time(tmp_path):
    rows = good_rows()
    rows[6][0] = rows[5][0]
    with pytest.raises(DataError, match=r"d1\.csv, line 8: time .* does not increase"):
        load_dataset(write_folder(tmp_path, rows_text(rows)))


def test_too_short(tmp_path):
    with pytest.raises(DataError, match=rf"fewer than the minimum {MIN_SAMPLES}"):
        load_dataset(write_folder(tmp_path, rows_text(good_rows(n=MIN_SAMPLES - 1))))


def test_dimension_mismatch_with_yaml(tmp_path):
    folder = write_folder(tmp_path, rows_text(good_rows()), dim=3)
    with pytest.raises(DataError, match=r"d1\.csv: 2 position columns but .*dimension 3"):
        load_dataset(folder)


def test_malformed_yaml(tmp_path):
    folder = write_folder(tmp_path, rows_text(good_rows()))
    (folder / "dataset.yaml").write_text("name: [unclosed\ndimension: 2\n")
    with pytest.raises(DataError, match=r"dataset\.yaml.*malformed YAML"):
        load_dataset(folder)


@pytest.mark.parametrize(
    "yaml_text, message",
    [
        ("name: a\ndimension: 2\nattractor: [0, 0]\n", "missing key 'files'"),
        ("name: a\ndimension: two\nattractor: [0, 0]\nfiles: [d1.csv]\n", "positive integer"),
        ("name: a\ndimension: 2\nattractor: [0]\nfiles: [d1.csv]\n", "list of 2 numbers"),
        (
            "name: a\ndimension: 2\nattractor: [0, 0]\nfiles: [gone.csv]\n",
            "gone.csv, which is missing",
        ),
        ("- just\n- a list\n", "expected a mapping"),
    ],
)
def test_incomplete_yaml(tmp_path, yaml_text, message):
    folder = write_folder(tmp_path, rows_text(good_rows()))
    (folder / "dataset.yaml").write_text(yaml_text)
    with pytest.raises(DataError, match=message):
        load_dataset(folder)


def test_missing_folder(tmp_path):
    with pytest.raises(DataError, match="not found"):
        load_dataset(tmp_path / "nowhere")


def test_gzip_csv_and_comments(tmp_path):
    path = tmp_path / "d.csv.gz"
    with gzip.open(path, "wt") as fh:
        fh.write("# a comment\n" + "t,x1,x2,v1,v2\n" + rows_text(good_rows()))
    tr = read_trajectory_csv(path)
    assert tr.name == "d" and len(tr) == 12 and tr.dim == 2 and tr.derived == ("a",)
    np.testing.assert_allclose(tr.a, 0.0, atol=1e-9)  # the positions move at constant speed


def test_trajectory_and_dataset_validation():
    t = np.arange(12) * 0.1
    x = np.zeros((12, 2))
    with pytest.raises(DataError, match="v has shape"):
        Trajectory(t=t, x=x, v=np.zeros((12, 3)))
    with pytest.raises(DataError, match="not strictly increasing at sample 3"):
        Trajectory(t=np.r_[t[:3], t[2], t[4:]], x=x, v=x)
    with pytest.raises(DataError, match="NaN/inf value at sample 5"):
        Trajectory(t=t, x=np.where(np.arange(12)[:, None] == 5, np.nan, x), v=x)
    tr = Trajectory(t=t, x=x, v=x, name="a")
    assert tr.dim == 2 and len(tr) == 12 and tr.dt.shape == (11,)
    with pytest.raises(DataError, match="attractor has 3 values"):
        Dataset(name="d", dim=2, trajectories=[tr], attractor=np.zeros(3))
    with pytest.raises(DataError, match="some demonstrations have accelerations"):
        Dataset(name="d", dim=2, trajectories=[tr, tr.replace(a=x)], attractor=np.zeros(2))


def test_spreadsheet_export_with_bom_and_crlf(tmp_path):
    path = tmp_path / "excel.csv"
    text = "t,x1,v1\r\n" + "".join(f"{0.1 * i},{i},{1.0}\r\n" for i in range(12))
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    tr = read_trajectory_csv(path)
    assert len(tr) == 12 and tr.dim == 1
