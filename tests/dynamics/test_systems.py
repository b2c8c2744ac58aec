"""First/second-order and geodesic systems: closed forms vs the autodiff oracle, stability."""

import math

import pytest
import torch

from geods_cli.dynamics import FirstOrderDS, GeodesicDS, SecondOrderDS, SPDMatrix, rollout
from geods_cli.geometry import PsiMLP, oracle


def _spd(d, seed):
    g = torch.Generator().manual_seed(seed)
    a = torch.randn(d, d, generator=g, dtype=torch.float64)
    return a @ a.t() + 0.5 * torch.eye(d, dtype=torch.float64)


def _systems(d, n=1, seed=0, scale=1.5):
    torch.manual_seed(seed)
    psi = PsiMLP(d, hidden=(16, 16), n_out=n).double()
    with torch.no_grad():
        for p in psi.parameters():
            p.mul_(scale)
    k = SPDMatrix(d, "full", _spd(d, seed)).double()
    dmp = SPDMatrix(d, "full", _spd(d, seed + 1)).double()
    att = torch.randn(d, dtype=torch.float64) * 0.1
    return psi, k, dmp, att


@pytest.mark.parametrize("d,n", [(2, 1), (3, 1), (2, 2), (3, 2)])
@pytest.mark.parametrize("mode", ["riemannian", "euclidean"])
def test_fields_match_oracle(d, n, mode):
    psi, k, dmp, att = _systems(d, n)
    g = torch.Generator().manual_seed(7)
    x = torch.randn(11, d, generator=g, dtype=torch.float64)
    v = torch.randn(11, d, generator=g, dtype=torch.float64)
    first = FirstOrderDS(psi, k, att)
    torch.testing.assert_close(first(x), oracle.first_order_field(psi, k(), x, att), atol=1e-10, rtol=0)
    second = SecondOrderDS(psi, k, dmp, att, damping_mode=mode)
    ref = oracle.second_order_field(psi, k(), dmp(), x, v, att, euclidean_damping=(mode == "euclidean"))
    torch.testing.assert_close(second(x, v), ref, atol=1e-10, rtol=0)
    geo = GeodesicDS(psi, att)
    torch.testing.assert_close(geo(x, v), -oracle.christoffel_acceleration(psi, x, v), atol=1e-10, rtol=0)


@pytest.mark.parametrize("structure", ["spherical", "diagonal", "full", "eigen"])
def test_spd_parameterisation_is_spd_and_deterministic(structure):
    init = _spd(3, 3) if structure in ("full", "eigen") else torch.diag(torch.tensor([0.5, 2.0, 3.0], dtype=torch.float64))
    if structure == "spherical":
        init = torch.tensor(2.0, dtype=torch.float64)
    m = SPDMatrix(3, structure, init).double()
    a, b = m(), m()
    torch.testing.assert_close(a, b, atol=0, rtol=0)
    assert (torch.linalg.eigvalsh(a) > 0).all()
    torch.testing.assert_close(a, a.t(), atol=0, rtol=0)
    expected = init * torch.eye(3, dtype=torch.float64) if structure == "spherical" else init
    torch.testing.assert_close(a, expected, atol=1e-12, rtol=1e-12)


def _random_starts(d, count=20, seed=0, radius=2.0):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(count, d, generator=g, dtype=torch.float64) * 2 - 1) * radius


@pytest.mark.parametrize("d", [2, 3])
def test_second_order_lyapunov_decreases_and_attractor_reached(d):
    psi, _, _, att = _systems(d, scale=1.0, seed=2)
    k = SPDMatrix(d, "full", 4.0 * torch.eye(d, dtype=torch.float64)).double()
    dmp = SPDMatrix(d, "full", 4.0 * torch.eye(d, dtype=torch.float64)).double()
    ds = SecondOrderDS(psi, k, dmp, att)
    x0 = _random_starts(d)
    out = rollout(ds, x0, dt=5e-3, steps=3000, method="rk4", record_every=5)
    xs, vs = out.x.reshape(-1, d), out.v.reshape(-1, d)
    lyap = ds.lyapunov(xs, vs).detach().reshape(out.x.shape[:2])
    increase = (lyap[1:] - lyap[:-1]).max().item()
    assert increase < 1e-9 * lyap[0].max().item() + 1e-12, increase
    assert (lyap[-1] < 1e-6 * lyap[0]).all()
    assert (out.x[-1] - att).norm(dim=-1).max() < 1e-3


@pytest.mark.parametrize("d", [2, 3])
def test_first_order_reaches_attractor_and_potential_decreases(d):
    psi, _, _, att = _systems(d, scale=1.0, seed=3)
    k = SPDMatrix(d, "full", 3.0 * torch.eye(d, dtype=torch.float64)).double()
    ds = FirstOrderDS(psi, k, att)
    out = rollout(ds, _random_starts(d, seed=1), dt=1e-2, steps=1500, method="rk4", record_every=10)
    pot = ds.potential(out.x.reshape(-1, d)).detach().reshape(out.x.shape[:2])
    assert (pot[1:] - pot[:-1]).max() <= 1e-12  # φ̇ = −∇φᵀG⁻¹∇φ ≤ 0
    assert (out.x[-1] - att).norm(dim=-1).max() < 1e-4


def test_rollout_matches_single_rollouts():
    psi, k, dmp, att = _systems(2, seed=5)
    ds = SecondOrderDS(psi, k, dmp, att)
    x0 = _random_starts(2, count=4)
    batch = rollout(ds, x0, dt=1e-2, steps=50, method="semi_implicit")
    for i in range(4):
        one = rollout(ds, x0[i : i + 1], dt=1e-2, steps=50, method="semi_implicit")
        torch.testing.assert_close(one.x[:, 0], batch.x[:, i], atol=1e-12, rtol=0)


def _linear_error(order, method, h, t_end=1.0):
    """Global error at t_end of a linear flat-space DS against its matrix-exponential solution."""
    from geods_cli.geometry import FlatEmbedding

    d = 2
    kmat = torch.tensor([[2.0, 0.5], [0.5, 1.0]], dtype=torch.float64)
    dmat = torch.tensor([[1.5, 0.2], [0.2, 1.0]], dtype=torch.float64)
    x0 = torch.tensor([[1.0, -0.5]], dtype=torch.float64)
    v0 = torch.tensor([[0.3, 0.7]], dtype=torch.float64)
    steps = round(t_end / h)
    flat = FlatEmbedding(d)
    if order == 1:
        ds = FirstOrderDS(flat, SPDMatrix(d, "full", kmat).double())
        exact = torch.linalg.matrix_exp(-kmat * t_end) @ x0[0]
        got = rollout(ds, x0, dt=h, steps=steps, method=method).x[-1, 0]
        return (got - exact).norm().item()
    ds = SecondOrderDS(flat, SPDMatrix(d, "full", kmat).double(), SPDMatrix(d, "full", dmat).double())
    a = torch.zeros(4, 4, dtype=torch.float64)
    a[:2, 2:] = torch.eye(2)
    a[2:, :2], a[2:, 2:] = -kmat, -dmat
    exact = torch.linalg.matrix_exp(a * t_end) @ torch.cat([x0[0], v0[0]])
    out = rollout(ds, x0, v0, dt=h, steps=steps, method=method)
    return (torch.cat([out.x[-1, 0], out.v[-1, 0]]) - exact).norm().item()


@pytest.mark.parametrize(
    "order,method,expected", [(1, "euler", 1), (1, "rk4", 4), (2, "euler", 1), (2, "semi_implicit", 1), (2, "rk4", 4)]
)
def test_convergence_order(order, method, expected):
    hs = [2.0**-k for k in range(4, 8)]
    errs = [_linear_error(order, method, h) for h in hs]
    slope = (math.log(errs[0]) - math.log(errs[-1])) / (math.log(hs[0]) - math.log(hs[-1]))
    assert abs(slope - expected) < 0.25, (slope, errs)


@pytest.mark.parametrize("mode", ["riemannian", "euclidean"])
def test_rescaled_psi_is_the_same_ds_in_unscaled_coordinates(mode):
    """ψ ← ψ(c·)/c (PsiMLP.rescale) turns a manifold DS trained on positions c·x into the same DS in x:
    ẋ = f_c(c x)/c and ẍ = f_c(c x, c ẋ)/c with the same K and D, for both orders and damping modes."""
    import copy

    torch.manual_seed(3)
    c = 0.1
    psi = PsiMLP(2, (16, 16)).double()
    K = SPDMatrix(2, "full", torch.tensor([[2.0, 0.3], [0.3, 0.5]], dtype=torch.float64))
    D = SPDMatrix(2, "full", torch.tensor([[1.0, -0.2], [-0.2, 0.8]], dtype=torch.float64))
    scaled1, scaled2 = FirstOrderDS(psi, K), SecondOrderDS(psi, K, D, damping_mode=mode)
    back = copy.deepcopy(psi)
    back.rescale(c)
    first, second = FirstOrderDS(back, K), SecondOrderDS(back, K, D, damping_mode=mode)
    x = torch.randn(50, 2, dtype=torch.float64) * 20.0
    v = torch.randn(50, 2, dtype=torch.float64) * 5.0
    with torch.no_grad():
        torch.testing.assert_close(first(x), scaled1(c * x) / c, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(second(x, v), scaled2(c * x, c * v) / c, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(back(x), psi(c * x) / c, rtol=1e-12, atol=1e-12)
        assert not torch.allclose(first(x), scaled1(x))  # the rescaling changes the field
    with pytest.raises(ValueError, match="positive"):
        back.rescale(0.0)
