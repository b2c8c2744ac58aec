"""Query-time modifiers: rebuild or wrap a trained DS without retraining (DESIGN.md §2).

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

* **additive** modifiers wrap a second-order system f(x, ẋ) and add a dissipative force:

  - :class:`DirectionalDissipation`   ẍ = f − λ_dir (ẋ/|ẋ| − f₁(x)/|f₁(x)|) (or G⁻¹ of it)
  - :class:`ExponentialDissipation`   ẍ = f − λ_exp exp(−τ|x − x*|²) ẋ

* a **time reparametrisation** of a first-order system (same paths, other speed):

  - :class:`SpeedFloor`   ẋ = s(x) f(x), s = max(1, ρ|K(x − x*)|/|f(x)|)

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
    "DirectionalDissipation",
    "ExponentialDissipation",
    "HybridDS",
    "Modifier",
    "SpeedFloor",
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
    """The innermost system that owns an embedding (unwraps :class:`Modifier` wrappers)."""
    while isinstance(system, Modifier):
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


class Modifier(DynamicalSystem):
    """A second-order system f(x, ẋ) plus an extra term: ``forward = base(x, v) + term(x, v)``."""

    order = 2

    def __init__(self, base: DynamicalSystem):
        if base.order != 2:
            raise ValueError(f"{type(self).__name__} modifies a second-order system; got order {base.order}")
        super().__init__(base.dim, base.attractor)
        self.base = base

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


def _unit(u: Tensor, eps: float) -> Tensor:
    return u / u.norm(dim=-1, keepdim=True).clamp_min(eps)


GATE_MODES = ("push", "pull")  # DirectionalDissipation(gate_mode=...): what the gate at rest takes away
PULL_ALLOWANCE = 0.5  # gate_mode="pull": the pull may oppose f1 at rest by up to this share of the push along f1
GATE_BAND = 0.1  # DirectionalDissipation(gate_at_rest=...): the gate ramps out over |F| in [1, 1 + band] λ_dir


def check_energy_levels(energy_cap: float | None, energy_floor: float | None, cap_band: float = 0.1,
                        descent_budget: float | None = None) -> None:
    """Refuse power limits of :class:`DirectionalDissipation` that are not positive (cap, floor,
    descent budget), a ``cap_band`` outside (0, 1], or a floor whose ramp, up to floor × (1 + band),
    overlaps the cap's, from cap × (1 − band) (ValueError naming the setting; config checks call it
    before a run starts)."""
    if descent_budget is not None and not float(descent_budget) > 0:
        raise ValueError(f"descent_budget must be positive, got {descent_budget}; or None (null) for off")
    if energy_cap is not None and not float(energy_cap) > 0:
        raise ValueError(f"energy_cap must be positive, got {energy_cap}; or None (null) for off")
    if energy_floor is not None and not float(energy_floor) > 0:
        raise ValueError(f"energy_floor must be positive, got {energy_floor}; or None (null) for off")
    if (energy_cap is not None or energy_floor is not None) and not 0 < float(cap_band) <= 1:
        raise ValueError(f"cap_band must be in (0, 1], got {cap_band}")
    if energy_cap is not None and energy_floor is not None \
            and not float(energy_floor) * (1.0 + float(cap_band)) <= float(energy_cap) * (1.0 - float(cap_band)):
        raise ValueError(f"energy_floor ({energy_floor:g}) must lie below energy_cap ({energy_cap:g}) with room for "
                         f"their ramps (floor × {1 + float(cap_band):g} ≤ cap × {1 - float(cap_band):g}): lower the "
                         "floor or raise the cap")


def check_gate(gate_at_rest: float | None, speed_scale: float | None, gate_mode: str = "push") -> None:
    """Refuse a ``gate_at_rest`` of :class:`DirectionalDissipation` that is not positive or has no
    ``speed_scale`` (ValueError naming both; config checks call it before a run starts)."""
    if gate_mode not in GATE_MODES:
        raise ValueError(f"gate_mode must be one of {GATE_MODES}, got {gate_mode!r}")
    if gate_at_rest is None:
        return
    if not float(gate_at_rest) > 0:
        raise ValueError(f"gate_at_rest must be positive (a multiple of speed_scale), got {gate_at_rest}; or null for off")
    if speed_scale is None:
        raise ValueError("gate_at_rest needs a speed_scale (the gate's speed is gate_at_rest x speed_scale); "
                         "set speed_scale or gate_at_rest=null")


class DirectionalDissipation(Modifier):
    """ẍ = f(x, ẋ) − λ_dir u (or − λ_dir G⁻¹u), u = ẋ/|ẋ| − f₁(x)/|f₁(x)|: steer the velocity
    toward a first-order field.

    Parameters
    ----------
    base : DynamicalSystem
        Second-order system f (a manifold system, with ``solve_metric`` / ``metric_norm``, when
        ``in_metric`` or ``norm="metric"``).
    reference : DynamicalSystem
        First-order reference f₁ (e.g. a trained first-order model of the same task).
    strength : float
        λ_dir (authors: 20 in simulation, 15 on the robot).
    eps : float
        Norms below eps are clamped (a zero velocity gives a unit push along f₁).
    in_metric : bool
        False: the paper's printed form, the term added to ẍ as is. True: the authors' code's form,
        the term added to the force inside G⁻¹(·) like K(x − x*) and Dẋ.
    norm : {"euclidean", "metric"}
        The length that makes ẋ and f₁ unit vectors: the paper's Euclidean |·|, or the base's metric
        |v|_G = sqrt(vᵀGv) = sqrt(|v|² + (∇ψ·v)²) (with ``in_metric=False`` only).
    energy_cap : float, optional
        A level of the base energy V (see Notes) above which the term may not raise V: there its
        component along ẋ that has positive power ⟨ẋ, w⟩_G is removed (a projection in G), so for a
        base with Theorem-1 damping (V̇ = −ẋᵀDẋ) V̇ ≤ 0 above the cap and the exact flow keeps
        V ≤ max(V(0), cap). It is ramped in from
        ``cap × (1 − cap_band)`` (continuous field). Below the cap the term is unchanged. None: off.
    cap_band : float
        Width of that ramp as a share of the cap, in (0, 1] (and of the floor's, above it).
    energy_floor : float, optional
        A level of V below which the term may not raise V either (the same projection, ramped out
        by ``floor × (1 + cap_band)``): the sublevel set {V ≤ floor} is then forward invariant for
        the exact flow of a Theorem-1 base, and with ``gate_mode="pull"`` (no equilibrium but x*)
        a region of attraction of x* by LaSalle's principle (see Notes, *cycles*). None: off.
    descent_budget : float, optional
        κ > 0: the term's power ⟨ẋ, w⟩_G may not exceed κ × (−∇φ₁·ẋ), the rate at which the
        reference's potential φ₁ = ½(x − x*)ᵀK₁(x − x*) falls (after the cap and floor; the excess
        removed along ẋ, as theirs). Then W = V + κφ₁ never rises for a Theorem-1 base: a Lyapunov
        function of the deployed system (see Notes, *descent budget*). Needs the reference's stiffness
        and the same x*. None: off.
    speed_scale : float, optional
        ε: the velocity's unit vector smoothed to ẋ/sqrt(|ẋ|² + ε²) (in the chosen norm), so that a
        state at rest feels the push λ_dir f₁/|f₁| without the friction −λ_dir ẋ/|ẋ| (see Notes,
        *stiction*). None: ẋ/max(|ẋ|, eps), the printed term.
    gate_at_rest : float, optional
        Needs ``speed_scale``. The push λ_dir f₁/|f₁| less its uphill part along ∇φ = K(x − x*) of
        the base's potential where a state at rest could balance it, weighted by
        ε_g²/(|ẋ|² + ε_g²), ε_g = ``gate_at_rest`` × ε: whole at rest, ≈ 1 % of it at ten times ε_g
        (see Notes, *spurious equilibria*). None: the push as printed.
    gate_mode : {"push", "pull"}
        What the gate at rest takes away: ``"push"``, the push's uphill part along K(x − x*), as
        above; ``"pull"``, instead the base's rest force f(x, 0)'s opposition to f₁ beyond half
        the push's own acceleration along f₁, with the same weight, everywhere (no reach to ramp
        out), the push left whole.

    Notes
    -----
    The forms differ in what they do to the energy V = ½ẋᵀGẋ + ½(x − x*)ᵀK(x − x*) of the base
    system (V̇ = −ẋᵀDẋ for Theorem-1 damping): an added acceleration a adds the power ẋᵀGa.

    * printed (Euclidean unit vectors, added as is): −λẋᵀGu has no sign where G ≠ I, it can pump
      energy in. LASA seed 0, 30 shapes (README): 32/3000 failed grid starts, 29 of them
      divergences (Zshape 15).
    * ``in_metric``: ẋᵀG(−λG⁻¹u) = −λ(|ẋ| − ẋᵀf₁/|f₁|) ≤ 0 (Cauchy–Schwarz), dissipative, but the
      push along a steep ∇ψ is divided by 1 + |∇ψ|²: 53/3000, mostly stalls (LShape 16, Snake 15).
    * ``norm="metric"``: u = ẋ/|ẋ|_G − f₁/|f₁|_G added as is, power −λ(|ẋ|_G − ⟨ẋ, f₁⟩_G/|f₁|_G) ≤ 0
      (Cauchy–Schwarz in G): dissipative like ``in_metric``, while the push along ∇ψ is divided
      only by sqrt(1 + |∇ψ|²) (a G-unit vector's Euclidean length). It equals the printed form
      where G = I. LASA seed 0 (README): Zshape 15 → 0 failed starts, but LShape 0 → 28, Angle
      0 → 9, all stalls where the trained K has a near-zero eigenvalue (no dissipative term can
      supply the energy to move along a flat potential).

    * ``energy_cap``: the printed form with its pumping switched off at high energy, so it keeps
      the push along f₁ (which stalled starts need, at low energy) but cannot drive V up without
      bound. It bounds V, not the position: with a near-zero eigenvalue of K the sublevel set of
      V is long. LASA seed 0, NShape (second order trained with ``data.settle_tail``; README):
      12 failed grid starts, blow-ups to 3e6 cm, without it; with the cap at 0.25 / 0.5 / 1 / 2 ×
      the training data's largest V: 3 / 17 / 6 / 13, the 17 and 13 with blow-ups again — which
      the exact flow cannot do under the cap: they are semi-implicit Euler's at dt 0.002 on the
      steep ψ, and the count is not monotone in the cap. An option, not a fix.

    * ``energy_floor``: the same projection at low energy. A trajectory whose V falls below the
      floor can no longer be pumped: V̇ = −ẋᵀDẋ + ⟨ẋ, w⟩_G ≤ −ẋᵀDẋ there, so it stays in
      {V ≤ floor}, and the largest invariant set in {ẋ = 0} is the set of equilibria, x* alone
      under the pull gate. *Cycles*: the pull gate rules out equilibria, not periodic orbits;
      LASA WShape, seed 2, 37 of the 100 grid starts end on one around x* (0.27–2.8 cm from it,
      up to 17 cm/s, V between 0.0016 and 0.24 × the data's largest V: pumped up by the term to
      the cap and back down through the damping, every cycle passing near x* at low energy). A
      floor above the orbit's lowest V catches it on its next pass (docs/reproduction.md).

    * ``descent_budget``: where the cap and the floor bound V, the budget bounds the energy the term
      may add by what the reference's potential loses: Ẇ = V̇ + κφ̇₁ = −ẋᵀDẋ + ⟨ẋ, w⟩_G + κ∇φ₁·ẋ ≤
      −ẋᵀDẋ, so W = ½|ẋ|²_G + φ + κφ₁ (radially unbounded) never rises, V ≤ W(0) (no blow-up), and
      the largest invariant set in {ẋ = 0} is the set of equilibria, x* alone under the pull gate:
      every trajectory of the exact flow that does not stick at rest (below) tends to x* (LaSalle;
      no cycle, since a cycle would need ∮Ẇ = 0 while ẋ ≠ 0). Moving along f₁ (φ₁ falls) the term
      may pump at up to κ|φ̇₁|; moving uphill in φ₁ it must brake, at a power κ∇φ₁·ẋ, a force of
      bounded size opposing ẋ (Coulomb-like, like the printed unit vector, so the projection
      switches at ẋ = 0, where the Filippov solution could hold a state whose rest acceleration
      points uphill in φ₁). The one-step velocity error at the demonstrations' states sees the
      braking where they climb φ₁ (RMSE grows with κ); the rollouts meet the budget where they lag
      behind f₁ or need more pumping than it allows (DTWD changes both ways). LASA WShape, seed 2
      (docs/reproduction.md): the cycle's 37 starts → 0 for κ = 0.1 … 10 (in units of the data's
      largest V per φ₁'s largest), 5 at 0.01; on all 30 shapes of seed 2 at κ = 1,
      0 of 3000 after the grid check's finer-step re-run.

    In every form the term vanishes when ẋ is aligned with f₁(x); the printed one is bounded by
    2λ_dir, the metric one by 2λ_dir in G-length.

    *Stiction.* −λ_dir ẋ/|ẋ| is Coulomb friction of magnitude λ_dir: a state at rest where the
    rest of the force, F = f(x, 0) + λ_dir f₁/|f₁| (printed form), has |F| ≤ λ_dir never moves
    (the Filippov solution of the discontinuous term stays at rest; with the clamp ``eps`` it creeps
    at ≈ eps |F|/λ_dir). That happens wherever the base's pull at rest and f₁ disagree by more than
    90° (|F| ≤ λ_dir ⟺ f₁·f(x, 0)/|f₁| ≤ −|f(x, 0)|²/(2λ_dir)), for any λ_dir. LASA seed 0: 593 of the
    3000 grid starts lie in that set; explicit time stepping chatters out of it at a speed ∝ dt
    (semi-implicit Euler: ≈ dt|F|), which is why the grid check at dt 0.002 sees few of them.
    ``speed_scale`` ε removes the friction at rest (the term is λ_dir f₁/|f₁| there) and turns it
    into a viscous −λ_dir ẋ/ε below speeds ≈ ε; where f(x, 0) opposes f₁ the state then moves
    along f₁ at ≈ ε(1 − r)/sqrt(r(2 − r)), r = |f(x, 0)|/λ_dir < 1.

    *Spurious equilibria.* Without friction a state at rest is an equilibrium iff the base's pull
    f(x, 0) = −G⁻¹K(x − x*) equals −λ_dir f₁/|f₁|: the push exactly cancelling the pull, which
    needs f₁ to point uphill in φ (f₁·K(x − x*) > 0) — possible, since the first-order model
    descends its own potential, not the base's. Such points are stable equilibria off x*: LASA
    Line, seed 1, 5 of the 100 grid starts settle at two of them, 5.8 and 6.0 cm from x*, at
    every step and with RK4 (README). ``gate_at_rest`` removes the push's uphill part p_up (along
    n = K(x − x*), x̃ = x − x*) at rest where the rest force F (the acceleration at rest; inside
    G⁻¹, G times it) has |F| ≤ λ_dir — the former stiction set —, ramped out by |F| = 1.1 λ_dir.
    No state at rest is then balanced but x*: where the gate is whole, ⟨F_gated, n⟩ =
    −(Kx̃)ᵀG⁻¹(Kx̃) (inside G⁻¹: −|Kx̃|²) + λ_dir × a push with no uphill part < 0; elsewhere
    F_gated = 0 would need F = λ_dir w p_up, |F| ≤ λ_dir w |push| ≤ λ_dir, where w = 1. Its weight
    ε_g²/(|ẋ|² + ε_g²) leaves moving states as they were. The smoothed term lets a start in the
    former stiction set creep along f₁ against the pull at speeds ≈ ε (which is how the deployed
    column follows the demonstrations there; the equilibria are where that creep stops): a gate
    at ε_g = ε slows that creep too (LASA Angle, seed 0: DTWD 245 → 392 mm), one at 0.1 ε lets
    the states near a former equilibrium out too slowly (NShape, seed 1: 2 starts still there
    after 300 s); 0.3 ε frees all 8 that seed 1's deployment held (Line 5, NShape 2, RShape 1)
    with DTWD within 2 % on 13 of 14 shapes measured, but slows the final approach where the
    pull is weak and f₁ disagrees with it (Angle, seed 0, full grid: 8/100 starts 0.05–0.07 cm
    short of x* after 300 s, 0 without the gate; README).

    ``gate_mode="pull"`` keeps the push and takes the opposition from the other side: at rest the
    acceleration is f(x, 0) − min(⟨f(x, 0), f̂₁⟩ + a/2, 0) f̂₁ + the push term, a = the push term's
    component along f̂₁ (λ_dir for the printed form, λ_dir f̂₁ᵀG⁻¹f̂₁ inside G⁻¹): the pull may oppose
    f₁ by up to half the push (``PULL_ALLOWANCE``), no more, so the component along f̂₁ is ≥ a/2 > 0
    wherever f₁ ≠ 0 and no state at rest but x* is an equilibrium, in every form, with no reach or
    ramp that could hide one. Where the pull opposes f₁ by less than that nothing changes (on the
    LASA data measured, everywhere: NShape, seed 1, 0 of 5049 samples), so the approach along the
    demonstrations and into x* is not slowed. The guarantee is about equilibria, not cycles: with
    no allowance, at ε_g = 0.3 ε a start of NShape, seed 1, ends in a relaxation cycle 7.7 cm from
    x* (creeping along f₁ at ≈ ε_g, snapped back by the pull once faster); with it, no grid start
    of the shapes measured fails (README).
    """

    def __init__(self, base: DynamicalSystem, reference: DynamicalSystem, strength: float = 20.0, eps: float = 1e-9,
                 in_metric: bool = False, norm: str = "euclidean", energy_cap: float | None = None,
                 cap_band: float = 0.1, speed_scale: float | None = None, gate_at_rest: float | None = None,
                 gate_mode: str = "push", energy_floor: float | None = None, descent_budget: float | None = None):
        super().__init__(base)
        if reference.order != 1:
            raise ValueError("the directional-dissipation reference must be a first-order system")
        if norm not in ("euclidean", "metric"):
            raise ValueError(f"directional dissipation norm must be 'euclidean' or 'metric', got {norm!r}")
        if in_metric and norm == "metric":
            raise ValueError("directional dissipation: in_metric=True with norm='metric' has no sign in the energy; "
                             "use one of them")
        need = "solve_metric" if in_metric else "metric_norm" if norm == "metric" else None
        if need and not callable(getattr(base, need, None)):
            raise ValueError(f"directional dissipation {'inside the metric' if in_metric else 'in the metric norm'} "
                             f"needs a manifold base system; {type(base).__name__} has none, use in_metric=False, "
                             "norm='euclidean'")
        try:
            check_energy_levels(energy_cap, energy_floor, cap_band, descent_budget)
        except ValueError as err:
            raise ValueError(f"directional dissipation {err}") from None
        if energy_cap is not None or energy_floor is not None:
            if not (callable(getattr(base, "metric_norm", None)) and callable(getattr(base, "potential", None))):
                raise ValueError(f"an energy cap or floor needs a manifold base system (metric and potential); "
                                 f"{type(base).__name__} has none, use energy_cap=None, energy_floor=None")
        if descent_budget is not None:
            if not (callable(getattr(base, "metric_norm", None)) and callable(getattr(reference, "stiffness", None))):
                raise ValueError(f"a descent budget needs a manifold base (metric) and a reference with a stiffness "
                                 f"K₁; {type(base).__name__} / {type(reference).__name__} lack one, use "
                                 "descent_budget=None")
            if not torch.allclose(base.attractor.to(torch.float64), reference.attractor.to(torch.float64)):
                raise ValueError("a descent budget needs the base and the reference to share their attractor x*; "
                                 "train both on the same demonstrations")
        if speed_scale is not None and not float(speed_scale) > 0:
            raise ValueError(f"directional dissipation speed_scale must be positive, got {speed_scale}; or None for "
                             "the printed unit vector")
        try:
            check_gate(gate_at_rest, speed_scale, gate_mode)
        except ValueError as err:
            raise ValueError(f"directional dissipation {err}") from None
        if gate_at_rest is not None and gate_mode == "push" and not callable(getattr(base, "stiffness", None)):
            raise ValueError(f"directional dissipation gate_at_rest needs a base system with a stiffness K; "
                             f"{type(base).__name__} has none, use gate_at_rest=None")
        self.gate_at_rest = None if gate_at_rest is None else float(gate_at_rest)
        self.gate_mode = gate_mode
        self.speed_scale = None if speed_scale is None else float(speed_scale)
        self.reference, self.strength, self.eps = reference, float(strength), float(eps)
        self.in_metric, self.norm = bool(in_metric), norm
        self.energy_cap = None if energy_cap is None else float(energy_cap)
        self.cap_band = float(cap_band)
        self.energy_floor = None if energy_floor is None else float(energy_floor)
        self.descent_budget = None if descent_budget is None else float(descent_budget)

    def _limited(self) -> bool:
        """Whether the term's power is limited at all (cap, floor or budget)."""
        return self.energy_cap is not None or self.energy_floor is not None or self.descent_budget is not None

    def _capped(self, x: Tensor, v: Tensor, w: Tensor) -> Tensor:
        """``w`` less its energy-raising part along ẋ where V is near or above the cap, or near or
        below the floor; then, with a descent budget κ, less what its power ⟨ẋ, w⟩_G has beyond
        κ × the reference's descent rate −K₁(x − x*)·ẋ."""
        nv, npl, nmi = self.base.metric_norm(x, torch.stack([v, v + w, v - w]))   # one ∇ψ for the three
        power = 0.25 * (npl ** 2 - nmi ** 2)                                        # ⟨ẋ, w⟩_G by polarisation
        speed2 = (nv ** 2).clamp_min(self.eps ** 2)
        if self.energy_cap is not None or self.energy_floor is not None:
            cut = self._ramp(x, nv) * power.clamp_min(0.0)
            w, power = w - cut / speed2 * v, power - cut
        if self.descent_budget is not None:
            grad1 = (x - self.reference.attractor.to(x)) @ self.reference.stiffness().to(x)   # ∇φ₁ (K₁ symmetric)
            allowed = -self.descent_budget * (grad1 * v).sum(-1, keepdim=True)            # κ × (−φ̇₁)
            w = w - (power - allowed).clamp_min(0.0) / speed2 * v
        return w

    def _ramp(self, x: Tensor, nv: Tensor) -> Tensor:
        """The cap's and floor's weight in [0, 1] on the energy-raising part of the term."""
        energy = 0.5 * nv ** 2 + self.base.potential(x).unsqueeze(-1)   # base.energy, from the norm at hand
        ramp = torch.zeros_like(energy)
        if self.energy_cap is not None:
            low = self.energy_cap * (1.0 - self.cap_band)
            ramp = ((energy - low) / (self.energy_cap - low)).clamp(0.0, 1.0)
        if self.energy_floor is not None:
            high = self.energy_floor * (1.0 + self.cap_band)
            ramp = torch.maximum(ramp, ((high - energy) / (high - self.energy_floor)).clamp(0.0, 1.0))
        return ramp

    def _speed(self, nv: Tensor) -> Tensor:
        """The length that divides ẋ: max(|ẋ|, eps), or sqrt(|ẋ|² + ε²) with a speed scale."""
        return nv.clamp_min(self.eps) if self.speed_scale is None else torch.sqrt(nv * nv + self.speed_scale ** 2)

    def _rest_force(self, x: Tensor, push: Tensor) -> Tensor:
        """The force at rest besides the friction, F: f(x, 0) + λ push (inside G⁻¹: G f(x, 0) + λ push)."""
        rest = self.base(x, torch.zeros_like(x))
        if self.in_metric:
            rest = (self.base.metric(x) @ rest.unsqueeze(-1)).squeeze(-1)
        return rest + self.strength * push

    def _rest_weight(self, nv: Tensor) -> Tensor:
        """The gates' weight ε_g²/(|ẋ|² + ε_g²), |ẋ| in the term's norm, ε_g = ``gate_at_rest`` × ε."""
        slow = (self.gate_at_rest * self.speed_scale) ** 2
        return slow / (nv * nv + slow)

    def _gated(self, x: Tensor, nv: Tensor, push: Tensor) -> Tensor:
        """``push`` less its uphill part along n = K(x − x*) where a state at rest could balance it
        (|F| ≤ λ_dir, ramped out by 1.1 λ_dir), weighted by ε_g²/(|ẋ|² + ε_g²)."""
        n = (x - self.base.attractor.to(x)) @ self.base.stiffness().to(x)      # K symmetric: ∇φ
        uphill = ((push * n).sum(-1, keepdim=True) / (n * n).sum(-1, keepdim=True).clamp_min(self.eps ** 2))
        near = ((1.0 + GATE_BAND) - self._rest_force(x, push).norm(dim=-1, keepdim=True) / self.strength) / GATE_BAND
        weight = near.clamp(0.0, 1.0) * self._rest_weight(nv)
        return push - weight * uphill.clamp_min(0.0) * n

    def _yield(self, x: Tensor, nv: Tensor, f1: Tensor, push: Tensor) -> Tensor:
        """``gate_mode="pull"``: the acceleration that caps the opposition of the base's rest force
        f(x, 0) to f₁ at ``PULL_ALLOWANCE`` × the push's own acceleration along f₁ at rest,
        weighted like the push gate (:meth:`_rest_weight`)."""
        rest = self.base(x, torch.zeros_like(x))
        unit = _unit(f1, self.eps)
        drive = self.strength * (self.base.solve_metric(x, push) if self.in_metric else push)  # the push at rest
        allowed = PULL_ALLOWANCE * (drive * unit).sum(-1, keepdim=True)
        excess = ((rest * unit).sum(-1, keepdim=True) + allowed).clamp_max(0.0)
        return -self._rest_weight(nv) * excess * unit

    def term(self, x: Tensor, v: Tensor) -> Tensor:
        f1 = self.reference(x)
        if self.norm == "metric":
            nv, nf = self.base.metric_norm(x, torch.stack([v, f1]))  # one ∇ψ for both
            push = f1 / nf.clamp_min(self.eps)
        else:
            nv, push = v.norm(dim=-1, keepdim=True), _unit(f1, self.eps)
        if self.gate_at_rest is not None and self.gate_mode == "push":
            push = self._gated(x, nv, push)
        u = v / self._speed(nv) - push
        if self.in_metric:
            u = self.base.solve_metric(x, u)
        w = -self.strength * u
        if self.gate_at_rest is not None and self.gate_mode == "pull":
            w = w + self._yield(x, nv, f1, push)
        return self._capped(x, v, w) if self._limited() else w

    def stuck_at_rest(self, x: Tensor) -> Tensor:
        """Which states x (B, d), at rest, the term's friction −λ_dir ẋ/|ẋ| holds there forever (B,) bool:
        the exact (Filippov) flow stays at rest iff the rest of the force F at ẋ = 0 is within the
        friction's reach, |F| ≤ λ_dir in the length the term uses — printed: F = f(x, 0) + λf₁/|f₁|;
        inside G⁻¹: F = G f(x, 0) + λf₁/|f₁|; metric unit vectors: |F|_G with F = f(x, 0) + λf₁/|f₁|_G.
        None is held with a ``speed_scale`` (no friction at rest)."""
        with torch.no_grad():
            if self.speed_scale is not None:
                return torch.zeros(x.shape[0], dtype=torch.bool)
            rest = self.base(x, torch.zeros_like(x))
            f1 = self.reference(x)
            lam = self.strength
            if self.norm == "metric":
                force = rest + lam * f1 / self.base.metric_norm(x, f1).clamp_min(self.eps)
                return self.base.metric_norm(x, force)[..., 0] <= lam
            if self.in_metric:
                rest = (self.base.metric(x) @ rest.unsqueeze(-1)).squeeze(-1)
            return (rest + lam * _unit(f1, self.eps)).norm(dim=-1) <= lam

    def rebuild(self, base):
        return DirectionalDissipation(base, self.reference, self.strength, self.eps, self.in_metric, self.norm,
                                      self.energy_cap, self.cap_band, self.speed_scale, self.gate_at_rest,
                                      self.gate_mode, self.energy_floor, self.descent_budget)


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


# --------------------------------------------------------------------------------------------
# Time reparametrisation (first order)
# --------------------------------------------------------------------------------------------


class SpeedFloor(DynamicalSystem):
    """ẋ = s(x) f(x), s = max(1, ρ|K(x − x*)|/|f(x)|): a first-order flow never slower than ρ times
    the flat-space speed |K(x − x*)|.

    The gradient flow f = −G⁻¹K(x − x*) crawls where K(x − x*) is nearly parallel to a steep ∇ψ
    (speed |K(x − x*)|/(1 + |∇ψ|²)); on LASA a few grid starts take hours of simulated time to
    arrive (README). A positive scalar factor only reparametrises time: the orbits are those of
    f, φ = ½(x − x*)ᵀK(x − x*) is still a strict Lyapunov function (φ̇ = s ∇φᵀf =
    −s (Kx̃)ᵀG⁻¹(Kx̃) < 0 for x̃ = x − x* ≠ 0), and x* is still the only equilibrium. Where f is at
    least ρ|K(x − x*)| fast it is f unchanged (on LASA at ρ = 0.02 the test RMSE moves by at
    most 4 %: the floor acts off the data and near x*); elsewhere the speed is ρ|K(x − x*)| along
    f's direction. s is continuous and ≥ 1, so the field is
    Lipschitz where f is. (The paper's related work recalls such a rescaling in diffeomorphic DS
    learning to recover the demonstrated speed profile.)

    Parameters
    ----------
    base : DynamicalSystem
        A first-order system with a ``stiffness()`` (K) and ``attractor``: a trained
        :class:`~geods_cli.dynamics.systems.FirstOrderDS` or its batched numpy twin.
    floor : float
        ρ > 0, the slowest speed allowed as a fraction of |K(x − x*)|.
    eps : float
        |f| below eps is clamped (at x*, f = 0 and s = 1).
    """

    order = 1

    def __init__(self, base, floor: float = 0.02, eps: float = 1e-300):
        if base.order != 1:
            raise ValueError(f"SpeedFloor reparametrises a first-order system; got order {base.order}")
        if not floor > 0:
            raise ValueError(f"the speed floor must be positive, got {floor}")
        if not callable(getattr(base, "stiffness", None)):
            raise ValueError("SpeedFloor needs a base system with a stiffness K (a manifold first-order DS)")
        super().__init__(base.dim, base.attractor)
        self.base, self.floor, self.eps = base, float(floor), float(eps)

    def scale(self, x: Tensor, f: Tensor) -> Tensor:
        """s(x) of shape (B, 1) given f = base(x)."""
        flat = ((x - self.attractor) @ self.base.stiffness().t()).norm(dim=-1, keepdim=True)
        return (self.floor * flat / f.norm(dim=-1, keepdim=True).clamp_min(self.eps)).clamp_min(1.0)

    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        f = self.base(x)
        return self.scale(x, f) * f
