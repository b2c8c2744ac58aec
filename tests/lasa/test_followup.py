"""The grid follow-ups: a job's failed grid starts run again, after the sweep, to a longer horizon
(slow convergence or a stuck start?), with a finer step (the system or the integrator?) or through
the exact flow, cached next to the grid check."""

from __future__ import annotations

from pathlib import Path

from dataclasses import replace

import numpy as np
import pytest

from geods_cli import runs
from geods_cli.config import DirectionalSpec
from geods_cli.errors import ConfigError
from geods_cli.lasa.deploy import deployed_records
from geods_cli.lasa.followup import followup_key, followup_records
from geods_cli.tables.experiment import compose_train
from geods_cli.tables.jobs import run_job
from geods_cli.tables.jobspec import job_dir, make_spec
from geods_cli.tables.schema import (DeployConfig, ExactConfig, ExperimentConfig, FollowupConfig, RefineConfig,
                                     StabilityConfig, check_experiment)
from geods_cli.stability import stability_check

# a horizon far too short for most starts: the follow-up has something to do
STAB = {"enabled": True, "grid": 3, "margin": 0.3, "tol": 0.01, "horizon": 1.0, "dt": 0.05}


@pytest.fixture(scope="module")
def pair(train_pair):
    return train_pair(STAB)


def _grid_points(record):
    loaded = runs.load_run(record.train_run)
    return loaded, np.concatenate([tr.x for tr in loaded.train.trajectories + loaded.test.trajectories])


def test_failed_starts_rerun_to_the_longer_horizon(pair):
    first = pair[0]
    assert 0 < first.value("stability_failed") <= 9, "the fixture's horizon should leave starts short of x*"
    out = followup_records([first], horizon=60.0)
    rec = out[0]
    assert rec.value("stability_followup_horizon") == 60.0
    # the first-order gradient flow has no other equilibrium: given time, the starts arrive
    assert rec.value("stability_followup_failed") < first.value("stability_failed")
    # the same count as the whole grid at 60 s, restricted to the starts that failed at 1 s
    loaded, pts = _grid_points(first)
    full = stability_check(loaded.model, pts, loaded.attractor, grid=3, tol=0.01, horizon=60.0, dt=0.05)
    before = np.load(Path(first.train_run).parent / "stability.npz")["failed"]
    assert rec.value("stability_followup_failed") == int((full.failed & before).sum())
    extent = float((pts.max(0) - pts.min(0)).max())
    blew_up = ~(np.linalg.norm(full.final - np.asarray(loaded.attractor), axis=1) <= extent)
    assert rec.value("stability_followup_diverged") == int((before & blew_up).sum())
    # the slowest settling time: finite (and past the first horizon) exactly when every start arrived
    slowest = rec.value("stability_followup_max_settle_time")
    assert np.isfinite(slowest) == (rec.value("stability_followup_failed") == 0)
    assert slowest > 1.0
    # cached: read back, not measured again; another horizon is another measurement
    cache = list(Path(first.train_run).parent.glob("followup-*/metrics.json"))
    assert len(cache) == 1
    stamp = cache[0].stat().st_mtime_ns
    assert followup_records([first], horizon=60.0)[0].value("stability_followup_failed") == rec.value("stability_followup_failed")
    assert cache[0].stat().st_mtime_ns == stamp
    followup_records([first], horizon=30.0)
    assert len(list(Path(first.train_run).parent.glob("followup-*/metrics.json"))) == 2


def test_cache_only_followup_keeps_the_grid_count(pair):
    """sweep.measure=false: a re-run not cached yet is not measured; the record keeps its grid count
    without the follow-up's fields."""
    from geods_cli.lasa.posthoc import pending

    first = pair[0]
    pending()
    rec = followup_records([first], horizon=47.0, compute=False)[0]
    assert "stability_followup_failed" not in rec.stability and rec.value("stability_failed") == first.value("stability_failed")
    assert not list(Path(first.train_run).parent.glob(f"followup-{followup_key(first, 47.0, None, False)}*"))
    assert [(left, of) for _, left, of in pending()] == [(1, 1)]


def test_failed_starts_rerun_with_a_finer_step(pair):
    first = pair[0]
    rec = followup_records([first], dt=0.01)[0]
    assert rec.value("stability_refined_dt") == 0.01 and rec.value("stability_refined_horizon") == STAB["horizon"]
    assert "stability_followup_failed" not in rec.stability  # the other follow-up's fields are its own
    # the same count as the whole grid at the finer step and the grid's horizon, on the failed starts
    loaded, pts = _grid_points(first)
    fine = stability_check(loaded.model, pts, loaded.attractor, grid=3, tol=0.01, horizon=STAB["horizon"], dt=0.01)
    before = np.load(Path(first.train_run).parent / "stability.npz")["failed"]
    assert rec.value("stability_refined_failed") == int((fine.failed & before).sum())
    assert rec.value("stability_refined_failed") > 0  # a finer step does not make 1 s long enough
    # cached in its own folder; a longer horizon with the finer step is another measurement
    folder = Path(first.train_run).parent
    assert len(list(folder.glob("refined-*/metrics.json"))) == 1
    longer = followup_records([first], dt=0.01, horizon=60.0)[0]
    assert longer.value("stability_refined_failed") < rec.value("stability_refined_failed")
    assert len(list(folder.glob("refined-*/metrics.json"))) == 2
    with pytest.raises(ValueError, match="horizon"):
        followup_records([first])


def test_failed_starts_rerun_in_the_exact_flow(pair, data_root, tmp_path):
    """An EF job's failed grid starts through its closed-form flow: the count equals the exact
    flow's on the whole grid restricted to them; to a horizon long enough, none fails (the flow has
    no other equilibrium); a model without an exact flow is refused."""
    cfg = compose_train(["model=euclideanizing_flow", "model.n_layers=2", "model.n_features=16", "data.n_points=60",
                         "train.max_epochs=25", "train.checkpoint_every=25", f"data.root={data_root}"])
    spec = make_spec("t", "a", "euclideanizing_flow", 0, cfg, eval_dt=0.05, eval_horizon=4.0, stability=STAB)
    ef = run_job(spec, job_dir(tmp_path, spec))
    assert ef.value("stability_failed") > 0, "1 s of e^-t in latent space should leave starts short of x*"
    rec = followup_records([ef], exact=True)[0]
    assert rec.value("stability_exact_horizon") == STAB["horizon"] and "stability_refined_failed" not in rec.stability
    loaded, pts = _grid_points(ef)
    full = stability_check(loaded.model, pts, loaded.attractor, grid=3, tol=0.01, horizon=STAB["horizon"],
                           dt=STAB["dt"], method="exact")
    before = np.load(Path(ef.train_run).parent / "stability.npz")["failed"]
    assert rec.value("stability_exact_failed") == int((full.failed & before).sum()) > 0
    assert followup_records([ef], exact=True, horizon=60.0)[0].value("stability_exact_failed") == 0
    assert len(list(Path(ef.train_run).parent.glob("exact-*/metrics.json"))) == 2
    with pytest.raises(ValueError, match="closed-form flow"):
        followup_records([pair[0]], exact=True)
    with pytest.raises(ValueError, match="no step"):
        followup_records([ef], exact=True, dt=0.01)


def test_method_filter_and_records_without_failures(pair):
    first, second = pair
    clean = replace(first, stability={**first.stability, "stability_failed": 0, "stability_max_settle_time": 0.7},
                    key="clean")
    out = followup_records([clean, second], horizon=60.0, methods=["first_order"])
    assert out[0].value("stability_followup_failed") == 0 and out[0].value("stability_followup_max_settle_time") == 0.7
    assert "stability_followup_failed" not in out[1].stability  # not a listed method: unchanged
    assert "stability_followup_failed" not in second.stability  # the input records are not modified


def test_deployed_records_are_followed_up_with_the_deployed_system(pair):
    printed = DirectionalSpec(energy_cap=None, descent_budget=None, speed_scale=None, gate_at_rest=None)
    dd = deployed_records(pair, base="second_order", reference="first_order", label="dd", spec=printed, n_jobs=1)
    if dd[0].value("stability_failed") == 0:
        pytest.skip("the deployed fixture converged within the short horizon")
    rec = followup_records(dd, horizon=30.0, methods=["dd"])[0]
    assert 0 <= rec.value("stability_followup_failed") <= dd[0].value("stability_failed")
    assert list(Path(dd[0].value("stability_npz")).parent.glob("followup-*/metrics.json"))


def test_followup_config_is_checked():
    def exp(**kw):
        return ExperimentConfig(rows={"a": []}, methods={"first_order": [], "second_order": []},
                                stability=StabilityConfig(enabled=True, horizon=300.0), **kw)

    check_experiment(exp(followup=FollowupConfig(horizon=3000.0, methods=["first_order"])), "lasa")
    check_experiment(exp(deploy=DeployConfig(enabled=True), followup=FollowupConfig(horizon=3000.0,
                                                                                    methods=["second_order_dd"])), "lasa")
    with pytest.raises(ConfigError, match="must exceed"):
        check_experiment(exp(followup=FollowupConfig(horizon=100.0)), "lasa")
    with pytest.raises(ConfigError, match="unknown methods"):
        check_experiment(exp(followup=FollowupConfig(horizon=3000.0, methods=["second_order_dd"])), "lasa")
    off = ExperimentConfig(rows={"a": []}, methods={"first_order": []}, followup=FollowupConfig(horizon=3000.0))
    with pytest.raises(ConfigError, match="stability.enabled"):
        check_experiment(off, "lasa")
    check_experiment(exp(exact=ExactConfig(methods=["first_order"])), "lasa")
    with pytest.raises(ConfigError, match="exact.methods"):
        check_experiment(exp(exact=ExactConfig(methods=["euclideanizing_flow"])), "lasa")
    check_experiment(exp(refine=RefineConfig(dt=0.001, methods=["second_order"])), "lasa")
    for bad, match in [(RefineConfig(dt=0.05), "below"), (RefineConfig(dt=0.0), r"refine.dt = 0.0 is out of range \(must be > 0\)"),
                       (RefineConfig(dt=0.001, methods=["second_order_dd"]), "refine.methods")]:
        with pytest.raises(ConfigError, match=match):
            check_experiment(exp(refine=bad), "lasa")
