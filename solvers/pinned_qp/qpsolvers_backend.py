"""Any qpsolvers backend behind the pinned QP, for cross-checks (``"qpsolvers:<name>"``).

qpsolvers builds a new solver per call (no warm start), and rows with an infinite side are dropped,
so this is for checking answers, not for speed. Options are the named solver's keyword arguments.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp

from solvers.pinned_qp.structure import QPData, QPStructure
from solvers.result import SolverError


class QPSolversBackend:
    """``solve(st, d) -> (status, u, seconds, iterations)`` through ``qpsolvers.solve_problem``."""

    def __init__(self, solver_name: str, options: Mapping[str, Any]) -> None:
        self.solver_name, self.options = solver_name, dict(options)

    def solve(self, st: QPStructure, d: QPData) -> tuple[str, np.ndarray | None, float, int]:
        import qpsolvers

        A = st.full(d.A_data).copy()
        eq = st.eq_rows
        up = [r for r in st.ineq_rows if np.isfinite(d.hi[r])]
        dn = [r for r in st.ineq_rows if np.isfinite(d.lo[r])]
        G = sp.vstack([A[up], -A[dn]], format="csc")
        h = np.concatenate([d.hi[up], -d.lo[dn]])
        prob = qpsolvers.Problem(st.P, d.q, G, h, A[eq], d.lo[eq], d.x_lb, d.x_ub)
        t0 = time.perf_counter()
        try:
            sol = qpsolvers.solve_problem(prob, solver=self.solver_name, **self.options)
        except (qpsolvers.SolverNotFound, qpsolvers.ParamError, ValueError) as e:
            raise SolverError(
                f"qpsolvers backend {self.solver_name!r} failed ({type(e).__name__}: {e})"
            ) from e
        elapsed = time.perf_counter() - t0
        status = "solved" if sol.found else "not found"
        return status, (None if sol.x is None else np.asarray(sol.x)), elapsed, 0
