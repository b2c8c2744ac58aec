"""SPD parameterisations: the log-eigen form, the authors' random start, and how a model config uses them."""

import math

import pytest
import torch

from geods_cli.config import ConfigError, ModelConfig, SPDConfig, TrainConfig, typed
from geods_cli.dynamics.spd import SPDMatrix, random_spd
from geods_cli.models import build_model
from geods_cli.tables.jobs import job_key

F64 = torch.float64


def test_eigen_structure_learns_eigenvalues_and_rotation():
    init = torch.tensor([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 3.0]], dtype=F64)
    m = SPDMatrix(3, "eigen", init).double()
    assert m.raw.numel() == 6  # 3 log-eigenvalues + 3 rotation angles
    torch.testing.assert_close(m(), init, atol=1e-12, rtol=0)
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        m.raw.add_(0.5 * torch.randn(6, generator=g, dtype=F64))
    k = m()
    torch.testing.assert_close(k, k.t(), atol=1e-12, rtol=0)
    # eigenvalues are exactly e^λ whatever the rotation
    torch.testing.assert_close(torch.linalg.eigvalsh(k), torch.sort(torch.exp(m.raw[:3].detach())).values,
                               atol=1e-12, rtol=1e-12)
    # the rotation part moves the eigenvectors: K differs from the unrotated matrix
    unrotated = m.basis @ torch.diag(torch.exp(m.raw[:3].detach())) @ m.basis.t()
    assert (k - unrotated).abs().max() > 1e-3
    # gradients reach every parameter
    (k * torch.arange(9, dtype=F64).reshape(3, 3)).sum().backward()
    assert (m.raw.grad.abs() > 0).all()


def test_eigen_structure_round_trips_through_state_dict():
    a = SPDMatrix(2, "eigen", random_spd(2, 1.0, torch.Generator().manual_seed(3))).double()
    with torch.no_grad():
        a.raw.add_(0.3)
    b = SPDMatrix(2, "eigen", 1.0).double()  # a different basis until loaded
    b.load_state_dict(a.state_dict())
    torch.testing.assert_close(a(), b(), atol=0, rtol=0)


def test_random_spd_is_the_authors_distribution():
    g = torch.Generator().manual_seed(0)
    logs = []
    for _ in range(2000):
        m = random_spd(2, 1.0, g).double()
        torch.testing.assert_close(m, m.t(), atol=1e-12, rtol=0)
        evals = torch.linalg.eigvalsh(m)
        assert 1.0 - 1e-6 <= float(evals[0]) and float(evals[1]) <= math.e * (1 + 1e-6)
        logs += torch.log(evals).tolist()
    # log-eigenvalues uniform on [0, 1]: mean 1/2, variance 1/12
    t = torch.tensor(logs)
    assert abs(float(t.mean()) - 0.5) < 0.02 and abs(float(t.var()) - 1 / 12) < 0.01


def test_random_spd_first_eigenvector_and_scale():
    g = torch.Generator().manual_seed(5)
    u = torch.rand(3, generator=g, dtype=F64)
    v = torch.rand(3, generator=g, dtype=F64)
    m = random_spd(3, 2.0, torch.Generator().manual_seed(5)).double()
    direction = v / v.norm()
    # m v̂ = 2 e^{u_1} v̂: v̂ is an eigenvector with the first drawn eigenvalue
    torch.testing.assert_close(m @ direction, 2.0 * math.exp(float(u[0])) * direction, atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(torch.sort(torch.linalg.eigvalsh(m)).values,
                               torch.sort(2.0 * torch.exp(u)).values, atol=1e-5, rtol=1e-6)
    with pytest.raises(ValueError, match="scale"):
        random_spd(2, 0.0)


def _model(seed, **stiffness):
    torch.manual_seed(seed)
    return build_model(ModelConfig(kind="first_order", stiffness=SPDConfig(**stiffness)), 2, torch.zeros(2))


def test_random_start_is_seeded_and_leaves_psi_as_in_fixed_mode():
    fixed = _model(0)
    a, b, c = _model(0, init_mode="random"), _model(0, init_mode="random"), _model(1, init_mode="random")
    torch.testing.assert_close(a.stiffness(), b.stiffness(), atol=0, rtol=0)
    assert (a.stiffness() - c.stiffness()).abs().max() > 1e-3
    assert (a.stiffness() - fixed.stiffness()).abs().max() > 1e-3
    for p, q in zip(fixed.embedding.parameters(), a.embedding.parameters()):
        torch.testing.assert_close(p, q, atol=0, rtol=0)
    # both parameterisations start from the same draw
    e = _model(0, init_mode="random", structure="eigen")
    torch.testing.assert_close(e.stiffness(), a.stiffness(), atol=1e-6, rtol=1e-6)


@pytest.mark.parametrize("override,match", [
    ({"init_mode": "authors"}, "init_mode"),
    ({"structure": "cholesky"}, "structure"),
    ({"init": -1.0}, "init must be > 0"),
])
def test_bad_spd_settings_are_refused(override, match):
    cfg = {"model": {"kind": "first_order", "stiffness": override}}
    with pytest.raises(ConfigError, match=match):
        typed(TrainConfig, cfg)


def test_job_key_of_the_fixed_start_is_the_key_without_the_field():
    from geods_cli.config import to_dict

    spec = {"train": to_dict(typed(TrainConfig, {})), "stability": None, "evaluate": True,
            "eval": {"dt": 0.01, "horizon": 20.0}, "test_mse": False, "recovery": {}}
    older = json_copy(spec)
    for part in ("stiffness", "damping"):
        del older["train"]["model"][part]["init_mode"]
    assert job_key(spec) == job_key(older)
    randomised = json_copy(spec)
    randomised["train"]["model"]["stiffness"]["init_mode"] = "random"
    assert job_key(randomised) != job_key(spec)


def json_copy(obj):
    import json

    return json.loads(json.dumps(obj))
