"""Query-time modifiers: rebuild or wrap a trained DS without retraining (docs/design.md §2).

Two kinds, both returning a :class:`~geods_cli.dynamics.systems.DynamicalSystem`, so they compose
(``ExponentialDissipation(DirectionalDissipation(deform(bump(model, X, r), obstacles), ref))``):

* **geometric** modifiers change the embedding and rebuild the same system on it, with the same
  stiffness K, damping D, attractor x* (shared modules, not copies):

  - :func:`with_embedding` — the generic rebuild;
  - :func:`deform` — obstacles, ``method="direct"`` ψ̂ = ψ + Σ η_i k(x, x̄_i) or
    ``method="classical"`` f = [ψ, Σ η_i k(Ψ(x), Ψ(x̄_i))];
  - :func:`bump` — ψ_b = α(x) ψ, flat space away from the data;
  - :func:`hybrid` / :class:`HybridDS` — concave obstacles:
    ẍ = −Ξẋ − S(ψ̄(x, ẋ)) G⁻¹(K(x − x*) + Dẋ) (or the Euclidean-damping form);

* **additive** modifiers (:class:`Modifier`) wrap a second-order system f(x, ẋ) and add a term:

  - :class:`ExponentialDissipation`   ẍ = f − λ_exp exp(−τ|x − x*|²) ẋ
  - the directional dissipation of :mod:`geods_cli.dynamics.deployed`, with the other deployed
    forms of a trained system.

Shapes: x, v (B, d); every field returns (B, d).
"""

from __future__ import annotations

from abc import abstractmethod

import torch
from torch import Tensor

from geods_cli.dynamics.systems import (
    DAMPING_MODES,
    DynamicalSystem,
    FirstOrderDS,
    GeodesicDS,
    ManifoldDS,
    SecondOrderDS,
    Wrapper,
)
from geods_cli.geometry import closed_form as gm
from geods_cli.geometry.embedding import Embedding, StackEmbedding, SumEmbedding
from geods_cli.geometry.kernels import (
    AmbientKernels,
    BumpedEmbedding,
    ChartKernels,
    RadialKernels,
    VelocityGatedKernels,
    velocity_gate,
)

__all__ = [
    "METHODS",
    "ExponentialDissipation",
    "HybridDS",
    "Modifier",
    "bump",
    "deform",
    "hybrid",
    "manifold_of",
    "obstacle_embedding",
    "with_embedding",
]

METHODS = ("direct", "classical")


# --------------------------------------------------------------------------------------------
# Geometric modifiers
# --------------------------------------------------------------------------------------------


def with_embedding(system: DynamicalSystem, embedding: Embedding) -> DynamicalSystem:
    """The same system (K, D, x*, damping mode) rebuilt on another embedding.

    Additive wrappers (:class:`Modifier`) are rebuilt around the rebuilt base.
    """
    if embedding.dim != system.dim:
        raise ValueError(f"embedding is {embedding.dim}-D but the system is {system.dim}-D")
    if isinstance(system, Modifier):
        return system.rebuild(with_embedding(system.base, embedding))
    if isinstance(system, HybridDS):
        return system.rebuilt(embedding)
    if isinstance(system, SecondOrderDS):
        return SecondOrderDS(embedding, system.stiffness, system.damping, system.attractor, system.damping_mode)
    if isinstance(system, FirstOrderDS):
        return FirstOrderDS(embedding, system.stiffness, system.attractor)
    if isinstance(system, GeodesicDS):
        return GeodesicDS(embedding, system.attractor)
    raise TypeError(f"cannot rebuild a {type(system).__name__} on a new embedding")


def obstacle_embedding(base: Embedding, kernels: RadialKernels | VelocityGatedKernels, method: str = "direct") -> tuple[Embedding, Embedding]:
    """The deformed embedding and the deformation term alone.

    Parameters
    ----------
    base : Embedding
        ψ (n components).
    kernels : ChartKernels or VelocityGatedKernels of ChartKernels
        The obstacles as chart kernels; their weights must have n columns for ``direct`` and
        one column for ``classical``.
    method : {"direct", "classical"}
        ``direct``: ψ̂ = ψ + Σ η_i k(x, x̄_i) (``SumEmbedding``); ``classical``: an extra graph
        component Σ η_i k(Ψ(x), Ψ(x̄_i)) (``StackEmbedding`` with :class:`AmbientKernels` that
        share the kernels' centres, profile and weights, and the gate if there is one).

    Returns
    -------
    (embedding, deformation)
        ``deformation`` is the term whose value ψ̄(x, ẋ) drives the hybrid switch.
    """
    if method not in METHODS:
        raise ValueError(f"unknown obstacle method {method!r}; choose one of {METHODS}")
    gated = isinstance(kernels, VelocityGatedKernels)
    chart = kernels.kernels if gated else kernels
    if not isinstance(chart, ChartKernels):
        raise TypeError("obstacles are given as ChartKernels (optionally velocity-gated)")
    if method == "direct":
        if chart.n_out != base.n_out:
            raise ValueError(f"direct deformation needs {base.n_out} weight columns, got {chart.n_out}")
        return SumEmbedding(base, kernels), kernels
    ambient = AmbientKernels(base, chart.centres, chart.profile, chart.weights[:, :1])
    term = VelocityGatedKernels(ambient, kernels.tau, kernels.cos_ref) if gated else ambient
    return StackEmbedding(base, term), term


def deform(system: DynamicalSystem, kernels: RadialKernels | VelocityGatedKernels, method: str = "direct") -> DynamicalSystem:
    """``system`` rebuilt on the obstacle-deformed embedding (see :func:`obstacle_embedding`)."""
    base = manifold_of(system)
    embedding, _ = obstacle_embedding(base.embedding, kernels, method)
    return with_embedding(system, embedding)


def bump(system: DynamicalSystem, data: Tensor, radius: float, neighbours: int = 1) -> DynamicalSystem:
    """``system`` rebuilt on ψ_b = α(x)ψ (:class:`~geods_cli.geometry.kernels.BumpedEmbedding`)."""
    base = manifold_of(system)
    return with_embedding(system, BumpedEmbedding(base.embedding, data, radius, neighbours))


def manifold_of(system: DynamicalSystem) -> ManifoldDS | GeodesicDS:
    """The innermost system that owns an embedding (unwraps every
    :class:`~geods_cli.dynamics.systems.Wrapper`: the modifiers and the deployed forms)."""
    while isinstance(system, Wrapper):
        system = system.base
    if not isinstance(system, (ManifoldDS, GeodesicDS)):
        raise TypeError(f"a {type(system).__name__} has no embedding to modify")
    return system


class HybridDS(ManifoldDS):
    """Hybrid geodesic/harmonic motion for concave obstacles (paper, eq. hybrid_dynamics).

        ẍ = −Ξ(x, ẋ)ẋ − S(x, ẋ) G⁻¹(K(x − x*) + Dẋ)                   (riemannian damping)
        ẍ = −Ξ(x, ẋ)ẋ − S(x, ẋ) (G⁻¹K(x − x*) + Dẋ)                   (euclidean damping)
        S = 1 / (1 + exp(τ_S (ψ̄_S(x, ẋ)/η_max − ℓ))),  ψ̄_S = Σ_i η_i s_i^S(x, ẋ) k_i(x)

    S ≈ 0 (pure geodesic: no potential, no damping, the speed is kept) near an obstacle while
    the motion approaches it, S ≈ 1 (the damped harmonic oscillator) elsewhere and once it moves
    away. η_max is the largest kernel weight, so ℓ counts "fully felt kernels" and does not
    depend on the deformation height. Ξ and G are those of the full deformed embedding (the
    metric helpers inherited from :class:`ManifoldDS` see it with every velocity gate open).

    The switch reads the deformation ψ̄(x, ẋ) (the paper's S(ψ̄(x, ẋ))); its gates s_i^S are the
    deformation's own velocity gates unless ``switch_cos_ref`` gives the switch a narrower
    approach cone cos∠(ẋ, x̄_i − x) > cos θ_S. A narrower cone keeps the harmonic part on while
    the motion slides along a *convex* face of the obstacle (the kernels ahead are seen at a
    glancing angle) and off while it is driven into a *concave* one (the wall ahead is seen
    head-on), which is what lets the motion leave a cavity and then be pulled to x*.

    What the geodesic phase can do (and cannot): it conserves ½ẋᵀGẋ, and where the deformation
    is locally symmetric about a centre (a ridge on an arc about the arc's centre) also the
    angular momentum r²θ̇, since G = I + ψ̄'(r)² r̂r̂ᵀ leaves the tangential metric unchanged. The
    ridge therefore creates no radial turning point: it slows the motion across it by ≈ 1/|∇ψ̄|
    while the motion along it keeps its speed. A cavity is left by that sliding, which needs
    tangential momentum; a motion aimed (nearly) through the arc centre has (nearly) none, and
    on the mirror axis of a symmetric scene it has none at all, so it either stalls or, given
    enough time, climbs over the wall. Kernels whose steepest part lies outside the obstacle
    (value ε ≳ 0.8 at its radius) make that climb stall in front of the obstacle. The flanks are
    steep (|∇ψ̄| of order 10²): integrate with RK4 (semi-implicit Euler at dt = 0.01 is not
    converged there).

    Parameters
    ----------
    embedding : Embedding
        The deformed embedding (it must contain ``deformation``).
    deformation : RadialKernels or VelocityGatedKernels
        ψ̄: the obstacle term alone (its first graph component is read).
    stiffness, damping : SPDMatrix
    attractor : Tensor, shape (d,)
    switch_tau : float
        Steepness τ_S.
    switch_level : float
        ℓ, in units of η_max.
    damping_mode : {"riemannian", "euclidean"}
    switch_cos_ref : float, optional
        cos θ_S of the switch's gates (needs a velocity-gated deformation; default: the same gates).
    """

    order = 2

    def __init__(self, embedding: Embedding, deformation: RadialKernels | VelocityGatedKernels, stiffness, damping,
                 attractor=None, switch_tau: float = 50.0, switch_level: float = 0.1,
                 damping_mode: str = "riemannian", switch_cos_ref: float | None = None):
        super().__init__(embedding, stiffness, attractor)
        if damping_mode not in DAMPING_MODES:
            raise ValueError(f"unknown damping_mode {damping_mode!r}; choose one of {DAMPING_MODES}")
        kernels = deformation.kernels if isinstance(deformation, VelocityGatedKernels) else deformation
        if not isinstance(kernels, RadialKernels):
            raise TypeError("the hybrid deformation must be (velocity-gated) RadialKernels")
        if switch_cos_ref is not None and not isinstance(deformation, VelocityGatedKernels):
            raise ValueError("switch_cos_ref needs a velocity-gated deformation")
        self.deformation, self.damping = deformation, damping
        self.switch_tau, self.switch_level = float(switch_tau), float(switch_level)
        self.damping_mode = damping_mode
        self.switch_cos_ref = None if switch_cos_ref is None else float(switch_cos_ref)
        self._kernels = kernels
        self._scale = float(kernels.weights.abs().max())

    def switch_deformation(self, x: Tensor, v: Tensor) -> Tensor:
        """ψ̄_S(x, ẋ) / η_max, shape (B,)."""
        k = self._kernels.kernel_values(x)  # (B, N)
        if isinstance(self.deformation, VelocityGatedKernels):
            cos_ref = self.deformation.cos_ref if self.switch_cos_ref is None else self.switch_cos_ref
            k = k * velocity_gate(x, v, self._kernels.centres, self.deformation.tau, cos_ref)
        return (k @ self._kernels.weights)[:, 0] / self._scale

    def switch(self, x: Tensor, v: Tensor) -> Tensor:
        """S(x, ẋ), shape (B,): 1 harmonic, 0 geodesic."""
        return torch.sigmoid(-self.switch_tau * (self.switch_deformation(x, v) - self.switch_level))

    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        if v is None:
            raise ValueError("the hybrid system needs the velocity v")
        jet = self.embedding.jet(x, v)
        geo = gm.christoffel_acceleration(jet.grad, jet.hvv)
        kx = (x - self.attractor) @ self.stiffness().t()
        dv = v @ self.damping().t()
        if self.damping_mode == "riemannian":
            harmonic = gm.solve_metric(jet.grad, kx + dv)
        else:
            harmonic = gm.solve_metric(jet.grad, kx) + dv
        return -geo - self.switch(x, v).unsqueeze(-1) * harmonic

    def rebuilt(self, embedding: Embedding) -> "HybridDS":
        """The same switch and gains on another embedding (which must still contain the deformation)."""
        return HybridDS(embedding, self.deformation, self.stiffness, self.damping, self.attractor, self.switch_tau,
                        self.switch_level, self.damping_mode, self.switch_cos_ref)


def hybrid(system: SecondOrderDS, kernels: VelocityGatedKernels | RadialKernels, method: str = "direct",
           switch_tau: float = 50.0, switch_level: float = 0.1, switch_cos_ref: float | None = None) -> HybridDS:
    """The hybrid DS on ``system``'s ψ, K, D, x* and damping mode, deformed by ``kernels``
    (see :class:`HybridDS`)."""
    if not isinstance(system, SecondOrderDS):
        raise TypeError(f"the hybrid motion needs a SecondOrderDS, got {type(system).__name__}")
    embedding, term = obstacle_embedding(system.embedding, kernels, method)
    return HybridDS(embedding, term, system.stiffness, system.damping, system.attractor, switch_tau, switch_level,
                    system.damping_mode, switch_cos_ref)


# --------------------------------------------------------------------------------------------
# Additive modifiers (second order)
# --------------------------------------------------------------------------------------------


class Modifier(Wrapper):
    """A second-order system f(x, ẋ) plus an extra term: ``forward = base(x, v) + term(x, v)``."""

    order = 2

    def __init__(self, base: DynamicalSystem):
        if base.order != 2:
            raise ValueError(f"{type(self).__name__} modifies a second-order system; got order {base.order}")
        super().__init__(base)

    @abstractmethod
    def term(self, x: Tensor, v: Tensor) -> Tensor:
        """The added acceleration, shape (B, d)."""

    @abstractmethod
    def rebuild(self, base: DynamicalSystem) -> "Modifier":
        """The same modifier around another base system."""

    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        if v is None:
            raise ValueError("a second-order DS needs the velocity v")
        return self.base(x, v) + self.term(x, v)


class ExponentialDissipation(Modifier):
    """ẍ = f(x, ẋ) − λ_exp exp(−τ|x − x*|²) ẋ: extra damping that arrests overshoot at x*.

    (The paper's printed term omits ẋ; without it the "dissipation" would be a constant push.)

    Parameters
    ----------
    base : DynamicalSystem
    strength : float
        λ_exp (authors: 150).
    tau : float
        τ (authors: 50).
    """

    def __init__(self, base: DynamicalSystem, strength: float = 150.0, tau: float = 50.0):
        super().__init__(base)
        self.strength, self.tau = float(strength), float(tau)

    def term(self, x: Tensor, v: Tensor) -> Tensor:
        r2 = ((x - self.attractor) ** 2).sum(-1, keepdim=True)
        return -self.strength * torch.exp(-self.tau * r2) * v

    def rebuild(self, base):
        return ExponentialDissipation(base, self.strength, self.tau)
