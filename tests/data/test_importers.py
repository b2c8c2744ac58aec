"""Importing user files: headerless == header format, files/folders/globs/gz, clear errors."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from geods_cli.data import import_csv, read_demonstration
from geods_cli.data.arm2 import ARM2_SETS, simulate_arm2
from geods_cli.data.csv_io import write_trajectory_csv
from geods_cli.errors import DataError

DT = 1e-3


@pytest.fixture(scope="module")
def short_arm():
    """Three 0.2 s arm trajectories as (t, q, qd, qdd)."""
    spec = ARM2_SETS["demo3"]
    return [simulate_arm2(q0, spec.target, duration=0.2) for q0 in spec.q0[:3]]


def write_headerless(path, q, qd, qdd, fmt="%.18e"):
    arr = np.hstack([q, qd] + ([qdd] if qdd is not None else []))
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "wt") as fh:
        np.savetxt(fh, arr, fmt=fmt, delimiter=" ")


def test_headerless_equals_header_format(tmp_path, short_arm):
    for k, (_, q, qd, qdd) in enumerate(short_arm):
        write_headerless(tmp_path / f"plain_{k}.csv.gz", q, qd, qdd)
    ds_plain = import_csv(str(tmp_path / "plain_*.csv.gz"), dt=DT, dim=2)
    header_dir = tmp_path / "header"
    header_dir.mkdir()
    for tr in ds_plain.trajectories:
        write_trajectory_csv(tr, header_dir / f"{tr.name}.csv")
    ds_header = import_csv(header_dir)
    assert ds_header.name == "header" and len(ds_header) == len(ds_plain) == 3
    pairs = zip(ds_plain.trajectories, ds_header.trajectories, short_arm, strict=True)
    for a, b, (t, q, _, qdd) in pairs:
        for key in "txva":
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        np.testing.assert_allclose(a.t, t, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(a.x, q)
        np.testing.assert_array_equal(a.a, qdd)
    ends = np.mean([tr.x[-1] for tr in ds_plain.trajectories], axis=0)
    np.testing.assert_allclose(ds_plain.attractor, ends)


def test_authors_file_imports(shared_data, arm2_first_trajectories):
    ds = import_csv(shared_data / "arm2-paper" / "demo1_1.csv.gz", dt=DT, dim=2, units="rad")
    tr = ds.trajectories[0]
    assert ds.name == "demo1_1" and tr.x.shape == (20001, 2) and tr.has_acceleration
    _, ref = arm2_first_trajectories["demo1"]
    np.testing.assert_allclose(np.hstack([tr.x, tr.v, tr.a]), ref, rtol=0, atol=1e-9)


def test_list_of_files_and_inferred_dimension(tmp_path, short_arm):
    paths = []
    for k, (_, q, qd, _) in enumerate(short_arm):
        paths.append(tmp_path / f"f{k}.txt")
        write_headerless(paths[-1], q, qd, None)  # 4 columns: d = 2, no accelerations
    ds = import_csv(paths, dt=DT, attractor=[0.0, 0.0], name="mine")
    assert ds.name == "mine" and ds.dim == 2 and ds.has_acceleration  # derived from the positions
    assert ds.meta["derived"]["accelerations"] == ["f0", "f1", "f2"] and "velocities" not in ds.meta["derived"]
    np.testing.assert_array_equal(ds.attractor, [0.0, 0.0])


def test_header_without_time_uses_dt(tmp_path):
    path = tmp_path / "d.csv"
    rows = "".join(f"{i},{2 * i},{1.0},{2.0}\n" for i in range(15))
    path.write_text("x1,x2,v1,v2\n" + rows)
    tr = read_demonstration(path, dt=0.5)
    np.testing.assert_allclose(tr.t, 0.5 * np.arange(15))
    with pytest.raises(DataError, match=r"d\.csv: the header has no t column.*pass dt="):
        read_demonstration(path)


def test_headerless_needs_dt(tmp_path, short_arm):
    t, q, qd, qdd = short_arm[0]
    write_headerless(tmp_path / "a.csv", q, qd, qdd)
    with pytest.raises(DataError, match=r"a\.csv: the file has no header .*pass dt=<seconds>"):
        import_csv(tmp_path / "a.csv", dim=2)
    with pytest.raises(DataError, match="positive number of seconds"):
        import_csv(tmp_path / "a.csv", dim=2, dt=-1.0)


def test_ambiguous_and_impossible_column_counts(tmp_path, short_arm):
    t, q, qd, qdd = short_arm[0]
    write_headerless(tmp_path / "six.csv", q, qd, qdd)
    with pytest.raises(DataError, match=r"6 headerless columns are ambiguous.*pass dim=2 or dim=3"):
        import_csv(tmp_path / "six.csv", dt=DT)
    with pytest.raises(DataError, match=r"6 columns do not fit dimension 4"):
        import_csv(tmp_path / "six.csv", dt=DT, dim=4)
    np.savetxt(tmp_path / "five.csv", np.ones((20, 5)))
    with pytest.raises(DataError, match="5 columns cannot be"):
        import_csv(tmp_path / "five.csv", dt=DT)


def test_mixed_dimensions_rejected(tmp_path, short_arm):
    t, q, qd, qdd = short_arm[0]
    write_headerless(tmp_path / "a.csv", q, qd, None)  # 4 columns: d = 2
    write_headerless(tmp_path / "b.csv", q[:, :1], qd[:, :1], None)  # 2 columns: d = 1
    with pytest.raises(DataError, match=r"b\.csv: dimension 1 differs from 2"):
        import_csv([tmp_path / "a.csv", tmp_path / "b.csv"], dt=DT, header=False)
    write_headerless(tmp_path / "c.csv", q, qd, qdd)
    ds = import_csv([tmp_path / "a.csv", tmp_path / "c.csv"], dt=DT, dim=2)  # a.csv's accelerations derived
    assert [tr.derived for tr in ds.trajectories] == [("a",), ()]
    assert ds.meta["derived"]["accelerations"] == ["a"]
    np.testing.assert_array_equal(ds.trajectories[1].a, qdd)


def test_headerless_ragged_and_nan(tmp_path):
    lines = ["1 2 3 4" for _ in range(12)]
    lines[5] = "1 2 3"
    (tmp_path / "r.txt").write_text("\n".join(lines))
    with pytest.raises(DataError, match=r"r\.txt, line 6: 3 values where 4 are expected"):
        import_csv(tmp_path / "r.txt", dt=DT)
    lines[5] = "1 nan 3 4"
    (tmp_path / "r.txt").write_text("\n".join(lines))
    with pytest.raises(DataError, match=r"r\.txt, line 6, column 2: value nan is not finite"):
        import_csv(tmp_path / "r.txt", dt=DT)


def test_missing_sources(tmp_path):
    with pytest.raises(DataError, match="file or folder not found"):
        import_csv(tmp_path / "nope.csv", dt=DT)
    with pytest.raises(DataError, match="matches no file"):
        import_csv(str(tmp_path / "*.csv"), dt=DT)
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="holds no demonstration files"):
        import_csv(tmp_path / "empty", dt=DT)
