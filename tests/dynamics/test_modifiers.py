"""Query-time modifiers: rebuilt systems against the autodiff oracle, hybrid switch, dissipation."""

import pytest
import torch

from geods_cli.dynamics import FirstOrderDS, GeodesicDS, SecondOrderDS, SPDMatrix
from geods_cli.dynamics.deployed import DirectionalDissipation, DirectionalParams
from geods_cli.dynamics.modifiers import (
    ExponentialDissipation,
    HybridDS,
    bump,
    deform,
    hybrid,
    manifold_of,
    with_embedding,
)
from geods_cli.geometry import FlatEmbedding, PsiMLP, oracle
from geods_cli.geometry.embedding import StackEmbedding, SumEmbedding
from geods_cli.geometry.kernels import (
    AmbientKernels,
    ChartKernels,
    GaussianProfile,
    VelocityGatedKernels,
)

F64 = torch.float64


def _spd(d, seed):
    g = torch.Generator().manual_seed(seed)
    a = torch.randn(d, d, generator=g, dtype=F64)
    return SPDMatrix(d, "full", a @ a.t() + 0.5 * torch.eye(d, dtype=F64)).double()


def _setup(d=2, seed=0):
    torch.manual_seed(seed)
    psi = PsiMLP(d, hidden=(12, 10)).double()
    with torch.no_grad():
        for p in psi.parameters():
            p.mul_(1.5)
    g = torch.Generator().manual_seed(seed + 3)
    centres = torch.randn(3, d, generator=g, dtype=F64) * 0.6
    ker = ChartKernels(centres, GaussianProfile(torch.tensor([0.4, 0.6, 0.8], dtype=F64)),
                       torch.tensor([1.0, 0.7, 1.5], dtype=F64))
    att = torch.randn(d, generator=g, dtype=F64) * 0.1
    x = torch.randn(7, d, generator=g, dtype=F64) * 0.8
    v = torch.randn(7, d, generator=g, dtype=F64)
    return psi, ker, _spd(d, seed), _spd(d, seed + 1), att, x, v


@pytest.mark.parametrize("method", ["direct", "classical"])
@pytest.mark.parametrize("mode", ["riemannian", "euclidean"])
def test_deformed_fields_match_oracle(method, mode):
    psi, ker, k, dmp, att, x, v = _setup()
    first = deform(FirstOrderDS(psi, k, att), ker, method)
    second = deform(SecondOrderDS(psi, k, dmp, att, damping_mode=mode), ker, method)
    emb = first.embedding
    assert isinstance(emb, SumEmbedding if method == "direct" else StackEmbedding)
    torch.testing.assert_close(first(x), oracle.first_order_field(emb, k(), x, att), atol=1e-10, rtol=0)
    ref = oracle.second_order_field(emb, k(), dmp(), x, v, att, euclidean_damping=(mode == "euclidean"))
    torch.testing.assert_close(second(x, v), ref, atol=1e-10, rtol=0)
    # the same K, D modules and attractor (shared, not copied)
    assert second.stiffness is k and second.damping is dmp and second.damping_mode == mode
    torch.testing.assert_close(second.attractor, att, atol=0, rtol=0)


@pytest.mark.parametrize("method", ["direct", "classical"])
def test_velocity_dependent_second_order_matches_frozen_oracle(method):
    """Gated deformation = per point, the static deformation with weights η_i s_i(x, ẋ) frozen."""
    psi, ker, k, dmp, att, x, v = _setup()
    gated = VelocityGatedKernels(ker, tau=3.0, cos_ref=0.1)
    sys2 = deform(SecondOrderDS(psi, k, dmp, att), gated, method)
    out = sys2(x, v)
    s = gated.gate(x, v)
    for b in range(x.shape[0]):
        frozen = ChartKernels(ker.centres, ker.profile, ker.weights * s[b].unsqueeze(-1))
        if method == "direct":
            emb = SumEmbedding(psi, frozen)
        else:
            emb = StackEmbedding(psi, AmbientKernels(psi, ker.centres, ker.profile, ker.weights * s[b].unsqueeze(-1)))
        ref = oracle.second_order_field(emb, k(), dmp(), x[b : b + 1], v[b : b + 1], att)
        torch.testing.assert_close(out[b : b + 1], ref, atol=1e-10, rtol=0)


@pytest.mark.parametrize("mode", ["riemannian", "euclidean"])
def test_hybrid_matches_oracle(mode):
    psi, ker, k, dmp, att, x, v = _setup()
    gated = VelocityGatedKernels(ker, tau=5.0)
    hyb = hybrid(SecondOrderDS(psi, k, dmp, att, damping_mode=mode), gated, "direct", switch_tau=3.0,
                 switch_level=0.2, switch_cos_ref=0.3)
    assert isinstance(hyb, HybridDS) and manifold_of(hyb) is hyb
    out = hyb(x, v)
    sw = hyb.switch(x, v)
    s = gated.gate(x, v)
    for b in range(x.shape[0]):
        emb = SumEmbedding(psi, ChartKernels(ker.centres, ker.profile, ker.weights * s[b].unsqueeze(-1)))
        xb, vb = x[b : b + 1], v[b : b + 1]
        gmat = oracle.metric(emb, xb)
        kx, dv = (xb - att) @ k().t(), vb @ dmp().t()
        harm = torch.linalg.solve(gmat, kx + dv) if mode == "riemannian" else torch.linalg.solve(gmat, kx) + dv
        ref = -oracle.christoffel_acceleration(emb, xb, vb) - sw[b] * harm
        torch.testing.assert_close(out[b : b + 1], ref, atol=1e-10, rtol=0)
    # the metric helpers (inherited from ManifoldDS) see the deformed graph with every gate open
    gmat = oracle.metric(SumEmbedding(psi, ChartKernels(ker.centres, ker.profile, ker.weights)), x)
    torch.testing.assert_close(hyb.metric(x), gmat, atol=1e-10, rtol=0)
    torch.testing.assert_close(hyb.solve_metric(x, v), torch.linalg.solve(gmat, v.unsqueeze(-1))[..., 0], atol=1e-10, rtol=0)
    e = x - att
    energy = 0.5 * torch.einsum("bi,bij,bj->b", v, gmat, v) + 0.5 * torch.einsum("bi,ij,bj->b", e, k(), e)
    torch.testing.assert_close(hyb.energy(x, v), energy, atol=1e-10, rtol=0)


def test_hybrid_switch_is_geodesic_near_and_harmonic_away():
    k, dmp = SPDMatrix(2, "spherical", 1.0, False).double(), SPDMatrix(2, "spherical", 2.0, False).double()
    ker = ChartKernels(torch.tensor([[0.0, 0.0]], dtype=F64), GaussianProfile(0.1), 2.0)
    hyb = hybrid(SecondOrderDS(FlatEmbedding(2), k, dmp, torch.tensor([1.0, 0.0], dtype=F64)),
                 VelocityGatedKernels(ker, 50.0), switch_tau=100.0, switch_level=0.05)
    x = torch.tensor([[-0.1, 0.0], [-0.1, 0.0], [-2.0, 0.0], [-0.1, 0.0]], dtype=F64)
    v = torch.tensor([[1.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, 0.0]], dtype=F64)
    s = hyb.switch(x, v)
    assert s[0] < 1e-6  # close and approaching: geodesic
    assert s[1] > 1 - 1e-2  # close and leaving: harmonic
    assert s[2] > 1 - 1e-2  # far: harmonic
    assert s[3] > 1 - 1e-2  # at rest: harmonic (cannot stall with S = 0)
    # geodesic part: with S = 0 the field is −Ξẋ
    geo = GeodesicDS(hyb.embedding)
    torch.testing.assert_close(hyb(x[:1], v[:1]), geo(x[:1], v[:1]), atol=1e-6, rtol=0)


def test_directional_dissipation_vanishes_when_aligned():
    psi, ker, k, dmp, att, x, v = _setup()
    base = SecondOrderDS(psi, k, dmp, att)
    ref = FirstOrderDS(psi, SPDMatrix(2, "spherical", 1.0, False).double(), att)
    mod = DirectionalDissipation(base, ref, DirectionalParams(strength=20.0))
    aligned = 3.7 * ref(x)
    torch.testing.assert_close(mod(x, aligned), base(x, aligned), atol=1e-12, rtol=0)
    term = mod(x, v) - base(x, v)
    expected = -20.0 * (v / v.norm(dim=-1, keepdim=True) - ref(x) / ref(x).norm(dim=-1, keepdim=True))
    torch.testing.assert_close(term, expected, atol=1e-12, rtol=0)
    assert (term.norm(dim=-1) <= 2 * 20.0 + 1e-9).all()  # bounded by 2λ
    with pytest.raises(ValueError):
        DirectionalDissipation(ref, ref)


def test_exponential_dissipation_acts_near_the_attractor_only():
    psi, ker, k, dmp, att, x, v = _setup()
    base = SecondOrderDS(psi, k, dmp, att)
    mod = ExponentialDissipation(base, strength=150.0, tau=50.0)
    at = att.expand(3, 2)
    vv = torch.tensor([[1.0, 0.0], [0.0, 2.0], [0.0, 0.0]], dtype=F64)
    torch.testing.assert_close(mod(at, vv) - base(at, vv), -150.0 * vv, atol=1e-12, rtol=0)
    far = att + torch.tensor([[2.0, 0.0]], dtype=F64)
    assert (mod(far, vv[:1]) - base(far, vv[:1])).abs().max() < 1e-80
    torch.testing.assert_close(mod(x, torch.zeros_like(x)), base(x, torch.zeros_like(x)), atol=0, rtol=0)


def test_modifiers_compose_and_rebuild():
    psi, ker, k, dmp, att, x, v = _setup()
    ref = FirstOrderDS(psi, k, att)
    base = SecondOrderDS(psi, k, dmp, att)
    wrapped = ExponentialDissipation(DirectionalDissipation(base, ref, DirectionalParams(15.0)), 150.0, 50.0)
    deformed = deform(wrapped, ker)  # deforms the inner system and keeps both wrappers
    assert isinstance(deformed, ExponentialDissipation) and isinstance(deformed.base, DirectionalDissipation)
    inner = manifold_of(deformed)
    assert isinstance(inner.embedding, SumEmbedding) and inner.stiffness is k
    expected = deform(base, ker)(x, v) + (wrapped(x, v) - base(x, v))
    torch.testing.assert_close(deformed(x, v), expected, atol=1e-12, rtol=0)
    with pytest.raises(ValueError):
        with_embedding(base, FlatEmbedding(3))


def test_bump_modifier_is_linear_far_from_data():
    psi, ker, k, dmp, att, x, v = _setup()
    data = torch.linspace(-0.5, 0.5, 30, dtype=F64).unsqueeze(-1) * torch.tensor([[1.0, 0.5]], dtype=F64)
    first = bump(FirstOrderDS(psi, k, att), data, radius=0.3)
    far = torch.tensor([[3.0, -2.0], [-4.0, 1.0]], dtype=F64)
    torch.testing.assert_close(first(far), -(far - att) @ k().t(), atol=1e-14, rtol=0)
    torch.testing.assert_close(first.embedding(data), psi(data), atol=1e-14, rtol=0)
    emb = first.embedding
    near = data[::5] + 0.05
    torch.testing.assert_close(first(near), oracle.first_order_field(emb, k(), near, att), atol=1e-10, rtol=0)
