"""``geods simulate`` end to end on a tiny trained Franka model, its input errors, and the retimed
Franka demonstrations it is trained on."""

from __future__ import annotations

import json

import pytest

TINY = ["dataset=franka_demos", "model.psi.hidden=[8]", "train.max_epochs=20", "data.n_points=100",
        "train.threads=1", "train.checkpoint_every=20"]
QUICK_SIM = ["sim.timeout=0.3", "sim.approach_timeout=4.0", "sim.figures=false", "sim.progress=false"]


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory, franka_demos):
    """A tiny first-order run and a second-order run started from it (incremental learning)."""
    from geods_cli.commands import run_command

    root = tmp_path_factory.mktemp("franka")
    first = run_command("train", [*TINY, "model=first_order", f"run_dir={root / 'first'}"])
    second = run_command("train", [*TINY, "model=second_order", f"init_from={first}", f"run_dir={root / 'second'}"])
    return first, second


def test_simulate_task_end_to_end(tiny_runs, tmp_path):
    """Train → simulate: the run folder holds the metrics scripts rely on, for the run's 3 test
    demonstrations (short learned phase, so no convergence is asked for)."""
    from geods_cli.commands import run_command

    first, second = tiny_runs
    out = run_command("simulate", [f"run={first}", "controller=qp_ik", *QUICK_SIM, f"run_dir={tmp_path / 'ik'}"])
    m = json.loads((out / "metrics.json").read_text())
    for key in ("dtwd", "final_error", "limit_violations", "qp_failures", "tick_median_us", "tick_p99_us",
                "rate_hz", "converged"):
        assert key in m, key
    assert m["controller"] == "qp_ik" and m["n_demos"] == 3 and m["train_run"] == str(first)
    assert m["qp_failures"] == 0
    from geods_cli.robot.demos import load_demos

    if load_demos()[0].joints is not None:
        # starts at the recorded joint configuration; without the raw recordings (a clone with no
        # shared/ data) the approach from the home pose needs longer than this test allows
        assert m["approach_failed"] == 0
    assert (out / "config.yaml").is_file() and (out / "paths.npz").is_file()
    # second order through QP-ID with directional dissipation toward the init_from run's field
    out2 = run_command("simulate", [f"run={second}", "controller=qp_id", "directional.weight=15", *QUICK_SIM,
                                    "demos=test", f"run_dir={tmp_path / 'id'}"])
    m2 = json.loads((out2 / "metrics.json").read_text())
    assert m2["controller"] == "qp_id" and m2["directional_run"] == str(first)
    assert m2["qp_failures"] == 0


def test_controller_and_run_order_must_match(tiny_runs, tmp_path):
    from geods_cli.commands import run_command
    from geods_cli.errors import ConfigError

    first, second = tiny_runs
    with pytest.raises(ConfigError, match="second-order"):
        run_command("simulate", [f"run={first}", "controller=qp_id", f"run_dir={tmp_path / 'a'}"])
    with pytest.raises(ConfigError, match="first-order"):
        run_command("simulate", [f"run={second}", "controller=operational_space", f"run_dir={tmp_path / 'b'}"])
    with pytest.raises(ConfigError, match="directional.run"):  # a second-order run without init_from
        run_command("simulate", [f"run={second}", "controller=qp_id", "directional.weight=1",
                                 f"directional.run={second}", f"run_dir={tmp_path / 'c'}"])
    with pytest.raises(ConfigError, match="controller = 'pid' is not one of operational_space, qp_ik, qp_id"):
        run_command("simulate", [f"run={first}", "controller=pid", f"run_dir={tmp_path / 'd'}"])
    assert not any((tmp_path / n).exists() for n in "abcd")  # no run folder for rejected input


@pytest.fixture(scope="module")
def raw_franka():
    from geods_cli.data.franka import default_raw_folder, load_franka_raw

    folder = default_raw_folder()
    if not (folder / "demo_5.csv").is_file():
        pytest.skip(f"raw Franka recordings not found in {folder}")
    return folder, load_franka_raw(folder / "demo_5.csv")


def test_retimed_demonstration_keeps_the_path(raw_franka):
    """velocity="retimed": same path (within the smoothing), speed min(α d, σ_max), consistent
    derivatives, and it ends on the recording's end point."""
    import numpy as np

    from geods_cli.data.franka import franka_trajectory

    _, rec = raw_franka
    tr = franka_trajectory(rec, velocity="retimed", decimals=None)
    orig = franka_trajectory(rec, decimals=None)
    np.testing.assert_allclose(tr.x[-1], rec.x[-1], atol=1e-9)
    np.testing.assert_allclose(tr.x[0], rec.x[0], atol=1e-9)
    # every retimed point lies on the recorded path (nearest recorded sample within 5 mm)
    near = np.sqrt(((tr.x[:, None, :] - orig.x[None, ::2, :]) ** 2).sum(-1)).min(1)
    assert near.max() < 5e-3
    speed = np.linalg.norm(tr.v, axis=1)
    d = np.linalg.norm(tr.x - rec.x[-1], axis=1)
    inner = slice(15, len(speed) - 15)  # away from the filter's end effects
    np.testing.assert_allclose(speed[inner], np.maximum(np.minimum(d[inner], 0.4), 1e-3), rtol=0.1, atol=0.01)
    # v is the derivative of x (trapezoidal integration back)
    dt = np.diff(tr.t)[:, None]
    drift = tr.x[0] + np.r_[np.zeros((1, 3)), np.cumsum(0.5 * (tr.v[1:] + tr.v[:-1]) * dt, axis=0)] - tr.x
    assert np.abs(drift).max() < 0.02
    assert orig.v[:50].std() < 0.05 < speed[:50].min()  # the recorded pause at the start is gone


def test_shipped_retimed_folder_matches_a_rebuild(raw_franka, tmp_path):
    import numpy as np

    from geods_cli.data import build_franka_folder, load_dataset
    from geods_cli.data.franka import shipped_franka_folder

    folder, _ = raw_franka
    shipped = load_dataset(shipped_franka_folder().parent / "franka_demos_retimed")
    rebuilt = load_dataset(build_franka_folder(folder, tmp_path / "rt", velocity="retimed"))
    assert shipped.name == rebuilt.name == "franka_demos_retimed"
    assert shipped.meta["velocity"] == "retimed" and shipped.meta["retime_speed"] == 0.4
    for a, b in zip(shipped.trajectories, rebuilt.trajectories, strict=True):
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.v, b.v)
    assert (shipped_franka_folder().parent / "franka_demos_retimed" / "README.md").is_file()
