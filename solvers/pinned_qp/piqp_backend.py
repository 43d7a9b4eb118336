"""PIQP (proximal interior point) behind the pinned QP: the default backend.

Fastest here and right on every infeasible candidate (benchmarks/miqp_results.md). One kept PIQP
solver (:class:`solvers.persistent_qp.PersistentPIQP`) per (N, shelf) is set up once and then only
updated: equality rows go to A, the rest to G with two-sided bounds. Options are ``piqp`` settings
(``eps_abs``, ``eps_rel``, ``max_iter``), set verbatim.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from solvers.persistent_qp import PersistentPIQP
from solvers.pinned_qp.structure import QPData, QPStructure


class PIQPBackend:
    """A kept PIQP solver for one QP structure; ``solve(st, d) -> (status, u, seconds, iterations)``."""

    def __init__(self, options: Mapping[str, Any]) -> None:
        self.options = dict(options)
        self._qp = PersistentPIQP(self.options, "the pinned QP")

    def solve(self, st: QPStructure, d: QPData) -> tuple[str, np.ndarray | None, float, int]:
        Aeq, G = st.block("eq", d.A_data), st.block("ineq", d.A_data)
        # an inactive mode row keeps its pattern (explicit zeros) and becomes 0 ≤ 1: PIQP warns
        # on rows infinite on both sides, and a big-M bound instead costs interior-point iterations
        h_l, h_u = d.lo[st.ineq_rows].copy(), d.hi[st.ineq_rows].copy()
        off = ~(np.isfinite(h_l) | np.isfinite(h_u))
        if off.any():
            G.data[off[G.indices]] = 0.0
            h_u[off] = 1.0
        return self._qp.solve(st.P_upper, d.q, Aeq, d.lo[st.eq_rows], G, h_l, h_u, d.x_lb, d.x_ub)
