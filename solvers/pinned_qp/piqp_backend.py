"""PIQP (proximal interior point) behind the pinned QP: the default backend.

Fastest here and right on every infeasible candidate (benchmarks/miqp_results.md). One
``piqp.SparseSolver`` per (N, shelf) is set up once and then only updated: equality rows go to A,
the rest to G with two-sided bounds. Options are ``piqp`` settings (``eps_abs``, ``eps_rel``,
``max_iter``), set verbatim.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from solvers.pinned_qp.structure import QPData, QPStructure
from solvers.result import SolverError


class PIQPBackend:
    """A kept PIQP solver for one QP structure; ``solve(st, d) -> (status, u, seconds, iterations)``."""

    def __init__(self, options: Mapping[str, Any]) -> None:
        self.options = dict(options)
        self._solver: Any = None

    def solve(self, st: QPStructure, d: QPData) -> tuple[str, np.ndarray | None, float, int]:
        import piqp

        try:
            Aeq, G = st.block("eq", d.A_data), st.block("ineq", d.A_data)
            # an inactive mode row keeps its pattern (explicit zeros) and becomes 0 ≤ 1: PIQP warns
            # on rows infinite on both sides, and a big-M bound instead costs interior-point iterations
            h_l, h_u = d.lo[st.ineq_rows].copy(), d.hi[st.ineq_rows].copy()
            off = ~(np.isfinite(h_l) | np.isfinite(h_u))
            if off.any():
                G.data[off[G.indices]] = 0.0
                h_u[off] = 1.0
            solver = self._solver
            if solver is None:
                solver = piqp.SparseSolver()
                solver.settings.verbose = False
                for k, v in self.options.items():
                    setattr(solver.settings, k, v)
                solver.setup(st.P_upper, d.q, Aeq, d.lo[st.eq_rows], G, h_l, h_u, d.x_lb, d.x_ub)
                self._solver = solver
            else:
                solver.update(
                    c=d.q,
                    A=Aeq,
                    b=d.lo[st.eq_rows],
                    G=G,
                    h_l=h_l,
                    h_u=h_u,
                    x_l=d.x_lb,
                    x_u=d.x_ub,
                )
            status = solver.solve()
            res = solver.result
            name = str(status).split(".")[-1].lower().replace("piqp_", "")
            return name, np.array(res.x), float(res.info.run_time), int(res.info.iter)
        except (RuntimeError, ValueError, TypeError, AttributeError) as e:
            raise SolverError(f"PIQP failed on the pinned QP ({type(e).__name__}: {e})") from e
