"""A PIQP sparse solver kept for one sparsity pattern: set up once, then only its values updated.

Shared by the QPs whose pattern is the same for every Θ and candidate: the pinned QP's PIQP backend
(:mod:`solvers.pinned_qp.piqp_backend`) and the exact re-solve (:mod:`solvers.exact`). The problem is

    min ½ uᵀPu + qᵀu   s.t.   A u = b,   h_l ≤ G u ≤ h_u,   x_l ≤ u ≤ x_u

with P fixed at set-up. ``settings`` are ``piqp`` settings, set verbatim (``kkt_solver`` may be
given by its ``piqp.KKTSolver`` name). PIQP's own errors are raised as :class:`SolverError`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp

from solvers.result import SolverError


class PersistentPIQP:
    """``solve(...) -> (status, u, seconds, iterations)`` on one kept ``piqp.SparseSolver``.

    Args:
        settings: ``piqp`` settings, set verbatim at set-up (``verbose`` is off unless given).
        what: the QP's name in error messages (e.g. ``"the pinned QP"``).
        update_bounds: pass the variable bounds again at every update (the pinned QP's vary with
            the candidate); False keeps the set-up's (the exact re-solve's are the same every time).
    """

    def __init__(self, settings: Mapping[str, Any], what: str, update_bounds: bool = True) -> None:
        self.settings, self.what, self.update_bounds = dict(settings), what, update_bounds
        self._solver: Any = None

    def solve(
        self,
        P_upper: sp.csc_matrix,
        q: np.ndarray,
        A: sp.csc_matrix,
        b: np.ndarray,
        G: sp.csc_matrix,
        h_l: np.ndarray,
        h_u: np.ndarray,
        x_l: np.ndarray,
        x_u: np.ndarray,
    ) -> tuple[str, np.ndarray, float, int]:
        """Solve with these values (P is the set-up's); status is PIQP's, lower case (``"solved"``).

        The seconds are the wall time of PIQP's own calls (set-up or update, then solve), so that
        they count whether or not PIQP's ``compute_timings`` is on, and its update as well.
        """
        import piqp

        began = time.perf_counter()
        try:
            solver = self._solver
            if solver is None:
                solver = piqp.SparseSolver()
                solver.settings.verbose = False
                for name, value in self.settings.items():
                    if name == "kkt_solver" and isinstance(value, str):
                        value = piqp.KKTSolver.__members__[value]
                    setattr(solver.settings, name, value)
                solver.setup(P_upper, q, A, b, G, h_l, h_u, x_l, x_u)
                self._solver = solver
            elif self.update_bounds:
                solver.update(c=q, A=A, b=b, G=G, h_l=h_l, h_u=h_u, x_l=x_l, x_u=x_u)
            else:
                solver.update(c=q, A=A, b=b, G=G, h_l=h_l, h_u=h_u)
            status = solver.solve()
            seconds = time.perf_counter() - began
            res = solver.result
        except (RuntimeError, ValueError, TypeError, AttributeError, KeyError) as e:
            raise SolverError(f"PIQP failed on {self.what} ({type(e).__name__}: {e})") from e
        name = _STATUS_NAMES.get(status)
        if name is None:
            name = _STATUS_NAMES[status] = str(status).split(".")[-1].lower().replace("piqp_", "")
        return name, np.array(res.x), seconds, int(res.info.iter)


_STATUS_NAMES: dict[Any, str] = {}  # PIQP's status enum -> its lower-case name ("solved")
