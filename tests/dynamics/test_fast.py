"""The numpy single-state path equals the torch model."""

import numpy as np
import pytest
import torch

from geods_cli.dynamics import FirstOrderDS, SecondOrderDS, SPDMatrix
from geods_cli.dynamics.fast import NumpyDS
from geods_cli.geometry import PsiMLP


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("activation", ["tanh", "softplus", "sin"])
@pytest.mark.parametrize("mode", ["riemannian", "euclidean"])
def test_numpy_path_equals_torch(d, activation, mode):
    torch.manual_seed(d)
    psi = PsiMLP(d, (16, 16), activation=activation)
    k = SPDMatrix(d, "full", torch.eye(d) * 2.0)
    second = SecondOrderDS(psi, k, SPDMatrix(d, "full", torch.eye(d)), torch.randn(d) * 0.1, damping_mode=mode)
    first = FirstOrderDS(psi, k, second.attractor)
    rng = np.random.default_rng(0)
    fs, ss = NumpyDS.from_model(first), NumpyDS.from_model(second)
    for _ in range(10):
        x, v = rng.normal(size=d), rng.normal(size=d)
        with torch.no_grad():
            ref1 = first(torch.tensor(x[None], dtype=torch.float32)).double().numpy()[0]
            ref2 = second(torch.tensor(x[None], dtype=torch.float32), torch.tensor(v[None], dtype=torch.float32)).double().numpy()[0]
        np.testing.assert_allclose(fs(x), ref1, atol=1e-5, rtol=1e-5)
        np.testing.assert_allclose(ss(x, v), ref2, atol=1e-5, rtol=1e-5)
    second.double()
    first.double()
    fs, ss = NumpyDS.from_model(first), NumpyDS.from_model(second)
    x, v = rng.normal(size=d), rng.normal(size=d)
    with torch.no_grad():
        np.testing.assert_allclose(fs(x), first(torch.tensor(x[None]))[0].numpy(), atol=1e-12, rtol=1e-10)
        np.testing.assert_allclose(ss(x, v), second(torch.tensor(x[None]), torch.tensor(v[None]))[0].numpy(), atol=1e-12, rtol=1e-10)


def test_numpy_kernels_equal_torch_sum_of_psi_and_gaussian():
    """ψ̂ = ψ + η k in the numpy path against autodiff of the same function."""
    torch.manual_seed(0)
    psi = PsiMLP(3, (8, 8)).double()
    second = SecondOrderDS(psi, SPDMatrix(3, "full", torch.eye(3, dtype=torch.float64)),
                           SPDMatrix(3, "full", torch.eye(3, dtype=torch.float64)))
    centre, sigma, eta = np.array([0.1, -0.2, 0.05]), 0.07, 1.3
    fast = NumpyDS.from_model(second).with_kernels([(centre, sigma, eta)])
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = centre + 0.1 * rng.normal(size=3)
        v = rng.normal(size=3)

        def f(p):
            e = p - torch.as_tensor(centre)
            return psi(p[None])[0, 0] + eta * torch.exp(-(e @ e) / (2 * sigma**2))

        xt, vt = torch.tensor(x), torch.tensor(v)
        g = torch.func.grad(f)(xt).detach().numpy()
        h = torch.func.hessian(f)(xt).detach().numpy()
        val, g2, hvv = fast.jet(x, v)
        np.testing.assert_allclose(g2, g, atol=1e-10)
        np.testing.assert_allclose(hvv, v @ h @ v, atol=1e-9)


@pytest.mark.parametrize("mode", ["riemannian", "euclidean"])
def test_numpy_batch_path_equals_torch_and_rolls_out_identically(mode):
    """The batched numpy path (grid stability checks) equals the torch model, also under
    directional dissipation, and a rollout through it matches the torch rollout."""
    from geods_cli.dynamics.deployed import DirectionalDissipation, DirectionalParams, numpy_twin
    from geods_cli.dynamics.integrate import rollout
    from geods_cli.dynamics.modifiers import ExponentialDissipation

    torch.manual_seed(3)
    psi = PsiMLP(2, (16, 16)).double()
    k = SPDMatrix(2, "full", torch.tensor([[2.0, 0.3], [0.3, 1.0]], dtype=torch.float64))
    second = SecondOrderDS(psi, k, SPDMatrix(2, "full", torch.eye(2, dtype=torch.float64)),
                           torch.tensor([0.1, -0.2], dtype=torch.float64), damping_mode=mode).double()
    first = FirstOrderDS(PsiMLP(2, (8,)).double(), k, second.attractor).double()
    dd = DirectionalDissipation(second, first, DirectionalParams(strength=20.0))
    x = torch.randn(50, 2, dtype=torch.float64)
    v = torch.randn(50, 2, dtype=torch.float64)
    with torch.no_grad():
        for model, args in ((first, (x,)), (second, (x, v)), (dd, (x, v))):
            fast = numpy_twin(model)
            assert fast is not None and fast.order == model.order
            np.testing.assert_allclose(fast(*args).numpy(), model(*args).numpy(), atol=1e-12, rtol=1e-10)
    a = rollout(dd, x, dt=0.01, steps=200, method="semi_implicit", record_every=50).x
    b = rollout(numpy_twin(dd), x, dt=0.01, steps=200, method="semi_implicit", record_every=50).x
    np.testing.assert_allclose(b.numpy(), a.numpy(), atol=1e-9)
    assert numpy_twin(ExponentialDissipation(second)) is None  # no batch path: callers fall back to torch


@pytest.mark.parametrize("variant", ["paper", "rana"])
@pytest.mark.parametrize("d", [2, 3])
def test_numpy_flow_equals_torch_and_rolls_out_identically(variant, d):
    """The numpy Euclideanizing Flow (the grid check's fast path) against the torch model: field
    values to 1e-10 away from identity (random output layers, a normalisation, an attractor off the
    origin), and the same Euler rollout."""
    from geods_cli.dynamics.fast import NumpyFlow, TorchFacing, batched
    from geods_cli.dynamics.flows import EuclideanizingFlow
    from geods_cli.dynamics.integrate import rollout

    torch.manual_seed(d)
    flow = EuclideanizingFlow(d, n_layers=4, n_features=32, variant=variant, seed=3,
                              attractor=torch.full((d,), 0.3)).double()
    with torch.no_grad():
        for layer in flow.layers:
            layer.net.output.weight.normal_(0.0, 0.5)
            layer.net.output.bias.normal_(0.0, 0.2)
        if variant == "rana":
            flow.log_speed.fill_(0.4)
    flow.set_normalisation(torch.linspace(-0.2, 0.1, d, dtype=torch.float64), 0.7)
    fast = batched(flow)
    assert isinstance(fast, TorchFacing) and isinstance(fast.field, NumpyFlow)
    x = torch.randn(64, d, dtype=torch.float64)
    with torch.no_grad():
        ref = flow(x)
    assert ref.abs().max() > 0.1  # far from the identity flow's field, so the comparison has teeth
    np.testing.assert_allclose(fast(x).numpy(), ref.numpy(), atol=1e-10, rtol=1e-10)
    np.testing.assert_allclose(NumpyFlow.from_model(flow).transform(x.numpy()), flow.transform(x).detach().numpy(),
                               atol=1e-12)
    # Rana's unit-speed field chatters about x* once there (steps of speed × dt across it), which
    # amplifies rounding: compare its rollouts before they arrive
    steps = 200 if variant == "paper" else 10
    a = rollout(flow, x[:8], dt=0.01, steps=steps).x
    b = rollout(fast, x[:8], dt=0.01, steps=steps).x
    np.testing.assert_allclose(b.numpy(), a.numpy(), atol=1e-9)


def test_kept_gradient_is_the_gradient_at_the_state_asked():
    """ψ and ∇ψ of the last batch are reused only at an equal x: a new x, a copy deformed by kernels
    and a state at rest (vᵀHv = 0) give what a fresh evaluation gives; the kept arrays are read-only."""
    torch.manual_seed(0)
    second = SecondOrderDS(PsiMLP(2, (8, 8)).double(), SPDMatrix(2, "full", torch.eye(2, dtype=torch.float64)),
                           SPDMatrix(2, "full", torch.eye(2, dtype=torch.float64)))
    rng = np.random.default_rng(0)
    x, v = rng.normal(size=(6, 2)), rng.normal(size=(6, 2))
    warm, cold = NumpyDS.from_model(second), lambda: NumpyDS.from_model(second)
    _, g, _ = warm.jet_batch(x, v)
    with pytest.raises(ValueError):
        g[0, 0] = 1.0
    np.testing.assert_array_equal(warm.solve_metric(x, v), cold().solve_metric(x, v))
    y = x + 1e-3
    np.testing.assert_array_equal(warm.jet_batch(y)[1], cold().jet_batch(y)[1])
    np.testing.assert_array_equal(warm.batch(x, np.zeros_like(v)), cold().batch(x, np.zeros_like(v)))
    bumped = warm.with_kernels([(x[0], 0.3, 2.0)])
    np.testing.assert_array_equal(bumped.jet_batch(x)[1], cold().with_kernels([(x[0], 0.3, 2.0)]).jet_batch(x)[1])
    assert not np.allclose(bumped.jet_batch(x)[1], warm.jet_batch(x)[1])
    t = second(torch.as_tensor(x), torch.zeros(6, 2, dtype=torch.float64)).detach().numpy()
    np.testing.assert_allclose(warm.batch(x, np.zeros_like(v)), t, atol=1e-10)
