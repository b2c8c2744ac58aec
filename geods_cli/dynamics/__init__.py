"""Dynamical systems on learned manifolds, their integrators and baselines."""

from geods_cli.dynamics.integrate import METHODS, Rollout, rollout
from geods_cli.dynamics.spd import SPDMatrix, spd_sqrt
from geods_cli.dynamics.systems import (
    DynamicalSystem,
    FirstOrderDS,
    GeodesicDS,
    ManifoldDS,
    SecondOrderDS,
)

__all__ = [
    "METHODS",
    "DynamicalSystem",
    "FirstOrderDS",
    "GeodesicDS",
    "ManifoldDS",
    "Rollout",
    "SPDMatrix",
    "SecondOrderDS",
    "rollout",
    "spd_sqrt",
]
