"""Tests for geods_cli.dynamics.flows (Euclideanizing Flows, Rana et al. 2020).

Closed forms are checked against autodiff / generic-solve oracles in float64 with random
(non-zero) output layers; behaviour (identity at init, Lyapunov decrease, rana speed, a short
fit) is checked on top.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from geods_cli.config import TrainSettings
from geods_cli.models import prepare

from geods_cli.dynamics.flows import (
    AffineCoupling,
    EuclideanizingFlow,
    RandomFourierFeatures,
    alternating_masks,
    box_normalisation,
)

torch.set_num_threads(1)
TOL = 1e-10


def randomise(model: torch.nn.Module, seed: int, std: float = 0.3) -> torch.nn.Module:
    """Replace every zero-initialised RFF output layer (and the speed) by seeded random values."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for mod in model.modules():
            if isinstance(mod, RandomFourierFeatures):
                w, b = mod.output.weight, mod.output.bias
                w.copy_(torch.randn(w.shape, generator=gen, dtype=torch.float64) * std)
                b.copy_(torch.randn(b.shape, generator=gen, dtype=torch.float64) * std)
        if getattr(model, "variant", None) == "rana":
            model.log_speed.fill_(0.4)
    return model


def make_flow(dim: int, variant: str = "paper", *, normalised: bool = True, seed: int = 0, **kw):
    model = EuclideanizingFlow(dim, n_layers=6, n_features=40, variant=variant, seed=seed, **kw)
    model = model.double()
    gen = torch.Generator().manual_seed(100 + seed)
    model.attractor.copy_(torch.randn(dim, generator=gen, dtype=torch.float64) * 0.3)
    if normalised:
        model.set_normalisation(
            torch.randn(dim, generator=gen, dtype=torch.float64) * 0.2,
            0.5 + torch.rand(dim, generator=gen, dtype=torch.float64),
        )
    return randomise(model, seed)


def points(n: int, dim: int, seed: int = 1) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return torch.randn(n, dim, generator=gen, dtype=torch.float64)


# -- structure -------------------------------------------------------------------------------


def test_masks_alternate_for_2d_and_cover_pairs_in_3d():
    assert alternating_masks(2, 4) == [[True, False], [False, True]] * 2
    m3 = alternating_masks(3, 6)
    assert m3[0] == [True, False, False] and m3[1] == [False, True, True]
    # every ordered pair (i conditions j) appears somewhere in the chain
    pairs = {(i, j) for m in m3 for i in range(3) for j in range(3) if m[i] and not m[j]}
    assert pairs == {(i, j) for i in range(3) for j in range(3) if i != j}


@pytest.mark.parametrize("dim", [2, 3, 4])
def test_coupling_layer_jacobian_and_inverse(dim):
    gen = torch.Generator().manual_seed(3)
    layer = AffineCoupling(dim, alternating_masks(dim, 2)[1], 30, 0.7, generator=gen).double()
    randomise(layer, 4, std=0.5)
    x = points(7, dim)
    jac = layer.jacobian(x)
    oracle = torch.func.vmap(torch.func.jacrev(lambda p: layer(p[None])[0]))(x)
    torch.testing.assert_close(jac, oracle, atol=TOL, rtol=0)
    torch.testing.assert_close(layer.inverse(layer(x)), x, atol=TOL, rtol=0)
    v = points(7, dim, seed=5)
    _, state = layer.forward_with_state(x)
    jv, solved = layer.jacobian_vector(state, v), layer.solve_jacobian(state, v)
    torch.testing.assert_close(jv, (jac @ v[..., None])[..., 0], atol=TOL, rtol=0)
    torch.testing.assert_close(solved, torch.linalg.solve(jac, v), atol=TOL, rtol=0)


@pytest.mark.parametrize("variant", ["paper", "rana"])
@pytest.mark.parametrize("dim", [2, 3])
def test_flow_jacobian_matches_autodiff(dim, variant):
    model = make_flow(dim, variant)
    x = points(9, dim)
    oracle = torch.func.vmap(torch.func.jacrev(lambda p: model.transform(p[None])[0]))(x)
    torch.testing.assert_close(model.jacobian(x), oracle, atol=TOL, rtol=0)
    # the flow really is non-trivial at these weights
    assert (oracle - torch.eye(dim, dtype=x.dtype)).abs().max() > 0.1


@pytest.mark.parametrize("dim", [2, 3])
def test_flow_inverse_is_exact(dim):
    model = make_flow(dim)
    x = points(50, dim) * 2.0
    y = model.transform(x)
    assert (y - x).abs().max() > 0.1
    torch.testing.assert_close(model.inverse(y), x, atol=TOL, rtol=0)


@pytest.mark.parametrize("dim", [2, 3])
def test_structured_solve_matches_generic_solve(dim):
    model = make_flow(dim)
    x, v = points(20, dim), points(20, dim, seed=2)
    expected = torch.linalg.solve(model.jacobian(x), v)
    torch.testing.assert_close(model.solve_jacobian(x, v), expected, atol=TOL, rtol=0)


@pytest.mark.parametrize("variant", ["paper", "rana"])
@pytest.mark.parametrize("dim", [2, 3])
def test_field_is_latent_field_pulled_back(dim, variant):
    model = make_flow(dim, variant)
    x = points(20, dim)
    y, y_star = model.transform(x), model.transform(model.attractor[None])
    expected = torch.linalg.solve(model.jacobian(x), model.latent_velocity(y, y_star))
    torch.testing.assert_close(model(x), expected, atol=TOL, rtol=0)


# -- behaviour -------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
def test_identity_at_initialisation(dim):
    model = EuclideanizingFlow(dim, n_layers=4, n_features=20).double()
    model.attractor.copy_(torch.arange(dim, dtype=torch.float64) * 0.1)
    model.set_normalisation(torch.full((dim,), 0.3, dtype=torch.float64), 2.0)
    x = points(15, dim)
    torch.testing.assert_close(model.inverse(model.transform(x)), x, atol=TOL, rtol=0)
    torch.testing.assert_close(model(x), -(x - model.attractor), atol=TOL, rtol=0)
    expected_v = 0.5 * ((x - model.attractor) * 2.0).square().sum(-1)
    torch.testing.assert_close(model.potential(x), expected_v, atol=TOL, rtol=0)


@pytest.mark.parametrize("variant", ["paper", "rana"])
@pytest.mark.parametrize("dim", [2, 3])
def test_lyapunov_decreases_along_field(dim, variant):
    model = make_flow(dim, variant)
    x = points(200, dim, seed=7) * 1.5
    y, y_star = model.transform(x), model.transform(model.attractor[None])
    grad_v = y - y_star  # ∇_y V
    v_dot = (grad_v[:, None, :] @ model.jacobian(x) @ model(x)[..., None])[:, 0, 0]
    assert (v_dot < 0).all()
    if variant == "paper":
        torch.testing.assert_close(v_dot, -grad_v.square().sum(-1), atol=TOL, rtol=0)
    # and by autodiff of the potential, independently of the closed-form Jacobian
    xr = x.clone().requires_grad_(True)
    (grad_x,) = torch.autograd.grad(model.potential(xr).sum(), xr)
    assert ((grad_x * model(x)).sum(-1) < 0).all()


def test_batched_equals_per_point():
    model = make_flow(3, "rana")
    x = points(12, 3)
    batched = model(x)
    single = torch.cat([model(x[i : i + 1]) for i in range(len(x))])
    torch.testing.assert_close(batched, single, atol=TOL, rtol=0)
    jac = model.jacobian(x)
    single_jac = torch.cat([model.jacobian(x[i : i + 1]) for i in range(len(x))])
    torch.testing.assert_close(jac, single_jac, atol=TOL, rtol=0)


def test_rana_latent_speed_is_normalised():
    model = make_flow(2, "rana")
    x = points(100, 2)  # cond(J) < 1e4 here; the round trip J (J⁻¹ ẏ) loses ~cond·eps
    y, y_star = model.transform(x), model.transform(model.attractor[None])
    r = (y - y_star).norm(dim=-1)
    y_dot = (model.jacobian(x) @ model(x)[..., None])[..., 0]
    speed = torch.exp(torch.tensor(0.4, dtype=torch.float64))
    expected = speed * r / torch.sqrt(r**2 + model.latent_eps**2)
    torch.testing.assert_close(y_dot.norm(dim=-1), expected, atol=TOL, rtol=0)
    cos = (y_dot * (y - y_star)).sum(-1) / (y_dot.norm(dim=-1) * r)
    torch.testing.assert_close(cos, -torch.ones_like(cos), atol=TOL, rtol=0)


def test_rana_defaults_and_normalisation_in_data_units():
    model = EuclideanizingFlow(2, n_layers=2, n_features=10, variant="rana").double()
    assert model.lengthscale == 0.45
    data = torch.tensor([[10.0, -4.0], [14.0, 0.0], [12.0, -2.0]], dtype=torch.float64)
    settings = prepare(model, TrainSettings(), SimpleNamespace(x=data))  # their optimiser, the box in [-0.5, 0.5]
    assert (settings.loss, settings.lr, settings.grad_clip) == ("smooth_l1", 1e-4, 1.0)
    offset, scale = box_normalisation(data)
    torch.testing.assert_close(model.offset, offset)
    torch.testing.assert_close(model.scale, scale)
    paper = EuclideanizingFlow(2, n_layers=2, n_features=10).double()
    assert prepare(paper, TrainSettings(), SimpleNamespace(x=data)) == TrainSettings()  # the paper's: as given
    xn = (data - model.offset) * model.scale
    assert xn.abs().max() == pytest.approx(0.5)
    model.attractor.copy_(data[2])
    # identity flow: unit latent speed in normalised units, divided by scale in data units
    diff = xn - xn[2]
    expected = -diff / torch.sqrt(diff.square().sum(-1, keepdim=True) + 1e-6) / scale
    torch.testing.assert_close(model(data), expected, atol=TOL, rtol=0)


def test_scale_clamp_keeps_float32_finite():
    model = randomise(EuclideanizingFlow(2, n_layers=10, n_features=50, seed=3), 1, std=1e3)
    x = torch.randn(64, 2, generator=torch.Generator().manual_seed(0)) * 3
    assert torch.isfinite(model.transform(x)).all()
    for layer in model.layers:
        _, state = layer.forward_with_state(x)
        assert (state.exp_s <= torch.exp(torch.tensor(3.0)) * (1 + 1e-6)).all()


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="variant"):
        EuclideanizingFlow(2, variant="nope")
    with pytest.raises(ValueError, match="dim >= 2"):
        EuclideanizingFlow(1)
    model = EuclideanizingFlow(2, n_layers=2, n_features=5)
    with pytest.raises(ValueError, match=r"shape \(B, 2\)"):
        model(torch.zeros(3, 3))
    with pytest.raises(ValueError, match="scale"):
        model.set_normalisation(torch.zeros(2), torch.tensor([1.0, 0.0]))


def test_short_fit_reduces_error():
    """200 Adam steps (paper settings) on a curved, stable 2-D first-order field."""
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    x = (torch.rand(400, 2, generator=gen) * 2 - 1) * 1.5

    def true_phi(p):  # a smooth diffeomorphism: shear by a sine
        return torch.stack([p[:, 0], p[:, 1] + 0.8 * torch.sin(1.5 * p[:, 0])], -1)

    # ẋ = -J*⁻¹ (φ*(x) - φ*(0)) with J* = [[1, 0], [c, 1]], c = 1.2 cos(1.5 x0), φ*(0) = 0
    y = true_phi(x)
    c = 1.2 * torch.cos(1.5 * x[:, 0])
    target = torch.stack([-y[:, 0], c * y[:, 0] - y[:, 1]], -1)

    model = EuclideanizingFlow(2, n_layers=6, n_features=50, seed=0)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2, weight_decay=1e-6)  # the paper's comparison (train=paper)
    with torch.no_grad():
        mse0 = (model(x) - target).square().mean().item()
    for _ in range(200):
        opt.zero_grad()
        loss = (model(x) - target).square().mean()
        loss.backward()
        opt.step()
    with torch.no_grad():
        mse1 = (model(x) - target).square().mean().item()
    assert mse1 < 0.05 * mse0, (mse0, mse1)


def test_field_gradients_match_numerical_differentiation():
    """Training differentiates through the structured solve and the fused cos/sin node."""
    model = EuclideanizingFlow(2, n_layers=3, n_features=8, variant="rana", seed=2).double()
    randomise(model, 3)
    x = points(4, 2).requires_grad_(True)
    assert torch.autograd.gradcheck(model, (x,))
    params = dict(model.named_parameters())

    def field_of(*values):
        return torch.func.functional_call(model, dict(zip(params, values)), (x.detach(),))

    values = tuple(p.detach().clone().requires_grad_(True) for p in params.values())
    assert torch.autograd.gradcheck(field_of, values)
    # the field's own Jacobian under torch.func (vmap rule of the fused node)
    jac = torch.func.vmap(torch.func.jacrev(lambda p: model(p[None])[0]))(x.detach())
    col = torch.stack([torch.autograd.grad(model(x)[:, i].sum(), x)[0] for i in range(2)], 1)
    torch.testing.assert_close(jac, col, atol=TOL, rtol=0)


def test_seed_fixes_the_random_features():
    a, b, c = (EuclideanizingFlow(2, n_layers=3, n_features=10, seed=s) for s in (0, 0, 1))
    wa, wb, wc = (m.layers[2].net.weight for m in (a, b, c))
    assert torch.equal(wa, wb) and not torch.equal(wa, wc)
    assert not torch.equal(a.layers[0].net.weight, a.layers[2].net.weight)
    assert "layers.0.net.weight" in a.state_dict()  # frequencies travel with checkpoints


@pytest.mark.parametrize("variant", ["paper", "rana"])
@pytest.mark.parametrize("dim", [2, 3])
def test_exact_flow_matches_a_fine_rollout_and_reaches_the_attractor(dim, variant):
    """``flow`` (latent closed form mapped back through Φ⁻¹) against RK4 at a step small enough
    to be exact to 1e-8, from random starts; then x(t) → x* (Rana's straight line arrives in
    finite time, r₀/σ plus the ε-smoothed tail)."""
    from geods_cli.dynamics.integrate import rollout

    # output layers at std 0.1: J_Φ well conditioned, so RK4 at dt 0.001 is an exact reference
    # (at make_flow's 0.3 some starts sit where J_Φ is near-singular and |ẋ| ≈ 80)
    model = randomise(make_flow(dim, variant), 3, std=0.1)
    x0 = points(12, dim, seed=11) * 1.2
    dt, steps, every = 0.001, 1500, 250
    ref = rollout(model, x0, dt=dt, steps=steps, method="rk4", record_every=every)
    with torch.no_grad():
        exact = model.flow(x0, ref.t)
    assert exact.shape == ref.x.shape
    torch.testing.assert_close(exact[0], x0, atol=1e-12, rtol=0)
    moved = (ref.x[-1] - x0).norm(dim=-1)
    assert moved.min() > 0.05  # the comparison is about motion, not the start
    # Rana's field turns on the scale ε = 1e-3 at y* (time scale ε/σ < dt): compare before arrival
    r = (model.transform(exact.reshape(-1, dim)) - model.transform(model.attractor[None])).norm(dim=-1)
    away = (r > 0.05).reshape(exact.shape[:2])
    assert away.float().mean() > 0.5
    torch.testing.assert_close(exact[away], ref.x.detach()[away], atol=1e-8, rtol=0)
    late = model.flow(x0, [60.0])[0]
    assert (late - model.attractor).norm(dim=-1).max() < 1e-6


def test_exact_flow_grid_check_has_no_failures_where_euler_blows_up():
    """The grid check's ``method="exact"``: a flow whose layers scale by up to e^{±3} each has
    Jacobian inverses large enough that explicit Euler at a coarse step leaves the data; its exact
    flow reaches x* from every grid start."""
    import numpy as np

    from geods_cli.stability import stability_check

    model = randomise(EuclideanizingFlow(2, n_layers=10, n_features=40, seed=2).double(), 5, std=0.8)
    pts = np.random.default_rng(0).uniform(-1, 1, (50, 2))
    euler = stability_check(model, pts, grid=6, horizon=30.0, dt=0.05, fast=False, method="fixed")
    exact = stability_check(model, pts, grid=6, horizon=30.0, dt=0.05, method="exact")
    assert euler.n_diverged > 0
    assert exact.n_failed == 0 and np.isfinite(exact.settle_time).all()
    from geods_cli.dynamics import FirstOrderDS, SPDMatrix
    from geods_cli.geometry import PsiMLP

    manifold = FirstOrderDS(PsiMLP(2, [8]), SPDMatrix(2, "full", torch.eye(2)), torch.zeros(2)).double()
    with pytest.raises(ValueError, match="closed-form flow"):
        stability_check(manifold, pts, grid=2, horizon=1.0, method="exact")
