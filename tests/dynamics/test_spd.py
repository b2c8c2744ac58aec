"""SPD parameterisations: the log-eigen form, the authors' random start, and how a model config uses them."""

import math

import pytest
import torch

from geods_cli.config import ConfigError, FirstOrderConfig, ModelConfig, SPDConfig, TrainConfig, typed
from geods_cli.dynamics.spd import SPDMatrix, random_spd
from geods_cli.models import build_model
from geods_cli.tables.jobspec import job_key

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
    return build_model(FirstOrderConfig(stiffness=SPDConfig(**stiffness)), 2, torch.zeros(2))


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
    ({"init": -1.0}, r"model.stiffness.init = -1.0 is out of range \(must be > 0\)"),
])
def test_bad_spd_settings_are_refused(override, match):
    cfg = {"model": {"kind": "first_order", "stiffness": override}}
    with pytest.raises(ConfigError, match=match):
        typed(TrainConfig, cfg)


def test_job_key_tells_a_random_start_from_the_fixed_one():
    from geods_cli.config import to_dict

    spec = {"train": to_dict(typed(TrainConfig, {})), "stability": None, "evaluate": True,
            "eval": {"dt": 0.01, "horizon": 20.0}, "test_mse": False, "recovery": {}}
    randomised = json_copy(spec)
    randomised["train"]["model"]["stiffness"]["init_mode"] = "random"
    assert job_key(randomised) != job_key(spec)


def json_copy(obj):
    import json

    return json.loads(json.dumps(obj))


def _rot(a: float) -> torch.Tensor:
    return torch.tensor([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]], dtype=F64)


def _climbing_demos(n_starts: int = 6, steps: int = 300):
    """Positions (x* = 0) and velocities of ẋ = −M K₁ x from a ring of starts: a gradient flow of
    φ₁ = ½xᵀK₁x in the metric M⁻¹ (K₁, M anisotropic, their axes 0.8 rad apart), so it descends φ₁
    everywhere and climbs ½|x|² on part of its length. Also returns K₁."""
    k1 = _rot(0.4) @ torch.diag(torch.tensor([0.2, 5.0], dtype=F64)) @ _rot(0.4).t()
    a = _rot(-0.4) @ torch.diag(torch.tensor([5.0, 0.2], dtype=F64)) @ _rot(-0.4).t() @ k1
    dt = 0.1 / float(torch.linalg.eigvals(a).real.max())
    angles = torch.linspace(0, 2 * math.pi, n_starts + 1, dtype=F64)[:-1]
    x = torch.stack([torch.cos(angles), torch.sin(angles)], -1)
    xs, vs = [], []
    for _ in range(steps):
        v = -x @ a.t()
        xs.append(x), vs.append(v)
        x = x + dt * v
    return torch.cat(xs), torch.cat(vs), k1


def _climbing(x, v, k):
    return float(((v * (x @ k)).sum(-1) > 0).double().mean())


def test_descent_spd_finds_a_potential_the_demonstrations_descend():
    """Demonstrations that climb ½|x|² (K = I) on part of their length and descend some φ₁: the
    descent fit finds an SPD K (det K = scale^d) they descend almost everywhere; demonstrations of
    a flat isotropic flow, which descend ½|x|² already, keep K ≈ I."""
    from geods_cli.dynamics.spd import descent_spd

    x, v, k1 = _climbing_demos()
    assert _climbing(x, v, torch.eye(2, dtype=F64)) > 0.05 and _climbing(x, v, k1) == 0
    k = descent_spd(x, v, scale=2.0)
    torch.testing.assert_close(k, k.t(), atol=1e-12, rtol=0)
    assert float(torch.linalg.eigvalsh(k).min()) > 0
    assert abs(float(torch.linalg.det(k)) - 4.0) < 1e-9
    assert _climbing(x, v, k) < 0.01
    x1 = torch.cat([x[:6] * 0.99**i for i in range(300)])  # ẋ = −x from the same ring
    torch.testing.assert_close(descent_spd(x1, -x1), torch.eye(2, dtype=F64), atol=0.02, rtol=0)
    torch.testing.assert_close(descent_spd(x1, 0 * x1, scale=3.0), 3 * torch.eye(2, dtype=F64), atol=0, rtol=0)


def test_descent_start_sets_k_and_a_critical_d_and_leaves_psi():
    from geods_cli.dynamics.spd import descent_spd, spd_sqrt
    from geods_cli.models import descent_start

    x, v, _ = _climbing_demos()
    cfg = typed(ModelConfig, {"kind": "second_order", "psi": {"hidden": [8]}, "stiffness": {"init_mode": "descent"}})
    torch.manual_seed(0)
    model = build_model(cfg, 2, torch.zeros(2)).double()
    psi = [p.detach().clone() for p in model.embedding.parameters()]
    descent_start(model, x, v, cfg.stiffness, cfg.damping)
    torch.testing.assert_close(model.stiffness(), descent_spd(x, v), atol=1e-10, rtol=0)
    torch.testing.assert_close(model.damping(), 2 * spd_sqrt(model.stiffness().detach()), atol=1e-10, rtol=0)
    for p, q in zip(psi, model.embedding.parameters()):
        torch.testing.assert_close(p, q, atol=0, rtol=0)
    with pytest.raises(ConfigError, match="stiffness only"):
        typed(TrainConfig, {"model": {"kind": "second_order", "damping": {"init_mode": "descent"}}})


def test_training_with_the_descent_start_begins_from_descent_spd(tmp_path):
    """``geods train model.stiffness.init_mode=descent`` (through run_train, on a CSV dataset of
    demonstrations that climb ½|x̃|²): after one epoch at a negligible learning rate K is the
    descent fit of the run's own training data, away from I."""
    from geods_cli import runs
    from geods_cli.data import stack
    from geods_cli.dynamics.spd import descent_spd
    from geods_cli.tables.experiment import compose_train
    from geods_cli.tasks import run_train

    k1 = _rot(0.4) @ torch.diag(torch.tensor([0.2, 5.0], dtype=F64)) @ _rot(0.4).t()
    a = _rot(-0.4) @ torch.diag(torch.tensor([5.0, 0.2], dtype=F64)) @ _rot(-0.4).t() @ k1
    t = torch.linspace(0, 200, 4001, dtype=F64)
    folder = tmp_path / "climbing"
    folder.mkdir()
    for i, ang in enumerate(torch.linspace(0.3, 5.5, 6, dtype=F64)):
        x0 = torch.stack([torch.cos(ang), torch.sin(ang)])
        x = torch.stack([torch.linalg.matrix_exp(-a * ti) @ x0 for ti in t])
        v = -x @ a.t()
        rows = ["t,x1,x2,v1,v2"] + [f"{ti:.6f},{p[0]:.12g},{p[1]:.12g},{q[0]:.12g},{q[1]:.12g}" for ti, p, q in zip(t, x, v)]
        (folder / f"demo{i}.csv").write_text("\n".join(rows) + "\n")
    cfg = compose_train(["model=first_order", "model.stiffness.init_mode=descent", f"dataset={folder}",
                         "data.n_points=200", "model.psi.hidden=[8]", "train.max_epochs=1", "train.lr=1e-12",
                         f"run_dir={tmp_path / 'run'}"])
    loaded = runs.load_run(run_train(cfg, progress=False))
    x, v, _ = stack(loaded.train)
    want = descent_spd(torch.as_tensor(x) - torch.as_tensor(loaded.attractor, dtype=F64), torch.as_tensor(v))
    assert (want - torch.eye(2, dtype=F64)).abs().max() > 0.1  # the fit moved K: the check has teeth
    torch.testing.assert_close(loaded.model.stiffness().detach(), want, atol=1e-6, rtol=0)
