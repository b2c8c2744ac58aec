"""The one builder of the deployed forms (:mod:`geods_cli.deployment`): the spec, its config group,
the data-relative parameters, the torch and numpy backends, and the refusals."""

from __future__ import annotations

from dataclasses import asdict, replace
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from geods_cli.compose import compose
from geods_cli.config import AttractorPull, DeploySpec, DirectionalSpec, typed
from geods_cli.data import Dataset, Trajectory
from geods_cli.deployment import (data_energy, data_potential, data_speed, deploy, deploy_field,
                                  directional_params)
from geods_cli.dynamics import FirstOrderDS, SecondOrderDS, SPDMatrix
from geods_cli.dynamics.deployed import DirectionalDissipation, PulledToAttractor, SpeedFloor, numpy_twin
from geods_cli.errors import ConfigError
from geods_cli.geometry import PsiMLP
from geods_cli.robot.task import ROBOT_DEPLOY


def _data(dim: int = 2) -> Dataset:
    t = np.linspace(0.0, 2.0, 60)
    trajs = []
    for k, start in enumerate(([1.0, 0.5], [-0.8, 0.9], [0.6, -1.0])):
        x = np.outer(np.exp(-2 * t), start[:dim]) + 0.1 * np.sin(3 * t)[:, None] * (k + 1) * np.exp(-2 * t)[:, None]
        v = np.gradient(x, t, axis=0)
        trajs.append(Trajectory(t, x, v, np.gradient(v, t, axis=0), name=f"d{k}"))
    return Dataset("synthetic", dim, trajs, np.zeros(dim))


def _run(order: int, warm: bool = True, dim: int = 2):
    torch.manual_seed(order)
    emb = PsiMLP(dim, (8, 8))
    first = FirstOrderDS(emb, SPDMatrix(dim)).to(torch.float64).eval()
    model = first if order == 1 else SecondOrderDS(emb, SPDMatrix(dim), SPDMatrix(dim)).to(torch.float64).eval()
    data = _data(dim)
    cfg = SimpleNamespace(init_from=None)
    return SimpleNamespace(path="runs/train/x", config=cfg, model=model, train=data, test=data,
                           warm_start=first if (order == 2 and warm) else None)


def test_the_config_group_is_the_dataclass_defaults():
    """conf/deploy/default.yaml (with its directional subgroup) restates DeploySpec's defaults and
    conf/deploy/robot.yaml composes to the robot preset the simulate config holds: one value each."""
    from omegaconf import OmegaConf

    group = lambda command, *over: OmegaConf.to_container(compose(command, ["run=x", *over]).deploy)  # noqa: E731
    assert group("evaluate") == asdict(DeploySpec())       # every key, every value: no default restated otherwise
    assert typed(DeploySpec, group("simulate"), "deploy") == ROBOT_DEPLOY
    assert typed(DeploySpec, group("export", "deploy=none"), "deploy") == replace(DeploySpec(), form="none")


def test_a_first_order_gets_its_speed_floor_and_the_pull_when_asked():
    run = _run(1)
    out = deploy(run)
    assert isinstance(out.system, SpeedFloor) and out.system.floor == 0.02 and out.form == "speed floor (rho 0.02)"
    pulled = deploy(run, replace(DeploySpec(), pull=AttractorPull(weight=2.0, tau=3.0)))
    assert isinstance(pulled.system, PulledToAttractor) and isinstance(pulled.system.base, SpeedFloor)
    assert "pull (w 2, tau 3)" in pulled.form
    plain = deploy(run, replace(DeploySpec(), form="none"))
    assert plain.system is run.model and not plain.deployed


def test_the_pull_keeps_the_potential_falling_and_its_numpy_twin_is_the_same_field():
    """V = ½x̃ᵀKx̃ falls along the pulled flow (V̇ = ∇Vᵀf − w e x̃ᵀKx̃ < 0 off x*), the pull fades far away,
    and the grid check's numpy twin computes the same field."""
    run = _run(1)
    pulled = deploy(run, replace(DeploySpec(), pull=AttractorPull(weight=5.0, tau=2.0))).system
    x = torch.randn(400, 2, dtype=torch.float64) * 2
    with torch.no_grad():
        f = pulled(x)
        grad = (x - run.model.attractor) @ run.model.stiffness()
        assert ((grad * f).sum(-1) < 0).all()
        far = torch.full((1, 2), 30.0, dtype=torch.float64)
        assert torch.allclose(pulled(far), pulled.base(far), rtol=1e-12, atol=0)
        twin = numpy_twin(pulled)
        assert twin is not None and torch.allclose(twin(x), f, rtol=1e-10, atol=1e-12)


def test_a_second_order_is_steered_toward_its_first_order_model_with_data_relative_settings():
    run = _run(2)
    out = deploy(run)
    assert isinstance(out.system, DirectionalDissipation) and out.reference.model is run.warm_start
    p, energy = out.system.params, data_energy(run.model, run.train)
    assert p.strength == 20.0 and p.energy_cap == pytest.approx(0.25 * energy)
    assert p.descent_budget == pytest.approx(energy / data_potential(run.warm_start, run.train))
    assert p.speed_scale == pytest.approx(0.1 * data_speed(run.train)) and p.gate_mode == "pull" and p.gate_at_rest == 1.0
    # the same resolution the LASA column records
    assert directional_params(DirectionalSpec(), run.model, run.warm_start, run.train) == p
    # no first-order model: the trained field, and the form says why
    alone = deploy(_run(2, warm=False))
    assert not alone.deployed and "no first-order model" in alone.form and alone.reference is None
    # lambda 0 switches the steering off
    off = deploy(run, replace(DeploySpec(), directional=DirectionalSpec(strength=0.0)))
    assert not off.deployed and isinstance(off.system, SecondOrderDS)


@pytest.mark.parametrize("spec", [ROBOT_DEPLOY, DeploySpec()], ids=["robot", "default"])
def test_the_numpy_backend_is_the_torch_form_at_one_state(spec):
    """The robot preset and the default spec (its smoothing, gate and data-relative settings)
    through the numpy backend (one state, a control loop) equal the torch form."""
    for order in (1, 2):
        run = _run(order)
        torch_out, numpy_out = deploy(run, spec), deploy(run, spec, backend="numpy")
        assert torch_out.form == numpy_out.form and numpy_out.deployed
        torch_form, numpy_form = torch_out.system, numpy_out.system
        rng = np.random.default_rng(order)
        for _ in range(20):
            x, v = rng.normal(size=2), rng.normal(size=2) * 0.3
            with torch.no_grad():
                xt, vt = torch.as_tensor(x[None]), torch.as_tensor(v[None])
                ref = (torch_form(xt) if order == 1 else torch_form(xt, vt)).numpy()[0]
            got = numpy_form(x) if order == 1 else numpy_form(x, v)
            np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_refusals_are_one_line_config_errors():
    run = _run(2)
    with pytest.raises(ConfigError, match="backend must be one of"):
        deploy_field(run.model, DeploySpec(), backend="jax")
    with pytest.raises(ConfigError, match="does not exist"):
        deploy(run, replace(DeploySpec(), reference="/nonexistent/run"))
    with pytest.raises(ConfigError, match="numpy backend only"):
        deploy(run, DeploySpec(), kernels=[(np.zeros(2), 0.3, 1.0)])


def test_the_metric_inner_product_is_u_g_w_and_its_numpy_twin_agrees():
    """⟨u, w⟩_G = uᵀGw (the power of the cap and the budget) against the explicit metric, in torch and in
    the grid check's numpy twin, and well conditioned where |u| ≪ |w| (float32 against float64)."""
    from geods_cli.dynamics.fast import batched_manifold
    from geods_cli.geometry import closed_form as gm

    run = _run(1)
    x = torch.randn(50, 2, dtype=torch.float64)
    u, w = torch.randn(3, 50, 2, dtype=torch.float64), torch.randn(3, 50, 2, dtype=torch.float64)
    with torch.no_grad():
        G = run.model.metric(x)
        ref = torch.einsum("kbi,bij,kbj->kb", u, G, w).unsqueeze(-1)
        assert torch.allclose(run.model.metric_inner(x, u, w), ref, rtol=1e-12, atol=1e-12)
        assert torch.allclose(batched_manifold(run.model).metric_inner(x, u, w), ref, rtol=1e-10, atol=1e-12)
        grad = run.model.embedding.jet(x).grad
        tiny = 1e-4 * u[0]
        exact = gm.metric_inner(grad, tiny, 20.0 * w[0])
        single = gm.metric_inner(grad.float(), tiny.float(), 20.0 * w[0].float()).double()
        assert ((single - exact).abs() <= 1e-5 * exact.abs().max()).all()
