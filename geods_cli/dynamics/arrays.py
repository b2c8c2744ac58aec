"""The few array operations the deployed terms need, for torch tensors and numpy arrays alike.

Each deployed term (:mod:`geods_cli.dynamics.deployed`, :mod:`geods_cli.dynamics.directional`) is
written once against these functions, so the same code runs on a torch model (training, export,
autograd checks) and on its numpy closed forms (:class:`~geods_cli.dynamics.fast.NumpyDS`: the
robot's control loop at one state, the grid check in batches). Reductions run over the last axis and
keep it (shape (..., 1)), so a single state (d,) and a batch (B, d) take the same code.
"""

from __future__ import annotations

import numpy as np
import torch


def is_torch(a) -> bool:
    """Whether ``a`` is a torch tensor (else a numpy array or a scalar)."""
    return isinstance(a, torch.Tensor)


def like(a, ref):
    """``a`` (a tensor or an array) in the backend, dtype and device of ``ref``."""
    if is_torch(ref):
        return torch.as_tensor(a).to(ref)
    return np.asarray(a.detach().cpu().numpy() if is_torch(a) else a, dtype=np.asarray(ref).dtype)


def numpy(a) -> np.ndarray:
    """``a`` (a tensor or an array) as a float64 numpy array."""
    return np.asarray(a.detach().cpu().numpy() if is_torch(a) else a, dtype=np.float64)


def norm(a):
    """|a| over the last axis, shape (..., 1)."""
    return a.norm(dim=-1, keepdim=True) if is_torch(a) else np.sqrt((a * a).sum(-1, keepdims=True))


def dot(a, b):
    """a·b over the last axis, shape (..., 1)."""
    return (a * b).sum(-1, keepdim=True) if is_torch(a) else (a * b).sum(-1, keepdims=True)


def clamp_min(a, low: float):
    """max(a, low), elementwise."""
    return a.clamp_min(low) if is_torch(a) else np.maximum(a, low)


def clamp_max(a, high: float):
    """min(a, high), elementwise."""
    return a.clamp_max(high) if is_torch(a) else np.minimum(a, high)


def clip(a, low: float, high: float):
    """a clipped to [low, high], elementwise."""
    return a.clamp(low, high) if is_torch(a) else np.clip(a, low, high)


def maximum(a, b):
    """The elementwise maximum of two arrays of one backend."""
    return torch.maximum(a, b) if is_torch(a) else np.maximum(a, b)


def sqrt(a):
    return torch.sqrt(a) if is_torch(a) else np.sqrt(a)


def exp(a):
    return torch.exp(a) if is_torch(a) else np.exp(a)


def stack(arrays):
    """The arrays stacked on a new first axis."""
    return torch.stack(list(arrays)) if is_torch(arrays[0]) else np.stack(arrays)


def zeros_like(a):
    return torch.zeros_like(a) if is_torch(a) else np.zeros_like(a)


def tiny(a) -> float:
    """The smallest positive normal number of ``a``'s dtype (a clamp that does not underflow in float32)."""
    return float(torch.finfo(a.dtype).tiny if is_torch(a) else np.finfo(np.asarray(a).dtype).tiny)
