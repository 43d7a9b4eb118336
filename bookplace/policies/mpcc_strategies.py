"""The MPCC strategies: which MPCC leaves, in which order, and what rejects a point.

A method's MPCC is a named strategy (:data:`MPCC_STRATEGIES`, selectable per method with
``mpcc_strategy=``): IPOPT alone (the paper's rows), Uno alone, or Uno first and IPOPT when verify
(or Uno's own status) rejects Uno's point, optionally with iteration caps.
"""

from __future__ import annotations

from typing import Any

from bookplace.policies.composites import Cascade
from bookplace.policies.solver_policy import SolverPolicy

# the iteration caps of the *_capped strategies, chosen from measured distributions (60 test
# instances, benchmarks/run.py mpcc_strategies): IPOPT solves that verified took at most 79 iterations
# from the manual guess, 70 from the constructive one, 117 from a neighbour's primal-dual start;
# Uno's verified solves p90 28, at most 140; failed IPOPT solves averaged ~200 (up to 1000). On 400
# instances verified IPOPT solves reach 101 (manual), 114 (constructive), 335 (neighbour, p99 211):
# a capped route loses such a candidate, and on those 400 lost no verified success (BENCHMARKS.md)
ITERATION_CAP = 150
UNO_ITERATION_CAP = 60
MPCC_STRATEGIES: dict[str, str] = {
    "ipopt": "IPOPT alone (casadi + MUMPS), the paper's rows",
    "uno": "Uno (filtersqp preset) alone: fast, verifies less",
    "uno_then_ipopt": "Uno first; IPOPT from the same guess when verify rejects Uno's placement",
    "uno_then_ipopt_status": "Uno first; IPOPT from the same guess when Uno does not claim success",
    "uno_then_ipopt_capped": f"uno_then_ipopt with both backends capped at {ITERATION_CAP} iterations",
    "uno_rounds_then_ipopt": "Uno over every candidate first; IPOPT over them only if Uno had none verified",
    "uno_rounds_then_ipopt_capped": f"uno_rounds_then_ipopt, both capped at {ITERATION_CAP} iterations",
}
PAPER_STRATEGY = "ipopt"  # the paper's rows (mpcc_zero, mpcc_manual, knn_mpcc) keep IPOPT
# our methods' defaults, measured side by side in benchmarks/run.py mpcc_strategies (BENCHMARKS.md):
FAST_STRATEGY = "uno_then_ipopt_capped"  # one candidate (mpcc_constructive)
FAST_STRATEGY_TOP_K = "uno_rounds_then_ipopt_capped"  # a learner's top k (knn_mpcc_fast)
# bc_mpcc keeps "ipopt": from behaviour cloning's regressed x Uno is slower, not faster (60 test
# instances: verified 46 / 46 / 44 / 44, median 101 / 182 / 188 / 139 ms for ipopt / uno_then_ipopt /
# uno_rounds_then_ipopt_capped / uno_then_ipopt_capped)


def check_strategy(strategy: str) -> str:
    if strategy not in MPCC_STRATEGIES:
        raise ValueError(f"unknown MPCC strategy {strategy!r}; known: {sorted(MPCC_STRATEGIES)}")
    return strategy


def mpcc_solver(strategy: str = PAPER_STRATEGY) -> Cascade:
    """The MPCC as the named strategy: a :class:`Cascade` of MPCC leaves (one leaf for ``ipopt``)."""
    from solvers.mpcc import MPCCSettings, MPCCSolver

    check_strategy(strategy)
    cap = ITERATION_CAP if strategy.endswith("_capped") else MPCCSettings().max_iter
    ipopt = MPCCSolver(MPCCSettings(max_iter=cap)) if strategy != "uno" else None
    uno_cap = UNO_ITERATION_CAP if strategy.endswith("_capped") else MPCCSettings().max_iter
    uno = MPCCSolver(MPCCSettings(plugin="uno", max_iter=uno_cap)) if strategy != "ipopt" else None
    leaves = [leaf for leaf in (uno, ipopt) if leaf is not None]
    return Cascade(leaves, reject="status" if strategy.endswith("_status") else "verify", name=strategy)


def mpcc_policy(strategy: str, shelf: Any, **policy: Any) -> SolverPolicy:
    """A SolverPolicy over the MPCC as ``strategy``: one cascade per candidate, or (``uno_rounds_*``)
    a round of Uno over every candidate, then a round of IPOPT over them (``SolverPolicy.then``)."""
    if check_strategy(strategy).startswith("uno_rounds"):
        both = mpcc_solver(strategy.replace("uno_rounds", "uno"))
        uno, ipopt = (Cascade([leaf], name=strategy) for leaf in both.leaves)
        return SolverPolicy(uno, shelf=shelf, then=(ipopt,), **policy)
    return SolverPolicy(mpcc_solver(strategy), shelf=shelf, **policy)
