"""Shared fixtures of the data tests: location of the reference data, full-length arm runs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

GOLDEN = Path(__file__).parent / "golden"


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long-running test (deselect with -m 'not slow')")


def shared_dir() -> Path:
    """``$GEODS_SHARED`` or the ``shared/`` folder next to the repository."""
    env = os.environ.get("GEODS_SHARED")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``shared/data``; skips the test where the reference data are absent (a user's clone)."""
    path = shared_dir() / "data"
    if not (path / "arm2-paper").is_dir():
        pytest.skip(f"reference data not found at {path} (set GEODS_SHARED to its parent folder)")
    return path


@pytest.fixture(scope="session")
def arm2_first_trajectories():
    """Full 20 s first trajectory of the 'demo1' and 'reference' sets, as (20001, 6) arrays
    ``q, qd, qdd``, simulated once per test run."""
    import numpy as np

    from geods_cli.data.arm2 import ARM2_SETS, simulate_arm2

    out = {}
    for key in ("demo1", "reference"):
        spec = ARM2_SETS[key]
        t, q, qd, qdd = simulate_arm2(spec.q0[0], spec.target)
        out[key] = (t, np.hstack([q, qd, qdd]))
    return out
