"""The evaluation's rollouts: sampled every dt, integrated in ``substeps`` steps per sample."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from geods_cli.dynamics.systems import Field
from geods_cli.evaluation import check_substeps, streamlines


class Linear(Field):  # a hand-made field declares the protocol the integrators take
    """ẋ = −a x (order 1), or ẍ = −a x − 2√a ẋ (order 2, critically damped)."""

    def __init__(self, a: float, order: int = 1):
        self.a, self.order = a, order

    def __call__(self, x, v=None):
        return -self.a * x if self.order == 1 else -self.a * x - 2.0 * np.sqrt(self.a) * v


def test_substeps_keep_the_sampling_and_converge_to_the_exact_path():
    starts = np.array([[1.0, -2.0]])
    dt, horizon = 0.1, 2.0
    t = np.arange(int(round(horizon / dt)) + 1) * dt
    exact = starts[0] * np.exp(-t)[:, None]
    errs = []
    for k in (1, 2, 8):
        paths = streamlines(Linear(1.0), starts, dt, horizon, substeps=k)
        assert paths.shape == (len(t), 1, 2)  # one sample per dt whatever k
        errs.append(np.abs(paths[:, 0] - exact).max())
    assert errs[0] > 1.8 * errs[1] > 3.2 * errs[2]  # explicit Euler: first order in the step
    # one sub-step is the authors' integrator unchanged
    x, ref = torch.tensor(starts), []
    for _ in t:
        ref.append(x.numpy().copy())
        x = x + dt * Linear(1.0)(x)
    np.testing.assert_allclose(streamlines(Linear(1.0), starts, dt, horizon)[:, 0], np.concatenate(ref), rtol=0, atol=1e-15)


def test_substeps_tame_a_step_that_blows_up():
    # semi-implicit Euler on a stiff critically damped oscillator: unstable at dt 0.1, fine in 10 steps
    starts = np.array([[1.0, 1.0]])
    coarse = streamlines(Linear(400.0, order=2), starts, 0.1, 10.0)
    fine = streamlines(Linear(400.0, order=2), starts, 0.1, 10.0, substeps=10)
    assert not np.all(np.abs(coarse[-1]) < 1.0)
    assert np.all(np.isfinite(fine)) and np.abs(fine[-1]).max() < 1e-6


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2x"])
def test_bad_substeps_refused(bad):
    with pytest.raises(ValueError, match="whole number >= 1"):
        check_substeps(bad)
