"""Kernel deformations: analytic jets and the resulting geometry against autodiff (float64)."""

import math

import pytest
import torch

from geods_cli.geometry import FlatEmbedding, PsiMLP, StackEmbedding, SumEmbedding, oracle
from geods_cli.geometry.closed_form import christoffel_acceleration, metric
from geods_cli.geometry.kernels import (
    AmbientKernels,
    BumpedEmbedding,
    BumpProfile,
    ChartKernels,
    GaussianProfile,
    VelocityGatedKernels,
    sigma_from_radius,
    velocity_gate,
)

F64 = torch.float64


def _psi(d, n=1, seed=0, scale=1.5):
    torch.manual_seed(seed)
    net = PsiMLP(d, hidden=(12, 10), n_out=n).double()
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(scale)
    return net


def _points(d, b=6, seed=1, spread=0.8):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, d, generator=g, dtype=F64) * spread, torch.randn(b, d, generator=g, dtype=F64))


def _centres(d, count=3, seed=2):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(count, d, generator=g, dtype=F64) * 0.6


def _assert_jet_matches_autograd(emb, x, v):
    jet = emb.jet(x, v)
    f = lambda p: emb(p[None])[0]  # noqa: E731
    torch.testing.assert_close(jet.value, emb(x), atol=1e-12, rtol=0)
    jac = torch.func.vmap(torch.func.jacrev(f))(x)
    torch.testing.assert_close(jet.grad, jac, atol=1e-10, rtol=0)
    hess = torch.func.vmap(torch.func.hessian(f))(x)
    torch.testing.assert_close(jet.hvv, torch.einsum("bnij,bi,bj->bn", hess, v, v), atol=1e-10, rtol=0)
    # and the geometry built from the jet equals the generic Koszul oracle
    torch.testing.assert_close(metric(jet.grad), oracle.metric(emb, x), atol=1e-10, rtol=0)
    torch.testing.assert_close(
        christoffel_acceleration(jet.grad, jet.hvv), oracle.christoffel_acceleration(emb, x, v), atol=1e-10, rtol=0
    )


def _gaussian(d, n=None):
    c = _centres(d)
    sig = torch.tensor([0.5, 0.7, 0.9], dtype=F64)
    w = torch.tensor([1.0, -0.5, 2.0], dtype=F64)
    if n is not None and n > 1:
        w = torch.stack([w, 0.3 * w.flip(0)], -1)[:, :n]
    return ChartKernels(c, GaussianProfile(sig), w)


def _bump(d):
    # support large enough that every test point sees some kernels, small enough that some do not
    return ChartKernels(_centres(d), BumpProfile(torch.tensor([1.2, 1.6, 2.0], dtype=F64)), 1.3)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("kind", ["gaussian", "bump"])
def test_chart_kernel_jets_match_autograd(d, kind):
    ker = _gaussian(d) if kind == "gaussian" else _bump(d)
    x, v = _points(d)
    _assert_jet_matches_autograd(ker, x, v)


@pytest.mark.parametrize("d,n", [(2, 1), (3, 1), (2, 2)])
def test_direct_deformation_matches_oracle(d, n):
    emb = SumEmbedding(_psi(d, n), _gaussian(d, n))
    x, v = _points(d)
    _assert_jet_matches_autograd(emb, x, v)


@pytest.mark.parametrize("d,n", [(2, 1), (3, 1), (2, 2)])
def test_classical_ambient_kernel_matches_oracle(d, n):
    psi = _psi(d, n)
    amb = AmbientKernels(psi, _centres(d), GaussianProfile(torch.tensor([0.6, 0.8, 1.0], dtype=F64)), 1.3)
    x, v = _points(d)
    _assert_jet_matches_autograd(amb, x, v)
    _assert_jet_matches_autograd(StackEmbedding(psi, amb), x, v)


def test_classical_metric_is_pullback_of_ambient_metric():
    """G = Jᵀ H J with H = I + ∇k∇kᵀ the ambient obstacle metric at y = Ψ(x) (paper, classical)."""
    d = 2
    psi = _psi(d)
    c = _centres(d)
    sig = 0.7
    amb = AmbientKernels(psi, c, GaussianProfile(torch.full((3,), sig, dtype=F64)), 1.0)
    x, _ = _points(d)
    ybar = torch.cat([c, psi(c)], -1)  # (N, d + 1)

    def kamb(y):
        return torch.exp(-((y - ybar) ** 2).sum(-1) / (2 * sig**2)).sum()

    y = psi.immersion(x)
    grad_k = torch.func.vmap(torch.func.grad(kamb))(y)  # (B, d + 1)
    h = torch.eye(d + 1, dtype=F64) + grad_k.unsqueeze(-1) * grad_k.unsqueeze(-2)
    jac = torch.func.vmap(torch.func.jacrev(lambda p: psi.immersion(p[None])[0]))(x)  # (B, d + 1, d)
    g_pull = jac.transpose(1, 2) @ h @ jac
    g_ours = metric(StackEmbedding(psi, amb).jet(x).grad)
    torch.testing.assert_close(g_ours, g_pull, atol=1e-10, rtol=0)


def test_classical_equals_direct_on_flat_space():
    d = 2
    ker = _gaussian(d)
    flat = FlatEmbedding(d)
    amb = AmbientKernels(flat, ker.centres, ker.profile, ker.weights)
    x, v = _points(d)
    a, b = amb.jet(x, v), ker.jet(x, v)
    torch.testing.assert_close(a.grad, b.grad, atol=1e-14, rtol=0)
    torch.testing.assert_close(a.hvv, b.hvv, atol=1e-14, rtol=0)


@pytest.mark.parametrize("radius,eps", [(0.1, 0.5), (0.05, 1e-3), (2.0, 0.9)])
def test_sigma_formula_gives_epsilon_at_radius(radius, eps):
    sig = sigma_from_radius(radius, eps)
    ker = ChartKernels(torch.zeros(1, 2, dtype=F64), GaussianProfile(sig), 1.0)
    on_circle = torch.tensor([[radius, 0.0], [0.0, -radius], [radius / math.sqrt(2), radius / math.sqrt(2)]], dtype=F64)
    torch.testing.assert_close(ker(on_circle)[:, 0], torch.full((3,), eps, dtype=F64), atol=1e-12, rtol=0)
    with pytest.raises(ValueError):
        sigma_from_radius(radius, 1.5)


def test_bump_profile_has_compact_support_and_unit_peak():
    prof = BumpProfile(torch.tensor([0.5], dtype=F64))
    q = torch.tensor([[0.0], [0.2**2], [0.5**2], [0.7**2]], dtype=F64)
    h, h1, h2 = prof.derivatives(q)
    assert h[0, 0] == 1.0 and h[2, 0] == 0.0 and h[3, 0] == 0.0
    assert h1[3, 0] == 0.0 and h2[3, 0] == 0.0
    assert 0.0 < h[1, 0] < 1.0


def _gated():
    ker = _gaussian(2)
    return VelocityGatedKernels(ker, tau=4.0, cos_ref=0.1)


def test_velocity_gated_jet_treats_gate_as_constant():
    """Per point, the gated jet equals the jet of static kernels whose weights are η_i s_i(x, ẋ)."""
    gated = _gated()
    x, v = _points(2)
    jet = gated.jet(x, v)
    s = gated.gate(x, v)
    for b in range(x.shape[0]):
        frozen = ChartKernels(gated.kernels.centres, gated.kernels.profile, gated.kernels.weights * s[b].unsqueeze(-1))
        _assert_jet_matches_autograd(frozen, x[b : b + 1], v[b : b + 1])
        ref = frozen.jet(x[b : b + 1], v[b : b + 1])
        torch.testing.assert_close(jet.value[b], ref.value[0], atol=1e-14, rtol=0)
        torch.testing.assert_close(jet.grad[b], ref.grad[0], atol=1e-14, rtol=0)
        torch.testing.assert_close(jet.hvv[b], ref.hvv[0], atol=1e-14, rtol=0)
    # without a velocity every gate is open: the static deformation
    torch.testing.assert_close(gated.jet(x).grad, gated.kernels.jet(x).grad, atol=0, rtol=0)


def test_velocity_gate_opens_when_approaching_and_closes_when_leaving():
    centre = torch.tensor([[1.0, 0.0]], dtype=F64)
    x = torch.zeros(3, 2, dtype=F64)
    v = torch.tensor([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]], dtype=F64)
    s = velocity_gate(x, v, centre, tau=50.0, cos_ref=0.0)[:, 0]
    assert s[0] > 1 - 1e-12  # heading to the obstacle
    assert s[1] < 1e-12  # moving away
    assert s[2] < 1e-12  # at rest: no deformation


def test_bump_jet_matches_autograd_and_flattens():
    d = 2
    psi = _psi(d)
    g = torch.Generator().manual_seed(5)
    data = torch.cumsum(torch.randn(40, d, generator=g, dtype=F64) * 0.05, 0)  # a random-walk "demo"
    for k in (1, 3):
        bumped = BumpedEmbedding(psi, data, radius=0.3, neighbours=k)
        # points near the data (inside the support) for a meaningful derivative check
        x = data[::7] + 0.04 * torch.randn(data[::7].shape, generator=g, dtype=F64)
        v = torch.randn(x.shape, generator=g, dtype=F64)
        _assert_jet_matches_autograd(bumped, x, v)
    bumped = BumpedEmbedding(psi, data, radius=0.3, neighbours=1)
    torch.testing.assert_close(bumped(data), psi(data), atol=1e-14, rtol=0)  # ψ on the data
    far = data.mean(0, keepdim=True) + torch.tensor([[5.0, -4.0], [-3.0, 6.0]], dtype=F64)
    assert (bumped(far) == 0).all()
    jet = bumped.jet(far, torch.ones_like(far))
    assert (jet.grad == 0).all() and (jet.hvv == 0).all()  # flat: G = I, Ξ = 0
