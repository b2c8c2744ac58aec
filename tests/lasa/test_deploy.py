"""The deployment columns, measured once (no training) and cached next to the base job: a trained
second-order job plus directional dissipation toward the first-order job of the same split, and a
first-order job with a speed floor."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from geods_cli import runs
from geods_cli.config import DirectionalSpec
from geods_cli.dynamics.deployed import DirectionalDissipation, DirectionalParams, SpeedFloor
from geods_cli.errors import ConfigError
from geods_cli.evaluation import evaluate
from geods_cli.deployment import data_energy, data_potential
from geods_cli.lasa.deploy import deploy_key, deployed_model, deployed_records, floored_records
from geods_cli.tables.records import JobRecord
from geods_cli.tables.schema import DeployConfig, ExperimentConfig, SpeedFloorConfig, check_experiment

STAB = {"enabled": True, "grid": 3, "margin": 0.3, "tol": 0.01, "horizon": 4.0, "dt": 0.05}
#: the printed term, no option: what each test below adds its options to
PRINTED = DirectionalSpec(energy_cap=None, descent_budget=None, speed_scale=None, gate_at_rest=None, gate_mode="push")


def spec(directional: float, **options) -> DirectionalSpec:
    return replace(PRINTED, strength=directional, **options)


def records(recs, directional: float, eval_substeps: int = 1, n_jobs=None, compute: bool = True, **options):
    """The deployed column of ``recs`` with the printed term at ``directional`` plus ``options``."""
    return deployed_records(recs, base="second_order", reference="first_order", label="dd",
                            spec=spec(directional, **options), eval_substeps=eval_substeps, n_jobs=n_jobs,
                            compute=compute)


def key(second, first, directional: float, eval_substeps: int = 1, **options) -> str:
    return deploy_key(second, first, spec(directional, **options), eval_substeps)


@pytest.fixture(scope="module")
def pair(train_pair):
    return train_pair(STAB)


def test_deployed_record_measures_the_modified_system_and_is_cached(pair):
    first, second = pair
    out = records(pair, directional=20.0)
    assert len(out) == 1
    rec = out[0]
    assert rec.method == "dd" and rec.row == "a" and rec.rep == 0 and rec.status == "done"
    assert rec.deployed_from == "second_order" and rec.reference_run == first.train_run
    assert rec.value("stability_starts") == 9 and np.load(rec.value("stability_npz"))["paths"].shape[1] == 9
    starts = torch.as_tensor(np.load(rec.value("stability_npz"))["starts"])
    assert rec.value("stability_stuck_at_rest") == int(deployed_model(rec).stuck_at_rest(starts).sum())
    # the numbers are those of DirectionalDissipation(second, first), not of the plain second order
    s, f = runs.load_run(second.train_run), runs.load_run(first.train_run)
    model = DirectionalDissipation(s.model.to(torch.float64), f.model.to(torch.float64), DirectionalParams(20.0))
    ref = evaluate(model, s.test, dt=0.05, horizon=4.0)["summary"]
    assert rec.value("dtwd_paper_code") == pytest.approx(ref["dtwd_paper_code"], rel=1e-9)
    assert rec.value("dtwd_paper_code") != pytest.approx(second.value("dtwd_paper_code"), rel=1e-6)
    # measured once: a second call reads the cache; another lambda is another measurement
    cache = sorted(p for p in (Path(second.train_run).parent).glob("deployed-*/metrics.json"))
    stamp = cache[0].stat().st_mtime_ns
    again = records(pair, directional=20.0)
    assert again[0].value("dtwd_paper_code") == rec.value("dtwd_paper_code") and cache[0].stat().st_mtime_ns == stamp
    # two pending measurements (another lambda; a second row) run in two worker processes
    twin = [replace(first, row="b", key="twin1"), replace(second, row="b", key="twin2")]
    other = records([*pair, *twin], directional=5.0, n_jobs=2)
    assert [r.row for r in other] == ["a", "b"] and all(r.directional["directional"] == 5.0 for r in other)
    assert other[0].value("dtwd_paper_code") == pytest.approx(other[1].value("dtwd_paper_code"), rel=1e-12)
    assert len(list(Path(second.train_run).parent.glob("deployed-*/metrics.json"))) == 3
    # the term inside G^-1 is another deployment (own folder), rebuilt as such
    inside = records(pair, directional=20.0,
                              in_metric=True, n_jobs=1)[0]
    assert inside.directional["directional_in_metric"] is True and deployed_model(inside).params.in_metric
    assert not deployed_model(rec).params.in_metric
    assert len(list(Path(second.train_run).parent.glob("deployed-*/metrics.json"))) == 4
    # so are metric unit vectors: each option its own key
    normed = records(pair, directional=20.0,
                              norm="metric", n_jobs=1)[0]
    assert normed.directional["directional_norm"] == "metric" and deployed_model(normed).params.norm == "metric"
    assert deployed_model(rec).params.norm == "euclidean"
    assert len({key(second, first, 20.0), key(second, first, 20.0, norm="metric"),
                key(second, first, 20.0, in_metric=True)}) == 3
    assert len(list(Path(second.train_run).parent.glob("deployed-*/metrics.json"))) == 5
    # an energy cap: a multiple of the training data's largest energy, recorded in both forms
    capped = records(pair, directional=20.0,
                              energy_cap=0.5, n_jobs=1)[0]
    scale = data_energy(s.model, s.train)
    assert capped.directional["directional_energy_cap"] == 0.5 and capped.directional["directional_energy_cap_value"] == pytest.approx(0.5 * scale)
    assert deployed_model(capped).params.energy_cap == pytest.approx(0.5 * scale)
    assert deployed_model(rec).params.energy_cap is None
    assert "directional_energy_cap" not in rec.directional
    assert key(second, first, 20.0, energy_cap=0.5) not in {key(second, first, 20.0),
                                                                  key(second, first, 20.0, energy_cap=1.0)}
    assert len(list(Path(second.train_run).parent.glob("deployed-*/metrics.json"))) == 6
    # an energy floor: the same scale, its own key and folder, rebuilt with the cap it came with
    floored = records(pair, directional=20.0,
                               energy_cap=0.5, energy_floor=0.1, n_jobs=1)[0]
    assert floored.directional["directional_energy_floor"] == 0.1
    assert floored.directional["directional_energy_floor_value"] == pytest.approx(0.1 * scale)
    rebuilt = deployed_model(floored)
    assert rebuilt.params.energy_floor == pytest.approx(0.1 * scale)
    assert rebuilt.params.energy_cap == pytest.approx(0.5 * scale)
    assert deployed_model(capped).params.energy_floor is None and "directional_energy_floor" not in capped.directional
    assert key(second, first, 20.0, energy_cap=0.5, energy_floor=0.1) != key(second, first, 20.0,
                                                                                          energy_cap=0.5)
    assert len(list(Path(second.train_run).parent.glob("deployed-*/metrics.json"))) == 7
    # a speed scale: a multiple of the training data's median speed, recorded in both forms
    smooth = records(pair, directional=20.0,
                              speed_scale=0.1, n_jobs=1)[0]
    median = float(np.median(np.concatenate([np.linalg.norm(t.v, axis=-1) for t in s.train.trajectories])))
    assert smooth.directional["directional_speed_scale"] == 0.1
    assert smooth.directional["directional_speed_scale_value"] == pytest.approx(0.1 * median, rel=1e-12)
    assert deployed_model(smooth).params.speed_scale == pytest.approx(0.1 * median)
    assert deployed_model(rec).params.speed_scale is None
    smoothed = DirectionalParams(20.0, speed_scale=0.1 * median)
    ref_s = evaluate(DirectionalDissipation(s.model.to(torch.float64), f.model.to(torch.float64), smoothed), s.test,
                     dt=0.05, horizon=4.0)["summary"]
    assert smooth.value("dtwd_paper_code") == pytest.approx(ref_s["dtwd_paper_code"], rel=1e-9)
    assert key(second, first, 20.0, speed_scale=0.1) not in {key(second, first, 20.0),
                                                                   key(second, first, 20.0, speed_scale=0.2)}
    assert len(list(Path(second.train_run).parent.glob("deployed-*/metrics.json"))) == 8
    # a gate at rest (on top of the speed scale): recorded, rebuilt, keyed
    gated = records(pair, directional=20.0,
                             speed_scale=0.1, gate_at_rest=0.5, gate_mode="push", n_jobs=1)[0]
    assert gated.directional["directional_gate_at_rest"] == 0.5 and "directional_gate_at_rest" not in smooth.directional
    assert deployed_model(gated).params.gate_at_rest == 0.5 and deployed_model(smooth).params.gate_at_rest is None
    assert key(second, first, 20.0, speed_scale=0.1, gate_at_rest=0.5) not in {
        key(second, first, 20.0, speed_scale=0.1), key(second, first, 20.0, speed_scale=0.1, gate_at_rest=1.0)}
    # the pull gate: recorded, rebuilt, keyed apart from the push gate (whose key is the one without a mode)
    pulled = records(pair, directional=20.0,
                              speed_scale=0.1, gate_at_rest=0.5, gate_mode="pull", n_jobs=1)[0]
    assert pulled.directional["directional_gate_mode"] == "pull" and gated.directional["directional_gate_mode"] == "push"
    assert deployed_model(pulled).params.gate_mode == "pull" and deployed_model(gated).params.gate_mode == "push"
    assert key(second, first, 20.0, speed_scale=0.1, gate_at_rest=0.5, gate_mode="pull") != \
        key(second, first, 20.0, speed_scale=0.1, gate_at_rest=0.5) == \
        key(second, first, 20.0, speed_scale=0.1, gate_at_rest=0.5, gate_mode="push")
    import geods_cli.dynamics.directional as deployed

    pull_key = key(second, first, 20.0, speed_scale=0.1, gate_at_rest=0.5, gate_mode="pull")
    deployed.PULL_ALLOWANCE, kept = 0.9, deployed.PULL_ALLOWANCE
    try:  # another allowance is another deployment
        assert key(second, first, 20.0, speed_scale=0.1, gate_at_rest=0.5, gate_mode="pull") != pull_key
    finally:
        deployed.PULL_ALLOWANCE = kept
    assert len(list(Path(second.train_run).parent.glob("deployed-*/metrics.json"))) == 10
    # a descent budget: κ in units of the data's largest V per the reference's largest potential φ₁
    budget = records(pair, directional=20.0,
                              energy_cap=0.5, descent_budget=0.1, n_jobs=1)[0]
    x = np.concatenate([t.x for t in s.train.trajectories])
    e = x - f.model.attractor.detach().double().numpy()
    k1 = f.model.stiffness().detach().double().numpy()
    assert data_potential(f.model, s.train) == pytest.approx(float((0.5 * ((e @ k1) * e).sum(-1)).max()), rel=1e-9)
    unit = scale / data_potential(f.model, s.train)
    assert budget.directional["directional_descent_budget"] == 0.1
    assert budget.directional["directional_descent_budget_value"] == pytest.approx(0.1 * unit, rel=1e-12)
    assert deployed_model(budget).params.descent_budget == pytest.approx(0.1 * unit)
    assert deployed_model(capped).params.descent_budget is None
    assert "directional_descent_budget" not in capped.directional
    assert key(second, first, 20.0, energy_cap=0.5, descent_budget=0.1) not in {
        key(second, first, 20.0, energy_cap=0.5), key(second, first, 20.0, energy_cap=0.5, descent_budget=1.0)}
    assert len(list(Path(second.train_run).parent.glob("deployed-*/metrics.json"))) == 11
    assert JobRecord.from_json(json.loads(json.dumps(rec.to_json()))) == rec  # a plain JSON record like every job's


def test_eval_substeps_reevaluate_and_reuse_the_grid(pair, monkeypatch):
    first, second = pair
    plain = records(pair, directional=20.0)[0]
    from geods_cli.tables import jobs

    def no_grid(*a, **k):
        raise AssertionError("the grid check of the same system must be reused")

    monkeypatch.setattr(jobs, "_stability", no_grid)
    fine = records(pair, directional=20.0,
                            eval_substeps=4, n_jobs=1)[0]
    assert key(second, first, 20.0, eval_substeps=4) != key(second, first, 20.0)
    assert key(second, first, 20.0, eval_substeps=1) == key(second, first, 20.0)
    assert fine.eval_substeps == 4 and plain.eval_substeps is None and "eval_substeps" not in plain.to_json()
    # the evaluation is the sub-stepped one ...
    s, f = runs.load_run(second.train_run), runs.load_run(first.train_run)
    model = DirectionalDissipation(s.model.to(torch.float64), f.model.to(torch.float64), DirectionalParams(20.0))
    ref = evaluate(model, s.test, dt=0.05, horizon=4.0, substeps=4)["summary"]
    assert fine.value("dtwd_paper_code") == pytest.approx(ref["dtwd_paper_code"], rel=1e-9)
    assert fine.value("dtwd_paper_code") != pytest.approx(plain.value("dtwd_paper_code"), rel=1e-9)
    # ... the grid check that of the same system, read from its measurement (rollouts included)
    assert fine.stability == plain.stability
    assert Path(fine.value("stability_npz")).is_file()


def test_pairs_need_both_finished_jobs(pair):
    first, second = pair
    assert records([second], directional=20.0) == []
    missing = replace(first, status="error")
    assert records([missing, second], directional=20.0) == []


def test_cache_only_leaves_unmeasured_deployments_out(pair):
    """sweep.measure=false builds the LASA table from the cache: a deployment not measured yet is left out (and
    counted), not measured; once measured, the cache-only call returns it."""
    from geods_cli.lasa.posthoc import pending

    first, second = pair
    kw = dict(directional=3.0)
    before = set(Path(second.train_run).parent.glob("deployed-*"))
    pending()
    assert records(pair, compute=False, **kw) == []
    assert set(Path(second.train_run).parent.glob("deployed-*")) == before, "nothing measured, no folder made"
    assert [(left, of) for _, left, of in pending()] == [(1, 1)] and pending() == []
    assert floored_records([first], base="first_order", label="sf", floor=0.37, compute=False) == []
    assert [(left, of) for _, left, of in pending()] == [(1, 1)]
    measured = records(pair, n_jobs=1, **kw)
    again = records(pair, compute=False, **kw)
    assert len(again) == 1 and again[0].value("dtwd_paper_code") == measured[0].value("dtwd_paper_code") and pending() == []


def test_deploy_config_names_trained_methods():
    exp = ExperimentConfig(rows={"a": []}, methods={"first_order": [], "second_order": []},
                           deploy=DeployConfig(enabled=True))
    check_experiment(exp, "lasa")
    bad = ExperimentConfig(rows={"a": []}, methods={"second_order": []}, deploy=DeployConfig(enabled=True))
    with pytest.raises(ConfigError, match="first_order"):
        check_experiment(bad, "lasa")
    clash = ExperimentConfig(rows={"a": []}, methods={"first_order": [], "second_order": []},
                             deploy=DeployConfig(enabled=True, label="first_order"))
    with pytest.raises(ConfigError, match="label"):
        check_experiment(clash, "lasa")
    on = lambda **o: DeployConfig(enabled=True, directional=spec(20.0, **o))  # noqa: E731
    for bad, match in [(on(norm="riemannian"), "deploy.directional.norm"),
                       (on(norm="metric", in_metric=True), "no sign"),
                       (on(energy_cap=0.0), "energy_cap"),
                       (on(energy_floor=0.0), r"deploy.directional.energy_floor = 0.0 is out of range \(must be > 0\)"),
                       (on(energy_cap=0.25, energy_floor=0.25), "below energy_cap"),
                       (on(descent_budget=0.0), r"deploy.directional.descent_budget = 0.0 is out of range \(must be > 0\)"),
                       (DeployConfig(enabled=True, eval_substeps=0), "eval_substeps"),
                       (on(speed_scale=0.0), "speed_scale"),
                       (on(speed_scale=0.1, gate_at_rest=0.0), r"deploy.directional.gate_at_rest = 0.0 is out of range \(must be > 0\)"),
                       (on(gate_at_rest=0.1), "gate_at_rest needs a speed_scale"),
                       (on(speed_scale=0.1, gate_at_rest=0.1, gate_mode="both"), "gate_mode")]:
        with pytest.raises(ConfigError, match=match):
            check_experiment(ExperimentConfig(rows={"a": []}, methods={"first_order": [], "second_order": []},
                                              deploy=bad), "lasa")


def test_speed_floor_record_measures_the_floored_first_order_and_is_cached(pair):
    first, second = pair
    # rho = 2: the tiny model is nearly flat (|f| ~ |K(x - x*)|), so only a floor above 1 changes it
    out = floored_records(pair, base="first_order", label="sf", floor=2.0, n_jobs=1)
    assert len(out) == 1
    rec = out[0]
    assert rec.method == "sf" and rec.deployed_from == "first_order" and rec.speed_floor == 2.0
    assert rec.value("stability_starts") == 9 and Path(rec.value("stability_npz")).is_file()
    f = runs.load_run(first.train_run)
    model = deployed_model(rec)
    assert isinstance(model, SpeedFloor) and model.floor == 2.0
    ref = evaluate(SpeedFloor(f.model.to(torch.float64), 2.0), f.test, dt=0.05, horizon=4.0)["summary"]
    assert rec.value("dtwd_paper_code") == pytest.approx(ref["dtwd_paper_code"], rel=1e-9)
    assert rec.value("rmse_paper_code") > first.value("rmse_paper_code")  # twice the speed or more: a worse velocity fit
    # cached beside the first-order job; another floor is another folder
    folder = Path(first.train_run).parent
    stamp = {p: p.stat().st_mtime_ns for p in folder.glob("deployed-*/metrics.json")}
    assert len(stamp) == 1
    assert floored_records(pair, base="first_order", label="sf", floor=2.0)[0].value("dtwd_paper_code") == rec.value("dtwd_paper_code")
    assert {p: p.stat().st_mtime_ns for p in folder.glob("deployed-*/metrics.json")} == stamp
    floored_records(pair, base="first_order", label="sf", floor=0.1, n_jobs=1)
    assert len(list(folder.glob("deployed-*/metrics.json"))) == 2
    # a second-order base is refused (by the model check, not silently measured)
    with pytest.raises(ValueError, match="first-order base"):
        floored_records([replace(second, method="first_order")], base="first_order", label="sf", floor=0.3, n_jobs=1)


def test_speed_floor_config_is_checked():
    ok = ExperimentConfig(rows={"a": []}, methods={"first_order": []}, speed_floor=SpeedFloorConfig(enabled=True))
    check_experiment(ok, "lasa")
    for bad, match in [(SpeedFloorConfig(enabled=True, base="second_order"), "speed_floor.base"),
                       (SpeedFloorConfig(enabled=True, label="first_order"), "label"),
                       (SpeedFloorConfig(enabled=True, floor=0.0), r"speed_floor.floor = 0.0 is out of range \(must be > 0\)")]:
        with pytest.raises(ConfigError, match=match):
            check_experiment(ExperimentConfig(rows={"a": []}, methods={"first_order": []}, speed_floor=bad), "lasa")
