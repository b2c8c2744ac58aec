"""Directional dissipation of a second-order system toward a first-order field (docs/design.md
§2.6–2.7): ẍ = f(x, ẋ) − λ_dir (ẋ/|ẋ| − f₁(x)/|f₁(x)|) (or G⁻¹ of it), with its options (smoothed
unit vector, gate at rest, energy cap and floor, descent budget; :class:`DirectionalParams`), written
once for torch tensors and numpy arrays (:mod:`geods_cli.dynamics.arrays`): around a torch model, or
around :class:`~geods_cli.dynamics.fast.NumpyDS` fields at one state or a batch (the robot's control
loop). :mod:`geods_cli.dynamics.deployed` re-exports it with the other deployed forms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from geods_cli.dynamics import arrays as ar
from geods_cli.dynamics.modifiers import Modifier
from geods_cli.dynamics.systems import DynamicalSystem, ManifoldField

__all__ = ["GATE_BAND", "GATE_MODES", "PULL_ALLOWANCE", "DirectionalDissipation", "DirectionalParams",
           "check_energy_levels", "check_gate"]

GATE_MODES = ("push", "pull")  # DirectionalParams.gate_mode: what the gate at rest takes away
PULL_ALLOWANCE = 0.5  # gate_mode="pull": the pull may oppose f1 at rest by up to this share of the push along f1
GATE_BAND = 0.1  # gate_mode="push": the gate ramps out over |F| in [1, 1 + band] λ_dir


# --------------------------------------------------------------------------------------------
# Directional dissipation (second order)
# --------------------------------------------------------------------------------------------


def check_energy_levels(energy_cap: float | None, energy_floor: float | None, cap_band: float = 0.1,
                        descent_budget: float | None = None) -> None:
    """Refuse power limits of the directional term that are not positive (cap, floor, descent
    budget), a ``cap_band`` outside (0, 1], or a floor whose ramp, up to floor × (1 + band),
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
    """Refuse a ``gate_mode`` not in :data:`GATE_MODES`, or a ``gate_at_rest`` that is not positive
    or has no ``speed_scale`` (ValueError naming both; config checks call it before a run starts)."""
    if gate_mode not in GATE_MODES:
        raise ValueError(f"gate_mode must be one of {GATE_MODES}, got {gate_mode!r}")
    if gate_at_rest is None:
        return
    if not float(gate_at_rest) > 0:
        raise ValueError(f"gate_at_rest must be positive (a multiple of speed_scale), got {gate_at_rest}; or null for off")
    if speed_scale is None:
        raise ValueError("gate_at_rest needs a speed_scale (the gate's speed is gate_at_rest x speed_scale); "
                         "set speed_scale or gate_at_rest=null")


def _optional(value) -> float | None:
    return None if value is None else float(value)


@dataclass(frozen=True)
class DirectionalParams:
    """The parameters of :class:`DirectionalDissipation`. Checked on construction (ValueError naming
    the setting).

    Attributes
    ----------
    strength : float
        λ_dir (authors: 20 in simulation, 15 on the robot).
    eps : float
        |ẋ| below eps is clamped (a zero velocity gives a unit push along f₁); so is |f₁| unless
        ``reference_eps`` is given.
    reference_eps : float, optional
        |f₁| below it is clamped (None: ``eps``).
    in_metric : bool
        False: the paper's printed form, the term added to ẍ as is. True: the authors' code's form,
        the term added to the force inside G⁻¹(·) like K(x − x*) and Dẋ.
    norm : {"euclidean", "metric"}
        The length that makes ẋ and f₁ unit vectors: the paper's Euclidean |·|, or the base's metric
        |v|_G = sqrt(vᵀGv) = sqrt(|v|² + (∇ψ·v)²) (with ``in_metric=False`` only).
    energy_cap : float, optional
        A level of the base energy V above which the term may not raise V: there its component
        along ẋ that has positive power ⟨ẋ, w⟩_G is removed (a projection in G), so for a base with
        Theorem-1 damping (V̇ = −ẋᵀDẋ) V̇ ≤ 0 above the cap and the exact flow keeps
        V ≤ max(V(0), cap). Ramped in from ``cap × (1 − cap_band)`` (continuous field); below the
        cap the term is unchanged. None: off.
    cap_band : float
        Width of that ramp as a share of the cap, in (0, 1] (and of the floor's, above it).
    energy_floor : float, optional
        A level of V below which the term may not raise V either (the same projection, ramped out
        by ``floor × (1 + cap_band)``): the sublevel set {V ≤ floor} is then forward invariant for
        the exact flow of a Theorem-1 base, and with ``gate_mode="pull"`` (no equilibrium but x*)
        a region of attraction of x* by LaSalle's principle. None: off.
    descent_budget : float, optional
        κ > 0: the term's power ⟨ẋ, w⟩_G may not exceed κ × (−∇φ₁·ẋ), the rate at which the
        reference's potential φ₁ = ½(x − x*)ᵀK₁(x − x*) falls (after the cap and floor; the excess
        removed along ẋ, as theirs). Then W = V + κφ₁ never rises for a Theorem-1 base: a Lyapunov
        function of the deployed system. Needs the reference's stiffness and the same x*. None: off.
    speed_scale : float, optional
        ε: the velocity's unit vector smoothed to ẋ/sqrt(|ẋ|² + ε²) (in the chosen norm), so that a
        state at rest feels the push λ_dir f₁/|f₁| without the friction −λ_dir ẋ/|ẋ|. None:
        ẋ/max(|ẋ|, eps), the printed term.
    gate_at_rest : float, optional
        Needs ``speed_scale``. The gate's speed ε_g = ``gate_at_rest`` × ε; its weight
        ε_g²/(|ẋ|² + ε_g²) is whole at rest and ≈ 1 % at ten times ε_g. None: no gate.
    gate_mode : {"push", "pull"}
        What the gate at rest takes away: ``"push"``, the push's uphill part along ∇φ = K(x − x*)
        of the base's potential where a state at rest could balance it; ``"pull"``, instead the
        base's rest force f(x, 0)'s opposition to f₁ beyond :data:`PULL_ALLOWANCE` × the push's own
        acceleration along f₁, everywhere (no reach to ramp out), the push left whole.
    """

    strength: float = 20.0
    eps: float = 1e-9
    in_metric: bool = False
    norm: str = "euclidean"
    energy_cap: float | None = None
    cap_band: float = 0.1
    speed_scale: float | None = None
    gate_at_rest: float | None = None
    gate_mode: str = "push"
    energy_floor: float | None = None
    descent_budget: float | None = None
    reference_eps: float | None = None

    def __post_init__(self):
        if self.norm not in ("euclidean", "metric"):
            raise ValueError(f"directional dissipation norm must be 'euclidean' or 'metric', got {self.norm!r}")
        if self.in_metric and self.norm == "metric":
            raise ValueError("directional dissipation: in_metric=True with norm='metric' has no sign in the energy; "
                             "use one of them")
        try:
            check_energy_levels(self.energy_cap, self.energy_floor, self.cap_band, self.descent_budget)
        except ValueError as err:
            raise ValueError(f"directional dissipation {err}") from None
        if self.speed_scale is not None and not float(self.speed_scale) > 0:
            raise ValueError(f"directional dissipation speed_scale must be positive, got {self.speed_scale}; or None "
                             "for the printed unit vector")
        try:
            check_gate(self.gate_at_rest, self.speed_scale, self.gate_mode)
        except ValueError as err:
            raise ValueError(f"directional dissipation {err}") from None
        typed = dict(strength=float(self.strength), eps=float(self.eps), in_metric=bool(self.in_metric),
                     energy_cap=_optional(self.energy_cap), cap_band=float(self.cap_band),
                     speed_scale=_optional(self.speed_scale), gate_at_rest=_optional(self.gate_at_rest),
                     energy_floor=_optional(self.energy_floor), descent_budget=_optional(self.descent_budget),
                     reference_eps=_optional(self.reference_eps))
        for name, value in typed.items():
            object.__setattr__(self, name, value)

    @property
    def unit_eps(self) -> float:
        """The clamp of |f₁|: ``reference_eps``, else ``eps``."""
        return self.eps if self.reference_eps is None else self.reference_eps

    @property
    def printed(self) -> bool:
        """Whether this is the paper's printed term, with no option set."""
        return (not self.in_metric and self.norm == "euclidean" and self.speed_scale is None
                and self.gate_at_rest is None and self.energy_cap is None and self.energy_floor is None
                and self.descent_budget is None)

    @property
    def limited(self) -> bool:
        """Whether the term's power is limited at all (cap, floor or budget)."""
        return self.energy_cap is not None or self.energy_floor is not None or self.descent_budget is not None


def _unit(u, eps: float):
    return u / ar.clamp_min(ar.norm(u), eps)


class DirectionalDissipation(Modifier):
    """ẍ = f(x, ẋ) − λ_dir u (or − λ_dir G⁻¹u), u = ẋ/|ẋ| − f₁(x)/|f₁(x)|: steer the velocity
    toward a first-order field.

    Parameters
    ----------
    base : DynamicalSystem
        Second-order system f. A manifold system (:class:`~geods_cli.dynamics.systems.ManifoldDS`,
        or its batched numpy twin) for the metric forms (``in_metric``, ``norm="metric"``), the
        energy cap and floor, the descent budget and the push gate.
    reference : DynamicalSystem
        First-order reference f₁ (e.g. a trained first-order model of the same task); a
        :class:`~geods_cli.dynamics.systems.FirstOrderDS` (or its numpy twin) for the descent budget.
    params : DirectionalParams
        λ_dir and the options of the term.

    Raises
    ------
    ValueError
        For a base or reference of another order, or a base or reference of a kind an option
        needs (named in the message).

    Notes
    -----
    The forms differ in what they do to the energy V = ½ẋᵀGẋ + ½(x − x*)ᵀK(x − x*) of the base
    system (V̇ = −ẋᵀDẋ for Theorem-1 damping): an added acceleration a adds the power ẋᵀGa.

    * printed (Euclidean unit vectors, added as is): −λẋᵀGu has no sign where G ≠ I, it can pump
      energy in.
    * ``in_metric``: ẋᵀG(−λG⁻¹u) = −λ(|ẋ| − ẋᵀf₁/|f₁|) ≤ 0 (Cauchy–Schwarz), dissipative, but the
      push along a steep ∇ψ is divided by 1 + |∇ψ|².
    * ``norm="metric"``: u = ẋ/|ẋ|_G − f₁/|f₁|_G added as is, power −λ(|ẋ|_G − ⟨ẋ, f₁⟩_G/|f₁|_G) ≤ 0
      (Cauchy–Schwarz in G): dissipative like ``in_metric``, while the push along ∇ψ is divided
      only by sqrt(1 + |∇ψ|²) (a G-unit vector's Euclidean length). It equals the printed form
      where G = I. No dissipative term can supply the energy to move along a flat potential (a
      near-zero eigenvalue of K).

    * ``energy_cap``: the printed form with its pumping switched off at high energy, so it keeps
      the push along f₁ at low energy but cannot drive V up without bound. It bounds V, not the
      position: with a near-zero eigenvalue of K the sublevel set of V is long. The bound is the
      exact flow's; an explicit integrator on a steep ψ can still blow up.

    * ``energy_floor``: the same projection at low energy. A trajectory whose V falls below the
      floor can no longer be pumped: V̇ = −ẋᵀDẋ + ⟨ẋ, w⟩_G ≤ −ẋᵀDẋ there, so it stays in
      {V ≤ floor}, and the largest invariant set in {ẋ = 0} is the set of equilibria, x* alone
      under the pull gate. *Cycles*: the pull gate rules out equilibria, not periodic orbits (a
      cycle pumped up by the term to the cap and back down through the damping); a floor above
      the orbit's lowest V catches it on its next pass.

    * ``descent_budget``: where the cap and the floor bound V, the budget bounds the energy the term
      may add by what the reference's potential loses: Ẇ = V̇ + κφ̇₁ = −ẋᵀDẋ + ⟨ẋ, w⟩_G + κ∇φ₁·ẋ ≤
      −ẋᵀDẋ, so W = ½|ẋ|²_G + φ + κφ₁ (radially unbounded) never rises, V ≤ W(0) (no blow-up), and
      the largest invariant set in {ẋ = 0} is the set of equilibria, x* alone under the pull gate:
      every trajectory of the exact flow that does not stick at rest (below) tends to x* (LaSalle;
      no cycle, since a cycle would need ∮Ẇ = 0 while ẋ ≠ 0). Moving along f₁ (φ₁ falls) the term
      may pump at up to κ|φ̇₁|; moving uphill in φ₁ it must brake, at a power κ∇φ₁·ẋ, a force of
      bounded size opposing ẋ (Coulomb-like, like the printed unit vector, so the projection
      switches at ẋ = 0, where the Filippov solution could hold a state whose rest acceleration
      points uphill in φ₁).

    In every form the term vanishes when ẋ is aligned with f₁(x); the printed one is bounded by
    2λ_dir, the metric one by 2λ_dir in G-length.

    *Stiction.* −λ_dir ẋ/|ẋ| is Coulomb friction of magnitude λ_dir: a state at rest where the
    rest of the force, F = f(x, 0) + λ_dir f₁/|f₁| (printed form), has |F| ≤ λ_dir never moves
    (the Filippov solution of the discontinuous term stays at rest; with the clamp ``eps`` it creeps
    at ≈ eps |F|/λ_dir). That happens wherever the base's pull at rest and f₁ disagree by more than
    90° (|F| ≤ λ_dir ⟺ f₁·f(x, 0)/|f₁| ≤ −|f(x, 0)|²/(2λ_dir)), for any λ_dir; explicit time
    stepping chatters out of that set at a speed ∝ dt (semi-implicit Euler: ≈ dt|F|).
    ``speed_scale`` ε removes the friction at rest (the term is λ_dir f₁/|f₁| there) and turns it
    into a viscous −λ_dir ẋ/ε below speeds ≈ ε; where f(x, 0) opposes f₁ the state then moves
    along f₁ at ≈ ε(1 − r)/sqrt(r(2 − r)), r = |f(x, 0)|/λ_dir < 1.

    *Spurious equilibria.* Without friction a state at rest is an equilibrium iff the base's pull
    f(x, 0) = −G⁻¹K(x − x*) equals −λ_dir f₁/|f₁|: the push exactly cancelling the pull, which
    needs f₁ to point uphill in φ (f₁·K(x − x*) > 0) — possible, since the first-order model
    descends its own potential, not the base's. Such points are stable equilibria off x*.
    ``gate_mode="push"`` removes the push's uphill part p_up (along n = K(x − x*), x̃ = x − x*) at
    rest where the rest force F (the acceleration at rest; inside G⁻¹, G times it) has
    |F| ≤ λ_dir — the former stiction set —, ramped out by |F| = (1 + :data:`GATE_BAND`) λ_dir.
    No state at rest is then balanced but x*: where the gate is whole, ⟨F_gated, n⟩ =
    −(Kx̃)ᵀG⁻¹(Kx̃) (inside G⁻¹: −|Kx̃|²) + λ_dir × a push with no uphill part < 0; elsewhere
    F_gated = 0 would need F = λ_dir w p_up, |F| ≤ λ_dir w |push| ≤ λ_dir, where w = 1. Its weight
    ε_g²/(|ẋ|² + ε_g²) leaves moving states as they were. The smoothed term lets a start in the
    former stiction set creep along f₁ against the pull at speeds ≈ ε; a gate slows that creep
    too, the more so the larger ε_g, and slows the final approach where the pull is weak and f₁
    disagrees with it.

    ``gate_mode="pull"`` keeps the push and takes the opposition from the other side: at rest the
    acceleration is f(x, 0) − min(⟨f(x, 0), f̂₁⟩ + a/2, 0) f̂₁ + the push term, a = the push term's
    component along f̂₁ (λ_dir for the printed form, λ_dir f̂₁ᵀG⁻¹f̂₁ inside G⁻¹): the pull may oppose
    f₁ by up to half the push (:data:`PULL_ALLOWANCE`), no more, so the component along f̂₁ is ≥ a/2 > 0
    wherever f₁ ≠ 0 and no state at rest but x* is an equilibrium, in every form, with no reach or
    ramp that could hide one. Where the pull opposes f₁ by less than that nothing changes, so the
    approach along the demonstrations and into x* is not slowed. The guarantee is about
    equilibria, not cycles: without the allowance a creep along f₁ at ≈ ε_g, snapped back by the
    pull once faster, can settle on a relaxation cycle.
    """

    def __init__(self, base: DynamicalSystem, reference: DynamicalSystem,
                 params: DirectionalParams = DirectionalParams()):
        super().__init__(base)
        p = params
        if reference.order != 1:
            raise ValueError("the directional-dissipation reference must be a first-order system")
        manifold = isinstance(base, ManifoldField)
        if (p.in_metric or p.norm == "metric") and not manifold:
            raise ValueError(f"directional dissipation {'inside the metric' if p.in_metric else 'in the metric norm'} "
                             f"needs a manifold base system (a ManifoldDS); {type(base).__name__} is none, use "
                             "in_metric=False, norm='euclidean'")
        if (p.energy_cap is not None or p.energy_floor is not None) and not manifold:
            raise ValueError(f"an energy cap or floor needs a manifold base system (metric and potential: a ManifoldDS); "
                             f"{type(base).__name__} is none, use energy_cap=None, energy_floor=None")
        if p.descent_budget is not None:
            if not (manifold and isinstance(reference, ManifoldField)):
                raise ValueError(f"a descent budget needs a manifold base (metric: a ManifoldDS) and a reference with a "
                                 f"stiffness K₁ (a FirstOrderDS); {type(base).__name__} / {type(reference).__name__} "
                                 "are not, use descent_budget=None")
            if not np.allclose(ar.numpy(base.attractor), ar.numpy(reference.attractor)):
                raise ValueError("a descent budget needs the base and the reference to share their attractor x*; "
                                 "train both on the same demonstrations")
        if p.gate_at_rest is not None and p.gate_mode == "push" and not manifold:
            raise ValueError(f"directional dissipation gate_at_rest needs a base system with a stiffness K (a "
                             f"ManifoldDS); {type(base).__name__} is none, use gate_at_rest=None")
        self.reference, self.params = reference, params

    def _capped(self, x: Tensor, v: Tensor, w: Tensor) -> Tensor:
        """``w`` less its energy-raising part along ẋ where V is near or above the cap, or near or
        below the floor; then, with a descent budget κ, less what its power ⟨ẋ, w⟩_G has beyond
        κ × the reference's descent rate −K₁(x − x*)·ẋ."""
        p = self.params
        sq, power = self.base.metric_inner(x, ar.stack([v, v]), ar.stack([v, w]))  # |ẋ|²_G, ⟨ẋ, w⟩_G: one ∇ψ
        nv = ar.sqrt(ar.clamp_min(sq, 0.0))
        speed2 = ar.clamp_min(sq, p.eps ** 2)
        if p.energy_cap is not None or p.energy_floor is not None:
            cut = self._ramp(x, nv) * ar.clamp_min(power, 0.0)
            w, power = w - cut / speed2 * v, power - cut
        if p.descent_budget is not None:
            grad1 = (x - ar.like(self.reference.attractor, x)) @ ar.like(self.reference.stiffness(), x)  # ∇φ₁ (K₁ sym.)
            allowed = -p.descent_budget * ar.dot(grad1, v)                                          # κ × (−φ̇₁)
            w = w - ar.clamp_min(power - allowed, 0.0) / speed2 * v
        return w

    def _ramp(self, x: Tensor, nv: Tensor) -> Tensor:
        """The cap's and floor's weight in [0, 1] on the energy-raising part of the term."""
        p = self.params
        energy = 0.5 * nv ** 2 + self.base.potential(x)[..., None]   # base.energy, from the norm at hand
        ramp = ar.zeros_like(energy)
        if p.energy_cap is not None:
            low = p.energy_cap * (1.0 - p.cap_band)
            ramp = ar.clip((energy - low) / (p.energy_cap - low), 0.0, 1.0)
        if p.energy_floor is not None:
            high = p.energy_floor * (1.0 + p.cap_band)
            ramp = ar.maximum(ramp, ar.clip((high - energy) / (high - p.energy_floor), 0.0, 1.0))
        return ramp

    def _speed(self, nv: Tensor) -> Tensor:
        """The length that divides ẋ: max(|ẋ|, eps), or sqrt(|ẋ|² + ε²) with a speed scale."""
        p = self.params
        return ar.clamp_min(nv, p.eps) if p.speed_scale is None else ar.sqrt(nv * nv + p.speed_scale ** 2)

    def _rest_force(self, x: Tensor, push: Tensor) -> Tensor:
        """The force at rest besides the friction, F: f(x, 0) + λ push (inside G⁻¹: G f(x, 0) + λ push)."""
        rest = self.base(x, ar.zeros_like(x))
        if self.params.in_metric:
            rest = (self.base.metric(x) @ rest[..., None])[..., 0]
        return rest + self.params.strength * push

    def _rest_weight(self, nv: Tensor) -> Tensor:
        """The gates' weight ε_g²/(|ẋ|² + ε_g²), |ẋ| in the term's norm, ε_g = ``gate_at_rest`` × ε."""
        slow = (self.params.gate_at_rest * self.params.speed_scale) ** 2
        return slow / (nv * nv + slow)

    def _gated(self, x: Tensor, nv: Tensor, push: Tensor) -> Tensor:
        """``push`` less its uphill part along n = K(x − x*) where a state at rest could balance it
        (|F| ≤ λ_dir, ramped out by (1 + GATE_BAND) λ_dir), weighted by ε_g²/(|ẋ|² + ε_g²)."""
        p = self.params
        n = (x - ar.like(self.base.attractor, x)) @ ar.like(self.base.stiffness(), x)      # K symmetric: ∇φ
        uphill = ar.dot(push, n) / ar.clamp_min(ar.dot(n, n), p.eps ** 2)
        near = ((1.0 + GATE_BAND) - ar.norm(self._rest_force(x, push)) / p.strength) / GATE_BAND
        weight = ar.clip(near, 0.0, 1.0) * self._rest_weight(nv)
        return push - weight * ar.clamp_min(uphill, 0.0) * n

    def _yield(self, x: Tensor, nv: Tensor, f1: Tensor, push: Tensor) -> Tensor:
        """``gate_mode="pull"``: the acceleration that caps the opposition of the base's rest force
        f(x, 0) to f₁ at ``PULL_ALLOWANCE`` × the push's own acceleration along f₁ at rest,
        weighted like the push gate (:meth:`_rest_weight`)."""
        p = self.params
        rest = self.base(x, ar.zeros_like(x))
        unit = _unit(f1, p.unit_eps)
        drive = p.strength * (self.base.solve_metric(x, push) if p.in_metric else push)  # the push at rest
        allowed = PULL_ALLOWANCE * ar.dot(drive, unit)
        excess = ar.clamp_max(ar.dot(rest, unit) + allowed, 0.0)
        return -self._rest_weight(nv) * excess * unit

    def term(self, x: Tensor, v: Tensor) -> Tensor:
        p = self.params
        f1 = self.reference(x)
        if p.norm == "metric":
            nv, nf = self.base.metric_norm(x, ar.stack([v, f1]))  # one ∇ψ for both
            push = f1 / ar.clamp_min(nf, p.unit_eps)
        else:
            nv, push = ar.norm(v), _unit(f1, p.unit_eps)
        if p.gate_at_rest is not None and p.gate_mode == "push":
            push = self._gated(x, nv, push)
        u = v / self._speed(nv) - push
        if p.in_metric:
            u = self.base.solve_metric(x, u)
        w = -p.strength * u
        if p.gate_at_rest is not None and p.gate_mode == "pull":
            w = w + self._yield(x, nv, f1, push)
        return self._capped(x, v, w) if p.limited else w

    def stuck_at_rest(self, x: Tensor) -> Tensor:
        """Which states x (B, d), at rest, the term's friction −λ_dir ẋ/|ẋ| holds there forever (B,) bool:
        the exact (Filippov) flow stays at rest iff the rest of the force F at ẋ = 0 is within the
        friction's reach, |F| ≤ λ_dir in the length the term uses — printed: F = f(x, 0) + λf₁/|f₁|;
        inside G⁻¹: F = G f(x, 0) + λf₁/|f₁|; metric unit vectors: |F|_G with F = f(x, 0) + λf₁/|f₁|_G.
        None is held with a ``speed_scale`` (no friction at rest)."""
        p = self.params
        with torch.no_grad():
            if p.speed_scale is not None:
                return ar.zeros_like(x[..., 0]) != 0
            rest = self.base(x, ar.zeros_like(x))
            f1 = self.reference(x)
            lam = p.strength
            if p.norm == "metric":
                force = rest + lam * f1 / ar.clamp_min(self.base.metric_norm(x, f1), p.unit_eps)
                return self.base.metric_norm(x, force)[..., 0] <= lam
            if p.in_metric:
                rest = (self.base.metric(x) @ rest[..., None])[..., 0]
            return ar.norm(rest + lam * _unit(f1, p.unit_eps))[..., 0] <= lam

    def rebuild(self, base: DynamicalSystem) -> "DirectionalDissipation":
        return DirectionalDissipation(base, self.reference, self.params)
