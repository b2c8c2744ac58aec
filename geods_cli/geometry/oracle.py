"""Generic autodiff geometry: the test oracle for the closed forms.

Everything here is derived from the immersion Ψ(x) = [x, f(x)] alone, the way a generic
Riemannian-geometry library would: J = ∂Ψ/∂x by autodiff, G = JᵀJ, ∂G by autodiff of G, and the
Christoffel symbols of the second kind by the Koszul formula

    Γ^k_ij = ½ G^{kl} (∂_i G_lj + ∂_j G_li − ∂_l G_ij).

It is slow (a full Jacobian of G per point and a generic inverse) and exists to check
:mod:`geods_cli.geometry.closed_form` and to be benchmarked against it. Index order of the returned
Γ: [b, k, i, j].
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.func import jacfwd, vmap

from geods_cli.geometry.embedding import Embedding


def _point_metric(embedding: Embedding):
    def immersion(x: Tensor) -> Tensor:
        return embedding.immersion(x.unsqueeze(0)).squeeze(0)

    def g(x: Tensor) -> Tensor:
        j = jacfwd(immersion)(x)  # (d + n, d)
        return j.t() @ j

    return g


def metric(embedding: Embedding, x: Tensor) -> Tensor:
    """G(x) = JᵀJ by autodiff, shape (B, d, d)."""
    return vmap(_point_metric(embedding))(x)


def christoffel(embedding: Embedding, x: Tensor) -> Tensor:
    """Γ^k_ij(x) by the Koszul formula on autodiff ∂G, shape (B, d, d, d)."""
    g = _point_metric(embedding)

    def gamma(xp: Tensor) -> Tensor:
        gm = g(xp)
        dg = jacfwd(g)(xp)  # dg[l, j, i] = ∂_i G_lj
        dgi = dg.permute(2, 0, 1)  # [i, l, j] = ∂_i G_lj
        first = 0.5 * (dgi.permute(1, 0, 2) + dgi.permute(1, 2, 0) - dgi)  # [l, i, j]
        return torch.einsum("kl,lij->kij", torch.linalg.inv(gm), first)

    return vmap(gamma)(x)


def christoffel_acceleration(embedding: Embedding, x: Tensor, v: Tensor) -> Tensor:
    """Γ^k_ij v^i v^j, shape (B, d)."""
    return torch.einsum("bkij,bi,bj->bk", christoffel(embedding, x), v, v)


def first_order_field(embedding: Embedding, stiffness: Tensor, x: Tensor, attractor: Tensor) -> Tensor:
    """ẋ = −G⁻¹K(x − x*) with G from autodiff and a generic solve."""
    gm = metric(embedding, x)
    return -torch.linalg.solve(gm, (x - attractor) @ stiffness.t())


def second_order_field(
    embedding: Embedding,
    stiffness: Tensor,
    damping: Tensor,
    x: Tensor,
    v: Tensor,
    attractor: Tensor,
    euclidean_damping: bool = False,
) -> Tensor:
    """ẍ = −G⁻¹(K(x − x*) + Dẋ) − Ξẋ (or −G⁻¹K(x − x*) − Dẋ − Ξẋ), all by autodiff."""
    gm = metric(embedding, x)
    xi = christoffel_acceleration(embedding, x, v)
    kx = (x - attractor) @ stiffness.t()
    dv = v @ damping.t()
    if euclidean_damping:
        return -torch.linalg.solve(gm, kx) - dv - xi
    return -torch.linalg.solve(gm, kx + dv) - xi
