"""Pure-torch geometry of graph embeddings: embeddings, jets, closed-form metric quantities.

No IO and no configuration here; see :mod:`geods_cli.geometry.closed_form` for the index conventions.
"""

from geods_cli.geometry.embedding import Embedding, FlatEmbedding, Jet, StackEmbedding, SumEmbedding
from geods_cli.geometry.closed_form import (
    christoffel_acceleration,
    christoffel_symbols,
    inverse_metric,
    metric,
    metric_det,
    solve_metric,
)
from geods_cli.geometry.mlp import ACTIVATIONS, PsiMLP

__all__ = [
    "ACTIVATIONS",
    "Embedding",
    "FlatEmbedding",
    "Jet",
    "PsiMLP",
    "StackEmbedding",
    "SumEmbedding",
    "christoffel_acceleration",
    "christoffel_symbols",
    "inverse_metric",
    "metric",
    "metric_det",
    "solve_metric",
]
