r"""Manifold dynamics in learned coordinates: the graph-of-ψ DS run in y = Φ(x).

The model
---------
:math:`\Phi: \mathbb{R}^d \to \mathbb{R}^d` is a diffeomorphism with :math:`\Phi(x^*) = 0`: a chain
:math:`\phi` of the Euclideanizing Flow's affine coupling layers
(:class:`~geods_cli.dynamics.coupling.AffineCoupling`, identity at initialisation) shifted so that the
attractor maps to the origin, :math:`\Phi(x) = \phi(x) - \phi(x^*)`. In :math:`y` the system is a
manifold DS of :mod:`geods_cli.dynamics.systems` (ψ a network on y, :math:`G_\psi = I + \nabla\psi
\nabla\psi^\top`, K and D SPD) with its attractor at the origin:

* first order: :math:`\dot y = -G_\psi(y)^{-1} K y`, pulled back :math:`\dot x = J_\Phi(x)^{-1}\dot y`;
* second order: :math:`\dot y = J_\Phi \dot x`,
  :math:`\ddot y = -G_\psi^{-1}(K y + D \dot y) - \Xi(y, \dot y)\dot y` (Theorem-1 damping; or the
  Euclidean form), pulled back :math:`\ddot x = J_\Phi^{-1}(\ddot y - \dot J_\Phi \dot x)`.

Stability by construction: :math:`\frac{d}{dt}\Phi(x(t)) = J_\Phi\dot x = \dot y`, so every motion in
x is the image under :math:`\Phi^{-1}` of a motion of the y system. First order:
:math:`V = \tfrac12 \Phi(x)^\top K \Phi(x)` has :math:`\dot V = -(Ky)^\top G_\psi^{-1} K y < 0` for
:math:`x \ne x^*`, and the field vanishes only where :math:`Ky = 0`, i.e. :math:`\Phi(x) = 0`, i.e.
:math:`x = x^*` (Φ is injective, :math:`J_\Phi` invertible: each layer's Jacobian is block
triangular with diagonal :math:`e^{s}`, :math:`|s| \le s_{max}`). Second order:
:math:`V = \tfrac12 \dot y^\top G_\psi \dot y + \tfrac12 y^\top K y` with
:math:`\dot V = -\dot y^\top D\dot y \le 0`. V is radially unbounded in y; in x it is as far as Φ is
proper, which the coupling chain is (each layer moves :math:`x_b` by a bounded scale
:math:`e^{\pm s_{max}}` and a bounded shift, so :math:`|\Phi(x)| \to \infty` as :math:`|x| \to \infty`).

Special cases (tested): with ψ ≡ 0 and K = I the first order is the Euclideanizing Flow's
``"paper"`` variant (:math:`\dot x = -J_\phi^{-1}(\phi(x) - \phi(x^*))`); with no coupling layer
(:math:`\Phi(x) = x - x^*`) it is :class:`~geods_cli.dynamics.systems.FirstOrderDS` (and the second
order :class:`~geods_cli.dynamics.systems.SecondOrderDS`) with ψ shifted by :math:`x^*`,
ψ_x(x) = ψ(x − x*) (the same ψ when :math:`x^* = 0`).

Closed forms
------------
:math:`J_\Phi^{-1} v` by the layers' triangular solves in reverse order
(:meth:`AffineCoupling.solve_jacobian`). :math:`\dot J_\Phi \dot x` is the second directional
derivative :math:`\frac{d^2}{dt^2}\Phi(x + t\dot x)|_{t=0}`, propagated through the chain with the
velocity: for a layer with input velocity u and second-order part c,
:math:`u' = J_k u`, :math:`c' = J_k c + h_k(u)` with, on the transformed block
(:math:`y_b = x_b e^{s(x_a)} + t(x_a)`, s' and s'' the first and second directional derivatives of s
along :math:`u_a`),

.. math::  h_{k,b} = 2 u_b e^{s} s' + x_b e^{s} (s'^2 + s'') + t'',

and :math:`h_{k,a} = 0`; for the random-Fourier-feature network
:math:`r = A\cos(Wx_a + \beta) + c`: :math:`r' = -A(\sin z \odot Wu_a)`,
:math:`r'' = -A(\cos z \odot (Wu_a)^2)`, and through :math:`s = s_{max}\tanh(s_{raw}/s_{max})`:
:math:`s' = q s_{raw}'`, :math:`s'' = q s_{raw}'' - 2\,\mathrm{th}\,q\,s_{raw}'^2/s_{max}`,
:math:`q = 1 - \mathrm{th}^2`. The y system's terms are those of
:class:`~geods_cli.dynamics.systems.FirstOrderDS` / :class:`~geods_cli.dynamics.systems.SecondOrderDS`
(Sherman–Morrison, the analytic jet of ψ), reused as the latent system.

Shapes: points are rows, ``x``, ``v`` (B, d).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

from geods_cli.dynamics.coupling import AffineCoupling, CouplingState, alternating_masks
from geods_cli.dynamics.spd import SPDMatrix
from geods_cli.dynamics.systems import Field, FirstOrderDS, ManifoldDS, SecondOrderDS
from geods_cli.geometry.embedding import Embedding

__all__ = ["LatentCoordinates", "LatentDS", "LatentFirstOrderDS", "LatentSecondOrderDS"]


class LatentState(NamedTuple):
    """A pass of x through Φ: ``y`` = Φ(x) (B, d) and each layer's :class:`CouplingState`."""

    y: Tensor
    states: list[CouplingState]


class LatentCoordinates(nn.Module):
    r""":math:`\Phi(x) = \phi(x) - \phi(x^*)`, :math:`\phi` a chain of ``n_layers`` affine coupling
    layers (masks :func:`~geods_cli.dynamics.coupling.alternating_masks`, RFF buffers drawn from one
    generator seeded ``seed``, as in :class:`~geods_cli.dynamics.flows.EuclideanizingFlow`, so the same
    arguments give the same layers). ``n_layers=0``: :math:`\Phi(x) = x - x^*`."""

    def __init__(self, dim: int, n_layers: int = 4, n_features: int = 64, lengthscale: float = 1.5,
                 *, seed: int = 0, s_max: float = 3.0):
        super().__init__()
        if n_layers < 0:
            raise ValueError(f"n_layers must be >= 0, got {n_layers}")
        if n_layers and dim < 2:
            raise ValueError(f"coupling layers need dim >= 2, got {dim}")
        self.dim = dim
        gen = torch.Generator().manual_seed(seed)
        masks = alternating_masks(dim, n_layers) if n_layers else []
        self.layers = nn.ModuleList(
            AffineCoupling(dim, m, n_features, lengthscale, s_max=s_max, generator=gen) for m in masks
        )

    def chain(self, x: Tensor) -> LatentState:
        r""":math:`\phi(x)` and the layers' states (for :math:`J^{-1}` and :math:`J` actions)."""
        states = []
        y = x
        for layer in self.layers:
            y, st = layer.forward_with_state(y)
            states.append(st)
        return LatentState(y, states)

    def phi(self, x: Tensor) -> Tensor:
        r""":math:`\phi(x)` alone (no states)."""
        for layer in self.layers:
            x = layer(x)
        return x

    def forward(self, x: Tensor, attractor: Tensor) -> LatentState:
        r""":math:`\Phi(x) = \phi(x) - \phi(x^*)` with the states at ``x``."""
        y, states = self.chain(x)
        return LatentState(y - self.phi(attractor.to(x.dtype).reshape(1, -1)), states)

    def solve(self, states: list[CouplingState], v: Tensor) -> Tensor:
        r""":math:`J_\Phi^{-1} v` from the states of :meth:`chain` (reverse-order layer solves)."""
        for layer, st in zip(reversed(self.layers), reversed(states)):
            v = layer.solve_jacobian(st, v)
        return v

    def apply_jacobian(self, states: list[CouplingState], v: Tensor) -> Tensor:
        r""":math:`J_\Phi v` from the states of :meth:`chain`."""
        for layer, st in zip(self.layers, states):
            v = layer.jacobian_vector(st, v)
        return v

    def jacobian(self, x: Tensor) -> Tensor:
        r"""Dense :math:`J_\Phi(x)`, ``(B, d, d)`` (diagnostics and tests)."""
        jac = torch.eye(self.dim, dtype=x.dtype, device=x.device).repeat(x.shape[0], 1, 1)
        y = x
        for layer in self.layers:
            y, st = layer.forward_with_state(y)
            jac = layer.dense_jacobian(st) @ jac
        return jac

    def inverse(self, y: Tensor, attractor: Tensor) -> Tensor:
        r""":math:`\Phi^{-1}(y)`, exact (the layers' inverses in reverse order)."""
        z = y + self.phi(attractor.to(y.dtype).reshape(1, -1))
        for layer in reversed(self.layers):
            z = layer.inverse(z)
        return z

    def velocity_jet(self, x: Tensor, v: Tensor) -> tuple[LatentState, Tensor, Tensor]:
        r""":math:`\phi(x)`'s state, :math:`J_\Phi v` and :math:`\dot J_\Phi v = \frac{d^2}{dt^2}
        \phi(x + tv)|_0` in one pass (module docstring). ``y`` of the returned state is
        :math:`\phi(x)`, not yet shifted by :math:`\phi(x^*)`."""
        states = []
        y, u = x, v
        c = torch.zeros_like(v)
        for layer in self.layers:
            y_next, st = layer.forward_with_state(y)
            h = _second_directional(layer, y, u, st)
            c = layer.jacobian_vector(st, c) + h
            u = layer.jacobian_vector(st, u)
            states.append(st)
            y = y_next
        return LatentState(y, states), u, c


def _second_directional(layer: AffineCoupling, x: Tensor, u: Tensor, st: CouplingState) -> Tensor:
    r""":math:`h_k(u) = \frac{d^2}{dt^2}\phi_k(x + tu)|_0` of one coupling layer, ``(B, d)``."""
    net = layer.net
    x_a, x_b = x.index_select(1, layer.a_idx), x.index_select(1, layer.b_idx)
    u_a, u_b = u.index_select(1, layer.a_idx), u.index_select(1, layer.b_idx)
    z = net.preactivation(x_a)  # (B, F)
    zd = u_a @ net.weight.T  # W u_a, (B, F)
    amp = net.output.weight * net.amplitude  # A, (2 n_b, F)
    r = torch.nn.functional.linear(torch.cos(z), amp, net.output.bias)
    r1 = -torch.nn.functional.linear(torch.sin(z) * zd, amp)
    r2 = -torch.nn.functional.linear(torch.cos(z) * zd * zd, amp)
    n_b = layer.n_b
    th = torch.tanh(r[:, :n_b] / layer.s_max)
    q = 1.0 - th * th
    s1 = q * r1[:, :n_b]
    s2 = q * r2[:, :n_b] - 2.0 * th * q * r1[:, :n_b] ** 2 / layer.s_max
    e = st.exp_s
    h_b = 2.0 * u_b * e * s1 + x_b * e * (s1 * s1 + s2) + r2[:, n_b:]
    return torch.zeros_like(x).index_copy(1, layer.b_idx, h_b)


class LatentDS(nn.Module, Field):
    r"""A manifold DS ``latent`` (attractor at the origin) run in the coordinates
    :math:`y = \Phi(x)` of ``coordinates``; see the module docstring. Declares :class:`Field` only:
    its metric and potential live in y, so the terms that take a
    :class:`~geods_cli.dynamics.systems.ManifoldField` (speed floor, directional dissipation) do not
    apply to it."""

    order: int

    def __init__(self, coordinates: LatentCoordinates, latent: ManifoldDS, attractor: Tensor | None = None):
        super().__init__()
        self.dim = coordinates.dim
        self.coordinates = coordinates
        self.latent = latent
        a = torch.zeros(self.dim) if attractor is None else torch.as_tensor(attractor)
        if not a.is_floating_point():
            a = a.to(torch.get_default_dtype())
        self.register_buffer("attractor", a.reshape(self.dim).clone())

    @property
    def embedding(self) -> Embedding:
        """ψ, a network on y."""
        return self.latent.embedding

    @property
    def stiffness(self) -> SPDMatrix:
        return self.latent.stiffness

    def transform(self, x: Tensor) -> Tensor:
        r""":math:`y = \Phi(x)`, (B, d)."""
        return self.coordinates(x, self.attractor).y

    def inverse(self, y: Tensor) -> Tensor:
        r""":math:`x = \Phi^{-1}(y)`, (B, d)."""
        return self.coordinates.inverse(y, self.attractor)

    def jacobian(self, x: Tensor) -> Tensor:
        r""":math:`J_\Phi(x)`, (B, d, d)."""
        return self.coordinates.jacobian(x)

    def potential(self, x: Tensor) -> Tensor:
        r""":math:`\tfrac12 \Phi(x)^\top K \Phi(x)`, (B,)."""
        return self.latent.potential(self.transform(x))


class LatentFirstOrderDS(LatentDS):
    r""":math:`\dot x = -J_\Phi(x)^{-1} G_\psi(y)^{-1} K y`, :math:`y = \Phi(x)`."""

    order = 1

    def __init__(self, coordinates: LatentCoordinates, embedding: Embedding, stiffness: SPDMatrix,
                 attractor: Tensor | None = None):
        super().__init__(coordinates, FirstOrderDS(embedding, stiffness), attractor)

    def latent_velocity(self, y: Tensor) -> Tensor:
        r""":math:`\dot y = -G_\psi(y)^{-1} K y`."""
        return self.latent(y)

    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        y, states = self.coordinates(x, self.attractor)
        return self.coordinates.solve(states, self.latent(y))

    def lyapunov(self, x: Tensor) -> Tensor:
        """V = ½ΦᵀKΦ, (B,)."""
        return self.potential(x)


class LatentSecondOrderDS(LatentDS):
    r""":math:`\ddot x = J_\Phi^{-1}(\ddot y - \dot J_\Phi\dot x)`, :math:`\ddot y` the damped
    oscillator on the graph of ψ in y (:class:`~geods_cli.dynamics.systems.SecondOrderDS`)."""

    order = 2

    def __init__(self, coordinates: LatentCoordinates, embedding: Embedding, stiffness: SPDMatrix,
                 damping: SPDMatrix, attractor: Tensor | None = None, damping_mode: str = "riemannian"):
        super().__init__(coordinates, SecondOrderDS(embedding, stiffness, damping, damping_mode=damping_mode),
                         attractor)

    @property
    def damping(self) -> SPDMatrix:
        return self.latent.damping

    def latent_state(self, x: Tensor, v: Tensor) -> tuple[Tensor, Tensor]:
        r""":math:`(y, \dot y) = (\Phi(x), J_\Phi v)`."""
        state, yd, _ = self.coordinates.velocity_jet(x, v)
        return state.y - self.coordinates.phi(self.attractor.to(x.dtype).reshape(1, -1)), yd

    def forward(self, x: Tensor, v: Tensor | None = None) -> Tensor:
        if v is None:
            raise ValueError("a second-order DS needs the velocity v")
        state, yd, jdot_v = self.coordinates.velocity_jet(x, v)
        y = state.y - self.coordinates.phi(self.attractor.to(x.dtype).reshape(1, -1))
        ydd = self.latent(y, yd)
        return self.coordinates.solve(state.states, ydd - jdot_v)

    def energy(self, x: Tensor, v: Tensor) -> Tensor:
        r""":math:`V = \tfrac12 \dot y^\top G_\psi \dot y + \tfrac12 y^\top K y`, (B,)."""
        y, yd = self.latent_state(x, v)
        return self.latent.energy(y, yd)

    def lyapunov(self, x: Tensor, v: Tensor) -> Tensor:
        return self.energy(x, v)
