"""Solvers for the book placement MIBLP, each reformulation behind one interface.

- :mod:`solvers.model`: the MIBLP as data (layout, bounds, rows A–L, objective, exact checks);
- :mod:`solvers.mpcc`: the MPCC reformulation in casadi / IPOPT;
- :mod:`solvers.guesses`: zero, manual (before-scene) and placement-based initial guesses;
- :mod:`solvers.result`: :class:`SolveResult`, what every solver returns;
- :mod:`solvers.policy`: :class:`SolverPolicy`, a solver as an SB3-style policy.
"""

from solvers.model import FAMILIES, BookshelfModel, Layout, ModelConfig, Row
from solvers.mpcc import MPCCSettings, MPCCSolver
from solvers.policy import SolverPolicy
from solvers.result import SolveResult

__all__ = [
    "FAMILIES",
    "BookshelfModel",
    "Layout",
    "MPCCSettings",
    "MPCCSolver",
    "ModelConfig",
    "Row",
    "SolveResult",
    "SolverPolicy",
]
