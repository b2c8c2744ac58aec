"""The deployed forms of a trained system: query-time terms that make it fit to drive a motion
without retraining (docs/design.md §2.6–2.7).

* :class:`SpeedFloor` — a first-order flow reparametrised in time,
  ẋ = s(x) f(x), s = max(1, ρ|K(x − x*)|/|f(x)|);
* :class:`DirectionalDissipation` — a second-order system steered toward a first-order field,
  ẍ = f(x, ẋ) − λ_dir (ẋ/|ẋ| − f₁(x)/|f₁(x)|) (or G⁻¹ of it), with its options: smoothed unit
  vector, gate at rest, energy cap and floor, descent budget (all in :class:`DirectionalParams`);
* :class:`AttractorPull` — ẋ = f(x) − w exp(−τ|x − x*|²)(x − x*), a linear pull that fades away
  from the attractor.

Each form has one implementation; the directional term lives in :mod:`geods_cli.dynamics.directional`
and is re-exported here with the others. The torch systems take (B, d) tensors. Built around the numpy
closed forms of their trained fields (:func:`numpy_twin`) they are the grid check's fast path:
the same term, the same parameters, numpy fields. Each term is written once for torch tensors and
numpy arrays (:mod:`geods_cli.dynamics.arrays`): around a :class:`~geods_cli.dynamics.fast.NumpyDS`
it is the robot's control loop's form, at one state (1-D arrays) or a batch.
"""

from __future__ import annotations

from torch import Tensor

from geods_cli.config import AttractorPull
from geods_cli.dynamics.directional import (GATE_BAND, GATE_MODES, PULL_ALLOWANCE, DirectionalDissipation,
                                            DirectionalParams, check_energy_levels, check_gate)
from geods_cli.dynamics import arrays as ar
from geods_cli.dynamics.fast import NumpyDS, batched, batched_manifold, numpy_face
from geods_cli.dynamics.systems import DynamicalSystem, ManifoldField, Wrapper

__all__ = [
    "GATE_BAND",
    "GATE_MODES",
    "PULL_ALLOWANCE",
    "AttractorPull",
    "DirectionalDissipation",
    "DirectionalParams",
    "PulledToAttractor",
    "SpeedFloor",
    "check_energy_levels",
    "check_gate",
    "numpy_field",
    "numpy_twin",
]


# --------------------------------------------------------------------------------------------
# Speed floor (first order)
# --------------------------------------------------------------------------------------------


class SpeedFloor(Wrapper):
    """ẋ = s(x) f(x), s = max(1, ρ|K(x − x*)|/|f(x)|): a first-order flow never slower than ρ times
    the flat-space speed |K(x − x*)|.

    The gradient flow f = −G⁻¹K(x − x*) crawls where K(x − x*) is nearly parallel to a steep ∇ψ
    (speed |K(x − x*)|/(1 + |∇ψ|²)). A positive scalar factor only reparametrises time: the orbits
    are those of f, φ = ½(x − x*)ᵀK(x − x*) is still a strict Lyapunov function (φ̇ = s ∇φᵀf =
    −s (Kx̃)ᵀG⁻¹(Kx̃) < 0 for x̃ = x − x* ≠ 0), and x* is still the only equilibrium. Where f is at
    least ρ|K(x − x*)| fast it is f unchanged; elsewhere the speed is ρ|K(x − x*)| along f's
    direction. s is continuous and ≥ 1, so the field is Lipschitz where f is. (The paper's related
    work recalls such a rescaling in diffeomorphic DS learning to recover the demonstrated speed
    profile.)

    Parameters
    ----------
    base : ManifoldField
        A trained first-order manifold system (K and x*), or its batched numpy twin.
    floor : float
        ρ > 0, the slowest speed allowed as a fraction of |K(x − x*)|.
    eps : float
        |f| below eps is clamped (at x*, f = 0 and s = 1).

    Raises
    ------
    ValueError
        For a base of another order or kind, or a floor that is not positive.
    """

    order = 1

    def __init__(self, base: ManifoldField, floor: float, eps: float = 1e-300):
        if base.order != 1:
            raise ValueError(f"SpeedFloor reparametrises a first-order system; got order {base.order}")
        if not floor > 0:
            raise ValueError(f"the speed floor must be positive, got {floor}")
        if not isinstance(base, ManifoldField):
            raise ValueError(f"SpeedFloor needs a manifold first-order base with a stiffness K (a FirstOrderDS); "
                             f"got a {type(base).__name__}")
        super().__init__(base)
        self.floor, self.eps = float(floor), float(eps)

    def scale(self, x, f):
        """s(x) of shape (..., 1) given f = base(x) (tensors or arrays)."""
        flat = ar.norm((x - ar.like(self.base.attractor, x)) @ ar.like(self.base.stiffness(), x).T)
        tiny = max(self.eps, ar.tiny(f))  # (1e-300 underflows in float32: 0/0 at x*)
        return ar.clamp_min(self.floor * flat / ar.clamp_min(ar.norm(f), tiny), 1.0)

    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        f = self.base(x)
        return self.scale(x, f) * f

    def rebuild(self, base: ManifoldField) -> "SpeedFloor":
        """The same floor on another base system."""
        return SpeedFloor(base, self.floor, self.eps)


def numpy_twin(system):
    """The numpy batch path of ``system`` for :func:`~geods_cli.dynamics.integrate.rollout`, or None
    (callers fall back to torch).

    A :class:`DirectionalDissipation` or :class:`SpeedFloor` of plain manifold systems is the same
    form, with the same parameters, around the batched numpy twins of its fields
    (:func:`~geods_cli.dynamics.fast.batched_manifold`); any other system is
    :func:`~geods_cli.dynamics.fast.batched`'s."""
    if type(system) is DirectionalDissipation:
        base, reference = batched_manifold(system.base), batched_manifold(system.reference)
        return None if base is None or reference is None else DirectionalDissipation(base, reference, system.params)
    if type(system) is SpeedFloor:
        base = batched_manifold(system.base)
        return None if base is None else system.rebuild(base)
    if type(system) is PulledToAttractor:
        base = numpy_twin(system.base)
        return None if base is None else system.rebuild(base)
    return batched(system)


def numpy_field(system):
    """``system`` on numpy arrays, or None: the same deployed terms, with the same parameters, around
    the numpy closed forms of its trained fields (:func:`~geods_cli.dynamics.fast.numpy_face`), so
    that a numpy integrator calls it with (n, d) arrays and no tensor is made."""
    if type(system) is DirectionalDissipation:
        base, reference = numpy_face(system.base), numpy_face(system.reference)
        if not isinstance(base, NumpyDS) or not isinstance(reference, NumpyDS):
            return None
        return DirectionalDissipation(base, reference, system.params)
    if type(system) in (SpeedFloor, PulledToAttractor):
        base = numpy_field(system.base)
        return None if base is None else system.rebuild(base)
    return numpy_face(system)


# --------------------------------------------------------------------------------------------
# Attractor pull (first order)
# --------------------------------------------------------------------------------------------


class PulledToAttractor(Wrapper):
    """ẋ = f(x) − w exp(−τ|x − x*|²)(x − x*) of a first-order ``base`` (:class:`AttractorPull`).

    Raises
    ------
    ValueError
        For a base of another order.
    """

    order = 1

    def __init__(self, base: DynamicalSystem, params: AttractorPull):
        if base.order != 1:
            raise ValueError(f"the attractor pull acts on a first-order system; got order {base.order}")
        super().__init__(base)
        self.params = params

    def forward(self, x, v=None):
        e = x - ar.like(self.base.attractor, x)
        fade = ar.exp(-self.params.tau * ar.dot(e, e))
        return self.base(x) - self.params.weight * fade * e

    def rebuild(self, base: DynamicalSystem) -> "PulledToAttractor":
        """The same pull on another base system."""
        return PulledToAttractor(base, self.params)
