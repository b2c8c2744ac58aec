r"""Euclideanizing Flows: a first-order baseline built from a learned diffeomorphism.

Reference
---------
M. A. Rana, A. Li, D. Fox, B. Boots, F. Ramos, N. Ratliff, "Euclideanizing Flows:
Diffeomorphic Reduction for Learning Stable Dynamical Systems", Proceedings of the 2nd
Conference on Learning for Dynamics and Control (L4DC), PMLR 120, 2020.

The method
----------
A diffeomorphism :math:`\phi: \mathbb{R}^d \to \mathbb{R}^d` maps the robot's coordinates
:math:`x` to a latent space :math:`y = \phi(x)` in which the motion is a gradient descent on the
quadratic potential :math:`V(y) = \tfrac12 |y - y^*|^2`, :math:`y^* = \phi(x^*)`. Pulled back:

.. math::  \dot x = -J_\phi(x)^{-1} \nabla_y V(\phi(x)) = -J_\phi(x)^{-1} (\phi(x) - \phi(x^*)),

so :math:`\dot y = J_\phi \dot x = -(y - y^*)` and :math:`V` decreases along every motion
(:math:`\dot V = -|y - y^*|^2`): global asymptotic stability at :math:`x^*` by construction.

:math:`\phi = \phi_L \circ \dots \circ \phi_1` is a chain of affine coupling layers. Layer
:math:`k` splits the coordinates into a conditioning block :math:`a` (kept) and a transformed
block :math:`b`:

.. math::  y_a = x_a, \qquad y_b = x_b \odot \exp(s(x_a)) + t(x_a),

with :math:`s, t` read off one random-Fourier-feature network
:math:`r(x_a) = L\,\sqrt{2/F}\cos(W x_a + \beta) + c`. Because the output layer :math:`(L, c)` is
initialised to zero, :math:`\phi` is the identity at the start of training and the field is
:math:`-(x - x^*)`.

Closed forms (no autodiff, no generic matrix inverse):

* Layer Jacobian, block lower-triangular in :math:`(a, b)` order,

  .. math::  J_k = \begin{bmatrix} I & 0 \\ C & \operatorname{diag}(e^{s}) \end{bmatrix},
             \quad C = \operatorname{diag}(x_b \odot e^{s})\,\partial s/\partial x_a
                       + \partial t/\partial x_a,

  with :math:`\partial r/\partial x_a = -L \operatorname{diag}(\sqrt{2/F}\sin(W x_a + \beta)) W`.
* Layer inverse-Jacobian action :math:`u = J_k^{-1} v`:
  :math:`u_a = v_a`, :math:`u_b = e^{-s} \odot (v_b - C v_a)`: :math:`C` is only
  ``(n_b, n_a)`` per point (one skinny product with :math:`\sin(W x_a + \beta)`), so a solve costs
  :math:`O(F\,n_a n_b)` per point and no ``d × d`` matrix is inverted.
* Chain: :math:`J_\phi = J_L \cdots J_1` (each at its own input) and
  :math:`J_\phi^{-1} v = J_1^{-1}(\cdots(J_L^{-1} v))`: solve in reverse layer order.
* Layer inverse: :math:`x_a = y_a`, :math:`x_b = (y_b - t(y_a)) \odot e^{-s(y_a)}`.

Index conventions (once for the module)
---------------------------------------
``B`` is the batch size, ``d`` the state dimension, ``F`` the number of Fourier features.
Points are rows: ``x`` has shape ``(B, d)``. ``J[n, i, j] = ∂y_i/∂x_j`` at point ``n``.

Numerical safeguards
--------------------
The log-scale is squashed, :math:`s = s_{max} \tanh(s_{raw} / s_{max})` (default
:math:`s_{max} = 3`, so each layer scales a coordinate by at most :math:`e^{\pm 3} \approx 20`
and :math:`\exp(s)` can never overflow). Near zero the squashing is the identity to first order,
so the identity initialisation is unaffected. The translation :math:`t` is bounded by the
output-layer weights (features are bounded by :math:`\sqrt{2/F}`).

Variants
--------
``"paper"`` — the comparison in Fichera & Billard (2024): 10 layers × 200 features, lengthscale
1.5, :math:`\dot y = -(y - y^*)`, trained with the method's optimiser (Adam, lr 1e-2, weight
decay 1e-6, MSE on velocities).

``"rana"`` — Rana et al.'s original: unit-norm latent gradient times a learned positive speed,
:math:`\dot y = -\sigma\,(y - y^*)/\sqrt{|y - y^*|^2 + \varepsilon^2}` with
:math:`\sigma = \exp(\log\sigma)` learned (:math:`\varepsilon` keeps the field smooth at the
attractor; default 1e-3 in normalised units), lengthscale 0.45, data scaled to
:math:`[-0.5, 0.5]`, Adam lr 1e-4, SmoothL1 loss, gradient clipping. The data scaling is a fixed
affine normalisation kept inside the module (:meth:`EuclideanizingFlow.set_normalisation`), so
the module takes and returns data units.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from geods_cli.dynamics.coupling import (AffineCoupling, CouplingState, RandomFourierFeatures, alternating_masks,
                                         box_normalisation, check_points)
from geods_cli.dynamics.systems import Field

__all__ = [
    "RandomFourierFeatures",
    "AffineCoupling",
    "CouplingState",
    "EuclideanizingFlow",
    "alternating_masks",
    "box_normalisation",
]

_VARIANTS = ("paper", "rana")
_DEFAULT_LENGTHSCALE = {"paper": 1.5, "rana": 0.45}


class EuclideanizingFlow(nn.Module, Field):
    r"""First-order DS :math:`\dot x = -J_\Phi(x)^{-1} \nabla_y V(\Phi(x))` (Rana et al. 2020).

    :math:`\Phi(x) = \phi((x - \text{offset}) \cdot \text{scale})` is the coupling chain behind a
    fixed affine normalisation (identity unless :meth:`set_normalisation` is called), so every
    method takes and returns data units; :math:`V(y) = \frac12 |y - \Phi(x^*)|^2`.

    Parameters
    ----------
    dim : int
        State dimension ``d >= 2``.
    n_layers : int
        Number of coupling layers (masks from :func:`alternating_masks`).
    n_features : int
        Fourier features per layer.
    lengthscale : float, optional
        RFF lengthscale, in normalised units; default 1.5 (``"paper"``) or 0.45 (``"rana"``).
    variant : {"paper", "rana"}
        ``"paper"``: :math:`\dot y = -(y - y^*)`. ``"rana"``:
        :math:`\dot y = -\sigma (y - y^*)/\sqrt{|y - y^*|^2 + \varepsilon^2}`, :math:`\sigma`
        learned as ``exp(log_speed)`` (starts at 1).
    seed : int
        Seed of the RFF frequencies and phases.
    attractor : Tensor, optional, (d,)
        :math:`x^*` in data units (default the origin); a buffer, may be overwritten in place.
    s_max : float
        Log-scale bound of every coupling layer.
    latent_eps : float
        :math:`\varepsilon` of the ``"rana"`` normalisation (normalised units).

    Attributes
    ----------
    order : int
        1 — the model returns velocities from positions.
    """

    order = 1

    def __init__(
        self,
        dim: int,
        n_layers: int = 10,
        n_features: int = 200,
        lengthscale: float | None = None,
        variant: str = "paper",
        seed: int = 0,
        attractor: Tensor | None = None,
        *,
        s_max: float = 3.0,
        latent_eps: float = 1e-3,
    ):
        super().__init__()
        if variant not in _VARIANTS:
            raise ValueError(f"variant must be one of {_VARIANTS}, got {variant!r}")
        if dim < 2:
            raise ValueError(f"EuclideanizingFlow needs dim >= 2 (coupling layers), got {dim}")
        if n_layers < 1:
            raise ValueError(f"n_layers must be >= 1, got {n_layers}")
        if not latent_eps > 0:
            raise ValueError(f"latent_eps must be positive, got {latent_eps}")
        self.dim = dim
        self.variant = variant
        if lengthscale is None:
            lengthscale = _DEFAULT_LENGTHSCALE[variant]
        self.lengthscale = float(lengthscale)
        self.latent_eps = float(latent_eps)
        gen = torch.Generator().manual_seed(seed)
        self.layers = nn.ModuleList(
            AffineCoupling(dim, m, n_features, self.lengthscale, s_max=s_max, generator=gen)
            for m in alternating_masks(dim, n_layers)
        )
        dtype = torch.get_default_dtype()
        if attractor is None:
            attractor = torch.zeros(dim, dtype=dtype)
        attractor = torch.as_tensor(attractor, dtype=dtype).reshape(-1)
        if attractor.shape != (dim,):
            raise ValueError(f"attractor must have shape ({dim},), got {tuple(attractor.shape)}")
        self.register_buffer("attractor", attractor.clone())
        self.register_buffer("offset", torch.zeros(dim, dtype=dtype))
        self.register_buffer("scale", torch.ones(dim, dtype=dtype))
        if variant == "rana":
            self.log_speed = nn.Parameter(torch.zeros((), dtype=dtype))

    # -- configuration ---------------------------------------------------------------------

    def set_normalisation(self, offset: Tensor, scale: Tensor | float) -> None:
        r"""Fix the input normalisation :math:`x_n = (x - \text{offset}) \cdot \text{scale}`.

        Rana et al. scale the data to :math:`[-0.5, 0.5]`; get ``offset, scale`` from
        :func:`box_normalisation` on the training positions. ``scale`` must be positive.
        """
        offset = torch.as_tensor(offset, dtype=self.offset.dtype).expand(self.dim)
        scale = torch.as_tensor(scale, dtype=self.scale.dtype).expand(self.dim)
        if not bool((scale > 0).all()) or not bool(torch.isfinite(scale).all()):
            raise ValueError(f"scale must be positive and finite, got {scale.tolist()}")
        self.offset.copy_(offset)
        self.scale.copy_(scale)

    @property
    def speed(self) -> Tensor:
        r"""Latent speed :math:`\sigma > 0` (``"rana"``), ``1`` for ``"paper"``."""
        if self.variant == "rana":
            return torch.exp(self.log_speed)
        return torch.ones((), dtype=self.scale.dtype, device=self.scale.device)

    # -- the diffeomorphism ------------------------------------------------------------------

    def _normalise(self, x: Tensor) -> Tensor:
        return (x - self.offset) * self.scale

    def _chain(self, x_n: Tensor) -> tuple[Tensor, list[CouplingState]]:
        states = []
        y = x_n
        for layer in self.layers:
            y, st = layer.forward_with_state(y)
            states.append(st)
        return y, states

    def _solve_chain(self, states: list[CouplingState], v: Tensor) -> Tensor:
        for layer, st in zip(reversed(self.layers), reversed(states)):
            v = layer.solve_jacobian(st, v)
        return v

    def transform(self, x: Tensor) -> Tensor:
        r""":math:`y = \Phi(x)`. ``x``: ``(B, d)`` → ``(B, d)``."""
        check_points(x, self.dim)
        y = self._normalise(x)
        for layer in self.layers:
            y = layer(y)
        return y

    def inverse(self, y: Tensor) -> Tensor:
        r""":math:`x = \Phi^{-1}(y)`, exact (layer inverses in reverse order).

        ``y``: ``(B, d)`` → ``(B, d)``.
        """
        check_points(y, self.dim, "y")
        for layer in reversed(self.layers):
            y = layer.inverse(y)
        return y / self.scale + self.offset

    def jacobian(self, x: Tensor) -> Tensor:
        r""":math:`J_\Phi(x) = J_L \cdots J_1 \operatorname{diag}(\text{scale})`, closed form.

        ``x``: ``(B, d)`` → ``(B, d, d)`` with ``J[n, i, j] = ∂Φ_i/∂x_j``.
        """
        check_points(x, self.dim)
        y = self._normalise(x)
        jac = torch.diag_embed(self.scale.expand_as(x))
        for layer in self.layers:
            y, state = layer.forward_with_state(y)
            jac = layer.dense_jacobian(state) @ jac
        return jac

    def solve_jacobian(self, x: Tensor, v: Tensor) -> Tensor:
        r""":math:`J_\Phi(x)^{-1} v` from the coupling structure (no generic solve).

        ``x, v``: ``(B, d)`` → ``(B, d)``.
        """
        check_points(x, self.dim)
        check_points(v, self.dim, "v")
        _, states = self._chain(self._normalise(x))
        return self._solve_chain(states, v) / self.scale

    def potential(self, x: Tensor) -> Tensor:
        r""":math:`V(\Phi(x)) = \frac12 |\Phi(x) - \Phi(x^*)|^2`. ``(B, d)`` → ``(B,)``."""
        y = self.transform(torch.cat([x, self.attractor.unsqueeze(0)], 0))
        return 0.5 * (y[:-1] - y[-1:]).square().sum(-1)

    def latent_velocity(self, y: Tensor, y_star: Tensor) -> Tensor:
        r"""Latent field :math:`\dot y`: ``-(y - y^*)`` (paper) or
        :math:`-\sigma (y - y^*)/\sqrt{|y - y^*|^2 + \varepsilon^2}` (rana).

        ``y``: ``(B, d)``, ``y_star``: ``(1, d)`` or ``(B, d)`` → ``(B, d)``.
        """
        diff = y - y_star
        if self.variant == "paper":
            return -diff
        norm = torch.sqrt(diff.square().sum(-1, keepdim=True) + self.latent_eps**2)
        return -self.speed * diff / norm

    def forward(self, x: Tensor) -> Tensor:
        r"""Velocity :math:`\dot x = J_\Phi(x)^{-1} \dot y(\Phi(x))`.

        One pass through the chain for ``x`` (and one for :math:`x^*`), then the per-layer
        inverse-Jacobian solves in reverse order; then :math:`\dot x = \dot x_n / \text{scale}`.

        Parameters
        ----------
        x : Tensor, (B, d)
            Positions in data units.

        Returns
        -------
        Tensor, (B, d)
            Velocities in data units.
        """
        check_points(x, self.dim)
        y, states = self._chain(self._normalise(x))
        # x* goes through the chain on its own: slicing it off a joint batch would make
        # autograd scatter every (B, F) state back into zeros (a dense backward per step)
        y_star = self.transform(self.attractor.unsqueeze(0))
        return self._solve_chain(states, self.latent_velocity(y, y_star)) / self.scale

    @torch.no_grad()
    def flow(self, x0: Tensor, times: Tensor | Sequence[float]) -> Tensor:
        r"""The exact solution :math:`x(t)` of the field from ``x0``, at ``times``: no time step.

        :math:`\Phi` maps solutions of :math:`\dot x = J_\Phi^{-1} \dot y(\Phi(x))` to those of the
        latent field (:math:`\frac{d}{dt}\Phi(x) = J_\Phi \dot x = \dot y`), which are known in
        closed form, so :math:`x(t) = \Phi^{-1}(y(t))`:

        * ``"paper"``: :math:`y(t) = y^* + (y_0 - y^*) e^{-t}`;
        * ``"rana"``: :math:`y(t) = y^* + r(t)\,(y_0 - y^*)/r_0`, a straight line to :math:`y^*`
          whose radius solves :math:`\dot r = -\sigma r/\sqrt{r^2 + \varepsilon^2}`, i.e.
          :math:`F(r(t)) = F(r_0) - \sigma t` with the increasing
          :math:`F(r) = \sqrt{r^2 + \varepsilon^2} + \varepsilon \ln\big(r / (\varepsilon + \sqrt{r^2 + \varepsilon^2})\big)`
          (:math:`F' = \sqrt{r^2 + \varepsilon^2}/r`), solved by bisection in :math:`\ln r`.

        What a time-stepped rollout of this field approaches as its step goes to zero; the grid
        check uses it to tell EF's own failures (there are none: :math:`x(t) \to x^*` from every
        start) from the integrator's (:func:`geods_cli.stability.stability_check`,
        ``method="exact"``).

        Parameters
        ----------
        x0 : Tensor, (B, d)
            Starts, data units.
        times : Tensor or sequence, (T,)
            Non-negative times (s).

        Returns
        -------
        Tensor, (T, B, d)
        """
        check_points(x0, self.dim, "x0")
        t = torch.as_tensor(times, dtype=x0.dtype, device=x0.device).reshape(-1, 1, 1)
        if (t < 0).any():
            raise ValueError("flow: times must be non-negative")
        y0 = self.transform(x0).unsqueeze(0)  # (1, B, d)
        y_star = self.transform(self.attractor.to(x0.dtype).unsqueeze(0)).unsqueeze(0)
        diff = y0 - y_star
        if self.variant == "paper":
            shrink = torch.exp(-t)  # (T, 1, 1)
        else:
            shrink = self._rana_shrink(diff.norm(dim=-1, keepdim=True), t)  # (T, B, 1)
        y = y_star + diff * shrink
        T, B, d = y.shape
        return self.inverse(y.reshape(T * B, d)).reshape(T, B, d)

    def _rana_shrink(self, r0: Tensor, t: Tensor, iters: int = 200) -> Tensor:
        """r(t)/r0 of the ``"rana"`` latent field (see :meth:`flow`); ``r0`` (1, B, 1), ``t`` (T, 1, 1)."""
        eps, sigma = self.latent_eps, float(self.speed)

        def F(log_r: Tensor) -> Tensor:
            r = torch.exp(log_r)
            s = torch.sqrt(r * r + eps * eps)
            return s + eps * (log_r - torch.log(eps + s))

        r0 = r0.clamp_min(torch.finfo(r0.dtype).tiny)
        hi = torch.log(r0).expand(t.shape[0], -1, -1).clone()
        target = F(hi) - sigma * t
        s0 = torch.sqrt(r0 * r0 + eps * eps)
        # F(r) <= s0 + eps ln r - eps ln(2 eps) for r <= r0, so F(e^lo) <= target (clamped: r ~ 1e-300 is x*)
        lo = torch.clamp((target - s0) / eps + math.log(2 * eps), min=-690.0)
        lo = torch.minimum(lo, hi)
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            above = F(mid) > target
            hi = torch.where(above, mid, hi)
            lo = torch.where(above, lo, mid)
        return torch.exp(0.5 * (lo + hi)) / r0
