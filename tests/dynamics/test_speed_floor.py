"""SpeedFloor: the first-order flow reparametrised in time, never slower than ρ|K(x − x*)|."""

import numpy as np
import pytest
import torch

from geods_cli.dynamics import FirstOrderDS, SecondOrderDS, SPDMatrix
from geods_cli.dynamics.fast import batched
from geods_cli.dynamics.integrate import rollout
from geods_cli.dynamics.modifiers import SpeedFloor
from geods_cli.geometry import PsiMLP


def _cliff(amplitude=2.0, sharpness=10.0):
    """ψ(x) = a tanh(b x₁) with K = I, x* = 0: along x₁ the flow's speed near x* is
    |x₁|/(1 + (ab)²), 401× slower than flat space for ab = 20."""
    psi = PsiMLP(2, (1,)).double()
    with torch.no_grad():
        first, last = psi.layers[0], psi.layers[-1]
        first.weight.copy_(torch.tensor([[sharpness, 0.0]]))
        first.bias.zero_()
        last.weight.copy_(torch.tensor([[amplitude]]))
        last.bias.zero_()
    return FirstOrderDS(psi, SPDMatrix(2, "full", torch.eye(2, dtype=torch.float64)), torch.zeros(2, dtype=torch.float64)).double()


def _random_first(seed=0):
    torch.manual_seed(seed)
    psi = PsiMLP(2, (16, 16))
    with torch.no_grad():
        psi.layers[-1].weight.mul_(30.0)  # steep enough that the floor is active somewhere
    k = SPDMatrix(2, "full", torch.tensor([[2.0, 0.3], [0.3, 1.0]]))
    return FirstOrderDS(psi, k, torch.tensor([0.2, -0.1])).double()


def test_same_direction_faster_only_where_slow():
    base = _random_first()
    floored = SpeedFloor(base, floor=0.2)
    x = torch.randn(2000, 2, dtype=torch.float64) * 2.0
    with torch.no_grad():
        f, out = base(x), floored(x)
        flat = ((x - base.attractor) @ base.stiffness().t()).norm(dim=-1)
    cos = (f * out).sum(-1) / (f.norm(dim=-1) * out.norm(dim=-1))
    assert torch.allclose(cos, torch.ones_like(cos), atol=1e-12)  # same direction field: same orbits
    assert (out.norm(dim=-1) >= 0.2 * flat * (1 - 1e-12)).all()
    fast = f.norm(dim=-1) >= 0.2 * flat
    assert fast.any() and (~fast).any()  # both regimes are exercised
    assert torch.equal(out[fast], f[fast])  # the trained system unchanged where it is fast enough
    with torch.no_grad():  # x* is still the equilibrium
        assert floored(base.attractor[None]).abs().max() == 0.0


def test_lyapunov_decreases_and_the_attractor_is_reached_where_the_gradient_flow_crawls():
    base = _cliff()
    starts = torch.tensor([[0.3, 0.0], [-0.4, 0.2], [0.2, -0.5], [0.05, 0.05]], dtype=torch.float64)
    with torch.no_grad():
        plain = rollout(batched(base), starts, dt=0.02, steps=3000, record_every=10).x  # explicit Euler
        fl = rollout(batched(SpeedFloor(base, floor=0.1)), starts, dt=0.02, steps=3000, record_every=10).x
    phi = 0.5 * (fl**2).sum(-1)  # K = I, x* = 0
    assert (phi[1:] <= phi[:-1] + 1e-15).all()
    d_plain, d_floor = plain[-1].norm(dim=-1), fl[-1].norm(dim=-1)
    assert (d_plain > 0.02).all()  # 60 s: the gradient flow is still creeping along x1 (rate 1/401)
    assert (d_floor < 2e-3).all()  # at >= 0.1 x the flat speed, ~e^-6 of the start


def test_numpy_path_equals_torch():
    floored = SpeedFloor(_random_first(3), floor=0.3)
    fast = batched(floored)
    assert isinstance(fast, SpeedFloor) and fast is not floored
    x = torch.randn(500, 2, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(fast(x).numpy(), floored(x).numpy(), rtol=1e-10, atol=1e-12)


def test_rejects_a_second_order_base_and_a_non_positive_floor():
    psi = PsiMLP(2, (8,))
    k = SPDMatrix(2, "full", torch.eye(2))
    second = SecondOrderDS(psi, k, SPDMatrix(2, "full", torch.eye(2)))
    with pytest.raises(ValueError, match="first-order"):
        SpeedFloor(second)
    with pytest.raises(ValueError, match="positive"):
        SpeedFloor(FirstOrderDS(psi, k), floor=0.0)
