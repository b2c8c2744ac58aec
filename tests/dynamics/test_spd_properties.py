"""Property tests of the SPD parameterisations, the square root and the authors' random start.

For every structure, any raw parameters give a symmetric positive definite matrix with the
spectrum the parameterisation promises; a matrix of the structure's family set as the initial
value (and moved into another instance through its state dict, as training does) comes back; and
spd_sqrt squares back to its argument. Float64, derandomised examples.
"""

from __future__ import annotations

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from geods_cli.dynamics import SPDMatrix, spd_sqrt
from geods_cli.dynamics.spd import STRUCTURES, random_spd

F64 = torch.float64
PROPERTY = settings(max_examples=60, deadline=None, derandomize=True, database=None)

dims = st.integers(1, 5)
structures = st.sampled_from(sorted(STRUCTURES))


def _n_raw(structure: str, d: int) -> int:
    return {"spherical": 1, "diagonal": d}.get(structure, d * (d + 1) // 2)


def _close(actual, expected, rtol):
    """|actual − expected| ≤ rtol · (1 + max |expected|), entrywise."""
    scale = 1.0 + float(expected.detach().abs().max())
    torch.testing.assert_close(actual, expected, rtol=0, atol=rtol * scale)


def _rotation(d: int, gen: torch.Generator) -> torch.Tensor:
    q, r = torch.linalg.qr(torch.randn(d, d, generator=gen, dtype=F64))
    return q * torch.sign(torch.diagonal(r))


@st.composite
def spd_matrices(draw):
    """(d, M): an SPD matrix Q diag(e^u) Qᵀ, Q a random rotation, u in [−3, 3] (condition ≤ e^6)."""
    d = draw(dims)
    gen = torch.Generator().manual_seed(draw(st.integers(0, 2**31 - 1)))
    u = torch.tensor(draw(st.lists(st.floats(-3, 3), min_size=d, max_size=d)), dtype=F64)
    q = _rotation(d, gen)
    m = (q * torch.exp(u)) @ q.t()
    return d, 0.5 * (m + m.t())


def _log_slots(structure: str, d: int) -> torch.Tensor:
    """Mask of the raw parameters that are logarithms (of eigenvalues, or of the diagonal of L)."""
    if structure in ("spherical", "diagonal"):
        return torch.ones(_n_raw(structure, d), dtype=torch.bool)
    if structure == "eigen":
        return torch.arange(_n_raw(structure, d)) < d
    rows, cols = torch.tril_indices(d, d)  # the order of the full structure's parameters
    return rows == cols


@PROPERTY
@given(structures, dims, st.data())
def test_any_raw_parameters_give_an_spd_matrix_with_the_promised_spectrum(structure, d, data):
    """Log-parameters in [−3, 3] ([−2, 2] for the diagonal of L), rotation generators in [−4, 4],
    off-diagonal entries of L in [−1, 1] (wider ranges make LLᵀ singular to double precision for
    d = 5: λ_min/λ_max reaches 1e-21 at e^−3 and 4)."""
    n = _n_raw(structure, d)
    unit = torch.tensor(data.draw(st.lists(st.floats(-1, 1), min_size=n, max_size=n)), dtype=F64)
    logs = _log_slots(structure, d)
    full = structure == "full"
    raw = unit * torch.where(logs, 2.0 if full else 3.0, 1.0 if full else 4.0)
    m = SPDMatrix(d, structure, 1.0).double()
    with torch.no_grad():
        m.raw.copy_(raw)
    k = m().detach()
    _close(k, k.t(), rtol=1e-15)
    evals = torch.linalg.eigvalsh(k)
    assert float(evals.min()) > 0
    assert torch.linalg.cholesky_ex(k).info == 0
    if structure == "spherical":
        _close(evals, torch.exp(raw).expand(d), rtol=1e-14)
    elif structure in ("diagonal", "eigen"):  # eigen: the eigenvalues are e^λ whatever the rotation
        _close(evals, torch.sort(torch.exp(raw[logs])).values, rtol=1e-11)
    else:  # M = LLᵀ with diag L = e^ξ: log det M = 2 Σ ξ_i
        sign, logdet = torch.linalg.slogdet(k)
        assert float(sign) == 1.0
        assert abs(float(logdet) - 2.0 * float(raw[logs].sum())) < 1e-8 * (1.0 + abs(float(logdet)))
    assert torch.equal(m(), m())  # a fixed function of the parameters


@PROPERTY
@given(structures, spd_matrices(), st.booleans())
def test_setting_from_a_matrix_round_trips(structure, dm, learnable):
    """The initial value comes back, for the structure's own family of matrices: any SPD matrix
    (full, eigen), its diagonal (diagonal), the mean of its diagonal times I (spherical); and the
    state dict carries it to another instance built from a different value (as training does)."""
    d, m0 = dm
    if structure == "diagonal":
        m0 = torch.diag(torch.diagonal(m0))
    elif structure == "spherical":
        m0 = torch.diagonal(m0).mean() * torch.eye(d, dtype=F64)
    set_ = SPDMatrix(d, structure, m0, learnable=learnable)
    _close(set_().detach(), m0, rtol=1e-12)
    other = SPDMatrix(d, structure, 2.0 * torch.eye(d, dtype=F64), learnable=learnable).double()
    other.load_state_dict(set_.state_dict())
    torch.testing.assert_close(other(), set_(), rtol=0, atol=0)
    again = SPDMatrix(d, structure, set_().detach(), learnable=learnable)  # set from its own output
    _close(again().detach(), m0, rtol=1e-12)


@PROPERTY
@given(structures, dims, st.floats(0.05, 20.0))
def test_a_scalar_sets_a_multiple_of_the_identity(structure, d, s):
    m = SPDMatrix(d, structure, torch.tensor(s, dtype=F64))
    _close(m().detach(), s * torch.eye(d, dtype=F64), rtol=1e-14)


@PROPERTY
@given(spd_matrices(), st.integers(0, 4))
def test_spd_sqrt_squares_back(dm, rank_drop):
    """S = √M is symmetric PSD and S² = M, also for a PSD M with up to 4 zero eigenvalues."""
    d, m = dm
    if rank_drop:
        evals, evecs = torch.linalg.eigh(m)
        evals[: min(rank_drop, d - 1)] = 0.0
        m = (evecs * evals) @ evecs.t()
        m = 0.5 * (m + m.t())
    s = spd_sqrt(m)
    _close(s, s.t(), rtol=1e-14)
    assert float(torch.linalg.eigvalsh(s).min()) > -1e-12 * (1.0 + float(s.abs().max()))
    _close(s @ s, m, rtol=1e-12)


@PROPERTY
@given(dims, st.floats(0.01, 100.0), st.integers(0, 2**31 - 1))
def test_random_spd_is_symmetric_with_eigenvalues_between_scale_and_e_scale(d, scale, seed):
    m = random_spd(d, scale, torch.Generator().manual_seed(seed))  # in the default dtype, float32
    torch.testing.assert_close(m, m.t(), rtol=0, atol=0)
    evals = torch.linalg.eigvalsh(m.double())
    assert scale * (1 - 1e-5) <= float(evals.min()) and float(evals.max()) <= scale * math.e * (1 + 1e-5)
