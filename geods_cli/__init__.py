"""geods: stable motion policies as dynamical systems on a learned manifold.

Implements Fichera & Billard (2024), "Learning Dynamical Systems Encoding Non-Linearity within
Space Curvature". The public Python API is re-exported here; see README.md for a tour.
"""

__version__ = "0.1.0"
