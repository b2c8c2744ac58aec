"""The deployed forms of geods_cli.dynamics.deployed.

Directional dissipation, as printed (added to ẍ), inside the metric (added to the force under
G⁻¹) and with metric unit vectors (ẋ/|ẋ|_G − f₁/|f₁|_G added to ẍ): the oracle of each term, and
what each does to the energy V = ½ẋᵀGẋ + φ. The speed floor: the first-order flow reparametrised
in time, never slower than ρ|K(x − x*)|. Each term is one code for torch models and their numpy closed forms (the robot's control loop).
"""

import copy
from dataclasses import replace

import numpy as np
import pytest
import torch

from geods_cli.dynamics import FirstOrderDS, SecondOrderDS, SPDMatrix
from geods_cli.dynamics.deployed import (PULL_ALLOWANCE, AttractorPull, DirectionalDissipation, DirectionalParams,
                                         PulledToAttractor, SpeedFloor, numpy_twin)
from geods_cli.dynamics.fast import NumpyDS, batched
from geods_cli.dynamics.integrate import rollout
from geods_cli.dynamics.modifiers import ExponentialDissipation
from geods_cli.dynamics.systems import DynamicalSystem
from geods_cli.geometry import PsiMLP
from geods_cli.geometry import closed_form as gm


def _pair(seed=0, steep=8.0):
    """A Theorem-1 second-order system on a steep random ψ and a first-order reference on another ψ."""
    torch.manual_seed(seed)
    psi, psi1 = PsiMLP(2, (16, 16)), PsiMLP(2, (16, 16))
    with torch.no_grad():
        psi.layers[-1].weight.mul_(steep)
    k = SPDMatrix(2, "full", torch.tensor([[2.0, 0.3], [0.3, 1.0]]))
    second = SecondOrderDS(psi, k, SPDMatrix(2, "full", torch.eye(2) * 0.5), torch.tensor([0.1, -0.2])).double()
    first = FirstOrderDS(psi1, SPDMatrix(2, "full", torch.eye(2)), second.attractor).double()
    return second, first


def _dd(base, reference, *args, **kw):
    """DirectionalDissipation(base, reference, DirectionalParams(*args, **kw))."""
    return DirectionalDissipation(base, reference, DirectionalParams(*args, **kw))


def _power(model, x, v):
    """ẋᵀG·term: the term's contribution to V̇."""
    g_term = (model.base.metric(x) @ model.term(x, v).unsqueeze(-1)).squeeze(-1)
    return (v * g_term).sum(-1)


def test_terms_equal_their_oracles():
    second, first = _pair()
    x, v = torch.randn(64, 2, dtype=torch.float64), torch.randn(64, 2, dtype=torch.float64)
    u = v / v.norm(dim=-1, keepdim=True) - (f := first(x)) / f.norm(dim=-1, keepdim=True)
    with torch.no_grad():
        printed = _dd(second, first, 20.0).term(x, v)
        inside = _dd(second, first, 20.0, in_metric=True).term(x, v)
        g_inv = torch.linalg.inv(second.metric(x))  # generic inverse as the oracle of Sherman–Morrison
    torch.testing.assert_close(printed, -20.0 * u, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(inside, -20.0 * (g_inv @ u.unsqueeze(-1)).squeeze(-1), rtol=1e-10, atol=1e-10)


def _g_norm(second, x, v):
    """sqrt(vᵀGv) with the full metric matrix (the oracle of the closed form)."""
    return (v * (second.metric(x) @ v.unsqueeze(-1)).squeeze(-1)).sum(-1, keepdim=True).sqrt()


def test_metric_norm_equals_the_quadratic_form():
    second, _ = _pair(steep=30.0)
    x, v = torch.randn(64, 2, dtype=torch.float64), torch.randn(3, 64, 2, dtype=torch.float64)
    with torch.no_grad():
        stacked = second.metric_norm(x, v)
        assert stacked.shape == (3, 64, 1)
        for k in range(3):
            torch.testing.assert_close(stacked[k], _g_norm(second, x, v[k]), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batched(second).metric_norm(x, v).numpy(), stacked.numpy(), rtol=1e-11)
    grad = torch.randn(10, 3, 4, dtype=torch.float64)  # three graph components: |v|² + |Av|²
    w = torch.randn(10, 4, dtype=torch.float64)
    quad = (w * (gm.metric(grad) @ w.unsqueeze(-1)).squeeze(-1)).sum(-1, keepdim=True).sqrt()
    torch.testing.assert_close(gm.metric_norm(grad, w), quad, rtol=1e-12, atol=1e-12)


def test_metric_unit_term_equals_its_oracle_and_the_printed_one_in_flat_space():
    second, first = _pair(steep=30.0)
    x, v = torch.randn(64, 2, dtype=torch.float64), torch.randn(64, 2, dtype=torch.float64)
    with torch.no_grad():
        f = first(x)
        u = v / _g_norm(second, x, v) - f / _g_norm(second, x, f)
        torch.testing.assert_close(_dd(second, first, 20.0, norm="metric").term(x, v), -20.0 * u,
                                   rtol=1e-10, atol=1e-10)
        flat, _ = _pair(steep=0.0)  # ψ ≡ const: G = I, the two forms coincide
        torch.testing.assert_close(_dd(flat, first, 20.0, norm="metric").term(x, v),
                                   _dd(flat, first, 20.0).term(x, v), rtol=1e-12, atol=1e-12)


def test_inside_the_metric_the_term_dissipates_as_printed_it_can_pump():
    second, first = _pair(steep=30.0)
    x, v = torch.randn(4000, 2, dtype=torch.float64) * 1.5, torch.randn(4000, 2, dtype=torch.float64)
    with torch.no_grad():
        p_in = _power(_dd(second, first, 20.0, in_metric=True), x, v)
        p_out = _power(_dd(second, first, 20.0), x, v)
        bound = -20.0 * (v.norm(dim=-1) - (v * first(x)).sum(-1) / first(x).norm(dim=-1))  # -λ(|v| - vᵀf̂₁)
    torch.testing.assert_close(p_in, bound, rtol=1e-9, atol=1e-9)
    assert (p_in <= 1e-12).all()
    assert (p_out > 1.0).sum() > 100  # where G ≠ I the printed term injects energy
    with torch.no_grad():  # metric unit vectors: -λ(|v|_G - <v, f₁>_G/|f₁|_G) <= 0 (Cauchy–Schwarz in G)
        p_norm = _power(_dd(second, first, 20.0, norm="metric"), x, v)
        f = first(x)
        gf = (second.metric(x) @ f.unsqueeze(-1)).squeeze(-1)
        bound = -20.0 * (_g_norm(second, x, v)[:, 0] - (v * gf).sum(-1) / _g_norm(second, x, f)[:, 0])
    torch.testing.assert_close(p_norm, bound, rtol=1e-9, atol=1e-9)
    assert (p_norm <= 1e-12).all() and (p_norm < -1.0).sum() > 1000


def _energy_along(model, second, x0, v0, dt):
    with torch.no_grad():
        out = rollout(numpy_twin(model), x0, v0, dt=dt, steps=2000, method="rk4")
        x, v = out.x.reshape(-1, 2), out.v.reshape(-1, 2)
        energy = 0.5 * (v * (second.metric(x) @ v.unsqueeze(-1)).squeeze(-1)).sum(-1) + second.potential(x)
    return energy.reshape(out.x.shape[:2]), out.v.norm(dim=-1)


def test_energy_never_increases_along_rollouts_inside_the_metric():
    """V = ½ẋᵀGẋ + φ along RK4 rollouts (Theorem-1 damping, steep ψ). The unit vector ẋ/|ẋ| jumps
    at ẋ = 0, where one step can overshoot through rest (a Coulomb-friction-like term): V may rise
    by one step's velocity jump (≤ 2λ_dir dt) there, and nowhere else."""
    second, first = _pair(seed=2, steep=30.0)
    torch.manual_seed(0)
    x0, v0 = torch.rand(16, 2, dtype=torch.float64) * 3.0 - 1.5, torch.randn(16, 2, dtype=torch.float64)
    dt, lam = 0.002, 20.0
    for form in ("in_metric", "metric_norm", "printed"):
        model = _dd(second, first, lam, in_metric=form == "in_metric",
                    norm="metric" if form == "metric_norm" else "euclidean")
        energy, speed = _energy_along(model, second, x0, v0, dt)
        rises = (energy[1:] > energy[:-1] + 1e-12) & (torch.minimum(speed[1:], speed[:-1]) > 2 * lam * dt)
        if form != "printed":
            assert not rises.any()
            assert (energy <= energy[0] * (1 + 1e-9)).all()
            assert (energy[-1] < 0.05 * energy[0]).sum() >= 12  # and it dissipates
        else:  # the printed form pumps energy in while moving: up to 2.4x the initial energy here
            assert rises.sum() > 1000 and (energy.max(0).values > 1.5 * energy[0]).any()


@pytest.mark.parametrize("in_metric,norm", [(True, "euclidean"), (False, "metric")])
def test_numpy_path_equals_torch(in_metric, norm):
    second, first = _pair(seed=2)
    model = _dd(second, first, 15.0, in_metric=in_metric, norm=norm)
    fast = numpy_twin(model)
    assert (fast.params.in_metric, fast.params.norm) == (in_metric, norm) and fast is not model
    x, v = torch.randn(300, 2, dtype=torch.float64), torch.randn(300, 2, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(fast(x, v).numpy(), model(x, v).numpy(), rtol=1e-9, atol=1e-10)


def test_metric_forms_need_a_manifold_base_and_do_not_combine():
    second, first = _pair()
    with pytest.raises(ValueError, match="manifold base"):
        _dd(ExponentialDissipation(second), first, in_metric=True)
    with pytest.raises(ValueError, match="manifold base"):
        _dd(ExponentialDissipation(second), first, norm="metric")
    with pytest.raises(ValueError, match="no sign"):
        _dd(second, first, in_metric=True, norm="metric")
    with pytest.raises(ValueError, match="'euclidean' or 'metric'"):
        _dd(second, first, norm="riemannian")


def test_energy_cap_removes_the_pumping_above_the_cap_only():
    """Above the cap the printed term's power ⟨ẋ, w⟩_G is clipped to ≤ 0; below cap·(1 − band) the
    term is the printed one; the systems' ``energy`` is ½|ẋ|²_G + ½(x − x*)ᵀK(x − x*)."""
    second, first = _pair(steep=30.0)
    x, v = torch.randn(4000, 2, dtype=torch.float64) * 1.5, torch.randn(4000, 2, dtype=torch.float64)
    printed = _dd(second, first, 20.0)
    cap = 2.0
    capped = _dd(second, first, 20.0, energy_cap=cap, cap_band=0.1)
    with torch.no_grad():
        energy = second.energy(x, v)
        torch.testing.assert_close(energy, 0.5 * _g_norm(second, x, v)[:, 0] ** 2 + second.potential(x))
        torch.testing.assert_close(batched(second).energy(x, v), energy, rtol=1e-11, atol=1e-12)
        p_cap, p_out = _power(capped, x, v), _power(printed, x, v)
        same = capped.term(x, v), printed.term(x, v)
    above, below = energy >= cap, energy <= cap * 0.9
    assert above.sum() > 500 and below.sum() > 500 and (p_out[above] > 1.0).sum() > 50
    assert (p_cap[above] <= 1e-9).all()
    torch.testing.assert_close(same[0][below], same[1][below], rtol=0, atol=0)
    assert (p_cap <= torch.maximum(p_out, torch.zeros_like(p_out)) + 1e-9).all()  # never adds power


@pytest.fixture(scope="module")
def pumped():
    """16 starts on a steep ψ, V along the printed form's RK4 rollouts from them, and a level 1.2× the
    start energy of the start it pumps most (to 2.4× its start): below that level, at least 3 starts."""
    second, first = _pair(seed=2, steep=30.0)
    torch.manual_seed(0)
    x0, v0 = torch.rand(16, 2, dtype=torch.float64) * 3.0 - 1.5, torch.randn(16, 2, dtype=torch.float64)
    free, _ = _energy_along(_dd(second, first, 20.0), second, x0, v0, 0.002)
    j = int((free.max(0).values / free[0]).argmax())
    level = 1.2 * float(free[0, j])
    assert free[:, j].max() > 2.0 * free[0, j] and (free[0] < level).sum() >= 3
    return second, first, x0, v0, free, level


def test_energy_cap_bounds_the_energy_along_rollouts(pumped):
    """With the cap at that level, every start below the cap stays below it (up to the integrator's
    error)."""
    second, first, x0, v0, free, cap = pumped
    below = free[0] < cap
    energy, _ = _energy_along(_dd(second, first, 20.0, energy_cap=cap), second, x0, v0, 0.002)
    assert energy[:, below].max() <= cap * 1.01
    assert (energy[-1] < 0.05 * energy[0]).sum() >= 12


def test_energy_floor_removes_the_pumping_below_the_floor_only():
    """Below the floor the term's power is clipped to ≤ 0 as above the cap; between
    floor·(1 + band) and cap·(1 − band) it is the capped term unchanged."""
    second, first = _pair(steep=30.0)
    x, v = torch.randn(4000, 2, dtype=torch.float64) * 1.5, torch.randn(4000, 2, dtype=torch.float64)
    cap, floor = 20.0, 2.0
    capped = _dd(second, first, 20.0, energy_cap=cap)
    both = _dd(second, first, 20.0, energy_cap=cap, energy_floor=floor)
    with torch.no_grad():
        energy = second.energy(x, v)
        p_both, p_cap = _power(both, x, v), _power(capped, x, v)
        w_both, w_cap = both.term(x, v), capped.term(x, v)
    low, mid = energy <= floor, (energy >= floor * 1.1) & (energy <= cap * 0.9)
    assert low.sum() > 200 and mid.sum() > 500 and (p_cap[low] > 1.0).sum() > 20   # the cap alone pumps there
    assert (p_both[low] <= 1e-9).all()
    torch.testing.assert_close(w_both[mid], w_cap[mid], rtol=0, atol=0)
    assert (p_both <= torch.maximum(p_cap, torch.zeros_like(p_cap)) + 1e-9).all()


def test_energy_floor_is_a_region_of_attraction_along_rollouts(pumped):
    """Starts whose V lies below the floor: the printed term lifts one of them above it (the fixture);
    with the floor V never rises above it (up to the integrator's error) and all reach x*."""
    second, first, x0, v0, free, floor = pumped
    below = free[0] < floor
    assert (free[:, below].max(0).values > floor).any()                  # the printed term pumps one out
    dt, lam = 0.002, 20.0
    kept, speed = _energy_along(_dd(second, first, lam, energy_floor=floor), second,
                                x0[below], v0[below], dt)
    assert kept.max() <= floor * 1.01
    moving = torch.minimum(speed[1:], speed[:-1]) > 2 * lam * dt        # (through rest a step may jump: see above)
    assert not ((kept[1:] > kept[:-1] + 1e-12) & moving).any()          # non-increasing while moving
    assert (kept[-1] < 0.05 * kept[0]).all()


def test_energy_cap_numpy_path_equals_torch_and_bad_caps_are_refused():
    second, first = _pair(seed=2)
    model = _dd(second, first, 15.0, energy_cap=0.5, cap_band=0.2)
    fast = numpy_twin(model)
    assert (fast.params.energy_cap, fast.params.cap_band) == (0.5, 0.2)
    x, v = torch.randn(300, 2, dtype=torch.float64), torch.randn(300, 2, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(fast(x, v).numpy(), model(x, v).numpy(), rtol=1e-9, atol=1e-10)
    assert model.rebuild(second).params.energy_cap == 0.5
    floored = _dd(second, first, 15.0, energy_cap=0.5, cap_band=0.2, energy_floor=0.3)
    assert numpy_twin(floored).params.energy_floor == 0.3 and floored.rebuild(second).params.energy_floor == 0.3
    x, v = torch.cat([x, second.attractor + 0.05 * x]), torch.cat([v, 0.1 * v])   # and states of low energy
    with torch.no_grad():
        np.testing.assert_allclose(numpy_twin(floored)(x, v).numpy(), floored(x, v).numpy(), rtol=1e-9, atol=1e-10)
        assert not torch.equal(floored(x, v), model(x, v))
    for kw, msg in (({"energy_cap": 0.0}, "positive"), ({"energy_cap": 1.0, "cap_band": 0.0}, "cap_band"),
                    ({"energy_cap": -1.0}, "positive"), ({"energy_floor": 0.0}, "energy_floor must be positive"),
                    ({"energy_cap": 1.0, "energy_floor": 0.9}, "below energy_cap")):
        with pytest.raises(ValueError, match=msg):
            _dd(second, first, **kw)
    with pytest.raises(ValueError, match="manifold base"):
        _dd(ExponentialDissipation(second), first, energy_cap=1.0)
    with pytest.raises(ValueError, match="manifold base"):
        _dd(ExponentialDissipation(second), first, energy_floor=1.0)


def _opposed_flat_pair():
    """Flat second- and first-order systems (G = I) with stiffnesses of condition 100 rotated by ±30°:
    their pulls at rest disagree by more than 90° on part of the plane."""
    def flat():
        psi = PsiMLP(2, (8,))
        with torch.no_grad():
            psi.layers[-1].weight.zero_()
        return psi

    def k(deg):
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        r = torch.tensor([[c, -s], [s, c]], dtype=torch.float32)
        return SPDMatrix(2, "full", r @ torch.diag(torch.tensor([100.0, 1.0])) @ r.T)

    second = SecondOrderDS(flat(), k(30), SPDMatrix(2, "full", torch.eye(2) * 4.0), torch.zeros(2)).double()
    return second, FirstOrderDS(flat(), k(-30), torch.zeros(2)).double()


def test_stiction_of_the_printed_term_and_the_speed_scale_that_removes_it():
    """Where |f(x, 0) + λ f₁/|f₁|| ≤ λ a state at rest is held by the friction −λẋ/|ẋ| (it only creeps
    out at a speed ∝ dt under semi-implicit Euler); with a speed scale ε the term at rest is the
    bare push λ f₁/|f₁| and the start leaves at a speed that does not depend on the step."""
    second, first = _opposed_flat_pair()
    lam = 20.0
    g = torch.stack(torch.meshgrid(torch.linspace(-2, 2, 41), torch.linspace(-2, 2, 41), indexing="xy"), -1)
    g = g.reshape(-1, 2).double()
    with torch.no_grad():
        f1 = first(g)
        rest = (second(g, torch.zeros_like(g)) + lam * f1 / f1.norm(dim=-1, keepdim=True)).norm(dim=-1)
    x0 = g[rest <= 0.9 * lam]  # well inside the stiction set
    assert len(x0) >= 4

    def moved(model, dt, t=0.5):
        out = rollout(model, x0, dt=dt, steps=int(round(t / dt)), method="semi_implicit", record_every=int(round(t / dt)))
        return (out.x[-1] - x0).norm(dim=-1)

    printed = _dd(second, first, lam)
    coarse, fine = moved(printed, 0.01), moved(printed, 0.0025)
    assert (coarse > 3.0 * fine).all()  # creep ∝ dt: the exact (Filippov) flow stays at rest
    smooth = _dd(second, first, lam, speed_scale=0.5)
    a, b = moved(smooth, 0.01), moved(smooth, 0.0025)
    assert (b > 0.15).all() and (b > 5.0 * fine).all()
    torch.testing.assert_close(a, b, rtol=0.05, atol=0.0)  # the system's motion, not the integrator's
    with torch.no_grad():  # at rest: the push alone; fast motion: the printed term up to O(ε²/|ẋ|²)
        zero = torch.zeros_like(x0)
        torch.testing.assert_close(smooth.term(x0, zero), lam * first(x0) / first(x0).norm(dim=-1, keepdim=True))
        v = torch.randn(len(x0), 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * 50.0
        gap = (smooth.term(x0, v) - printed.term(x0, v)).norm(dim=-1)
        assert (gap <= lam * 0.5 ** 2 / (2 * v.norm(dim=-1) ** 2) * 1.001).all()  # λ(1 − |v|/sqrt(|v|² + ε²))
    final = rollout(smooth, x0, dt=0.005, steps=8000, method="semi_implicit", record_every=8000).x[-1]
    assert final.norm(dim=-1).max() < 1e-3  # and it reaches x*


@pytest.mark.parametrize("in_metric,norm", [(False, "euclidean"), (True, "euclidean"), (False, "metric")])
def test_speed_scale_in_every_form_numpy_equals_torch_and_bad_scales_are_refused(in_metric, norm):
    second, first = _pair(seed=2, steep=8.0)
    model = _dd(second, first, 15.0, in_metric=in_metric, norm=norm, speed_scale=0.3)
    fast = numpy_twin(model)
    assert fast.params.speed_scale == 0.3 and model.rebuild(second).params.speed_scale == 0.3
    x, v = torch.randn(300, 2, dtype=torch.float64), torch.randn(300, 2, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(fast(x, v).numpy(), model(x, v).numpy(), rtol=1e-9, atol=1e-10)
        n = second.metric_norm(x, v) if norm == "metric" else v.norm(dim=-1, keepdim=True)
        u = v / torch.sqrt(n ** 2 + 0.09)
        f = first(x)
        nf = second.metric_norm(x, f) if norm == "metric" else f.norm(dim=-1, keepdim=True)
        u = u - f / nf
        if in_metric:
            u = (torch.linalg.inv(second.metric(x)) @ u.unsqueeze(-1)).squeeze(-1)
        torch.testing.assert_close(model.term(x, v), -15.0 * u, rtol=1e-10, atol=1e-10)
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="speed_scale"):
            _dd(second, first, speed_scale=bad)


def test_stuck_at_rest_is_the_filippov_condition_of_each_form():
    lam = 20.0
    flat2, flat1 = _opposed_flat_pair()
    g = torch.stack(torch.meshgrid(torch.linspace(-2, 2, 41), torch.linspace(-2, 2, 41), indexing="xy"), -1)
    g = g.reshape(-1, 2).double()
    with torch.no_grad():
        f = flat1(g)
        held = (flat2(g, torch.zeros_like(g)) + lam * f / f.norm(dim=-1, keepdim=True)).norm(dim=-1) <= lam
    printed = _dd(flat2, flat1, lam)
    assert held.sum() >= 4 and torch.equal(printed.stuck_at_rest(g), held)
    assert torch.equal(_dd(flat2, flat1, lam, in_metric=True).stuck_at_rest(g), held)  # G = I
    assert not _dd(flat2, flat1, lam, speed_scale=0.1).stuck_at_rest(g).any()
    # the same stiffnesses on a steep ψ, against oracles: inside G⁻¹ the force at rest is G(−G⁻¹K x̃) = −K x̃,
    # so the held set is the flat one whatever ψ; metric lengths by the full quadratic form
    torch.manual_seed(3)
    psi = PsiMLP(2, (16, 16))
    with torch.no_grad():
        psi.layers[-1].weight.mul_(20.0)
    second = SecondOrderDS(psi, copy.deepcopy(flat2.stiffness), copy.deepcopy(flat2.damping), torch.zeros(2)).double()
    first = flat1
    x = g
    with torch.no_grad():
        f1 = first(x)
        force = second(x, torch.zeros_like(x)) + lam * f1 / _g_norm(second, x, f1)
        metric = _g_norm(second, x, force)[:, 0] <= lam
        steep = (second(x, torch.zeros_like(x)) + lam * f1 / f1.norm(dim=-1, keepdim=True)).norm(dim=-1) <= lam
    got_in = _dd(second, first, lam, in_metric=True).stuck_at_rest(x)
    got_m = _dd(second, first, lam, norm="metric").stuck_at_rest(x)
    assert metric.sum() >= 4 and not torch.equal(steep, held)  # the steep ψ moves the printed form's set
    assert torch.equal(_dd(second, first, lam).stuck_at_rest(x), steep)
    assert (got_in != held).sum() <= 2 and (got_m != metric).sum() <= 2  # (rounding at |F| = λ)


class _Linear1(DynamicalSystem):
    """ẋ = −A(x − x*): a stable first-order reference (A's eigenvalues have positive real parts)
    that descends neither φ = ½|x − x*|²_K nor any other quadratic of K."""

    order = 1

    def __init__(self, a: torch.Tensor):
        super().__init__(2, torch.zeros(2, dtype=torch.float64))
        self.register_buffer("a", a)

    def forward(self, x, v=None):
        return -(x - self.attractor) @ self.a.T


def _balanced_pair(lam=20.0):
    """A flat second order with K = diag(1, 100), a linear reference whose push λf₁/|f₁| exactly
    balances the pull −K x at a state at rest x_e ≠ x* (f₁ ∥ +K x along an eigenvector of K⁻¹A with
    a negative eigenvalue, at |K x_e| = λ), and x_e."""
    psi = PsiMLP(2, (8,))
    with torch.no_grad():
        psi.layers[-1].weight.zero_()
    k = torch.diag(torch.tensor([1.0, 100.0]))
    second = SecondOrderDS(psi, SPDMatrix(2, "full", k), SPDMatrix(2, "full", torch.eye(2) * 4.0), torch.zeros(2)).double()
    a = torch.tensor([[-1.0, -5.0], [5.0, 3.0]], dtype=torch.float64)
    with torch.no_grad():
        k = second.stiffness()  # (as parameterised)
    mu, vec = torch.linalg.eig(torch.linalg.solve(k, a))
    assert (mu.real < 0).all() and (mu.imag == 0).all()
    e = vec[:, 0].real
    e = e if (-(a @ e)) @ (k @ e) > 0 else -e
    return second, _Linear1(a), e * lam / (k @ e).norm()


def _plain_and_gated(lam, in_metric, norm, **gate):
    """The balanced pair, its x_e, and directional dissipation over it without and with a gate."""
    second, first, xe = _balanced_pair(lam)
    plain = _dd(second, first, lam, in_metric=in_metric, norm=norm, speed_scale=0.3)
    gated = _dd(second, first, lam, in_metric=in_metric, norm=norm, speed_scale=0.3, **gate)
    return second, first, xe, plain, gated


@pytest.mark.parametrize("in_metric,norm", [(False, "euclidean"), (False, "metric"), (True, "euclidean")])
def test_gate_at_rest_leaves_x_star_the_only_equilibrium(in_metric, norm):
    lam = 20.0
    second, first, xe, plain, gated = _plain_and_gated(lam, in_metric, norm, gate_at_rest=0.1)
    zero = torch.zeros(1, 2, dtype=torch.float64)
    with torch.no_grad():
        assert plain(xe[None], zero).norm() < 1e-9            # a spurious equilibrium of the plain term (G = I)
        k = second.stiffness()
        g = torch.stack(torch.meshgrid(torch.linspace(-3, 3, 61), torch.linspace(-0.5, 0.5, 61), indexing="xy"), -1)
        x = torch.cat([g.reshape(-1, 2).double(), xe[None] * torch.linspace(0.5, 1.5, 41, dtype=torch.float64)[:, None]])
        x = x[x.norm(dim=-1) > 1e-6]
        rest = torch.zeros_like(x)
        down_plain, down = ((plain(x, rest) * (x @ k)).sum(-1), (gated(x, rest) * (x @ k)).sum(-1))
        assert (down_plain >= 0).any() and (down < 0).all()  # gated: every state at rest accelerates downhill in φ
        # the gate only acts at rest where the push could be balanced, and fades with speed
        f = first(x)
        push = f / (second.metric_norm(x, f) if norm == "metric" else f.norm(dim=-1, keepdim=True))
        beyond = plain._rest_force(x, push).norm(dim=-1) > 1.1 * lam   # out of the gate's reach
        assert beyond.sum() >= 100 and (~beyond).sum() >= 100
        torch.testing.assert_close(gated(x[beyond], rest[beyond]), plain(x[beyond], rest[beyond]), rtol=0, atol=1e-12)
        fast = torch.randn(len(x), 2, dtype=torch.float64)
        fast = fast / fast.norm(dim=-1, keepdim=True) * 0.3   # |ẋ| = ε = 10 ε_g: weight 1/101
        assert ((gated(x, fast) - plain(x, fast)).norm(dim=-1) <= lam / 101 * 1.0001).all()
    # from next to x_e the plain term stays there (a stable equilibrium); gated, the state creeps out
    # downhill at a speed that grows with the gate's (printed form: 0.1 ε takes ≈ 200 s to x*, 0.3 ε ≈ 100 s, ε 60 s)
    faster = DirectionalDissipation(second, first, replace(gated.params, gate_at_rest=1.0))
    _held_then_freed(plain, faster, xe, printed=not in_metric and norm == "euclidean")


def _held_then_freed(plain, gated, xe, printed):
    """From next to the spurious equilibrium x_e the plain term (printed form) stays there; gated, the
    state reaches x* within 60 s."""
    start = xe[None] + torch.tensor([[1e-3, 0.0]], dtype=torch.float64)
    end_plain, end = (rollout(m, start, dt=0.005, steps=12000, method="semi_implicit", record_every=12000).x[-1]
                      for m in (plain, gated))
    if printed:
        assert (end_plain - xe).norm() < 1e-3
    assert end.norm() < 0.05 * xe.norm()


def test_gate_at_rest_numpy_equals_torch_and_bad_gates_are_refused():
    second, first = _opposed_flat_pair()   # (batched needs trained-model types: no linear reference)
    torch.manual_seed(0)
    with torch.no_grad():
        second.embedding.layers[-1].weight.normal_()   # not flat
    model = _dd(second, first, 20.0, speed_scale=0.3, gate_at_rest=0.2)
    fast = numpy_twin(model)
    assert fast.params.gate_at_rest == 0.2 and model.rebuild(second).params.gate_at_rest == 0.2
    x = 4.0 * torch.rand(400, 2, dtype=torch.float64) - 2.0
    v = 0.02 * torch.randn(400, 2, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(fast(x, v).numpy(), model(x, v).numpy(), rtol=1e-9, atol=1e-10)
        assert (model(x, v) - _dd(second, first, 20.0, speed_scale=0.3)(x, v)).abs().max() > 1.0
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="gate_at_rest"):
            _dd(second, first, speed_scale=0.3, gate_at_rest=bad)
    with pytest.raises(ValueError, match="needs a speed_scale"):
        _dd(second, first, gate_at_rest=0.1)


@pytest.mark.parametrize("in_metric,norm", [(False, "euclidean"), (False, "metric"), (True, "euclidean")])
def test_pull_gate_leaves_x_star_the_only_equilibrium_and_keeps_the_push(in_metric, norm):
    lam = 20.0
    second, first, xe, plain, gated = _plain_and_gated(lam, in_metric, norm, gate_at_rest=0.3, gate_mode="pull")
    zero = torch.zeros(1, 2, dtype=torch.float64)
    with torch.no_grad():
        assert plain(xe[None], zero).norm() < 1e-9            # the plain term's spurious equilibrium
        g = torch.stack(torch.meshgrid(torch.linspace(-3, 3, 61), torch.linspace(-0.5, 0.5, 61), indexing="xy"), -1)
        x = torch.cat([g.reshape(-1, 2).double(), xe[None] * torch.linspace(0.5, 1.5, 41, dtype=torch.float64)[:, None]])
        x = x[x.norm(dim=-1) > 1e-6]
        rest = torch.zeros_like(x)
        f1 = first(x)
        along_plain, along = (plain(x, rest) * f1).sum(-1), (gated(x, rest) * f1).sum(-1)
        assert (along_plain <= 0).any() and (along > 0).all()  # gated: every state at rest accelerates along f₁
        # only the pull's opposition to f₁ beyond half the push's own acceleration along f₁ goes, and only
        # near rest: elsewhere nothing changes
        pull = second(x, rest)
        unit = f1 / f1.norm(dim=-1, keepdim=True)
        push = f1 / (second.metric_norm(x, f1) if norm == "metric" else f1.norm(dim=-1, keepdim=True))
        drive = lam * (second.solve_metric(x, push) if in_metric else push)
        excess = ((pull * unit).sum(-1, keepdim=True) + PULL_ALLOWANCE * (drive * unit).sum(-1, keepdim=True)).clamp_max(0)
        acts = excess[:, 0] < 0
        assert acts.sum() >= 100 and (~acts).sum() >= 100
        torch.testing.assert_close(gated(x[~acts], rest[~acts]), plain(x[~acts], rest[~acts]), rtol=0, atol=1e-12)
        torch.testing.assert_close(gated(x[acts], rest[acts]) - plain(x[acts], rest[acts]), -(excess * unit)[acts],
                                   rtol=1e-10, atol=1e-10)
        # at rest the gated acceleration along f̂₁ is at least (1 − allowance) × the push's
        assert (along[:, None] / f1.norm(dim=-1, keepdim=True) >=
                (1 - PULL_ALLOWANCE) * (drive * unit).sum(-1, keepdim=True) - 1e-9).all()
        fast = torch.randn(len(x), 2, dtype=torch.float64)
        fast = fast / fast.norm(dim=-1, keepdim=True) * 0.9   # |ẋ| = 10 ε_g: weight 1/101
        bound = excess.norm(dim=-1) / 101 * 1.0001 + 1e-12
        assert ((gated(x, fast) - plain(x, fast)).norm(dim=-1) <= bound).all()
    _held_then_freed(plain, gated, xe, printed=not in_metric and norm == "euclidean")


def test_pull_gate_numpy_equals_torch_rebuilds_and_bad_modes_are_refused():
    second, first = _opposed_flat_pair()
    torch.manual_seed(0)
    with torch.no_grad():
        second.embedding.layers[-1].weight.normal_()   # not flat
    model = _dd(second, first, 20.0, speed_scale=0.3, gate_at_rest=0.3, gate_mode="pull")
    fast = numpy_twin(model)
    assert fast.params.gate_mode == "pull" and model.rebuild(second).params.gate_mode == "pull"
    x = 4.0 * torch.rand(400, 2, dtype=torch.float64) - 2.0
    v = 0.02 * torch.randn(400, 2, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(fast(x, v).numpy(), model(x, v).numpy(), rtol=1e-9, atol=1e-10)
        push = _dd(second, first, 20.0, speed_scale=0.3, gate_at_rest=0.3)
        assert (model(x, v) - push(x, v)).abs().max() > 1e-3
    with pytest.raises(ValueError, match="gate_mode"):
        _dd(second, first, speed_scale=0.3, gate_at_rest=0.3, gate_mode="both")


def test_descent_budget_bounds_the_power_by_the_reference_descent():
    """With a descent budget κ the term's power ⟨ẋ, w⟩_G is at most κ × (−∇φ₁·ẋ), φ₁ the reference's
    potential: where the capped term is within that budget it is unchanged, elsewhere cut to it
    exactly (moving uphill in φ₁ it brakes: negative power)."""
    second, first = _pair(steep=30.0)
    x, v = torch.randn(4000, 2, dtype=torch.float64) * 1.5, torch.randn(4000, 2, dtype=torch.float64)
    kappa = 20.0
    capped = _dd(second, first, 20.0, energy_cap=20.0)
    budget = _dd(second, first, 20.0, energy_cap=20.0, descent_budget=kappa)
    with torch.no_grad():
        p_cap, p_bud = _power(capped, x, v), _power(budget, x, v)
        w_cap, w_bud = capped.term(x, v), budget.term(x, v)
        allowed = -kappa * ((x - first.attractor) @ first.stiffness() * v).sum(-1)
    within = p_cap <= allowed
    assert within.sum() > 500 and (~within).sum() > 200
    assert (allowed[~within] < 0).sum() > 100 and (allowed[~within] > 0).sum() > 50   # brakes, and pumping cut
    torch.testing.assert_close(w_bud[within], w_cap[within], rtol=0, atol=0)
    torch.testing.assert_close(p_bud[~within], allowed[~within], rtol=1e-9, atol=1e-9)
    # the cut is along ẋ only
    cut = w_cap - w_bud
    assert (cut[:, 0] * v[:, 1] - cut[:, 1] * v[:, 0]).abs().max() < 1e-9


def test_descent_budget_makes_v_plus_kappa_phi1_a_lyapunov_function(pumped):
    """Along RK4 rollouts from the fixture's starts, W = V + κφ₁ rises under the capped term (it pumps
    a start to 2.4× its energy) and never rises with the budget, up to one step's jump through rest
    (the projection, like the printed unit vector, switches at ẋ = 0); every start reaches x*."""
    second, first, x0, v0, free, cap = pumped
    dt, lam, kappa = 0.002, 20.0, 0.5

    def lyapunov(model):
        with torch.no_grad():
            out = rollout(numpy_twin(model), x0, v0, dt=dt, steps=2000, method="rk4")
            x, v = out.x.reshape(-1, 2), out.v.reshape(-1, 2)
            w = second.energy(x, v) + kappa * first.potential(x)
        return w.reshape(out.x.shape[:2]), out.v.norm(dim=-1), out.x

    w_free, _, _ = lyapunov(_dd(second, first, lam))
    assert (w_free.max(0).values > 1.5 * w_free[0]).any()
    w, speed, x = lyapunov(_dd(second, first, lam, descent_budget=kappa))
    moving = torch.minimum(speed[1:], speed[:-1]) > 2 * lam * dt
    assert not ((w[1:] > w[:-1] + 1e-9 * w[0]) & moving).any()
    assert (w.max(0).values <= w[0] * 1.001).all()
    assert ((x[-1] - second.attractor).norm(dim=-1) < 0.05).all()


def test_descent_budget_numpy_path_equals_torch_and_bad_budgets_are_refused():
    second, first = _pair(seed=2)
    model = _dd(second, first, 15.0, energy_cap=0.5, descent_budget=20.0, speed_scale=0.1,
                gate_at_rest=1.0, gate_mode="pull")
    fast = numpy_twin(model)
    assert fast.params.descent_budget == 20.0 and model.rebuild(second).params.descent_budget == 20.0
    x, v = torch.randn(300, 2, dtype=torch.float64), torch.randn(300, 2, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(fast(x, v).numpy(), model(x, v).numpy(), rtol=1e-9, atol=1e-10)
        assert not torch.equal(model(x, v), _dd(second, first, 15.0, energy_cap=0.5, speed_scale=0.1,
                                                gate_at_rest=1.0, gate_mode="pull")(x, v))
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="descent_budget must be positive"):
            _dd(second, first, descent_budget=bad)
    elsewhere = FirstOrderDS(first.embedding, first.stiffness, second.attractor + 1.0).double()
    with pytest.raises(ValueError, match="share their attractor"):
        _dd(second, elsewhere, descent_budget=1.0)
    with pytest.raises(ValueError, match="manifold base"):
        _dd(ExponentialDissipation(second), first, descent_budget=1.0)


# --------------------------------------------------------------------------------------------
# speed floor
# --------------------------------------------------------------------------------------------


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


def test_speed_floor_same_direction_faster_only_where_slow():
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


def test_speed_floor_lyapunov_decreases_and_the_attractor_is_reached_where_the_gradient_flow_crawls():
    base = _cliff()
    starts = torch.tensor([[0.3, 0.0], [-0.4, 0.2], [0.2, -0.5], [0.05, 0.05]], dtype=torch.float64)
    with torch.no_grad():
        plain = rollout(numpy_twin(base), starts, dt=0.02, steps=3000, record_every=10).x  # explicit Euler
        fl = rollout(numpy_twin(SpeedFloor(base, floor=0.1)), starts, dt=0.02, steps=3000, record_every=10).x
    phi = 0.5 * (fl**2).sum(-1)  # K = I, x* = 0
    assert (phi[1:] <= phi[:-1] + 1e-15).all()
    d_plain, d_floor = plain[-1].norm(dim=-1), fl[-1].norm(dim=-1)
    assert (d_plain > 0.02).all()  # 60 s: the gradient flow is still creeping along x1 (rate 1/401)
    assert (d_floor < 2e-3).all()  # at >= 0.1 x the flat speed, ~e^-6 of the start


def test_speed_floor_numpy_path_equals_torch():
    floored = SpeedFloor(_random_first(3), floor=0.3)
    fast = numpy_twin(floored)
    assert isinstance(fast, SpeedFloor) and fast is not floored
    x = torch.randn(500, 2, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(fast(x).numpy(), floored(x).numpy(), rtol=1e-10, atol=1e-12)


def test_speed_floor_rejects_a_second_order_base_and_a_non_positive_floor():
    psi = PsiMLP(2, (8,))
    k = SPDMatrix(2, "full", torch.eye(2))
    second = SecondOrderDS(psi, k, SPDMatrix(2, "full", torch.eye(2)))
    with pytest.raises(ValueError, match="first-order"):
        SpeedFloor(second, 0.02)
    with pytest.raises(ValueError, match="positive"):
        SpeedFloor(FirstOrderDS(psi, k), floor=0.0)


# --------------------------------------------------------------------------------------------
# the single-state numpy twins (the robot's control loop)
# --------------------------------------------------------------------------------------------


def _states(n: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 2, dtype=torch.float64, generator=g)
    v = torch.randn(n, 2, dtype=torch.float64, generator=g) * torch.logspace(-3, 0, n, dtype=torch.float64)[:, None]
    return x, v


@pytest.mark.parametrize("params", [
    DirectionalParams(15.0, eps=0.05, reference_eps=1e-12),                       # the robot's printed term
    DirectionalParams(20.0, speed_scale=0.1, gate_at_rest=1.0, gate_mode="pull"),  # the default deployment's
    DirectionalParams(20.0, speed_scale=0.1, gate_at_rest=1.0, gate_mode="push", in_metric=True),
    DirectionalParams(20.0, norm="metric", energy_cap=2.0, energy_floor=0.2, descent_budget=0.5),
], ids=["printed", "pull-gate", "push-gate-in-metric", "metric-cap-floor-budget"])
def test_directional_term_is_one_code_for_torch_and_numpy(params):
    """DirectionalDissipation around NumpyDS fields (numpy arrays, the robot's control loop) equals
    the same term around the torch models, at one state and for a batch, for every option."""
    second, first = _pair(seed=4)
    torch_dd = DirectionalDissipation(second, first, params)
    numpy_dd = DirectionalDissipation(NumpyDS.from_model(second), NumpyDS.from_model(first), params)
    assert numpy_dd.order == 2
    x, v = _states(20, 0)
    with torch.no_grad():
        ref = torch_dd(x, v).numpy()
        held = torch_dd.stuck_at_rest(x).numpy()
    batch = numpy_dd(x.numpy(), v.numpy())
    assert isinstance(batch, np.ndarray)
    np.testing.assert_allclose(batch, ref, rtol=1e-10, atol=1e-10)
    single = np.stack([numpy_dd(xi, vi) for xi, vi in zip(x.numpy(), v.numpy())])
    np.testing.assert_allclose(single, ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(numpy_dd.stuck_at_rest(x.numpy()), held)
    assert not np.allclose(batch, NumpyDS.from_model(second)(x.numpy(), v.numpy()))  # the term acts


def test_attractor_pull_is_one_code_for_torch_and_numpy():
    """PulledToAttractor adds the fading linear pull, the same around a NumpyDS (arrays) as around
    the torch model, and nothing at x*."""
    first = _random_first(5)
    fast = NumpyDS.from_model(first)
    params = AttractorPull(weight=2.0, tau=3.0)
    pulled = PulledToAttractor(fast, params)
    assert pulled.order == 1
    x = np.array([0.4, -0.7])
    e = x - fast.attractor
    np.testing.assert_allclose(pulled(x), fast(x) - 2.0 * np.exp(-3.0 * float(e @ e)) * e, rtol=1e-14)
    np.testing.assert_array_equal(pulled(fast.attractor), fast(fast.attractor))
    xs, _ = _states(30, 1)
    with torch.no_grad():
        ref = PulledToAttractor(first, params)(xs).numpy()
    np.testing.assert_allclose(pulled(xs.numpy()), ref, rtol=1e-10, atol=1e-14)


def test_speed_floor_is_one_code_for_torch_and_numpy():
    """SpeedFloor on a NumpyDS field (arrays, one state or a batch) equals SpeedFloor on the torch
    model, where the floor acts
    and where it does not (a large and a small ρ), and refuses a second order or a bad floor."""
    first = _random_first(6)
    x = torch.randn(30, 2, dtype=torch.float64) * torch.logspace(-3, 1, 30, dtype=torch.float64)[:, None]
    for rho in (0.02, 5.0):
        with torch.no_grad():
            ref = SpeedFloor(first, rho)(x).numpy()
        twin = SpeedFloor(NumpyDS.from_model(first), rho)
        got = np.stack([twin(xi) for xi in x.numpy()])
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(twin(x.numpy()), ref, rtol=1e-10, atol=1e-14)
    fast = NumpyDS.from_model(first)
    assert not np.allclose(SpeedFloor(fast, 5.0)(x[0].numpy()), fast(x[0].numpy()))  # the floor acts
    second, _ = _pair(seed=4)
    with pytest.raises(ValueError, match="first-order"):
        SpeedFloor(NumpyDS.from_model(second), 0.02)
    with pytest.raises(ValueError, match="positive"):
        SpeedFloor(fast, 0.0)
