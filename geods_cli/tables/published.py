"""The paper's published numbers (Fichera & Billard 2024; docs/design.md §4 and the paper's appendix).

Every number here is copied from the paper's LaTeX source:
the "Evaluation results" table (rows a–f = ``arm2_demo1`` … ``arm2_demo6``), the "Training
results" table, the appendix "Ablation Study" table and the robot "Experimental results" table,
plus the DTW of the authors' stored *simulation* runs (docs/design.md §4). The published metrics were
computed by the authors' code, i.e. under the ``paper_code`` convention (:mod:`geods_cli.metrics`);
the cosine dissimilarity has one definition under both conventions.

A value is a :class:`Published` (mean, std); ``bound=True`` marks the paper's "> 10" cells, where
``mean`` is the bound and ``std`` is None.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

__all__ = [
    "Published",
    "ROWS",
    "METHODS",
    "METRICS",
    "EVALUATION",
    "TRAINING",
    "ABLATION",
    "ABLATION_LAYERS",
    "ABLATION_WIDTHS",
    "ROBOT_REAL",
    "ROBOT_SIM",
    "ROBOT_RATE_HZ",
    "PUBLISHED_CONVENTION",
    "PUBLISHED_AS",
    "published_method",
]

PUBLISHED_CONVENTION = "paper_code"
"""The convention under which the authors' code computed the published metrics."""


@dataclass(frozen=True)
class Published:
    """One published cell: ``mean ± std`` or, with ``bound``, "> mean"."""

    mean: float
    std: Optional[float] = None
    bound: bool = False

    def text(self, digits: int = 2) -> str:
        if self.bound:
            return f">{self.mean:g}"
        if self.std is None:
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} ± {self.std:.{digits}f}"

    def upper(self) -> Optional[float]:
        """mean + std (the "within one standard deviation" limit); None for a bound."""
        if self.bound:
            return None
        return self.mean + (self.std or 0.0)


# row label -> dataset name (the paper's panels (a)-(f))
ROWS: dict[str, str] = {
    "a": "arm2_demo1",
    "b": "arm2_demo2",
    "c": "arm2_demo3",
    "d": "arm2_demo4",
    "e": "arm2_demo5",
    "f": "arm2_demo6",
}
METHODS = ("euclideanizing_flow", "first_order", "second_order")

PUBLISHED_AS: dict[str, str] = {"second_order_euclidean": "second_order"}
"""Our method variants whose published column is another method's: the second-order model with the
authors' code's Euclidean damping (−Dẋ instead of Theorem 1's −G⁻¹Dẋ, docs/design.md §1) is compared with
the paper's second-order numbers, which that code produced."""


def published_method(method: str) -> str:
    """The method whose published numbers apply to ``method`` (itself unless :data:`PUBLISHED_AS`)."""
    return PUBLISHED_AS.get(method, method)
METRICS = ("rmse", "cs", "dtwd")

_P, _B = Published, Published(10.0, None, True)

# EVALUATION[row][metric][method]
EVALUATION: dict[str, dict[str, dict[str, Published]]] = {
    "a": {
        "rmse": {"euclideanizing_flow": _P(1.35, 0.66), "first_order": _P(0.40, 0.20), "second_order": _P(0.02, 0.00)},
        "cs": {"euclideanizing_flow": _P(0.04, 0.03), "first_order": _P(0.01, 0.00), "second_order": _P(0.01, 0.00)},
        "dtwd": {"euclideanizing_flow": _P(1.04, 0.89), "first_order": _P(0.20, 0.16), "second_order": _P(0.15, 0.06)},
    },
    "b": {
        "rmse": {"euclideanizing_flow": _P(6.81, 3.10), "first_order": _P(0.30, 0.07), "second_order": _P(0.02, 0.00)},
        "cs": {"euclideanizing_flow": _P(0.37, 0.25), "first_order": _P(0.01, 0.00), "second_order": _P(0.01, 0.00)},
        "dtwd": {"euclideanizing_flow": _P(2.57, 1.10), "first_order": _P(0.28, 0.07), "second_order": _P(0.70, 0.24)},
    },
    "c": {
        "rmse": {"euclideanizing_flow": _B, "first_order": _P(1.31, 0.13), "second_order": _P(0.04, 0.01)},
        "cs": {"euclideanizing_flow": _P(0.49, 0.44), "first_order": _P(0.01, 0.00), "second_order": _P(0.00, 0.00)},
        "dtwd": {"euclideanizing_flow": _B, "first_order": _P(1.59, 0.31), "second_order": _P(1.19, 0.26)},
    },
    "d": {
        "rmse": {"euclideanizing_flow": _B, "first_order": _P(1.25, 0.07), "second_order": _P(0.05, 0.01)},
        "cs": {"euclideanizing_flow": _P(0.71, 0.31), "first_order": _P(0.02, 0.00), "second_order": _P(0.00, 0.00)},
        "dtwd": {"euclideanizing_flow": _B, "first_order": _P(3.15, 0.57), "second_order": _P(2.33, 0.18)},
    },
    "e": {
        "rmse": {"euclideanizing_flow": _P(4.17, 2.79), "first_order": _P(0.72, 0.11), "second_order": _P(0.02, 0.00)},
        "cs": {"euclideanizing_flow": _P(0.03, 0.01), "first_order": _P(0.00, 0.00), "second_order": _P(0.00, 0.00)},
        "dtwd": {"euclideanizing_flow": _P(1.21, 0.48), "first_order": _P(0.26, 0.11), "second_order": _P(0.31, 0.10)},
    },
    "f": {
        "rmse": {"euclideanizing_flow": _B, "first_order": _P(0.88, 0.11), "second_order": _P(0.03, 0.00)},
        "cs": {"euclideanizing_flow": _P(0.49, 0.33), "first_order": _P(0.01, 0.00), "second_order": _P(0.00, 0.00)},
        "dtwd": {"euclideanizing_flow": _P(7.45, 5.28), "first_order": _P(5.17, 5.65), "second_order": _P(1.04, 0.45)},
    },
}

# Training results (paper table, RTX 3090): TRAINING[method][quantity]
TRAINING: dict[str, dict[str, Published]] = {
    "euclideanizing_flow": {"final_loss": _P(6.8e-4, 9.6e-4), "seconds_per_epoch": _P(0.017, 8.7e-5), "epochs": _P(4404.3, 1744.9)},
    "first_order": {"final_loss": _P(8.7e-5, 2.2e-5), "seconds_per_epoch": _P(0.003, 1.9e-4), "epochs": _P(4168.3, 797.3)},
    "second_order": {"final_loss": _P(1.1e-3, 8.5e-4), "seconds_per_epoch": _P(0.011, 1.2e-4), "epochs": _P(13257.0, 2280.3)},
}
TRAINING_MACHINE = "NVIDIA GeForce RTX 3090 (paper)"
AUTHORS_RUN_SECONDS = {"euclideanizing_flow": "35–94", "first_order": "3–10", "second_order": "22–38"}
"""Wall time of one stored run of the authors (their GPU), docs/design.md §4."""

# Appendix ablation: second-order MSE in units of 1e-3, K and D spherical and fixed, 10 runs.
ABLATION_LAYERS = (1, 2, 3, 4, 5, 6)
ABLATION_WIDTHS = (8, 16, 32, 64, 128, 256)
ABLATION_UNIT = 1e-3
_ABL = [
    [(1.935, 2.144), (0.839, 0.798), (1.317, 0.652), (0.632, 0.306), (1.066, 0.528), (0.543, 0.314)],
    [(0.209, 0.074), (1.195, 2.370), (0.133, 0.020), (0.183, 0.083), (0.159, 0.096), (2.092, 2.073)],
    [(0.335, 0.325), (0.192, 0.061), (1.093, 1.990), (0.193, 0.115), (0.477, 0.480), (3.507, 3.777)],
    [(0.232, 0.080), (0.161, 0.077), (0.121, 0.040), (0.718, 1.282), (2.094, 1.984), (1.972, 2.235)],
    [(1.226, 2.111), (0.844, 1.507), (1.221, 2.296), (0.702, 0.766), (2.564, 1.451), (2.598, 2.406)],
    [(0.686, 0.554), (1.191, 2.356), (2.318, 2.860), (2.542, 2.516), (3.887, 1.637), (7.678, 4.950)],
]
ABLATION: dict[tuple[int, int], Published] = {
    (layers, width): _P(*_ABL[i][j]) for i, layers in enumerate(ABLATION_LAYERS) for j, width in enumerate(ABLATION_WIDTHS)
}
"""(layers, width) -> MSE / 1e-3 (the paper's unit)."""

# Robot experiments (docs/design.md §4): controller -> DTWD (m, sqrt of summed squared distances)
ROBOT_CONTROLLERS = ("operational_space", "qp_ik", "qp_id")
ROBOT_REAL = {"operational_space": _P(2.26, 0.22), "qp_ik": _P(2.57, 0.10), "qp_id": _P(2.17, 0.25)}
ROBOT_SIM = {"operational_space": _P(1.21, 0.07), "qp_ik": _P(2.46, 0.09), "qp_id": _P(2.06, 0.27)}
ROBOT_RATE_HZ = {"operational_space": 1300.0, "qp_ik": 1300.0, "qp_id": 500.0}
ROBOT_ORDER = {"operational_space": 1, "qp_ik": 1, "qp_id": 2}
