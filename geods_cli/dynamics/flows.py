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
from typing import Any, NamedTuple

import torch
from torch import Tensor, nn

from geods_cli.dynamics.systems import Field

__all__ = [
    "RandomFourierFeatures",
    "AffineCoupling",
    "EuclideanizingFlow",
    "alternating_masks",
    "box_normalisation",
]

_VARIANTS = ("paper", "rana")
_DEFAULT_LENGTHSCALE = {"paper": 1.5, "rana": 0.45}


def _check_points(x: Tensor, dim: int, name: str = "x") -> None:
    if x.ndim != 2 or x.shape[1] != dim:
        raise ValueError(f"{name} must have shape (B, {dim}), got {tuple(x.shape)}")


# --------------------------------------------------------------------------------------------
# Random Fourier features
# --------------------------------------------------------------------------------------------


class RandomFourierFeatures(nn.Module):
    r"""Random-Fourier-feature network :math:`r(x) = L\,\sqrt{2/F}\cos(W x + \beta) + c`.

    The frequencies :math:`W \sim \mathcal N(0, I/\ell^2)` (shape ``(F, in_dim)``) and phases
    :math:`\beta \sim \mathcal U(0, 2\pi)` (shape ``(F,)``) are fixed buffers; the features
    approximate a squared-exponential kernel of lengthscale :math:`\ell`. The linear output
    layer ``output`` (weight :math:`L`, ``(out_dim, F)``, bias :math:`c`) is the only trainable
    part and starts at zero, so :math:`r \equiv 0` at initialisation.

    Parameters
    ----------
    in_dim, n_features, out_dim : int
        Input dimension, number of features ``F``, output dimension.
    lengthscale : float
        Kernel lengthscale :math:`\ell > 0`.
    seed : int
        Seed of the ``torch.Generator`` used when ``generator`` is not given.
    generator : torch.Generator, optional
        Draw ``W`` and ``β`` from this generator instead (the flow passes one generator through
        all its layers so one seed fixes the whole model).
    """

    def __init__(
        self,
        in_dim: int,
        n_features: int,
        lengthscale: float,
        out_dim: int,
        *,
        seed: int = 0,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        if in_dim < 1 or n_features < 1 or out_dim < 1:
            raise ValueError(
                "in_dim, n_features, out_dim must be positive, "
                f"got {in_dim}, {n_features}, {out_dim}"
            )
        if not lengthscale > 0:
            raise ValueError(f"lengthscale must be positive, got {lengthscale}")
        gen = generator if generator is not None else torch.Generator().manual_seed(seed)
        dtype = torch.get_default_dtype()
        w = torch.randn(n_features, in_dim, generator=gen, dtype=torch.float64) / lengthscale
        b = torch.rand(n_features, generator=gen, dtype=torch.float64) * (2.0 * math.pi)
        self.register_buffer("weight", w.to(dtype))  # W, (F, in_dim)
        self.register_buffer("phase", b.to(dtype))  # β, (F,)
        self.in_dim, self.n_features, self.out_dim = in_dim, n_features, out_dim
        self.lengthscale = float(lengthscale)
        self.amplitude = math.sqrt(2.0 / n_features)
        self.output = nn.Linear(n_features, out_dim)
        nn.init.zeros_(self.output.weight)
        nn.init.zeros_(self.output.bias)

    def preactivation(self, x: Tensor) -> Tensor:
        r""":math:`z = W x + \beta`. ``x``: ``(B, in_dim)`` → ``(B, F)``."""
        return torch.addmm(self.phase, x, self.weight.T)

    def forward(self, x: Tensor) -> Tensor:
        r""":math:`r(x)`. ``x``: ``(B, in_dim)`` → ``(B, out_dim)``."""
        return self.features_to_output(torch.cos(self.preactivation(x)))

    def features_to_output(self, cos_z: Tensor) -> Tensor:
        r""":math:`L \sqrt{2/F} \cos z + c` from ``cos_z`` ``(B, F)``; the amplitude is folded
        into the ``(out_dim, F)`` weight rather than the ``(B, F)`` features."""
        weight = self.output.weight * self.amplitude
        return torch.nn.functional.linear(cos_z, weight, self.output.bias)

    def value_and_jacobian(self, x: Tensor) -> tuple[Tensor, Tensor]:
        r""":math:`r(x)` ``(B, out_dim)`` and :math:`\partial r/\partial x
        = -L \operatorname{diag}(\sqrt{2/F}\sin z) W` ``(B, out_dim, in_dim)``.

        :math:`\cos z` and :math:`\sin z` come from one autograd node (:class:`_CosSin`) whose
        backward reuses them, and the Jacobian is one skinny product :math:`\sin z\, K^\top`
        with :math:`K_{(o,i),f} = -\sqrt{2/F} L_{of} W_{fi}` (``(out_dim·in_dim, F)``), so no
        ``(B, F)`` outer product is ever formed.
        """
        cos_z, sin_z = _CosSin.apply(self.preactivation(x))
        k = (-self.amplitude) * self.output.weight.unsqueeze(1) * self.weight.T.unsqueeze(0)
        jac = (sin_z @ k.reshape(-1, self.n_features).T).view(x.shape[0], self.out_dim, self.in_dim)
        return self.features_to_output(cos_z), jac

    def jacobian(self, x: Tensor) -> Tensor:
        r""":math:`\partial r/\partial x`. ``x``: ``(B, in_dim)`` → ``(B, out_dim, in_dim)``."""
        return self.value_and_jacobian(x)[1]


class _CosSin(torch.autograd.Function):
    r"""``(cos z, sin z)`` with backward :math:`\bar z = -\bar c \sin z + \bar s \cos z` from
    the saved outputs (autograd of separate ``cos``/``sin`` would evaluate both again).

    The backward is written in differentiable torch ops, so double backward works, and
    ``generate_vmap_rule`` makes it usable under ``torch.func`` (jacrev, vmap).
    """

    generate_vmap_rule = True

    @staticmethod
    def forward(z: Tensor) -> tuple[Tensor, Tensor]:
        return torch.cos(z), torch.sin(z)

    @staticmethod
    def setup_context(ctx: Any, inputs: tuple[Tensor], output: tuple[Tensor, Tensor]) -> None:
        ctx.save_for_backward(*output)

    @staticmethod
    def backward(ctx: Any, grad_cos: Tensor | None, grad_sin: Tensor | None) -> Tensor:
        cos_z, sin_z = ctx.saved_tensors
        if grad_sin is None:
            return -grad_cos * sin_z
        if grad_cos is None:
            return grad_sin * cos_z
        return torch.addcmul(grad_sin * cos_z, grad_cos, sin_z, value=-1.0)


# --------------------------------------------------------------------------------------------
# Affine coupling layer
# --------------------------------------------------------------------------------------------


class CouplingState(NamedTuple):
    r"""What one coupling layer's forward pass keeps for its Jacobian actions.

    ``coupling`` is the lower-left block :math:`C = \operatorname{diag}(x_b \odot e^{s})\,
    \partial s/\partial x_a + \partial t/\partial x_a`, ``(B, n_b, n_a)``; ``exp_s`` is
    :math:`e^{s(x_a)}`, ``(B, n_b)``.
    """

    coupling: Tensor
    exp_s: Tensor


def alternating_masks(dim: int, n_layers: int) -> list[list[bool]]:
    r"""Conditioning masks of a coupling chain (``True`` = conditioning block :math:`a`).

    Layer ``k`` uses the split :math:`A = \{0..\lfloor d/2\rfloor - 1\}`,
    :math:`B = \{\lfloor d/2\rfloor..d-1\}` with the roles of :math:`A, B` swapped on odd layers,
    so consecutive layers transform complementary blocks. For :math:`d = 2` this is exactly
    "0 conditions 1, then 1 conditions 0". For :math:`d \ge 3` the coordinates are also rotated
    by :math:`\lfloor k/2 \rfloor` so every pair of coordinates eventually conditions the other
    (with a fixed split, coordinates inside one block would never condition each other).

    Returns
    -------
    list of ``n_layers`` lists of ``dim`` booleans.
    """
    if dim < 2:
        raise ValueError(f"coupling layers need dim >= 2, got {dim}")
    n_a = dim // 2
    masks = []
    for k in range(n_layers):
        shift = (k // 2) % dim if dim >= 3 else 0
        first = [(i - shift) % dim < n_a for i in range(dim)]
        masks.append(first if k % 2 == 0 else [not m for m in first])
    return masks


class AffineCoupling(nn.Module):
    r"""Affine coupling layer :math:`y_a = x_a,\; y_b = x_b \odot e^{s(x_a)} + t(x_a)`.

    :math:`[s_{raw}, t] = r(x_a)` from one :class:`RandomFourierFeatures` network with
    ``2 n_b`` outputs (``s`` and ``t`` share the features), and
    :math:`s = s_{max}\tanh(s_{raw}/s_{max})`.

    Parameters
    ----------
    dim : int
        State dimension ``d >= 2``.
    mask : sequence of bool, length ``d``
        ``True`` marks the conditioning coordinates :math:`a` (both blocks non-empty).
    n_features : int
        Number of Fourier features ``F``.
    lengthscale : float
        RFF lengthscale.
    s_max : float
        Bound on :math:`|s|` (see module docstring).
    seed, generator
        Randomness of the RFF buffers, as in :class:`RandomFourierFeatures`.
    """

    def __init__(
        self,
        dim: int,
        mask: Sequence[bool],
        n_features: int,
        lengthscale: float,
        *,
        s_max: float = 3.0,
        seed: int = 0,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        mask = [bool(m) for m in mask]
        if len(mask) != dim:
            raise ValueError(f"mask must have {dim} entries, got {len(mask)}")
        if all(mask) or not any(mask):
            raise ValueError(
                f"mask must have both conditioning and transformed entries, got {mask}"
            )
        if not s_max > 0:
            raise ValueError(f"s_max must be positive, got {s_max}")
        self.dim = dim
        self.mask = tuple(mask)
        self.s_max = float(s_max)
        a_idx = [i for i, m in enumerate(mask) if m]
        b_idx = [i for i, m in enumerate(mask) if not m]
        self.register_buffer("a_idx", torch.tensor(a_idx, dtype=torch.long), persistent=False)
        self.register_buffer("b_idx", torch.tensor(b_idx, dtype=torch.long), persistent=False)
        self.n_b = len(b_idx)
        self.net = RandomFourierFeatures(
            len(a_idx), n_features, lengthscale, 2 * self.n_b, seed=seed, generator=generator
        )

    def _scale_shift(self, out: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``(s, t, ds/ds_raw)`` from the RFF output ``out = [s_raw, t]``, ``(B, 2 n_b)``."""
        s_raw, t = out[:, : self.n_b], out[:, self.n_b :]
        th = torch.tanh(s_raw / self.s_max)
        return self.s_max * th, t, 1.0 - th * th

    def forward_with_state(self, x: Tensor) -> tuple[Tensor, CouplingState]:
        r""":math:`y = \phi_k(x)` and the :class:`CouplingState` for the Jacobian actions.

        ``x``: ``(B, d)`` → ``y``: ``(B, d)``.
        """
        x_a, x_b = x.index_select(1, self.a_idx), x.index_select(1, self.b_idx)
        out, dr = self.net.value_and_jacobian(x_a)  # (B, 2 n_b), (B, 2 n_b, n_a)
        s, t, dsq = self._scale_shift(out)
        exp_s = torch.exp(s)
        xb_exp_s = x_b * exp_s
        coupling = (xb_exp_s * dsq).unsqueeze(-1) * dr[:, : self.n_b] + dr[:, self.n_b :]
        return x.index_copy(1, self.b_idx, xb_exp_s + t), CouplingState(coupling, exp_s)

    def forward(self, x: Tensor) -> Tensor:
        r""":math:`y = \phi_k(x)`, ``(B, d)`` → ``(B, d)``."""
        x_a, x_b = x.index_select(1, self.a_idx), x.index_select(1, self.b_idx)
        s, t, _ = self._scale_shift(self.net(x_a))
        return x.index_copy(1, self.b_idx, x_b * torch.exp(s) + t)

    def inverse(self, y: Tensor) -> Tensor:
        r"""Exact inverse :math:`x_a = y_a,\; x_b = (y_b - t(y_a)) \odot e^{-s(y_a)}`."""
        y_a, y_b = y.index_select(1, self.a_idx), y.index_select(1, self.b_idx)
        s, t, _ = self._scale_shift(self.net(y_a))
        return y.index_copy(1, self.b_idx, (y_b - t) * torch.exp(-s))

    def solve_jacobian(self, state: CouplingState, v: Tensor) -> Tensor:
        r""":math:`u = J_k(x)^{-1} v`: :math:`u_a = v_a`, :math:`u_b = e^{-s} \odot (v_b - C v_a)`.

        Parameters
        ----------
        state : CouplingState
            From :meth:`forward_with_state` at the layer input ``x``.
        v : Tensor, (B, d)

        Returns
        -------
        Tensor, (B, d)
        """
        v_a, v_b = v.index_select(1, self.a_idx), v.index_select(1, self.b_idx)
        c_va = (state.coupling @ v_a.unsqueeze(-1)).squeeze(-1)
        return v.index_copy(1, self.b_idx, (v_b - c_va) / state.exp_s)

    def jacobian_vector(self, state: CouplingState, v: Tensor) -> Tensor:
        r""":math:`J_k(x) v`: :math:`(J v)_a = v_a`, :math:`(J v)_b = e^{s} \odot v_b + C v_a`.

        ``v``: ``(B, d)`` → ``(B, d)``.
        """
        v_a, v_b = v.index_select(1, self.a_idx), v.index_select(1, self.b_idx)
        c_va = (state.coupling @ v_a.unsqueeze(-1)).squeeze(-1)
        return v.index_copy(1, self.b_idx, state.exp_s * v_b + c_va)

    def jacobian(self, x: Tensor) -> Tensor:
        r"""Dense layer Jacobian at ``x``: ``(B, d)`` → ``(B, d, d)`` (:meth:`dense_jacobian`)."""
        return self.dense_jacobian(self.forward_with_state(x)[1])

    def dense_jacobian(self, state: CouplingState) -> Tensor:
        r"""Dense layer Jacobian ``(B, d, d)``: identity on :math:`a`, :math:`C` in the
        :math:`(b, a)` block, :math:`\operatorname{diag}(e^{s})` in the :math:`(b, b)` block."""
        e = state.exp_s
        jac = torch.eye(self.dim, dtype=e.dtype, device=e.device).repeat(e.shape[0], 1, 1)
        bi, ai = self.b_idx, self.a_idx
        jac[:, bi.unsqueeze(1), ai.unsqueeze(0)] = state.coupling
        jac[:, bi, bi] = state.exp_s
        return jac


# --------------------------------------------------------------------------------------------
# The flow and its dynamical system
# --------------------------------------------------------------------------------------------


def box_normalisation(
    x: Tensor, half_width: float = 0.5, isotropic: bool = True
) -> tuple[Tensor, Tensor]:
    r"""``(offset, scale)`` that map the bounding box of ``x`` into :math:`[-h, h]^d`.

    :math:`x_n = (x - \text{offset}) \cdot \text{scale}` with offset the box centre and scale
    :math:`2h / \text{extent}` (one common factor, the largest extent, when ``isotropic``, so
    angles and the shape of the motion are preserved). ``x``: ``(N, d)`` → two ``(d,)`` tensors.
    """
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"x must have shape (N, d) with N > 0, got {tuple(x.shape)}")
    lo, hi = x.min(0).values, x.max(0).values
    extent = hi - lo
    if isotropic:
        extent = extent.max().expand_as(lo)
    extent = torch.where(extent > 0, extent, torch.ones_like(extent))
    return (lo + hi) / 2, (2.0 * half_width) / extent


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

    def recommended_optimizer(self) -> dict[str, Any]:
        """Optimiser settings of this variant (a plain dict for the training loop).

        Returns
        -------
        dict with keys ``optimizer`` ("adam"), ``lr``, ``weight_decay``, ``loss``
        ("mse" | "smooth_l1", on velocities), ``grad_clip_norm`` (``None`` = no clipping) and
        ``data_box`` (half-width the data should be normalised to, ``None`` = raw units).

        ``"paper"``: Adam lr 1e-2, weight decay 1e-6, MSE — the method's own optimiser, as in
        the paper's comparison. ``"rana"``: Adam lr 1e-4, SmoothL1, gradient norm clipped at
        1.0, data in [-0.5, 0.5] (Rana et al. 2020); weight decay 1e-6 as for the paper.
        """
        if self.variant == "paper":
            return {
                "optimizer": "adam",
                "lr": 1e-2,
                "weight_decay": 1e-6,
                "loss": "mse",
                "grad_clip_norm": None,
                "data_box": None,
            }
        return {
            "optimizer": "adam",
            "lr": 1e-4,
            "weight_decay": 1e-6,
            "loss": "smooth_l1",
            "grad_clip_norm": 1.0,
            "data_box": 0.5,
        }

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
        _check_points(x, self.dim)
        y = self._normalise(x)
        for layer in self.layers:
            y = layer(y)
        return y

    def inverse(self, y: Tensor) -> Tensor:
        r""":math:`x = \Phi^{-1}(y)`, exact (layer inverses in reverse order).

        ``y``: ``(B, d)`` → ``(B, d)``.
        """
        _check_points(y, self.dim, "y")
        for layer in reversed(self.layers):
            y = layer.inverse(y)
        return y / self.scale + self.offset

    def jacobian(self, x: Tensor) -> Tensor:
        r""":math:`J_\Phi(x) = J_L \cdots J_1 \operatorname{diag}(\text{scale})`, closed form.

        ``x``: ``(B, d)`` → ``(B, d, d)`` with ``J[n, i, j] = ∂Φ_i/∂x_j``.
        """
        _check_points(x, self.dim)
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
        _check_points(x, self.dim)
        _check_points(v, self.dim, "v")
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
        _check_points(x, self.dim)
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
        _check_points(x0, self.dim, "x0")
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
