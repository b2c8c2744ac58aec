"""Directional dissipation, as printed (added to ẍ) and inside the metric (added to the force under
G⁻¹): the oracle of each term, and what each does to the energy V = ½ẋᵀGẋ + φ."""

import numpy as np
import pytest
import torch

from geods_cli.dynamics import FirstOrderDS, SecondOrderDS, SPDMatrix
from geods_cli.dynamics.fast import batched
from geods_cli.dynamics.integrate import rollout
from geods_cli.dynamics.modifiers import DirectionalDissipation, ExponentialDissipation
from geods_cli.geometry import PsiMLP


def _pair(seed=0, steep=8.0):
    """A Theorem-1 second-order system on a steep random ψ and a first-order reference on another ψ."""
    torch.manual_seed(seed)
    psi, psi1 = PsiMLP(2, (16, 16)), PsiMLP(2, (16, 16))
    with torch.no_grad():
        psi.layers[-1].weight.mul_(steep)
    k = SPDMatrix(2, "full", torch.tensor([[2.0, 0.3], [0.3, 1.0]]))
    second = SecondOrderDS(psi, k, SPDMatrix(2, "full", torch.eye(2) * 0.5), torch.tensor([0.1, -0.2])).double()
    first = FirstOrderDS(psi1, SPDMatrix(2, "full", torch.eye(2)), second.attractor).double()
    return second, first


def _power(model, x, v):
    """ẋᵀG·term: the term's contribution to V̇."""
    g_term = (model.base.metric(x) @ model.term(x, v).unsqueeze(-1)).squeeze(-1)
    return (v * g_term).sum(-1)


def test_terms_equal_their_oracles():
    second, first = _pair()
    x, v = torch.randn(64, 2, dtype=torch.float64), torch.randn(64, 2, dtype=torch.float64)
    u = v / v.norm(dim=-1, keepdim=True) - (f := first(x)) / f.norm(dim=-1, keepdim=True)
    with torch.no_grad():
        printed = DirectionalDissipation(second, first, 20.0).term(x, v)
        inside = DirectionalDissipation(second, first, 20.0, in_metric=True).term(x, v)
        g_inv = torch.linalg.inv(second.metric(x))  # generic inverse as the oracle of Sherman–Morrison
    torch.testing.assert_close(printed, -20.0 * u, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(inside, -20.0 * (g_inv @ u.unsqueeze(-1)).squeeze(-1), rtol=1e-10, atol=1e-10)


def test_inside_the_metric_the_term_dissipates_as_printed_it_can_pump():
    second, first = _pair(steep=30.0)
    x, v = torch.randn(4000, 2, dtype=torch.float64) * 1.5, torch.randn(4000, 2, dtype=torch.float64)
    with torch.no_grad():
        p_in = _power(DirectionalDissipation(second, first, 20.0, in_metric=True), x, v)
        p_out = _power(DirectionalDissipation(second, first, 20.0), x, v)
        bound = -20.0 * (v.norm(dim=-1) - (v * first(x)).sum(-1) / first(x).norm(dim=-1))  # -λ(|v| - vᵀf̂₁)
    torch.testing.assert_close(p_in, bound, rtol=1e-9, atol=1e-9)
    assert (p_in <= 1e-12).all()
    assert (p_out > 1.0).sum() > 100  # where G ≠ I the printed term injects energy


def _energy_along(model, second, x0, v0, dt):
    with torch.no_grad():
        out = rollout(batched(model), x0, v0, dt=dt, steps=2000, method="rk4")
        x, v = out.x.reshape(-1, 2), out.v.reshape(-1, 2)
        energy = 0.5 * (v * (second.metric(x) @ v.unsqueeze(-1)).squeeze(-1)).sum(-1) + second.potential(x)
    return energy.reshape(out.x.shape[:2]), out.v.norm(dim=-1)


def test_energy_never_increases_along_rollouts_inside_the_metric():
    """V = ½ẋᵀGẋ + φ along RK4 rollouts (Theorem-1 damping, steep ψ). The unit vector ẋ/|ẋ| jumps
    at ẋ = 0, where one step can overshoot through rest (a Coulomb-friction-like term): V may rise
    by one step's velocity jump (≤ 2λ_dir dt) there, and nowhere else."""
    second, first = _pair(seed=2, steep=30.0)
    torch.manual_seed(0)
    x0, v0 = torch.rand(16, 2, dtype=torch.float64) * 3.0 - 1.5, torch.randn(16, 2, dtype=torch.float64)
    dt, lam = 0.002, 20.0
    for in_metric in (True, False):
        energy, speed = _energy_along(DirectionalDissipation(second, first, lam, in_metric=in_metric), second, x0, v0, dt)
        rises = (energy[1:] > energy[:-1] + 1e-12) & (torch.minimum(speed[1:], speed[:-1]) > 2 * lam * dt)
        if in_metric:
            assert not rises.any()
            assert (energy <= energy[0] * (1 + 1e-9)).all()
            assert (energy[-1] < 0.05 * energy[0]).sum() >= 12  # and it dissipates
        else:  # the printed form pumps energy in while moving: up to 2.4x the initial energy here
            assert rises.sum() > 1000 and (energy.max(0).values > 1.5 * energy[0]).any()


def test_numpy_path_equals_torch_inside_the_metric():
    second, first = _pair(seed=2)
    model = DirectionalDissipation(second, first, 15.0, in_metric=True)
    fast = batched(model)
    assert fast.in_metric and fast is not model
    x, v = torch.randn(300, 2, dtype=torch.float64), torch.randn(300, 2, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(fast(x, v).numpy(), model(x, v).numpy(), rtol=1e-9, atol=1e-10)


def test_inside_the_metric_needs_a_manifold_base():
    second, first = _pair()
    with pytest.raises(ValueError, match="manifold base"):
        DirectionalDissipation(ExponentialDissipation(second), first, in_metric=True)
