"""OSQP (ADMM) behind the pinned QP: the paper's backend.

Variable bounds become rows (OSQP has none). Warm-started from the previous candidate when asked
(the paper's setting); misses some feasible candidates at its iteration limit. Options are OSQP
settings (``eps_abs``, ``eps_rel``, ``max_iter``, ``polishing``), forwarded verbatim.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from solvers.pinned_qp.structure import QPData, QPStructure
from solvers.result import SolverError


class OSQPBackend:
    """A kept OSQP solver for one QP structure; ``solve(st, d) -> (status, u, seconds, iterations)``."""

    def __init__(self, options: Mapping[str, Any], warm_start: bool = True) -> None:
        self.options, self.warm_start = dict(options), warm_start
        self._solver: Any = None

    def solve(self, st: QPStructure, d: QPData) -> tuple[str, np.ndarray | None, float, int]:
        import osqp

        opts = self.options
        try:
            Afull = st.block("osqp", d.A_data)
            lo = np.concatenate([d.lo, d.x_lb[st.box_cols]])
            hi = np.concatenate([d.hi, d.x_ub[st.box_cols]])
            solver = self._solver
            if solver is None:
                solver = osqp.OSQP()
                settings = {
                    "verbose": False,
                    "eps_abs": 1e-6,
                    "eps_rel": 1e-6,
                    "max_iter": 20000,
                    "polishing": True,
                    "warm_starting": self.warm_start,
                }
                settings.update(opts)
                solver.setup(st.P_upper, d.q, Afull, lo, hi, **settings)
                self._solver = solver
            else:
                # same pattern every call (bound rows keep their 1s), so the data are in setup's order
                solver.update(q=d.q, l=lo, u=hi, Ax=Afull.data)
            res = solver.solve()
            return (
                str(res.info.status).lower(),
                (None if res.x is None else np.array(res.x)),
                float(res.info.run_time),
                int(res.info.iter),
            )
        except (RuntimeError, ValueError, TypeError) as e:
            raise SolverError(f"OSQP failed on the pinned QP ({type(e).__name__}: {e})") from e
