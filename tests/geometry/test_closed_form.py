"""Closed-form geometry against the generic autodiff oracle (float64, random networks)."""

import pytest
import torch

from geods_cli.geometry import (
    FlatEmbedding,
    PsiMLP,
    StackEmbedding,
    SumEmbedding,
    christoffel_acceleration,
    christoffel_symbols,
    inverse_metric,
    metric,
    metric_det,
    solve_metric,
)
from geods_cli.geometry import oracle

CASES = [(2, 1), (3, 1), (2, 2), (3, 2)]


def _random_mlp(d, n, activation="tanh", seed=0, scale=1.5):
    torch.manual_seed(seed)
    net = PsiMLP(d, hidden=(16, 12), activation=activation, n_out=n).double()
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(scale)  # make curvature strong, not near-flat
    return net


def _points(d, b=7, seed=1):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(b, d, generator=g, dtype=torch.float64), torch.randn(b, d, generator=g, dtype=torch.float64)


@pytest.mark.parametrize("d,n", CASES)
@pytest.mark.parametrize("activation", ["tanh", "softplus", "sin", "sigmoid"])
def test_jet_matches_autograd(d, n, activation):
    net = _random_mlp(d, n, activation)
    x, v = _points(d)
    jet = net.jet(x, v)
    torch.testing.assert_close(jet.value, net(x), atol=1e-12, rtol=0)
    jac = torch.func.vmap(torch.func.jacrev(lambda p: net(p[None])[0]))(x)  # (B, n, d)
    torch.testing.assert_close(jet.grad, jac, atol=1e-10, rtol=0)
    hess = torch.func.vmap(torch.func.hessian(lambda p: net(p[None])[0]))(x)  # (B, n, d, d)
    hvv = torch.einsum("bnij,bi,bj->bn", hess, v, v)
    torch.testing.assert_close(jet.hvv, hvv, atol=1e-10, rtol=0)


@pytest.mark.parametrize("hidden", [(8,), (16, 12), (5, 6, 7)])
@pytest.mark.parametrize("activation", ["tanh", "softplus", "sin", "sigmoid"])
def test_reverse_gradient_and_its_backward_match_autograd(hidden, activation):
    """jet(x) of a one-output ψ is the reverse sweep with a hand-written backward: its value and
    gradient equal autograd's, and gradcheck verifies the backward in x and every weight, for the
    gradient alone (the first-order loss) and with the value."""
    from geods_cli.geometry.mlp import _ReverseGradient

    torch.manual_seed(0)
    net = PsiMLP(3, hidden=hidden, activation=activation).double()
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(1.5)
    x = torch.randn(6, 3, dtype=torch.float64, requires_grad=True)
    jet = net.jet(x)
    torch.testing.assert_close(jet.value, net(x), atol=1e-13, rtol=0)
    jac = torch.func.vmap(torch.func.jacrev(lambda p: net(p[None])[0]))(x.detach())
    torch.testing.assert_close(jet.grad, jac, atol=1e-13, rtol=0)
    params = [p for layer in net.layers for p in (layer.weight, layer.bias)]
    both = lambda x, *ps: _ReverseGradient.apply(x, net._sigma, net._deriv, *ps)  # noqa: E731
    assert torch.autograd.gradcheck(both, [x, *params])
    assert torch.autograd.gradcheck(lambda x, *ps: both(x, *ps)[1], [x, *params])
    assert torch.autograd.gradcheck(lambda x, *ps: both(x, *ps)[0], [x, *params])


def test_reverse_gradient_refuses_a_second_derivative():
    """The hand-written backward is differentiable once: asking for more raises, never a wrong value."""
    net = PsiMLP(2, hidden=(4,)).double()
    x = torch.randn(3, 2, dtype=torch.float64, requires_grad=True)
    (g,) = torch.autograd.grad(net.jet(x).grad.sum(), x, create_graph=True)
    with pytest.raises(RuntimeError):
        g.sum().backward()


@pytest.mark.parametrize("d,n", CASES)
def test_metric_inverse_det_match_oracle(d, n):
    net = _random_mlp(d, n)
    x, w = _points(d)
    grad = net.jet(x).grad
    g_or = oracle.metric(net, x)
    torch.testing.assert_close(metric(grad), g_or, atol=1e-10, rtol=0)
    torch.testing.assert_close(metric_det(grad), torch.linalg.det(g_or), atol=1e-10, rtol=1e-12)
    torch.testing.assert_close(inverse_metric(grad), torch.linalg.inv(g_or), atol=1e-10, rtol=0)
    torch.testing.assert_close(solve_metric(grad, w), torch.linalg.solve(g_or, w), atol=1e-10, rtol=0)


@pytest.mark.parametrize("d,n", CASES)
def test_christoffel_matches_koszul_oracle(d, n):
    net = _random_mlp(d, n)
    x, v = _points(d)
    jet = net.jet(x, v)
    gamma_or = oracle.christoffel(net, x)
    torch.testing.assert_close(
        christoffel_acceleration(jet.grad, jet.hvv), oracle.christoffel_acceleration(net, x, v), atol=1e-10, rtol=0
    )
    hess = torch.func.vmap(torch.func.hessian(lambda p: net(p[None])[0]))(x)
    torch.testing.assert_close(christoffel_symbols(jet.grad, hess), gamma_or, atol=1e-10, rtol=0)


@pytest.mark.parametrize("d,n", CASES)
def test_metric_spd_and_gamma_symmetric(d, n):
    net = _random_mlp(d, n, scale=3.0)
    x, _ = _points(d, b=32, seed=4)
    grad = net.jet(x).grad
    evals = torch.linalg.eigvalsh(metric(grad))
    assert (evals >= 1.0 - 1e-12).all()  # G = I + AᵀA ⪰ I
    gamma = oracle.christoffel(net, x)
    torch.testing.assert_close(gamma, gamma.transpose(-1, -2), atol=1e-12, rtol=0)


def test_batched_equals_per_point():
    net = _random_mlp(3, 1)
    x, v = _points(3, b=9)
    batched = net.jet(x, v)
    for i in range(x.shape[0]):
        single = net.jet(x[i : i + 1], v[i : i + 1])
        torch.testing.assert_close(single.grad[0], batched.grad[i], atol=1e-14, rtol=0)
        torch.testing.assert_close(single.hvv[0], batched.hvv[i], atol=1e-14, rtol=0)


def test_nasty_inputs_stay_finite():
    """Huge gradients (steep ψ): Sherman–Morrison stays finite and G⁻¹ still inverts G."""
    net = _random_mlp(2, 1, seed=3)
    with torch.no_grad():
        net.layers[-1].weight.mul_(1e5)
    x, w = _points(2, b=64, seed=5)
    grad = net.jet(x).grad
    assert grad.abs().max() > 1e3
    sol = solve_metric(grad, w)
    assert torch.isfinite(sol).all()
    torch.testing.assert_close((metric(grad) @ sol.unsqueeze(-1)).squeeze(-1), w, atol=1e-4, rtol=1e-6)  # cond(G) ≈ 1e10 here


def test_sum_and_stack_compose():
    a, b = _random_mlp(2, 1, seed=1), _random_mlp(2, 1, seed=2)
    x, v = _points(2)
    s, st = SumEmbedding(a, b), StackEmbedding(a, b)
    torch.testing.assert_close(s.jet(x, v).grad, a.jet(x, v).grad + b.jet(x, v).grad)
    assert st.jet(x, v).grad.shape == (x.shape[0], 2, 2)
    torch.testing.assert_close(
        christoffel_acceleration(st.jet(x, v).grad, st.jet(x, v).hvv), oracle.christoffel_acceleration(st, x, v),
        atol=1e-10, rtol=0,
    )
    flat = FlatEmbedding(2)
    torch.testing.assert_close(metric(flat.jet(x).grad), torch.eye(2, dtype=x.dtype).expand(x.shape[0], 2, 2))
