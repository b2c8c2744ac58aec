"""Symmetric positive definite matrices (stiffness K, damping D) with a deterministic parameterisation.

* ``spherical``: M = e^ξ I                       (1 parameter)
* ``diagonal``:  M = diag(e^ξ_1, …, e^ξ_d)        (d parameters)
* ``full``:      M = L Lᵀ, L lower triangular with diagonal e^ξ_i   (d(d+1)/2 parameters)
* ``eigen``:     M = R diag(e^λ) Rᵀ, R = R₀ exp(A − Aᵀ), A strictly lower triangular
                 (d(d+1)/2 parameters: log-eigenvalues and a rotation; R₀ is the initial value's
                 eigenbasis, a fixed buffer). The authors' parameterisation (learned log-eigenvalues
                 and eigenvectors), made deterministic.

Unlike the paper's "QR of a matrix whose first column is α" (underdetermined for d ≥ 3; the
authors' code completes it with fresh random columns on every call), M is a fixed function of
its parameters, so K does not change from call to call.

``random_spd`` draws the authors' starting value (their ``SPD`` class, ``covariances/full.py`` of
github.com/nash169/learn-embedding): eigenvalues e^u, u ~ U(0, 1), and a first eigenvector along a
vector of U(0, 1) entries (so, in 2-D, at a random angle in the first quadrant).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from geods_cli.config import SPD_STRUCTURES as STRUCTURES  # one list: the config check and the class


class SPDMatrix(nn.Module):
    """A d×d SPD matrix, fixed or learned.

    Parameters
    ----------
    dim : int
    structure : {"spherical", "diagonal", "full", "eigen"}
    init : float or Tensor (d, d)
        Initial value: a scalar s gives s·I; a matrix must be SPD (and diagonal/spherical to
        match the structure; off-diagonal terms are dropped otherwise).
    learnable : bool
        Learned parameters or a fixed buffer.
    """

    def __init__(self, dim: int, structure: str = "full", init: float | Tensor = 1.0, learnable: bool = True):
        super().__init__()
        if structure not in STRUCTURES:
            raise ValueError(f"unknown SPD structure {structure!r}; choose one of {STRUCTURES}")
        self.dim, self.structure, self.learnable = dim, structure, learnable
        m = torch.as_tensor(init)
        if not m.is_floating_point():
            m = m.to(torch.get_default_dtype())
        if m.ndim == 0:
            m = m * torch.eye(dim, dtype=m.dtype)
        if m.shape != (dim, dim):
            raise ValueError(f"SPD init has shape {tuple(m.shape)}, expected ({dim}, {dim})")
        if structure == "spherical":
            raw = torch.log(torch.diagonal(m).mean()).reshape(1)
        elif structure == "diagonal":
            raw = torch.log(torch.diagonal(m))
        elif structure == "eigen":
            evals, evecs = torch.linalg.eigh(0.5 * (m + m.t()))
            if bool((evals <= 0).any()):
                raise ValueError("SPD init must be positive definite")
            self.register_buffer("basis", evecs.contiguous())
            raw = torch.cat([torch.log(evals), evals.new_zeros(dim * (dim - 1) // 2)])
        else:
            chol = torch.linalg.cholesky(m)
            raw = chol.clone()
            raw.diagonal().copy_(torch.log(torch.diagonal(chol)))
            raw = raw[torch.tril_indices(dim, dim).unbind()]
        if learnable:
            self.raw = nn.Parameter(raw)
        else:
            self.register_buffer("raw", raw)
        if structure == "full":
            self.register_buffer("_tril", torch.tril_indices(dim, dim), persistent=False)
        if structure == "eigen":
            self.register_buffer("_tril", torch.tril_indices(dim, dim, offset=-1), persistent=False)

    def forward(self) -> Tensor:
        """The matrix M, shape (d, d)."""
        if self.structure == "spherical":
            return torch.exp(self.raw) * torch.eye(self.dim, dtype=self.raw.dtype, device=self.raw.device)
        if self.structure == "diagonal":
            return torch.diag(torch.exp(self.raw))
        if self.structure == "eigen":
            d = self.dim
            a = self.raw.new_zeros(d, d).index_put((self._tril[0], self._tril[1]), self.raw[d:])
            rot = self.basis.to(self.raw.dtype) @ torch.linalg.matrix_exp(a - a.t())
            half = rot * torch.exp(0.5 * self.raw[:d])
            return half @ half.t()
        lower = self.raw.new_zeros(self.dim, self.dim)
        lower = lower.index_put((self._tril[0], self._tril[1]), self.raw)
        diag = torch.diagonal(lower)
        lower = lower - torch.diag(diag) + torch.diag(torch.exp(diag))
        return lower @ lower.t()

    def extra_repr(self) -> str:
        return f"dim={self.dim}, structure={self.structure!r}, learnable={self.learnable}"


def spd_sqrt(m: Tensor) -> Tensor:
    """Principal square root of an SPD matrix (for the critically damped D = 2√K)."""
    evals, evecs = torch.linalg.eigh(m)
    return (evecs * evals.clamp_min(0).sqrt()) @ evecs.t()


def random_spd(dim: int, scale: float = 1.0, generator: torch.Generator | None = None) -> Tensor:
    """The authors' random SPD start, times ``scale``: eigenvalues scale·e^u, u ~ U(0, 1), first
    eigenvector along a vector of U(0, 1) entries, the others completing an orthonormal basis.

    Drawn from torch's global generator unless ``generator`` is given (training seeds it).
    """
    if dim < 1:
        raise ValueError(f"dim must be >= 1, got {dim}")
    if not scale > 0:
        raise ValueError(f"the SPD scale must be > 0, got {scale}")
    u = torch.rand(dim, generator=generator, dtype=torch.float64)
    v = torch.rand(dim, generator=generator, dtype=torch.float64) + 1e-12
    # Householder reflection taking e_1 to v/|v|: an orthonormal basis whose first vector is v/|v|
    e1 = torch.zeros(dim, dtype=torch.float64)
    e1[0] = 1.0
    w = v / v.norm() - e1
    basis = torch.eye(dim, dtype=torch.float64)
    if float(w.norm()) > 1e-12:
        w = w / w.norm()
        basis = basis - 2.0 * torch.outer(w, w)
    m = (basis * (scale * torch.exp(u))) @ basis.t()
    return (0.5 * (m + m.t())).to(torch.get_default_dtype())


def descent_spd(x_tilde: Tensor, v: Tensor, scale: float = 1.0, *, steps: int = 400, temperature: float = 0.05,
                isotropy: float = 1e-3) -> Tensor:
    r"""An SPD K, det K = scale^d, under whose potential φ = ½ x̃ᵀKx̃ the demonstrations descend.

    A first-order model of the method is a gradient flow of φ in the learned metric, so along its
    paths φ̇ = −∇φᵀG⁻¹∇φ ≤ 0 whatever ψ is: where a demonstration climbs φ (ẋᵀKx̃ > 0) no ψ lets
    it follow. Minimises the mean over points of the smoothed violation
    τ·softplus(cᵢ/τ), cᵢ = ẋᵢᵀKx̃ᵢ / (|ẋᵢ| |Kx̃ᵢ|) the cosine between the velocity and ∇φ, plus
    ``isotropy`` × |log K − tr(log K)/d I|² (of the K that descend, the nearest to isotropic), over
    K = scale · exp(S − tr(S)/d I), S symmetric, by Adam from S = 0 (K = scale·I).

    Parameters
    ----------
    x_tilde, v : Tensor (N, d)
        Positions relative to the attractor and velocities of the training points (points at rest
        are ignored).
    scale : float
        Geometric mean of K's eigenvalues (the fixed start's ``init``).

    Returns
    -------
    Tensor (d, d), float64.
    """
    x_tilde, v = torch.as_tensor(x_tilde, dtype=torch.float64), torch.as_tensor(v, dtype=torch.float64)
    d = x_tilde.shape[-1]
    moving = (v.norm(dim=-1) > 1e-9 * float(v.norm(dim=-1).max().clamp_min(1e-300))) & (x_tilde.norm(dim=-1) > 0)
    x_tilde, v = x_tilde[moving], v[moving]
    if len(v) == 0:  # nothing moves: nothing to descend
        return scale * torch.eye(d, dtype=torch.float64)
    u = v / v.norm(dim=-1, keepdim=True)
    tril = torch.tril_indices(d, d)
    raw = torch.zeros(tril.shape[1], dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([raw], lr=0.05)

    def log_k(p: Tensor) -> Tensor:
        a = p.new_zeros(d, d).index_put((tril[0], tril[1]), p)
        s = a + a.t() - torch.diag(torch.diagonal(a))
        return s - torch.trace(s) / d * torch.eye(d, dtype=s.dtype)

    for _ in range(steps):
        opt.zero_grad()
        s = log_k(raw)
        grad = x_tilde @ torch.linalg.matrix_exp(s)  # (K x̃)ᵀ rows; K symmetric
        c = (u * grad).sum(-1) / grad.norm(dim=-1)
        loss = temperature * torch.nn.functional.softplus(c / temperature).mean() + isotropy * s.square().sum()
        loss.backward()
        opt.step()
    with torch.no_grad():
        k = scale * torch.linalg.matrix_exp(log_k(raw))
    return 0.5 * (k + k.t())
