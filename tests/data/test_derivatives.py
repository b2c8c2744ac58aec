"""Recordings without velocities or accelerations: both derived from the positions by the one
Savitzky–Golay differentiation (geods_cli.data.timing.derivatives), stated and recorded."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.signal import savgol_coeffs

from geods_cli.data import derivatives, import_csv, load_dataset
from geods_cli.data.timing import SAVGOL_ORDER, SAVGOL_WINDOW
from geods_cli.errors import DataError

HZ = 100.0
AMPLITUDE = np.array([0.5, 0.3])      # m
OMEGA = np.array([1.1, 2.3])          # rad/s
NOISE = 1e-4                          # m, standard deviation of the position noise


def sinusoids(t: np.ndarray, noise: float = NOISE, seed: int = 0):
    """Positions A sin(ω t) per axis plus Gaussian noise, and their exact v and a."""
    x = AMPLITUDE * np.sin(OMEGA * t[:, None])
    v = AMPLITUDE * OMEGA * np.cos(OMEGA * t[:, None])
    a = -AMPLITUDE * OMEGA ** 2 * np.sin(OMEGA * t[:, None])
    return x + noise * np.random.default_rng(seed).standard_normal(x.shape), v, a


def tolerance(deriv: int, step: float) -> np.ndarray:
    """Per-axis bound on |estimate − exact| of the deriv-th derivative at interior samples.

    The estimate is Σ_j c_j x(t + j h) with the filter's coefficients c (scipy.signal.savgol_coeffs).
    Noise: the position noise σ passes as σ |c| (c's Euclidean norm, the differentiation gain), so
    5 σ |c| bounds it at every one of a few thousand samples. Bias: on A sin(ω t) the filter returns
    A ω^k H_k(ω) times the exact sinusoidal factor, H_k(ω) = Σ_j c_j sin(ω j h) / ω (k = 1) or
    Σ_j c_j cos(ω j h) / (−ω²) (k = 2), its gain relative to the exact derivative; the cubic fit
    misses the curvature by A ω^k |1 − H_k(ω)|."""
    c = savgol_coeffs(SAVGOL_WINDOW, SAVGOL_ORDER, deriv=deriv, delta=step, use="dot")
    j = np.arange(SAVGOL_WINDOW) - SAVGOL_WINDOW // 2
    if deriv == 1:
        gain = np.array([c @ np.sin(w * j * step) / w for w in OMEGA])
    else:
        gain = np.array([c @ np.cos(w * j * step) / -w ** 2 for w in OMEGA])
    bias = AMPLITUDE * OMEGA ** deriv * np.abs(1.0 - gain)
    return 5.0 * NOISE * np.linalg.norm(c) + bias


def write_csv(path, t, columns: dict[str, np.ndarray]) -> None:
    names = ["t"] + [f"{k}{i + 1}" for k, arr in columns.items() for i in range(arr.shape[1])]
    data = np.column_stack([t] + list(columns.values()))
    path.write_text(",".join(names) + "\n" + "".join(",".join(map(repr, row)) + "\n" for row in data.tolist()))


def test_derived_velocities_and_accelerations_match_the_analytic_ones_on_a_noisy_recording(tmp_path):
    t = np.arange(0, 1000) / HZ
    x, v, a = sinusoids(t)
    write_csv(tmp_path / "mocap.csv", t, {"x": x})  # positions only
    ds = import_csv(tmp_path / "mocap.csv")
    tr = ds.trajectories[0]
    assert tr.derived == ("v", "a")
    inner = slice(SAVGOL_WINDOW // 2, -(SAVGOL_WINDOW // 2))  # the ends use the edge window's polynomial
    for deriv, (got, exact) in enumerate([(tr.v, v), (tr.a, a)], start=1):
        err = np.abs(got - exact)[inner].max(axis=0)
        assert np.all(err <= tolerance(deriv, 1 / HZ)), (deriv, err, tolerance(deriv, 1 / HZ))
    # the bound is not loose: without the noise the error is the bias alone, well under it
    clean = derivatives(t, sinusoids(t, noise=0.0)[0])
    assert np.abs(clean[1] - a)[inner].max() < 0.2 * tolerance(2, 1 / HZ).max()


def test_positions_and_velocities_keep_the_recorded_velocities(tmp_path, capsys):
    t = np.arange(0, 300) / HZ
    x, v, a = sinusoids(t)
    write_csv(tmp_path / "teleop.csv", t, {"x": x, "v": v})
    ds = import_csv(tmp_path / "teleop.csv", units="m")
    tr = ds.trajectories[0]
    assert tr.derived == ("a",)
    np.testing.assert_array_equal(tr.v, v)
    np.testing.assert_array_equal(tr.a, derivatives(t, x)[1])
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"note: dataset 'teleop': accelerations of every demonstration derived from the recorded "
                   f"positions by Savitzky–Golay differentiation (window {SAVGOL_WINDOW} samples, order {SAVGOL_ORDER})"]
    assert ds.meta["derived"]["accelerations"] == ["teleop"] and ds.meta["derived"]["window"] == SAVGOL_WINDOW


def test_jittered_time_stamps_are_resampled_and_uneven_ones_refused():
    # motion capture at 120 Hz with time stamps rounded to the millisecond: periods of 8 and 9 ms
    t = np.round(np.arange(0, 600) / 120.0, 3)
    x, v, a = sinusoids(t, noise=0.0)
    got_v, got_a = derivatives(t, x)
    inner = slice(SAVGOL_WINDOW, -SAVGOL_WINDOW)
    # linear interpolation onto the grid errs by at most h²/8 |ẍ| in x; the filter passes it on smoothed
    assert np.abs(got_v - v)[inner].max() < 1e-3 and np.abs(got_a - a)[inner].max() < 2e-2
    gappy = np.r_[np.arange(0, 20) * 0.01, 100.0 + np.arange(0, 20) * 0.01]
    with pytest.raises(DataError, match=r"^rec: the sampling period varies from 0.01 to 99.8 s.*resample it") as err:
        derivatives(gappy, np.ones((40, 1)), "rec")
    assert len(str(err.value).splitlines()) == 1


def test_headerless_positions_only_need_dim(tmp_path):
    t = np.arange(0, 200) / HZ
    np.savetxt(tmp_path / "p.txt", sinusoids(t)[0])
    tr = import_csv(tmp_path / "p.txt", dt=1 / HZ, dim=2).trajectories[0]
    assert tr.derived == ("v", "a") and tr.dim == 2
    np.savetxt(tmp_path / "five.txt", np.ones((20, 5)))
    with pytest.raises(DataError, match="5 columns cannot be x1..xd v1..vd .*pass dim=5 for positions only"):
        import_csv(tmp_path / "five.txt", dt=0.01)


def _positions_folder(root, n=5, T=400):
    """A dataset folder of ``n`` demonstrations recorded as positions only (t, x1, x2)."""
    folder = root / "demos"
    folder.mkdir()
    t = np.arange(0, T) / HZ
    for k in range(n):
        s = t / t[-1]
        x = np.column_stack([(1.0 - s) * np.cos(2.5 * s + 0.3 * k), (1.0 - s) * np.sin(2.5 * s + 0.3 * k)])
        write_csv(folder / f"demo_{k}.csv", t, {"x": x})
    return folder


def test_a_folder_of_positions_only_trains_a_second_order_model(tmp_path, monkeypatch):
    from geods_cli.commands import run_command

    monkeypatch.chdir(tmp_path)
    folder = _positions_folder(tmp_path)
    run = run_command("train", [f"dataset={folder}", "model=second_order", "train=paper", "data.n_points=60",
                                "model.psi.hidden=[4]", "train.max_epochs=2", "train.checkpoint_every=0",
                                f"run_dir={tmp_path / 'run'}"])
    saved = yaml.safe_load((run / "data" / "train" / "dataset.yaml").read_text())
    assert saved["columns"] == "t,x1,x2,v1,v2,a1,a2"
    assert set(saved["meta"]["derived"]) >= {"velocities", "accelerations", "method", "window", "polyorder"}
    assert len(saved["meta"]["derived"]["accelerations"]) == 5  # every demonstration, train and test
    train = load_dataset(run / "data" / "train")
    assert train.has_acceleration and all(tr.derived == () for tr in train.trajectories)  # saved, not re-derived
