"""The CONDOR-style stability-grid counter on systems whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from geods_cli.dynamics.spd import SPDMatrix
from geods_cli.dynamics.systems import Field, FirstOrderDS, SecondOrderDS
from geods_cli.geometry.mlp import PsiMLP
from geods_cli.stability import grid_starts, stability_check


def _flat_psi(dim=2):
    psi = PsiMLP(dim, hidden=(4,), init="near_zero")
    with torch.no_grad():
        for p in psi.parameters():
            p.zero_()  # psi = 0: the manifold is the plane, G = I
    return psi.double()


DATA = np.array([[-3.0, -1.0], [1.0, 2.0], [0.0, 0.0]])  # box [-3, 1] x [-1, 2], extent 4


def test_grid_covers_the_enlarged_box():
    s = grid_starts(np.array([-3.0, -1.0]), np.array([1.0, 2.0]), 5, margin=0.3)
    assert s.shape == (25, 2)
    np.testing.assert_allclose(s.min(0), [-3.0 - 0.6, -1.0 - 0.45])
    np.testing.assert_allclose(s.max(0), [1.0 + 0.6, 2.0 + 0.45])


def test_flat_first_order_all_starts_converge():
    ds = FirstOrderDS(_flat_psi(), SPDMatrix(2, "spherical", 1.0, False), torch.zeros(2)).double()
    res = stability_check(ds, DATA, grid=6, horizon=15.0, dt=0.01)
    assert res.n_starts == 36 and res.n_failed == 0
    assert res.threshold == pytest.approx(0.04)
    assert res.max_final_distance <= 0.95 * 0.04  # taken out on arrival, within 0.95 x the threshold
    full = stability_check(ds, DATA, grid=6, horizon=15.0, dt=0.01, early_exit=False)
    assert full.max_final_distance < 1e-4  # e^-15 times at most ~4.5
    old = stability_check(ds, DATA, grid=6, horizon=15.0, dt=0.01, method="fixed", early_exit=False)
    assert old.max_final_distance < 1e-4


def test_flat_second_order_critically_damped_converges():
    K = SPDMatrix(2, "spherical", 1.0, False)
    D = SPDMatrix(2, "spherical", 2.0, False)
    ds = SecondOrderDS(_flat_psi(), K, D, torch.zeros(2)).double()
    res = stability_check(ds, DATA, grid=5, horizon=20.0, dt=0.01)
    assert res.n_failed == 0


def test_short_horizon_counts_non_convergence():
    ds = FirstOrderDS(_flat_psi(), SPDMatrix(2, "spherical", 1.0, False), torch.zeros(2)).double()
    res = stability_check(ds, DATA, grid=6, horizon=1.0, dt=0.01)  # e^-1: nobody arrives
    assert res.n_failed == 36 - int(np.sum(np.linalg.norm(res.starts, axis=1) * np.exp(-1.0) <= 0.04))
    assert res.n_failed > 30


class _Spurious(Field):  # a hand-made field declares the protocol the checks take
    """xdot = -(x - c): globally stable at c, not at the attractor 0."""

    order = 1
    attractor = torch.zeros(2, dtype=torch.float64)

    def __call__(self, x):
        return -(x - torch.tensor([0.5, 0.0], dtype=x.dtype))


class _Blowup(Field):  # a hand-made field declares the protocol the checks take
    order = 1
    attractor = torch.zeros(2, dtype=torch.float64)

    def __call__(self, x):
        return torch.where(x[:, :1] > 0, torch.full_like(x, float("nan")), -x)


def test_spurious_attractor_and_nan_are_failures():
    res = stability_check(_Spurious(), DATA, grid=4, horizon=15.0)
    assert res.n_failed == res.n_starts == 16
    blow = stability_check(_Blowup(), DATA, grid=4, horizon=15.0)
    n_right = int((blow.starts[:, 0] > 0).sum())
    assert blow.n_failed == n_right > 0 and blow.max_final_distance == np.inf
    assert blow.as_metrics()["stability_failed"] == n_right


def test_spurious_is_stalled_and_nan_is_diverged():
    assert stability_check(_Spurious(), DATA, grid=4, horizon=15.0).n_diverged == 0  # 0.5 < extent 4
    blow = stability_check(_Blowup(), DATA, grid=4, horizon=15.0)
    assert blow.n_diverged == blow.n_failed > 0
    assert blow.as_metrics()["stability_diverged"] == blow.n_diverged


class _Stiff(Field):  # a hand-made field declares the protocol the checks take
    """ẍ = −k x − 2√k ẋ, k = 4e4: semi-implicit Euler at dt = 0.02 is unstable (ω dt = 4 > 2), RK4 is not
    (its stability region reaches |λ dt| ≈ 2.8 on the real axis; λ = −200 gives 4 > 2.8, so take dt = 0.01)."""

    order = 2
    attractor = torch.zeros(2, dtype=torch.float64)

    def __call__(self, x, v):
        return -4e4 * x - 400.0 * v


def test_rk4_option_integrates_a_stiff_system_semi_implicit_euler_cannot():
    for exit_early in (False, True):
        euler = stability_check(_Stiff(), DATA, grid=3, horizon=2.0, dt=0.02, method="fixed", early_exit=exit_early)
        assert euler.n_diverged == euler.n_failed == 9  # no lattice point sits on the attractor
    rk4 = stability_check(_Stiff(), DATA, grid=3, horizon=2.0, dt=0.01, method="rk4")
    assert rk4.n_failed == 0
    adaptive = stability_check(_Stiff(), DATA, grid=3, horizon=2.0, dt=0.02)  # the error control shrinks the step
    assert adaptive.n_failed == 0


@pytest.mark.parametrize("method", ["adaptive", "fixed"])
def test_settle_time_of_a_flat_gradient_flow(method):
    ds = FirstOrderDS(_flat_psi(), SPDMatrix(2, "spherical", 1.0, False), torch.zeros(2)).double()
    res = stability_check(ds, DATA, grid=4, horizon=15.0, dt=0.01, record_every=1, method=method)
    expected = np.log(np.maximum(np.linalg.norm(res.starts, axis=1), 1e-12) / 0.04).clip(min=0)  # |x| = |x0| e^-t
    np.testing.assert_allclose(res.settle_time, expected, atol=0.03)
    assert res.as_metrics()["stability_max_settle_time"] == pytest.approx(expected.max(), abs=0.03)


def test_unknown_method_is_refused():
    ds = FirstOrderDS(_flat_psi(), SPDMatrix(2, "spherical", 1.0, False), torch.zeros(2)).double()
    with pytest.raises(ValueError, match="unknown method"):
        stability_check(ds, DATA, grid=2, horizon=1.0, method="leapfrog")
