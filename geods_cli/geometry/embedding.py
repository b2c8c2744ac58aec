"""Graph embeddings Ψ(x) = [x, f(x)] and their jets.

Conventions (used throughout :mod:`geods_cli.geometry`):

* ``d`` is the dimension of the robot's coordinates x (the chart), ``n`` the number of extra
  graph components f = (f_1, …, f_n); the paper uses n = 1, f = ψ.
* Batches come first: x has shape ``(B, d)``; f(x) has shape ``(B, n)``; the gradients ∇f_a
  are stacked as the rows of ``grad`` with shape ``(B, n, d)`` (grad[b, a, i] = ∂_i f_a);
  the second directional derivative along a velocity v, vᵀH_a v = d²/dt² f_a(x + t v)|₀, has
  shape ``(B, n)``.

An :class:`Embedding` supplies ``forward(x) -> f(x)`` (differentiable by autograd: the autodiff
oracle of :mod:`geods_cli.geometry.oracle` uses only this) and ``jet(x, v)``, the value,
gradient and directional second derivative that the closed forms of
:mod:`geods_cli.geometry.closed_form` need. A jet never forms a Hessian.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import torch
from torch import Tensor, nn


@dataclass(frozen=True)
class Jet:
    """Value and derivatives of the graph components f at a batch of points.

    Attributes
    ----------
    value : Tensor, shape (B, n)
        f(x).
    grad : Tensor, shape (B, n, d)
        ∇f_a(x) as rows.
    hvv : Tensor or None, shape (B, n)
        vᵀ H_a(x) v for the velocity v the jet was taken along; None when no v was given.
    """

    value: Tensor
    grad: Tensor
    hvv: Tensor | None = None

    def __add__(self, other: "Jet") -> "Jet":
        hvv = None if self.hvv is None or other.hvv is None else self.hvv + other.hvv
        return Jet(self.value + other.value, self.grad + other.grad, hvv)

    def cat(self, other: "Jet") -> "Jet":
        """Stack the components of two jets: n = n_self + n_other."""
        hvv = None if self.hvv is None or other.hvv is None else torch.cat([self.hvv, other.hvv], -1)
        return Jet(
            torch.cat([self.value, other.value], -1), torch.cat([self.grad, other.grad], -2), hvv
        )


class Embedding(nn.Module, ABC):
    """The extra graph components f: R^d → R^n of the embedding Ψ(x) = [x, f(x)].

    Subclasses implement :meth:`forward` (value only, autograd-differentiable) and :meth:`jet`
    (value, gradient and directional second derivative in closed form).
    """

    dim: int
    n_out: int

    @abstractmethod
    def forward(self, x: Tensor) -> Tensor:
        """f(x): (B, d) → (B, n)."""

    @abstractmethod
    def jet(self, x: Tensor, v: Tensor | None = None) -> Jet:
        """f, ∇f and (if v is given) vᵀH v at x; x, v of shape (B, d)."""

    def immersion(self, x: Tensor) -> Tensor:
        """Ψ(x) = [x, f(x)]: (B, d) → (B, d + n)."""
        return torch.cat([x, self(x)], dim=-1)


class FlatEmbedding(Embedding):
    """f ≡ 0: Euclidean space, G = I, Ξ = 0 (the linear DS of the paper's flat-space examples)."""

    def __init__(self, dim: int, n_out: int = 1):
        super().__init__()
        self.dim, self.n_out = dim, n_out

    def forward(self, x: Tensor) -> Tensor:
        return x.new_zeros(x.shape[:-1] + (self.n_out,)) + 0.0 * x.sum(-1, keepdim=True)

    def jet(self, x: Tensor, v: Tensor | None = None) -> Jet:
        b = x.shape[0]
        z = x.new_zeros(b, self.n_out)
        return Jet(z, x.new_zeros(b, self.n_out, self.dim), None if v is None else z.clone())


class SumEmbedding(Embedding):
    """f = f_1 + f_2 + …, component-wise (e.g. ψ̂ = ψ + Σ η_i k_i, the direct deformation)."""

    def __init__(self, *parts: Embedding):
        super().__init__()
        if not parts:
            raise ValueError("SumEmbedding needs at least one part")
        dims = {(p.dim, p.n_out) for p in parts}
        if len(dims) != 1:
            raise ValueError(f"SumEmbedding parts disagree in (dim, n_out): {sorted(dims)}")
        self.parts = nn.ModuleList(parts)
        self.dim, self.n_out = parts[0].dim, parts[0].n_out

    def forward(self, x: Tensor) -> Tensor:
        return sum(p(x) for p in self.parts)

    def jet(self, x: Tensor, v: Tensor | None = None) -> Jet:
        out = self.parts[0].jet(x, v)
        for p in self.parts[1:]:
            out = out + p.jet(x, v)
        return out


class StackEmbedding(Embedding):
    """f = [f_1; f_2; …]: more graph components, n = Σ n_i (e.g. the classical obstacle metric)."""

    def __init__(self, *parts: Embedding):
        super().__init__()
        if len({p.dim for p in parts}) != 1:
            raise ValueError("StackEmbedding parts disagree in dim")
        self.parts = nn.ModuleList(parts)
        self.dim, self.n_out = parts[0].dim, sum(p.n_out for p in parts)

    def forward(self, x: Tensor) -> Tensor:
        return torch.cat([p(x) for p in self.parts], dim=-1)

    def jet(self, x: Tensor, v: Tensor | None = None) -> Jet:
        out = self.parts[0].jet(x, v)
        for p in self.parts[1:]:
            out = out.cat(p.jet(x, v))
        return out
