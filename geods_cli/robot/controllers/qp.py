"""The OSQP problem the QP controllers update every tick (:class:`FixedQP`: a fixed sparsity
pattern, dense-matrix updates, warm starts) and the bound intersection they share
(:func:`box_bounds`)."""

from __future__ import annotations

import numpy as np

from geods_cli.robot.controllers.settings import OSQPSettings

__all__ = ["FixedQP", "box_bounds"]


class FixedQP:
    """An OSQP problem with a fixed sparsity pattern and dense-matrix updates.

    Parameters
    ----------
    P : (n, n) ndarray
        Cost Hessian (only its upper triangle's pattern and values are used; fixed).
    A_mask : (rows, n) bool ndarray
        Structural non-zeros of A (entries that may ever be non-zero, explicit zeros kept).
    settings : OSQPSettings
    """

    def __init__(self, P: np.ndarray, A_mask: np.ndarray, settings: OSQPSettings):
        import osqp
        import scipy.sparse as sp

        n = P.shape[0]
        rows = A_mask.shape[0]
        A_t = sp.csc_matrix(A_mask.astype(float))
        A_t.sort_indices()
        self._ai = A_t.indices.copy()
        self._aj = np.repeat(np.arange(n), np.diff(A_t.indptr))
        P_csc = sp.csc_matrix(np.triu(P))
        self._new_api = hasattr(osqp, "SolverStatus")  # osqp ≥ 1.0 renamed settings
        kw = dict(verbose=False, eps_abs=settings.eps_abs, eps_rel=settings.eps_rel,
                  max_iter=settings.max_iter, adaptive_rho=settings.adaptive_rho,
                  check_termination=settings.check_termination)
        if self._new_api:
            kw.update(warm_starting=True, polishing=settings.polishing)
        else:  # pragma: no cover - osqp 0.6
            kw.update(warm_start=True, polish=settings.polishing)
        self.solver = osqp.OSQP()
        self.solver.setup(P_csc, np.zeros(n), A_t, -np.ones(rows), np.ones(rows), **kw)
        self.n, self.rows = n, rows
        self.iterations = 0
        self.run_time = 0.0
        """OSQP's own wall time of the last solve (s; setup excluded, update + solve)."""

    def update(self, A: np.ndarray, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        """New dense A (values read on the fixed pattern), linear cost and bounds."""
        self.solver.update(q=q, l=l, u=u, Ax=A[self._ai, self._aj])

    def solve(self) -> tuple[np.ndarray, str, bool, bool]:
        """Returns (x, status, solved, usable)."""
        res = self.solver.solve(raise_error=False) if self._new_api else self.solver.solve()
        info = res.info
        self.iterations = int(info.iter)
        self.run_time = float(info.run_time)
        status = str(info.status)
        solved = status == "solved"
        x = res.x
        usable = (x is not None and "infeasible" not in status and "convex" not in status
                  and bool(np.all(np.isfinite(x))))
        return x, status, solved, usable


def box_bounds(lo_list, hi_list, hard_lo, hard_hi):
    """Intersection of lower/upper bounds; where it is empty, both become the midpoint clipped to
    the hard box (so the QP stays feasible and the hard limit wins)."""
    lo = np.maximum.reduce(lo_list)
    hi = np.minimum.reduce(hi_list)
    bad = lo > hi
    if np.any(bad):
        mid = np.clip(0.5 * (lo + hi), hard_lo, hard_hi)
        lo = np.where(bad, mid, lo)
        hi = np.where(bad, mid, hi)
    return lo, hi
