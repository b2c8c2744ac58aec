"""ψ as a multilayer perceptron with an analytic forward-mode jet.

The jet propagates, layer by layer, the value h, the Jacobian ∂h/∂x (d columns) and the second
directional derivative s = d²h/dt² along a velocity v. For z = W h + b and h' = σ(z):

    ∂z = W ∂h,   t = ∂z v,   s_z = W s_h,   ∂h' = σ'(z) ∂z,   s_h' = σ'(z) s_z + σ''(z) t²

All d + 2 slots share one matrix product per layer, so a jet costs about d + 2 forward passes and
stays differentiable by autograd for training (no double backward, no Hessian).
"""

from __future__ import annotations

from typing import Callable

import torch
from torch import Tensor, nn

from geods_cli.geometry.embedding import Embedding, Jet

# name → (σ, (y, z) ↦ (σ'(z), σ''(z))) ; y = σ(z) is passed to reuse it.
_Deriv = Callable[[Tensor, Tensor], tuple[Tensor, Tensor]]


def _tanh_d(y: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
    d1 = 1.0 - y * y
    return d1, -2.0 * y * d1


def _softplus_d(y: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
    s = torch.sigmoid(z)
    return s, s * (1.0 - s)


def _sigmoid_d(y: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
    d1 = y * (1.0 - y)
    return d1, d1 * (1.0 - 2.0 * y)


def _sin_d(y: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
    return torch.cos(z), -y


ACTIVATIONS: dict[str, tuple[Callable[[Tensor], Tensor], _Deriv]] = {
    "tanh": (torch.tanh, _tanh_d),
    "softplus": (nn.functional.softplus, _softplus_d),
    "sigmoid": (torch.sigmoid, _sigmoid_d),
    "sin": (torch.sin, _sin_d),
}


class PsiMLP(Embedding):
    """ψ: R^d → R^n, an MLP d → w_1 → … → w_L → n with a smooth activation.

    Parameters
    ----------
    dim : int
        Input dimension d.
    hidden : sequence of int
        Widths of the hidden layers (the paper's code: (64, 64); its text: (32, 32)).
    activation : str
        One of :data:`ACTIVATIONS` (default ``"tanh"``).
    n_out : int
        Number of graph components n (default 1).
    init : {"default", "near_zero"}
        PyTorch's default initialisation, or default hidden layers with an output layer of
        standard deviation ``near_zero_scale`` and zero bias (ψ ≈ 0: the manifold starts flat).
    """

    def __init__(
        self,
        dim: int,
        hidden: tuple[int, ...] | list[int] = (64, 64),
        activation: str = "tanh",
        n_out: int = 1,
        init: str = "default",
        near_zero_scale: float = 1e-3,
    ):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; choose one of {sorted(ACTIVATIONS)}")
        if init not in ("default", "near_zero"):
            raise ValueError(f"unknown init {init!r}; choose 'default' or 'near_zero'")
        self.dim, self.n_out = dim, n_out
        self.hidden = tuple(int(h) for h in hidden)
        self.activation = activation
        widths = (dim, *self.hidden, n_out)
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        if init == "near_zero":
            with torch.no_grad():
                self.layers[-1].weight.normal_(0.0, near_zero_scale)
                self.layers[-1].bias.zero_()
        self._sigma, self._deriv = ACTIVATIONS[activation]

    def forward(self, x: Tensor) -> Tensor:
        h = x
        for layer in self.layers[:-1]:
            h = self._sigma(layer(h))
        return self.layers[-1](h)

    def jet(self, x: Tensor, v: Tensor | None = None) -> Jet:
        # Slots are kept slot-major, (S, B, w), so every slot is a contiguous (B, w) block:
        # value z, the d Jacobian columns ∂z/∂x_i, and along v the first (t = ∂z v) and second
        # (s) directional derivatives. One matrix product per layer moves all of them.
        d, b = self.dim, x.shape[0]
        first = self.layers[0]
        z = first(x)  # (B, w)
        jz = first.weight.t().unsqueeze(1).expand(d, b, first.weight.shape[0])  # (d, B, w)
        tz = None if v is None else v @ first.weight.t()
        sz = None
        for layer in self.layers[1:]:
            y = self._sigma(z)
            d1, d2 = self._deriv(y, z)
            jh = d1 * jz
            parts = [y.unsqueeze(0), jh]
            if v is not None:
                sh = d2 * tz * tz if sz is None else d1 * sz + d2 * tz * tz
                parts += [(d1 * tz).unsqueeze(0), sh.unsqueeze(0)]
            slots = torch.cat(parts, 0)
            out = (slots.reshape(-1, slots.shape[-1]) @ layer.weight.t()).reshape(slots.shape[0], b, -1)
            # split (not indexing): its backward concatenates instead of zero-filling `out`
            if v is None:
                z, jz = out.split([1, d], 0)
            else:
                z, jz, tz, sz = out.split([1, d, 1, 1], 0)
                tz, sz = tz[0], sz[0]
            z = z[0] + layer.bias
        grad = jz.permute(1, 2, 0)  # (B, n, d)
        if v is not None and sz is None:  # no hidden layer: ψ is affine
            sz = torch.zeros_like(z)
        return Jet(z, grad, sz)

    def extra_repr(self) -> str:
        return f"dim={self.dim}, hidden={self.hidden}, activation={self.activation!r}, n_out={self.n_out}"


