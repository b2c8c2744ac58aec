"""Property tests: the closed forms and the MLP jet against the autodiff oracle, on random networks.

Hypothesis draws the chart dimension d, the number of graph components n, the depth, widths and
activation of ψ (or a sum or stack of two networks, or a network plus the flat embedding), the
weight scale, and the states, with |x| up to the order of 40 so that tanh and sigmoid saturate.
Everything is float64 and compared with tolerances relative to the size of the oracle's value.
Examples are derandomised: a run is deterministic.

One exception to the tight tolerances: torch's softplus is exactly z beyond z = 20, while the jet
differentiates log(1 + e^z) (σ(z) and σ(z)(1 − σ(z))). Where a softplus unit passes 20 the jet and
autograd differ by about e^−20 ≈ 2e-9 relative (more in vᵀHv, where autograd's is 0), so those
cases are compared with a slack of 1e4.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from geods_cli.dynamics import FirstOrderDS, GeodesicDS, SecondOrderDS, SPDMatrix
from geods_cli.geometry import (
    ACTIVATIONS,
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
from geods_cli.geometry.closed_form import metric_norm

F64 = torch.float64
PROPERTY = settings(max_examples=40, deadline=None, derandomize=True, database=None)


def _mlp(d, n, hidden, activation, scale, gen):
    net = PsiMLP(d, hidden=hidden, activation=activation, n_out=n).double()
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(scale * torch.randn(p.shape, generator=gen, dtype=F64))
    return net


class Case(NamedTuple):
    emb: object
    x: torch.Tensor
    v: torch.Tensor
    gen: torch.Generator
    slack: float  # 1, or 1e4 where a softplus unit is linear in torch (module docstring)


def _softplus_past_threshold(emb, x) -> bool:
    """Whether a softplus unit of ψ sees a pre-activation above torch's threshold 20 at some x."""
    x = x.detach()
    for net in emb.modules():
        if isinstance(net, PsiMLP) and net.activation == "softplus":
            h = x
            for layer in net.layers[:-1]:
                z = layer(h).detach()
                if float(z.max()) > 20.0:
                    return True
                h = net._sigma(z)
    return False


@st.composite
def cases(draw, compose=True):
    """A :class:`Case`: a random ψ in float64 and a batch of states x, v of shape (B, d).

    ψ is an MLP of depth 0 to 3 (depth 0: affine) or, when ``compose``, possibly the sum of two of
    them, the stack of two (n plus 1 or 2 components), or one plus the flat embedding f ≡ 0."""
    d = draw(st.integers(1, 4))
    n = draw(st.integers(1, 3))
    gen = torch.Generator().manual_seed(draw(st.integers(0, 2**31 - 1)))

    def one(n_out):
        hidden = tuple(draw(st.lists(st.integers(1, 10), min_size=0, max_size=3)))
        activation = draw(st.sampled_from(sorted(ACTIVATIONS)))
        return _mlp(d, n_out, hidden, activation, draw(st.floats(0.2, 2.5)), gen)

    kind = draw(st.sampled_from(["mlp", "sum", "stack", "flat"])) if compose else "mlp"
    if kind == "flat":
        emb = SumEmbedding(FlatEmbedding(d, n), one(n))
    elif kind == "sum":
        emb = SumEmbedding(one(n), one(n))
    elif kind == "stack":
        emb = StackEmbedding(one(n), one(draw(st.integers(1, 2))))
    else:
        emb = one(n)
    b = draw(st.integers(1, 4))
    radius = draw(st.sampled_from([0.1, 1.0, 3.0, 10.0, 40.0]))  # 10, 40: saturated units
    x = radius * torch.randn(b, d, generator=gen, dtype=F64)
    v = draw(st.sampled_from([0.01, 1.0, 10.0])) * torch.randn(b, d, generator=gen, dtype=F64)
    return Case(emb, x, v, gen, 1e4 if _softplus_past_threshold(emb, x) else 1.0)


def _close(actual, expected, rtol):
    """|actual − expected| ≤ rtol · (1 + max |expected|), entrywise."""
    scale = 1.0 + float(expected.detach().abs().max())
    torch.testing.assert_close(actual, expected, rtol=0, atol=rtol * scale)


def _hessian(emb, x):
    """∇²f_a at each point by autograd, shape (B, n, d, d)."""
    return torch.func.vmap(torch.func.hessian(lambda p: emb(p[None])[0]))(x)


@PROPERTY
@given(cases())
def test_jet_is_the_autograd_value_gradient_and_second_derivative(case):
    emb, x, v, _, slack = case
    jet = emb.jet(x, v)
    _close(jet.value, emb(x), rtol=1e-12)
    jac = torch.func.vmap(torch.func.jacrev(lambda p: emb(p[None])[0]))(x)  # (B, n, d)
    _close(jet.grad, jac, rtol=1e-12 * slack)
    _close(jet.hvv, torch.einsum("bnij,bi,bj->bn", _hessian(emb, x), v, v), rtol=1e-11 * slack)
    without_v = emb.jet(x)  # the reverse sweep (one component) or fewer slots: equal up to rounding
    assert without_v.hvv is None
    _close(without_v.value, jet.value, rtol=1e-14)
    _close(without_v.grad, jet.grad, rtol=1e-12 * slack)


@PROPERTY
@given(cases())
def test_metric_inverse_solve_det_and_norm_match_the_oracle(case):
    emb, x, w, _, slack = case
    grad = emb.jet(x).grad
    g_or = oracle.metric(emb, x)
    _close(metric(grad), g_or, rtol=1e-12 * slack)
    _close(metric_det(grad), torch.linalg.det(g_or), rtol=1e-10 * slack)
    # G ⪰ I, so |G⁻¹| ≤ 1 and |G⁻¹w| ≤ |w|; the generic inverse loses cond(G)·ε (cond ≲ 1e6 here)
    _close(inverse_metric(grad), torch.linalg.inv(g_or), rtol=1e-9 * slack)
    _close(solve_metric(grad, w), torch.linalg.solve(g_or, w), rtol=1e-9 * slack)
    _close(metric_norm(grad, w)[..., 0] ** 2, torch.einsum("bi,bij,bj->b", w, g_or, w), rtol=1e-12 * slack)


@PROPERTY
@given(cases())
def test_christoffel_symbols_and_acceleration_match_the_koszul_oracle(case):
    emb, x, v, _, slack = case
    jet = emb.jet(x, v)
    gamma = christoffel_symbols(jet.grad, _hessian(emb, x))
    _close(gamma, oracle.christoffel(emb, x), rtol=1e-9 * slack)
    _close(gamma, gamma.transpose(-1, -2), rtol=1e-12)  # Γ^k_ij = Γ^k_ji (as symmetric as autograd's Hessian)
    _close(christoffel_acceleration(jet.grad, jet.hvv), oracle.christoffel_acceleration(emb, x, v),
           rtol=1e-9 * slack)


def _spd(d, gen):
    a = torch.randn(d, d, generator=gen, dtype=F64)
    return SPDMatrix(d, "full", a @ a.t() + 0.1 * torch.eye(d, dtype=F64)).double()


@PROPERTY
@given(cases(compose=False), st.sampled_from(["riemannian", "euclidean"]))
def test_first_and_second_order_fields_match_the_oracle(case, mode):
    emb, x, v, gen, slack = case
    d = x.shape[1]
    k, dmp = _spd(d, gen), _spd(d, gen)
    att = torch.randn(d, generator=gen, dtype=F64)
    _close(FirstOrderDS(emb, k, att)(x), oracle.first_order_field(emb, k(), x, att), rtol=1e-9 * slack)
    second = SecondOrderDS(emb, k, dmp, att, damping_mode=mode)
    ref = oracle.second_order_field(emb, k(), dmp(), x, v, att, euclidean_damping=(mode == "euclidean"))
    _close(second(x, v), ref, rtol=1e-9 * slack)
    _close(GeodesicDS(emb, att)(x, v), -oracle.christoffel_acceleration(emb, x, v), rtol=1e-9 * slack)
    e = x - att
    lyap = 0.5 * torch.einsum("bi,bij,bj->b", v, oracle.metric(emb, x), v) + 0.5 * torch.einsum(
        "bi,ij,bj->b", e, k(), e)
    _close(second.lyapunov(x, v), lyap, rtol=1e-12 * slack)
    _close(second.energy(x, v), lyap, rtol=1e-12 * slack)
