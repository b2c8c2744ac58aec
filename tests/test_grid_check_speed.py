"""The fast grid check (adaptive steps, arrived starts out of the batch) against references: the
same verdicts as an independent fine fixed-step integration to the full horizon, on untrained and
tiny trained systems of both orders and their deployed forms; an arrival it declares is never
left later; the Lyapunov functions its arrivals rest on do not rise along the fields."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from geods_cli.dynamics.deployed import DirectionalDissipation, DirectionalParams, SpeedFloor
from geods_cli.dynamics.spd import SPDMatrix
from geods_cli.dynamics.systems import FirstOrderDS, SecondOrderDS
from geods_cli.geometry.mlp import PsiMLP
from geods_cli.stability import ARRIVAL_RADIUS, arrival_certificate, stability_check

DATA = np.array([[-3.0, -1.0], [1.0, 2.0], [0.0, 0.0]])  # box [-3, 1] x [-1, 2], extent 4


def _psi(seed: int, gain: float = 1.5) -> PsiMLP:
    torch.manual_seed(seed)
    psi = PsiMLP(2, hidden=(16, 16))
    with torch.no_grad():
        for p in psi.parameters():
            p.mul_(gain)  # a curved manifold: slow valleys, where a coarse step is wrong
    return psi.double()


def _first(seed=0, k=1.0):
    return FirstOrderDS(_psi(seed), SPDMatrix(2, "full", torch.tensor([[k, 0.3], [0.3, 0.6 * k]])),
                        torch.zeros(2)).double().eval()


def _second(seed=1):
    K = SPDMatrix(2, "full", torch.tensor([[2.0, 0.2], [0.2, 1.0]]))
    D = SPDMatrix(2, "full", torch.tensor([[2.0, 0.0], [0.0, 1.5]]))
    return SecondOrderDS(_psi(seed), K, D, torch.zeros(2)).double().eval()


def _directional(seed=1):
    params = DirectionalParams(strength=2.0, energy_cap=5.0, descent_budget=1.0, speed_scale=0.05,
                               gate_at_rest=1.0, gate_mode="pull")
    return DirectionalDissipation(_second(seed), _first(seed + 10), params).double().eval()


def _reference(system, **kw):
    """RK4 at a fine step, every start to the horizon (no arrival rule)."""
    return stability_check(system, DATA, method="rk4", early_exit=False, **kw)


SYSTEMS = {
    # name: (system, a horizon by which about half the grid has arrived, the reference's step)
    "first order": (_first, 7.3, 0.01),
    "first order, speed floor": (lambda: SpeedFloor(_first(), 0.02).double(), 7.3, 0.01),
    "second order": (_second, 4.7, 0.005),
    "second order, directional": (_directional, 3.3, 0.0025),
}


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_verdicts_equal_the_fine_step_reference(name):
    make, horizon, dt = SYSTEMS[name]
    system = make()
    assert arrival_certificate(system, 1.0) is not None  # the arrivals are taken out early
    new = stability_check(system, DATA, grid=5, horizon=horizon, dt=0.01)
    ref = _reference(system, grid=5, horizon=horizon, dt=dt, record_every=int(round(0.01 / dt)) * 10)
    assert 0 < ref.n_failed < ref.n_starts, "a horizon that splits the grid makes the comparison count"
    np.testing.assert_array_equal(new.failed, ref.failed)
    assert new.n_diverged == ref.n_diverged
    ok = ~ref.failed
    np.testing.assert_allclose(new.settle_time[ok], ref.settle_time[ok], atol=0.11)  # one record step
    # still running at the horizon: the same final states
    running = ref.failed
    np.testing.assert_allclose(new.final[running], ref.final[running], atol=1e-2 * new.threshold)


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_an_arrival_is_never_left(name):
    """Every start taken out as arrived stays within the threshold for the rest of the horizon when
    it is rolled on (the same integrator without the arrival rule), and the verdicts agree."""
    make, horizon, _ = SYSTEMS[name]
    system = make()
    kw = dict(grid=5, horizon=2 * horizon, dt=0.01, record_every=1)
    fast = stability_check(system, DATA, **kw)
    full = stability_check(system, DATA, early_exit=False, **kw)
    np.testing.assert_array_equal(fast.failed, full.failed)
    stopped = ~np.isfinite(fast.paths).all(-1)  # (T, S): past an arrival
    assert stopped[-1].sum() == (~fast.failed).sum() > 0  # every arrival left the batch before the horizon
    dist = np.linalg.norm(full.paths, axis=-1)
    assert (dist[stopped] <= fast.threshold).all()
    # the arrival states are within 0.95 x the threshold; the recorded part matches the full run
    arrived = stopped[-1]
    assert (np.linalg.norm(fast.final[arrived], axis=-1) <= ARRIVAL_RADIUS * fast.threshold).all()
    np.testing.assert_allclose(fast.paths[~stopped], full.paths[~stopped], atol=1e-9)


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_the_arrival_function_does_not_rise(name):
    """L(x(t)) is non-increasing along the field (its time derivative by autograd at random
    states): what makes {L ≤ c} a set no path leaves."""
    system = SYSTEMS[name][0]()
    cert = arrival_certificate(system, 1.0)
    g = torch.Generator().manual_seed(3)
    x = (4 * torch.rand(400, 2, generator=g, dtype=torch.float64) - 2).requires_grad_(True)
    if system.order == 1:
        L = torch.as_tensor(cert.function(x.detach().numpy(), None))
        # φ = ½x̃ᵀKx̃: dφ/dt = (Kx̃)·f
        K = (system.base if isinstance(system, SpeedFloor) else system).stiffness().detach()
        with torch.no_grad():
            rate = ((x @ K) * system(x)).sum(-1)
        np.testing.assert_allclose(L.numpy(), 0.5 * ((x @ K) * x).sum(-1).detach().numpy(), rtol=1e-12)
    else:
        v = (torch.randn(400, 2, generator=g, dtype=torch.float64) * 0.5).requires_grad_(True)
        base = system.base if isinstance(system, DirectionalDissipation) else system
        W = base.energy(x, v)
        if isinstance(system, DirectionalDissipation):
            W = W + system.params.descent_budget * system.reference.potential(x)
        np.testing.assert_allclose(cert.function(x.detach().numpy(), v.detach().numpy()), W.detach().numpy(),
                                   rtol=1e-12)
        gx, gv = torch.autograd.grad(W.sum(), (x, v))
        with torch.no_grad():
            rate = (gx * v).sum(-1) + (gv * system(x, v)).sum(-1)
    assert (rate <= 1e-9 * (1 + rate.abs().max())).all()


def test_the_level_set_lies_inside_the_ball():
    """{L ≤ c} ⊂ {|x − x*| ≤ r}: the smallest L on the circle of radius r is at least c."""
    for name, (make, _, _) in SYSTEMS.items():
        system = make()
        cert = arrival_certificate(system, 0.3)
        a = np.linspace(0, 2 * np.pi, 721)
        ring = 0.3 * np.stack([np.cos(a), np.sin(a)], -1)
        L = cert.function(ring, None if system.order == 1 else np.zeros_like(ring))
        assert L.min() >= cert.level * (1 - 1e-12), name


def test_no_certificate_runs_to_the_horizon():
    """Systems without a known Lyapunov function (euclidean damping) keep every start to the horizon."""
    K = SPDMatrix(2, "spherical", 1.0, False)
    D = SPDMatrix(2, "spherical", 2.0, False)
    ds = SecondOrderDS(_psi(0, 0.0), K, D, torch.zeros(2), damping_mode="euclidean").double()
    assert arrival_certificate(ds, 1.0) is None
    res = stability_check(ds, DATA, grid=4, horizon=20.0)
    assert res.n_failed == 0 and np.isfinite(res.paths).all()


# --------------------------------------------------------------------------- tiny trained runs


@pytest.fixture(scope="module")
def trained(data_root, tmp_path_factory):
    """A tiny first-order and second-order run on arm2_demo1, with their deployed forms."""
    from geods_cli import runs
    from geods_cli.config import DeploySpec
    from geods_cli.deployment import deploy
    from geods_cli.tables.experiment import compose_train
    from geods_cli.tasks import run_train

    root = tmp_path_factory.mktemp("grid_runs")
    out = {}
    for model in ("first_order", "second_order"):
        cfg = compose_train([f"model={model}", "train=fast", "train.max_epochs=40", "data.n_points=100",
                             "model.psi.hidden=[16,16]", f"data.root={data_root}", f"run_dir={root / model}"])
        loaded = runs.load_run(run_train(cfg, progress=False))
        out[model] = (loaded, loaded.model)
        deployed = deploy(loaded, DeploySpec())
        assert deployed.deployed, deployed.form
        out[model + " deployed"] = (loaded, deployed.system)
    return out


@pytest.mark.parametrize("name", ["first_order", "first_order deployed", "second_order", "second_order deployed"])
def test_trained_verdicts_equal_the_reference(trained, name):
    loaded, system = trained[name]
    pts = np.concatenate([t.x for t in (*loaded.train.trajectories, *loaded.test.trajectories)])
    kw = dict(grid=5, tol=0.01)
    new = stability_check(system, pts, horizon=30.0, dt=0.01, **kw)
    ref = stability_check(system, pts, method="rk4", early_exit=False, horizon=30.0, dt=0.0025, record_every=40, **kw)
    np.testing.assert_array_equal(new.failed, ref.failed)
    assert new.n_diverged == ref.n_diverged


def test_a_start_the_error_control_cannot_finish_is_handed_to_the_fixed_step_and_said():
    """Coulomb friction (ẍ = −x − sign(ẋ)) chatters at ẋ = 0: the adaptive steps collapse, the loop
    runs out of steps and the fixed step finishes those starts; ``fixed_from`` says when, and is
    inf for a smooth field and for the fixed-step method."""

    from geods_cli.dynamics.systems import Field

    class Friction(Field):
        order, dim = 2, 1
        attractor = torch.zeros(1, dtype=torch.float64)

        def __call__(self, x, v):
            return -x - torch.sign(v)

    pts = np.array([[-3.0], [3.0]])
    rough = stability_check(Friction(), pts, grid=4, horizon=10.0, dt=0.01, early_exit=False)
    assert np.isfinite(rough.fixed_from).any() and (rough.fixed_from[np.isfinite(rough.fixed_from)] < 10.0).all()
    fixed = stability_check(Friction(), pts, grid=4, horizon=10.0, dt=0.01, method="fixed", early_exit=False)
    assert np.isinf(fixed.fixed_from).all()
    smooth = stability_check(_first(), np.array([[-1.0, -1.0], [1.0, 1.0]]), grid=3, horizon=20.0, dt=0.01)
    assert np.isinf(smooth.fixed_from).all()
