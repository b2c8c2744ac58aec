"""Closed-form Riemannian quantities of a graph embedding (docs/design.md §1).

For Ψ(x) = [x, f(x)] with Euclidean ambient metric and A = ∇f ∈ R^{n×d} (rows ∇f_a):

* metric            G = JᵀJ = I + AᵀA
* determinant       det G = det(I_n + AAᵀ)            (matrix determinant lemma; n = 1: 1 + |g|²)
* inverse           G⁻¹ = I − Aᵀ(I_n + AAᵀ)⁻¹A        (Woodbury; n = 1: Sherman–Morrison)
* Christoffel       Γ_{k,ij} = Σ_a ∂_k f_a H_a,ij     (first kind), Γ^k_ij = (G⁻¹)^{kl} Γ_{l,ij}
* acceleration      Ξ(x, ẋ)ẋ = Γ^k_ij ẋ^i ẋ^j = G⁻¹ Aᵀ (ẋᵀH_a ẋ)_a

Only an n×n "capacitance" system is ever solved (a division for n = 1); the d×d metric is never
inverted and no Hessian is formed. Shapes: grad (B, n, d), vectors (B, d), hvv (B, n).
"""

from __future__ import annotations

import torch
from torch import Tensor


def _capacitance(grad: Tensor) -> Tensor:
    """I_n + AAᵀ, shape (B, n, n)."""
    n = grad.shape[-2]
    eye = torch.eye(n, dtype=grad.dtype, device=grad.device)
    return eye + grad @ grad.transpose(-1, -2)


def metric(grad: Tensor) -> Tensor:
    """G = I + AᵀA, shape (B, d, d)."""
    d = grad.shape[-1]
    eye = torch.eye(d, dtype=grad.dtype, device=grad.device)
    return eye + grad.transpose(-1, -2) @ grad


def metric_det(grad: Tensor) -> Tensor:
    """det G = det(I_n + AAᵀ), shape (B,)."""
    if grad.shape[-2] == 1:
        return 1.0 + (grad[..., 0, :] ** 2).sum(-1)
    return torch.linalg.det(_capacitance(grad))


def metric_norm(grad: Tensor, v: Tensor) -> Tensor:
    """|v|_G = sqrt(vᵀGv) = sqrt(|v|² + |Av|²); grad (B, n, d), v (..., B, d) → (..., B, 1)."""
    av = (grad @ v.unsqueeze(-1)).squeeze(-1)  # (B, n)
    return ((v * v).sum(-1, keepdim=True) + (av * av).sum(-1, keepdim=True)).sqrt()


def metric_inner(grad: Tensor, u: Tensor, w: Tensor) -> Tensor:
    """⟨u, w⟩_G = uᵀGw = u·w + (Au)·(Aw); grad (B, n, d), u and w (..., B, d) → (..., B, 1). Exact
    where the polarisation ¼(|u + w|²_G − |u − w|²_G) cancels (|u| ≪ |w|)."""
    au = (grad @ u.unsqueeze(-1)).squeeze(-1)  # (..., B, n)
    aw = (grad @ w.unsqueeze(-1)).squeeze(-1)
    return (u * w).sum(-1, keepdim=True) + (au * aw).sum(-1, keepdim=True)


def solve_metric(grad: Tensor, w: Tensor) -> Tensor:
    """G⁻¹w by Sherman–Morrison/Woodbury; grad (B, n, d), w (B, d) → (B, d)."""
    if grad.shape[-2] == 1:
        g = grad[..., 0, :]
        return w - g * ((g * w).sum(-1, keepdim=True) / (1.0 + (g * g).sum(-1, keepdim=True)))
    aw = (grad @ w.unsqueeze(-1))  # (B, n, 1)
    chol = torch.linalg.cholesky(_capacitance(grad))
    return w - (grad.transpose(-1, -2) @ torch.cholesky_solve(aw, chol)).squeeze(-1)


def inverse_metric(grad: Tensor) -> Tensor:
    """G⁻¹ = I − Aᵀ(I + AAᵀ)⁻¹A as a matrix, shape (B, d, d) (plots and diagnostics)."""
    d = grad.shape[-1]
    eye = torch.eye(d, dtype=grad.dtype, device=grad.device)
    if grad.shape[-2] == 1:
        g = grad[..., 0, :]
        return eye - g.unsqueeze(-1) * g.unsqueeze(-2) / (1.0 + (g * g).sum(-1))[..., None, None]
    chol = torch.linalg.cholesky(_capacitance(grad))
    return eye - grad.transpose(-1, -2) @ torch.cholesky_solve(grad, chol)


def christoffel_acceleration(grad: Tensor, hvv: Tensor) -> Tensor:
    """Ξ(x, ẋ)ẋ = G⁻¹ Σ_a ∇f_a (ẋᵀH_a ẋ); grad (B, n, d), hvv (B, n) → (B, d)."""
    rhs = (grad * hvv.unsqueeze(-1)).sum(-2)
    return solve_metric(grad, rhs)


def christoffel_symbols(grad: Tensor, hess: Tensor) -> Tensor:
    """Γ^k_ij as a tensor of shape (B, d, d, d), index order [b, k, i, j].

    Diagnostics only (it needs the Hessians ``hess`` of shape (B, n, d, d)); the dynamics use
    :func:`christoffel_acceleration`.
    """
    first = torch.einsum("bak,baij->bkij", grad, hess)  # Γ_{k,ij}
    return torch.einsum("bkl,blij->bkij", inverse_metric(grad), first)
