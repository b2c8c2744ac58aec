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
