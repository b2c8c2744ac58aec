"""Errors that reach the user as one clear line.

Every problem caused by input (a file, a config value, a run directory) is raised as a
:class:`GeodsError` whose message names the problem and the fix. The command line prints the
message alone (no traceback) and exits with status 2.
"""

from __future__ import annotations


class GeodsError(Exception):
    """A user-facing error: ``str(err)`` is a single line naming the problem and the fix."""

    def __init__(self, message: str, run_dir=None):
        super().__init__(" ".join(str(message).split()))
        #: the run directory the failed command created (kept, never deleted), if any
        self.run_dir = run_dir


class DataError(GeodsError):
    """Malformed or unusable demonstration data."""


class ConfigError(GeodsError):
    """An unknown or ill-typed configuration value."""


class RunError(GeodsError):
    """A missing, corrupt or already existing run directory or checkpoint."""


class TrainingDiverged(GeodsError):
    """Training produced NaN/inf or a loss that exploded; the last good state was kept."""


class Interrupted(GeodsError):
    """The user interrupted the work (Ctrl-C); what was done so far is saved."""
