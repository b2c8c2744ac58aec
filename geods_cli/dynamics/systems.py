"""Dynamical systems that are linear on the manifold Ψ(x) = [x, f(x)] (docs/design.md §1).

* :class:`FirstOrderDS`  — gradient flow   ẋ = −G⁻¹K(x − x*)
* :class:`SecondOrderDS` — damped harmonic ẍ = −G⁻¹(K(x − x*) + Dẋ) − Ξẋ   (paper, Theorem 1)
  or, with ``damping_mode="euclidean"`` (the authors' code since Dec 2023),
  ẍ = −G⁻¹K(x − x*) − Dẋ − Ξẋ
* :class:`GeodesicDS`    — geodesic flow  ẍ = −Ξẋ

The protocol is declared, never probed: :class:`Field` (order, dim, attractor, a call),
:class:`ManifoldField` (a metric, a stiffness, a potential), :class:`Wrapper` (a system around a
``base``).

Lyapunov function of the second-order system: V = ½ẋᵀGẋ + ½(x − x*)ᵀK(x − x*),
V̇ = −ẋᵀDẋ ≤ 0 (paper damping). Shapes: x, v (B, d); outputs (B, d).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch
from torch import Tensor, nn

from geods_cli.geometry import closed_form as gm
from geods_cli.geometry.embedding import Embedding
from geods_cli.dynamics.spd import SPDMatrix

DAMPING_MODES = ("riemannian", "euclidean")


class Field(ABC):
    """The declared protocol of a vector field the integrators and checks take: ``order`` (1: ẋ = f(x);
    2: ẍ = f(x, ẋ)), ``dim``, ``attractor`` (a (d,) tensor, or array for a numpy field) and a call on
    (B, d) tensors (arrays). Declared by every :class:`DynamicalSystem` and by the numpy fields of
    :mod:`geods_cli.dynamics.fast`."""

    order: int
    dim: int
    attractor: Tensor


class ManifoldField(Field):
    """A field on the graph of ψ that carries its metric G(x) = I + ∇ψ∇ψᵀ, its stiffness K
    (``stiffness()``, a (d, d) tensor) and the potential φ = ½(x − x*)ᵀK(x − x*): what the deployed
    terms that need G, K or φ take. Declared by :class:`ManifoldDS`, by its numpy closed forms
    (:class:`~geods_cli.dynamics.fast.NumpyDS`, on arrays) and by those facing torch
    (:class:`~geods_cli.dynamics.fast.TorchFacingManifold`)."""

    @abstractmethod
    def metric(self, x: Tensor) -> Tensor:
        """G(x), shape (B, d, d)."""

    @abstractmethod
    def solve_metric(self, x: Tensor, w: Tensor) -> Tensor:
        """G(x)⁻¹w, shape (B, d)."""

    @abstractmethod
    def metric_norm(self, x: Tensor, v: Tensor) -> Tensor:
        """|v|_G(x); v (..., B, d) → (..., B, 1)."""

    @abstractmethod
    def metric_inner(self, x: Tensor, u: Tensor, w: Tensor) -> Tensor:
        """⟨u, w⟩_G(x); u, w (..., B, d) → (..., B, 1)."""

    @abstractmethod
    def potential(self, x: Tensor) -> Tensor:
        """φ(x), shape (B,)."""

    @abstractmethod
    def energy(self, x: Tensor, v: Tensor) -> Tensor:
        """V = ½|v|²_G(x) + φ(x), shape (B,)."""


class DynamicalSystem(nn.Module, Field):
    """A time-invariant DS of order 1 (``forward(x)``) or 2 (``forward(x, v)``)."""

    order: int
    dim: int

    def __init__(self, dim: int, attractor: Tensor | None = None):
        super().__init__()
        self.dim = dim
        a = torch.zeros(dim) if attractor is None else torch.as_tensor(attractor)
        if not a.is_floating_point():
            a = a.to(torch.get_default_dtype())
        self.register_buffer("attractor", a.reshape(dim).clone())

    @abstractmethod
    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        """Velocity (order 1) or acceleration (order 2), shape (B, d)."""


class Wrapper(DynamicalSystem):
    """A system built around another, ``base`` (the additive modifiers, the deployed forms): the
    same order, dimension and attractor, and :meth:`rebuild` around another base."""

    def __init__(self, base: DynamicalSystem):
        super().__init__(base.dim, base.attractor)
        self.base = base

    @abstractmethod
    def rebuild(self, base: DynamicalSystem) -> "Wrapper":
        """The same wrapper around another base system."""


class ManifoldDS(DynamicalSystem, ManifoldField):
    """Common part of the systems defined on the graph of an :class:`Embedding`."""

    def __init__(self, embedding: Embedding, stiffness: SPDMatrix, attractor: Tensor | None = None):
        super().__init__(embedding.dim, attractor)
        self.embedding = embedding
        self.stiffness = stiffness

    def psi(self, x: Tensor) -> Tensor:
        """Graph components f(x), shape (B, n)."""
        return self.embedding(x)

    def metric(self, x: Tensor) -> Tensor:
        """G(x), shape (B, d, d)."""
        return gm.metric(self.embedding.jet(x).grad)

    def solve_metric(self, x: Tensor, w: Tensor) -> Tensor:
        """G(x)⁻¹w (Sherman–Morrison), shape (B, d)."""
        return gm.solve_metric(self.embedding.jet(x).grad, w)

    def metric_norm(self, x: Tensor, v: Tensor) -> Tensor:
        """|v|_G(x) = sqrt(vᵀG(x)v); v (..., B, d) → (..., B, 1) (several vectors share one ∇ψ)."""
        return gm.metric_norm(self.embedding.jet(x).grad, v)

    def metric_inner(self, x: Tensor, u: Tensor, w: Tensor) -> Tensor:
        """⟨u, w⟩_G(x) = uᵀG(x)w; u, w (..., B, d) → (..., B, 1) (several pairs share one ∇ψ)."""
        return gm.metric_inner(self.embedding.jet(x).grad, u, w)

    def metric_det(self, x: Tensor) -> Tensor:
        """det G(x), shape (B,)."""
        return gm.metric_det(self.embedding.jet(x).grad)

    def potential(self, x: Tensor) -> Tensor:
        """φ = ½(x − x*)ᵀK(x − x*), shape (B,)."""
        e = x - self.attractor
        return 0.5 * ((e @ self.stiffness()) * e).sum(-1)

    def energy(self, x: Tensor, v: Tensor) -> Tensor:
        """V = ½|v|²_G(x) + φ(x), shape (B,): the second-order system's Lyapunov function; for the
        inheriting :class:`~geods_cli.dynamics.modifiers.HybridDS` only an energy (its geodesic phase,
        S ≈ 0, does not dissipate it)."""
        return 0.5 * self.metric_norm(x, v)[..., 0] ** 2 + self.potential(x)


class FirstOrderDS(ManifoldDS):
    """Gradient flow on the manifold: ẋ = −G⁻¹K(x − x*)."""

    order = 1

    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        grad = self.embedding.jet(x).grad
        return -gm.solve_metric(grad, (x - self.attractor) @ self.stiffness().t())


class SecondOrderDS(ManifoldDS):
    """Damped harmonic oscillator on the manifold (paper, Theorem 1)."""

    order = 2

    def __init__(
        self,
        embedding: Embedding,
        stiffness: SPDMatrix,
        damping: SPDMatrix,
        attractor: Tensor | None = None,
        damping_mode: str = "riemannian",
    ):
        super().__init__(embedding, stiffness, attractor)
        if damping_mode not in DAMPING_MODES:
            raise ValueError(f"unknown damping_mode {damping_mode!r}; choose one of {DAMPING_MODES}")
        self.damping = damping
        self.damping_mode = damping_mode

    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        if v is None:
            raise ValueError("a second-order DS needs the velocity v")
        jet = self.embedding.jet(x, v)
        kx = (x - self.attractor) @ self.stiffness().t()
        dv = v @ self.damping().t()
        if self.damping_mode == "riemannian":
            rhs = kx + dv + (jet.grad * jet.hvv.unsqueeze(-1)).sum(-2)
            return -gm.solve_metric(jet.grad, rhs)
        rhs = kx + (jet.grad * jet.hvv.unsqueeze(-1)).sum(-2)
        return -gm.solve_metric(jet.grad, rhs) - dv

    def lyapunov(self, x: Tensor, v: Tensor) -> Tensor:
        """V = ½ẋᵀGẋ + ½(x − x*)ᵀK(x − x*), shape (B,). Uses |v|² + Σ_a (∇f_a·v)²."""
        grad = self.embedding.jet(x).grad
        kinetic = 0.5 * ((v * v).sum(-1) + ((grad @ v.unsqueeze(-1)).squeeze(-1) ** 2).sum(-1))
        return kinetic + self.potential(x)


class GeodesicDS(DynamicalSystem):
    """Geodesic flow ẍ = −Ξ(x, ẋ)ẋ (no potential, no dissipation)."""

    order = 2

    def __init__(self, embedding: Embedding, attractor: Tensor | None = None):
        super().__init__(embedding.dim, attractor)
        self.embedding = embedding

    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        if v is None:
            raise ValueError("the geodesic flow needs the velocity v")
        jet = self.embedding.jet(x, v)
        return -gm.christoffel_acceleration(jet.grad, jet.hvv)
