"""The manifold DS in learned coordinates (geods_cli.dynamics.latent): one equilibrium, a Lyapunov
function along rollouts, far starts that converge, the closed forms against autodiff, the two
special cases (the Euclideanizing Flow, the plain manifold DS) and the command line end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from geods_cli.dynamics import rollout
from geods_cli.dynamics.flows import EuclideanizingFlow
from geods_cli.dynamics.latent import LatentCoordinates, LatentFirstOrderDS, LatentSecondOrderDS
from geods_cli.dynamics.spd import SPDMatrix
from geods_cli.dynamics.systems import Field, FirstOrderDS, ManifoldField, SecondOrderDS
from geods_cli.geometry import oracle
from geods_cli.geometry.mlp import PsiMLP

D = torch.float64


def _coords(dim=2, n_layers=4, n_features=16, scale=0.3, seed=0) -> LatentCoordinates:
    """A coupling chain with random (not identity) output layers."""
    c = LatentCoordinates(dim, n_layers, n_features, 1.5, seed=seed).to(D)
    gen = torch.Generator().manual_seed(seed + 10)
    with torch.no_grad():
        for p in c.parameters():
            p.copy_(scale * torch.randn(p.shape, generator=gen, dtype=D))
    return c


def _spd(dim, seed, scale=1.0) -> SPDMatrix:
    gen = torch.Generator().manual_seed(seed)
    a = torch.randn(dim, dim, generator=gen, dtype=D)
    return SPDMatrix(dim, "full", scale * (a @ a.T / dim + 0.5 * torch.eye(dim, dtype=D))).to(D)


def _first(dim=2, seed=0, attractor=None, **kw) -> LatentFirstOrderDS:
    torch.manual_seed(seed)
    att = torch.tensor([0.4, -0.3, 0.2][:dim], dtype=D) if attractor is None else attractor
    return LatentFirstOrderDS(_coords(dim, seed=seed, **kw), PsiMLP(dim, (8, 8)), _spd(dim, seed), att).to(D)


def _second(dim=2, seed=0, damping_mode="riemannian", **kw) -> LatentSecondOrderDS:
    torch.manual_seed(seed)
    att = torch.tensor([0.4, -0.3, 0.2][:dim], dtype=D)
    return LatentSecondOrderDS(_coords(dim, seed=seed, **kw), PsiMLP(dim, (8, 8)), _spd(dim, seed),
                               _spd(dim, seed + 1), att, damping_mode=damping_mode).to(D)


def test_protocol_is_declared():
    m = _first()
    assert isinstance(m, Field) and not isinstance(m, ManifoldField) and m.order == 1
    s = _second()
    assert isinstance(s, Field) and not isinstance(s, ManifoldField) and s.order == 2


@pytest.mark.parametrize("dim,seed", [(2, 0), (2, 1), (3, 2)])
def test_one_equilibrium_at_the_attractor(dim, seed):
    """The field vanishes at x* and nowhere else: Φ(x*) = 0, J_Φ invertible (det = Π e^s > 0), Φ
    injective (Φ⁻¹Φ = id), and |ẋ| bounded away from 0 on a grid outside a small ball around x*."""
    m = _first(dim, seed)
    x_star = m.attractor.unsqueeze(0)
    assert m.transform(x_star).abs().max() < 1e-14
    assert m(x_star).abs().max() < 1e-14
    axes = [torch.linspace(-3, 3, 41 if dim == 2 else 13, dtype=D)] * dim
    x = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, dim)
    det = torch.linalg.det(m.jacobian(x))
    assert bool((det > 0).all())
    with torch.no_grad():
        assert torch.allclose(m.inverse(m.transform(x)), x, atol=1e-10)
        far = (x - x_star).norm(dim=-1) > 0.05
        speed = m(x).norm(dim=-1)
    assert float(speed[far].min()) > 1e-4
    # the only zero: the latent field -G⁻¹Ky vanishes only at y = 0, and y = 0 only at x*
    with torch.no_grad():
        y = m.transform(x)
    assert float(y[far].norm(dim=-1).min()) > 1e-4


@pytest.mark.parametrize("seed", [0, 1])
def test_lyapunov_never_rises_along_rollouts(seed):
    """V = ½ΦᵀKΦ (first order) and V = ½ẏᵀG_ψẏ + ½yᵀKy (second order) along RK4 rollouts from
    random starts (and random initial velocities)."""
    gen = torch.Generator().manual_seed(100 + seed)
    x0 = 4 * torch.rand(16, 2, generator=gen, dtype=D) - 2
    m = _first(2, seed)
    with torch.no_grad():
        path = rollout(m, x0, dt=0.03, steps=80, method="rk4").x  # (T, B, d)
        v = torch.stack([m.potential(p) for p in path])
    assert bool((v[1:] <= v[:-1] + 1e-12).all())
    assert bool((v[-1] < 0.5 * v[0]).all())
    s = _second(2, seed)
    v0 = torch.randn(16, 2, generator=gen, dtype=D)
    with torch.no_grad():
        out = rollout(s, x0, v0, dt=0.005, steps=100, method="rk4")
        e = torch.stack([s.energy(p, q) for p, q in zip(out.x, out.v)])
    assert bool((e[1:] <= e[:-1] + 1e-9 * e[0]).all())
    assert bool((e[-1] < e[0]).all())


def test_starts_far_beyond_the_data_converge():
    """First order: starts 10× the half-width of a data box [-1, 1]² away from its centre reach x*
    (the grid check's explicit Euler). Second order: from there at rest its energy only falls (RK4 at
    a fine step; at dt ≥ 0.02 the speed it gains falling from that far can blow up an explicit step)."""
    m = _first(2, 0, scale=0.15)
    s = _second(2, 0, scale=0.15)
    angles = torch.linspace(0, 2 * torch.pi, 9, dtype=D)[:-1]
    x0 = 10.0 * torch.stack([angles.cos(), angles.sin()], -1)
    with torch.no_grad():
        out = rollout(m, x0, dt=0.05, steps=600, record_every=600)
        assert float((out.x[-1] - m.attractor).norm(dim=-1).max()) < 1e-3
        out2 = rollout(s, x0, dt=0.005, steps=200, method="rk4", record_every=20)
        e = torch.stack([s.energy(p, q) for p, q in zip(out2.x, out2.v)])
    assert bool(torch.isfinite(e).all()) and bool((e[1:] <= e[:-1] + 1e-9 * e[0]).all())


def _point_jacobian(fn, x: torch.Tensor) -> torch.Tensor:
    return torch.stack([torch.autograd.functional.jacobian(lambda p: fn(p.unsqueeze(0))[0], xi) for xi in x])


def test_closed_forms_match_autodiff():
    torch.manual_seed(5)
    m2 = _second(2, 3)
    m1 = LatentFirstOrderDS(m2.coordinates, m2.embedding, m2.stiffness, m2.attractor).to(D)
    c = m2.coordinates
    x = torch.randn(6, 2, dtype=D)
    v = torch.randn(6, 2, dtype=D)
    phi = lambda p: c(p, m2.attractor).y  # noqa: E731
    jac = _point_jacobian(phi, x)
    assert torch.allclose(c.jacobian(x), jac, atol=1e-12)
    state, jv, jdot_v = c.velocity_jet(x, v)
    assert torch.allclose(jv, (jac @ v.unsqueeze(-1)).squeeze(-1), atol=1e-12)
    # J̇v = d²/dt² Φ(x + t v) at t = 0, by nested autodiff
    t0 = torch.zeros((), dtype=D)
    line = lambda t: phi(x + t * v)  # noqa: E731
    second = torch.autograd.functional.jacobian(
        lambda t: torch.autograd.functional.jacobian(line, t, create_graph=True), t0)
    assert torch.allclose(jdot_v, second, atol=1e-11)
    assert torch.allclose(c.apply_jacobian(state.states, v), jv, atol=1e-12)
    # the fields: J⁻¹ by a generic solve, the y system by the autodiff oracle (G = JᵀJ, Koszul Γ)
    y = phi(x)
    K, Dm = m2.stiffness().detach(), m2.damping().detach()
    zero = torch.zeros(2, dtype=D)
    with torch.no_grad():
        f1 = m1(x)
        f2 = m2(x, v)
    yd1 = oracle.first_order_field(m2.embedding, K, y.detach(), zero)
    assert torch.allclose(f1, torch.linalg.solve(jac, yd1), atol=1e-10)
    ydd = oracle.second_order_field(m2.embedding, K, Dm, y.detach(), jv.detach(), zero)
    assert torch.allclose(f2, torch.linalg.solve(jac, ydd - second.detach()), atol=1e-10)
    # and the motion it defines: d²/dt² Φ(x + t v + ½t² ẍ) = ÿ of the y system
    path = lambda t: phi(x + t * v + 0.5 * t * t * f2)  # noqa: E731
    acc = torch.autograd.functional.jacobian(
        lambda t: torch.autograd.functional.jacobian(path, t, create_graph=True), t0)
    assert torch.allclose(acc, ydd, atol=1e-10)
    # the inverse and the potential
    with torch.no_grad():
        assert torch.allclose(m1.inverse(y), x, atol=1e-12)
        assert torch.allclose(m1.potential(x), 0.5 * ((y @ K) * y).sum(-1), atol=1e-12)


@pytest.mark.parametrize("attractor", [[0.0, 0.0], [0.7, -0.4]])
def test_flat_psi_and_unit_stiffness_is_the_euclideanizing_flow(attractor):
    att = torch.tensor(attractor, dtype=D)
    ef = EuclideanizingFlow(2, n_layers=4, n_features=16, variant="paper", attractor=att).to(D)
    gen = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for p in ef.parameters():
            p.copy_(0.3 * torch.randn(p.shape, generator=gen, dtype=D))
    coords = LatentCoordinates(2, 4, 16, ef.lengthscale).to(D)
    coords.layers.load_state_dict(ef.layers.state_dict())
    psi = PsiMLP(2, (8,)).to(D)
    with torch.no_grad():
        psi.layers[-1].weight.zero_()
        psi.layers[-1].bias.zero_()
    m = LatentFirstOrderDS(coords, psi, SPDMatrix(2, "full", 1.0).to(D), att).to(D)
    x = 3 * torch.randn(50, 2, generator=gen, dtype=D)
    with torch.no_grad():
        assert torch.allclose(m(x), ef(x), atol=1e-12)
        assert torch.allclose(m.potential(x), ef.potential(x), atol=1e-12)
    # the same layers: the same RFF draws from the same seed
    for a, b in zip(coords.layers, ef.layers):
        assert torch.equal(a.net.weight, b.net.weight) and torch.equal(a.net.phase, b.net.phase)


def test_identity_coordinates_are_the_manifold_ds():
    """Φ = x − x*: the first order is FirstOrderDS and the second SecondOrderDS (both damping
    forms), with ψ shifted by x* (ψ_x(x) = ψ(x − x*); the same ψ where x* = 0)."""
    torch.manual_seed(0)
    att = torch.tensor([0.6, -0.2], dtype=D)
    psi = PsiMLP(2, (8, 8)).to(D)
    shifted = PsiMLP(2, (8, 8)).to(D)
    shifted.load_state_dict(psi.state_dict())
    with torch.no_grad():
        shifted.layers[0].bias.sub_(shifted.layers[0].weight @ att)
    K, Dm = _spd(2, 1), _spd(2, 2)
    ident = LatentCoordinates(2, 0).to(D)
    x = 2 * torch.randn(40, 2, dtype=D)
    v = torch.randn(40, 2, dtype=D)
    with torch.no_grad():
        lat = LatentFirstOrderDS(ident, psi, K, att)
        assert torch.allclose(lat(x), FirstOrderDS(shifted, K, att)(x), atol=1e-12)
        at0 = LatentFirstOrderDS(ident, psi, K, torch.zeros(2, dtype=D))
        assert torch.allclose(at0(x), FirstOrderDS(psi, K)(x), atol=1e-12)
        for mode in ("riemannian", "euclidean"):
            lat2 = LatentSecondOrderDS(ident, psi, K, Dm, att, damping_mode=mode)
            ref = SecondOrderDS(shifted, K, Dm, att, damping_mode=mode)
            assert torch.allclose(lat2(x, v), ref(x, v), atol=1e-12)
            assert torch.allclose(lat2.energy(x, v), ref.energy(x, v), atol=1e-12)


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_train_and_evaluate_on_the_command_line(workdir, data_root):
    from geods_cli import runs
    from geods_cli.cli import app

    runner = CliRunner()

    def ok(*args) -> Path:
        res = runner.invoke(app, list(args))
        assert res.exit_code == 0, (res.stdout, res.stderr, res.exception)
        return Path(res.stdout.strip().splitlines()[-1])

    tiny = [f"data.root={data_root}", "dataset=arm2_demo1", "train=fast", "data.n_points=60", "model.psi.hidden=[8]",
            "model.n_layers=2", "model.n_features=16", "train.max_epochs=10"]
    trained = ok("train", "model=latent_first_order", *tiny)
    loaded = runs.load_run(trained)
    assert isinstance(loaded.model, LatentFirstOrderDS)
    ev = ok("evaluate", f"run={trained}", "eval.horizon=1.0", "eval.check_horizon=1.0", "eval.check_grid=3",
            "eval.grid=4")
    em = json.loads((ev / "metrics.json").read_text())
    assert all(em[k] == em[k] for k in ("rmse", "cs", "dtwd"))  # finite, not NaN
    second = ok("train", "model=latent_second_order", *tiny[:-1], "train.max_epochs=3")
    assert isinstance(runs.load_run(second).model, LatentSecondOrderDS)
