"""geods: stable motion policies as dynamical systems on a learned manifold.

Implements Fichera & Billard (2024), "Learning Dynamical Systems Encoding Non-Linearity within
Space Curvature". The public Python API is re-exported here; see README.md for a tour.
"""

__version__ = "0.1.0"


def load(run_dir):
    """Load a trained run: ``geods_cli.load("runs/train/...")`` → :class:`geods_cli.runs.LoadedRun`.

    The returned object exposes ``field(x[, v])`` (the DS at a batch of states), ``psi(x)``,
    ``metric(x)``, ``attractor``, ``K``, ``D``, the torch ``model`` and the ``train``/``test``
    demonstrations.
    """
    from geods_cli.runs import load_run

    return load_run(run_dir)


__all__ = ["__version__", "load"]
